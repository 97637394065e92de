//! A uniform grid over a world's obstacles, so that ray casts, point and disc queries
//! look only at the obstacles near them instead of scanning all of them.
//!
//! Each grid cell lists (in increasing index order) the obstacles that come within
//! `ObstacleIndex::margin` of its square. The answers are those of a linear scan
//! over [`crate::world::World::shapes`], bit for bit: every candidate is tested with
//! the same per-shape function, a ray keeps the hit with the lowest distance and, on
//! a tie, the lowest shape index; the margin (far above floating-point error) makes
//! sure the cells a query visits hold every obstacle that could change its answer.

use std::sync::OnceLock;

use super::geometry::RayHit;
use super::shape::Shape;

/// Worlds with at most this many obstacles are scanned linearly (as fast, no index).
pub const LINEAR_MAX: usize = 16;
/// Most grid cells along one axis.
const MAX_AXIS_CELLS: usize = 2048;

/// The grid.
#[derive(Debug, Clone)]
pub struct ObstacleIndex {
    /// Lower-left corner of the grid, mm.
    origin: [f64; 2],
    /// Cell edge, mm.
    cell: f64,
    cols: usize,
    rows: usize,
    /// CSR: the obstacles of cell `k` are `items[start[k]..start[k + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// How far outside a cell an obstacle may be and still be listed in it, mm.
    margin: f64,
    /// The shapes it was built for (count and buffer), to notice a changed list.
    n_shapes: usize,
    shapes_ptr: usize,
}

impl ObstacleIndex {
    /// Builds the grid, or `None` for worlds small enough to scan.
    pub fn build(shapes: &[Shape]) -> Option<ObstacleIndex> {
        let n = shapes.len();
        if n <= LINEAR_MAX || n > u32::MAX as usize {
            return None;
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for s in shapes {
            let b = s.kind.bounds();
            if !b.iter().all(|v| v.is_finite()) {
                return None;
            }
            lo = [lo[0].min(b[0]), lo[1].min(b[1])];
            hi = [hi[0].max(b[2]), hi[1].max(b[3])];
        }
        let scale = lo
            .iter()
            .chain(hi.iter())
            .fold(1.0f64, |m, v| m.max(v.abs()));
        let margin = 1e-6 * scale;
        let lo = [lo[0] - margin, lo[1] - margin];
        let hi = [hi[0] + margin, hi[1] + margin];
        let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
        // About two obstacles' worth of cells each, square cells, bounded per axis.
        let mut cell = (w * h / (2.0 * n as f64)).sqrt();
        cell = cell
            .max(w / MAX_AXIS_CELLS as f64)
            .max(h / MAX_AXIS_CELLS as f64)
            .max(margin);
        let cols = ((w / cell).ceil() as usize).clamp(1, MAX_AXIS_CELLS);
        let rows = ((h / cell).ceil() as usize).clamp(1, MAX_AXIS_CELLS);
        let half_diag = cell * std::f64::consts::FRAC_1_SQRT_2;
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (i, s) in shapes.iter().enumerate() {
            let b = s.kind.bounds();
            let c0 = axis_cell(b[0] - margin, lo[0], cell, cols);
            let c1 = axis_cell(b[2] + margin, lo[0], cell, cols);
            let r0 = axis_cell(b[1] - margin, lo[1], cell, rows);
            let r1 = axis_cell(b[3] + margin, lo[1], cell, rows);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let centre = [
                        lo[0] + (c as f64 + 0.5) * cell,
                        lo[1] + (r as f64 + 0.5) * cell,
                    ];
                    // The shape comes within `margin` of the cell's square only if its
                    // distance from the centre is at most the half diagonal + margin.
                    if s.kind.signed_distance(centre) <= half_diag + margin {
                        pairs.push(((r * cols + c) as u32, i as u32));
                    }
                }
            }
        }
        // Stable: within a cell the obstacles stay in increasing index order.
        pairs.sort_by_key(|&(k, _)| k);
        let mut start = vec![0u32; cols * rows + 1];
        for &(k, _) in &pairs {
            start[k as usize + 1] += 1;
        }
        for k in 0..cols * rows {
            start[k + 1] += start[k];
        }
        Some(ObstacleIndex {
            origin: lo,
            cell,
            cols,
            rows,
            start,
            items: pairs.into_iter().map(|(_, i)| i).collect(),
            margin,
            n_shapes: n,
            shapes_ptr: shapes.as_ptr() as usize,
        })
    }

    /// Was it built for this very list (same buffer, same length)?
    pub fn matches(&self, shapes: &[Shape]) -> bool {
        self.n_shapes == shapes.len() && self.shapes_ptr == shapes.as_ptr() as usize
    }

    fn cell_items(&self, c: usize, r: usize) -> &[u32] {
        let k = r * self.cols + c;
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// The range of cells along x (or y) that `[a, b]` overlaps, or `None` when it
    /// misses the grid.
    fn span(&self, a: f64, b: f64, axis: usize) -> Option<(usize, usize)> {
        let n = if axis == 0 { self.cols } else { self.rows };
        let end = self.origin[axis] + n as f64 * self.cell;
        if b < self.origin[axis] || a > end {
            return None;
        }
        Some((
            axis_cell(a, self.origin[axis], self.cell, n),
            axis_cell(b, self.origin[axis], self.cell, n),
        ))
    }

    /// Is `p` inside an obstacle? Same answer as `shapes.iter().any(contains)`;
    /// `None` for a non-finite point (the caller scans: NaN arithmetic has its own
    /// answers).
    pub fn in_obstacle(&self, shapes: &[Shape], p: [f64; 2]) -> Option<bool> {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        let (Some((c, _)), Some((r, _))) = (self.span(p[0], p[0], 0), self.span(p[1], p[1], 1))
        else {
            return Some(false);
        };
        Some(
            self.cell_items(c, r)
                .iter()
                .any(|&i| shapes[i as usize].kind.contains(p)),
        )
    }

    /// Are all obstacles at least `radius` from `p` (signed distance ≥ radius)? Same
    /// answer as the linear scan; `None` when the disc spans so many cells that the
    /// scan is cheaper.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN answers as the scan's
    pub fn clear_of_all(&self, shapes: &[Shape], p: [f64; 2], radius: f64) -> Option<bool> {
        if !(p[0].is_finite() && p[1].is_finite() && radius.is_finite()) {
            return None;
        }
        let reach = radius.max(0.0) + self.margin;
        let (Some((c0, c1)), Some((r0, r1))) = (
            self.span(p[0] - reach, p[0] + reach, 0),
            self.span(p[1] - reach, p[1] + reach, 1),
        ) else {
            return Some(true);
        };
        if (c1 - c0 + 1) * (r1 - r0 + 1) > shapes.len() {
            return None;
        }
        for r in r0..=r1 {
            for c in c0..=c1 {
                for &i in self.cell_items(c, r) {
                    // Negated as the scan's `all(d >= radius)` (the same for NaN).
                    if !(shapes[i as usize].kind.signed_distance(p) >= radius) {
                        return Some(false);
                    }
                }
            }
        }
        Some(true)
    }

    /// The first obstacle along `origin + t·dir`, 0 < t ≤ `max_mm`: the same hit as the
    /// linear scan (lowest t, then lowest shape index). `None` as the outer value when
    /// the inputs are not finite (the caller scans).
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN ranges end the walk
    pub fn ray_cast(
        &self,
        shapes: &[Shape],
        origin: [f64; 2],
        dir: [f64; 2],
        max_mm: f64,
    ) -> Option<Option<RayHit>> {
        if !origin.iter().chain(dir.iter()).all(|v| v.is_finite()) || max_mm.is_nan() {
            return None;
        }
        // Clip [0, max] to the grid's box (slabs).
        let mut t0 = 0.0f64;
        let mut t1 = max_mm;
        let n = [self.cols, self.rows];
        for a in 0..2 {
            let lo = self.origin[a];
            let hi = lo + n[a] as f64 * self.cell;
            if dir[a] == 0.0 {
                if origin[a] < lo || origin[a] > hi {
                    return Some(None);
                }
            } else {
                let ta = (lo - origin[a]) / dir[a];
                let tb = (hi - origin[a]) / dir[a];
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
        }
        if !(t0 <= t1) {
            return Some(None);
        }
        // The start cell, then a DDA walk; cell boundaries are computed afresh at each
        // step (no accumulated error).
        let at = |t: f64, a: usize| origin[a] + t * dir[a];
        let mut cell = [0usize; 2];
        for a in 0..2 {
            cell[a] = axis_cell(at(t0, a), self.origin[a], self.cell, n[a]);
        }
        let step: [i64; 2] = [
            if dir[0] > 0.0 {
                1
            } else if dir[0] < 0.0 {
                -1
            } else {
                0
            },
            if dir[1] > 0.0 {
                1
            } else if dir[1] < 0.0 {
                -1
            } else {
                0
            },
        ];
        let mut best: Option<(f64, usize, [f64; 2])> = None;
        let still = step == [0, 0];
        loop {
            for &i in self.cell_items(cell[0], cell[1]) {
                let i = i as usize;
                if let Some((t, nrm)) = shapes[i].kind.ray_cast(origin, dir) {
                    let better = match best {
                        None => true,
                        Some((bt, bi, _)) => t < bt || (t == bt && i < bi),
                    };
                    if t <= max_mm && better {
                        best = Some((t, i, nrm));
                    }
                }
            }
            // Where the ray leaves this cell.
            let mut t_exit = [f64::INFINITY; 2];
            for a in 0..2 {
                if step[a] != 0 {
                    let edge = self.origin[a]
                        + (cell[a] as f64 + if step[a] > 0 { 1.0 } else { 0.0 }) * self.cell;
                    t_exit[a] = (edge - origin[a]) / dir[a];
                }
            }
            let leave = t_exit[0].min(t_exit[1]);
            if let Some((bt, _, _)) = best {
                // Every obstacle hit before `leave` lies in (or within the margin of) a
                // cell visited so far.
                if bt <= leave {
                    break;
                }
            }
            if still || !(leave <= t1) {
                break;
            }
            let a = if t_exit[0] <= t_exit[1] { 0 } else { 1 };
            let next = cell[a] as i64 + step[a];
            if next < 0 || next >= n[a] as i64 {
                break;
            }
            cell[a] = next as usize;
        }
        Some(best.map(|(t, i, nrm)| RayHit {
            distance_mm: t,
            normal: nrm,
            reflectivity: shapes[i].reflectivity,
            shape: i,
        }))
    }
}

/// The cell along one axis holding coordinate `v`, clamped to `[0, n − 1]`.
#[inline]
fn axis_cell(v: f64, origin: f64, cell: f64, n: usize) -> usize {
    let k = ((v - origin) / cell).floor();
    if k.is_nan() || k <= 0.0 {
        0
    } else if k >= (n - 1) as f64 {
        n - 1
    } else {
        k as usize
    }
}

/// A world's lazily built index. Cloning gives an empty one (the clone's shapes live
/// elsewhere, so it builds its own on first use); it takes no part in equality.
#[derive(Default)]
pub struct IndexCell(OnceLock<Option<ObstacleIndex>>);

impl IndexCell {
    /// The index for `shapes`, built on first use; `None` when the world is small or
    /// `shapes` changed since it was built (the caller then scans).
    pub fn get(&self, shapes: &[Shape]) -> Option<&ObstacleIndex> {
        self.0
            .get_or_init(|| ObstacleIndex::build(shapes))
            .as_ref()
            .filter(|ix| ix.matches(shapes))
    }
}

impl Clone for IndexCell {
    fn clone(&self) -> Self {
        IndexCell::default()
    }
}

impl PartialEq for IndexCell {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for IndexCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.get() {
            Some(Some(ix)) => write!(f, "grid {}x{}", ix.cols, ix.rows),
            _ => f.write_str("linear"),
        }
    }
}
