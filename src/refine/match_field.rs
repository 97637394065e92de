//! The raster a window of stops is matched against: how strongly each cell is
//! occupied (blurred hits) and free (blurred free points), both in 0..1.
//!
//! Each hit adds a Gaussian of σ = [`FieldParams::hit_sigma_mm`] to a density D; the
//! stored value is 1 − e^(−D), so one hit on a cell gives ≈ 0.63 at its centre and many
//! agreeing hits saturate at 1 instead of outweighing everything else. Free points
//! likewise with [`FieldParams::free_sigma_mm`]. The raster covers the points' bounding
//! box grown by a margin; outside it both values are 0.

use crate::refine::evidence::StopEvidence;

/// Blur and cell size of a field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldParams {
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// σ of a hit's blur, mm.
    pub hit_sigma_mm: f32,
    /// σ of a free point's blur, mm.
    pub free_sigma_mm: f32,
    /// Cells beyond the points' bounding box, mm (what a match may move into).
    pub margin_mm: f32,
}

/// A match field (see the module docs). Cell (c, r) covers
/// `[origin + (c, r)·cell, origin + (c + 1, r + 1)·cell)`, row-major, row 0 = lowest y.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchField {
    /// Lower-left corner of cell (0, 0), mm.
    pub origin_mm: [f32; 2],
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// Columns (along x).
    pub cols: usize,
    /// Rows (along y).
    pub rows: usize,
    /// Occupied strength per cell, 0..1.
    pub occ: Vec<f32>,
    /// Free strength per cell, 0..1.
    pub free: Vec<f32>,
}

/// Largest side of a field, cells (a window of stops spans a few hundred mm).
pub const MAX_FIELD_SIDE: usize = 4096;

impl MatchField {
    /// The field of `hits` and `free` points (one frame, mm). `None` when there are no
    /// points at all.
    pub fn build(hits: &[[f32; 2]], free: &[[f32; 2]], p: &FieldParams) -> Option<MatchField> {
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for q in hits.iter().chain(free) {
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        if !(lo[0].is_finite() && hi[0].is_finite()) {
            return None;
        }
        let pad = p.margin_mm + 3.0 * p.hit_sigma_mm.max(p.free_sigma_mm);
        let mut f = MatchField::empty([[lo[0] - pad, lo[1] - pad], [hi[0] + pad, hi[1] + pad]], p);
        let (cols, rows) = (f.cols, f.rows);
        let mut density = vec![0.0f32; cols * rows];
        f.splat(&mut density, hits, p.hit_sigma_mm);
        for (o, &d) in f.occ.iter_mut().zip(&density) {
            if d > 0.0 {
                *o = 1.0 - (-d).exp();
            }
        }
        density.iter_mut().for_each(|d| *d = 0.0);
        f.splat(&mut density, free, p.free_sigma_mm);
        for (o, &d) in f.free.iter_mut().zip(&density) {
            if d > 0.0 {
                *o = 1.0 - (-d).exp();
            }
        }
        Some(f)
    }

    /// A field of zeros covering `[lo, hi]` (mm).
    pub fn empty([lo, hi]: [[f32; 2]; 2], p: &FieldParams) -> MatchField {
        let origin = [
            (lo[0] / p.cell_mm).floor() * p.cell_mm,
            (lo[1] / p.cell_mm).floor() * p.cell_mm,
        ];
        let side =
            |k: usize| (((hi[k] - origin[k]) / p.cell_mm).ceil() as usize).clamp(1, MAX_FIELD_SIDE);
        let (cols, rows) = (side(0), side(1));
        MatchField {
            origin_mm: origin,
            cell_mm: p.cell_mm,
            cols,
            rows,
            occ: vec![0.0; cols * rows],
            free: vec![0.0; cols * rows],
        }
    }

    /// The field of a window's evidence, each stop's points already in one frame.
    pub fn of_evidence(ev: &[StopEvidence], p: &FieldParams) -> Option<MatchField> {
        let hits: Vec<[f32; 2]> = ev.iter().flat_map(|e| e.hits.iter().copied()).collect();
        let free: Vec<[f32; 2]> = ev.iter().flat_map(|e| e.free.iter().copied()).collect();
        MatchField::build(&hits, &free, p)
    }

    fn splat(&self, density: &mut [f32], pts: &[[f32; 2]], sigma: f32) {
        // exp(−(x² + y²)/2σ²) = exp(−x²/2σ²)·exp(−y²/2σ²): one row and one column of
        // weights per point, from a table over sixteenths of a cell of where the point
        // lies in its cell (a shift of at most 1/32 of a cell).
        const SUB: usize = 16;
        let reach = (3.0 * sigma / self.cell_mm).ceil() as i64;
        let inv = 1.0 / (2.0 * sigma * sigma);
        let span = (2 * reach + 1) as usize;
        let table: Vec<f32> = (0..SUB)
            .flat_map(|f| {
                let frac = (f as f32 + 0.5) / SUB as f32;
                (0..span).map(move |k| {
                    let x = ((k as i64 - reach) as f32 + 0.5 - frac) * self.cell_mm;
                    (-(x * x) * inv).exp()
                })
            })
            .collect();
        for q in pts {
            let u = (q[0] - self.origin_mm[0]) / self.cell_mm;
            let v = (q[1] - self.origin_mm[1]) / self.cell_mm;
            let (cx, cy) = (u.floor() as i64, v.floor() as i64);
            let fx = (((u - u.floor()) * SUB as f32) as usize).min(SUB - 1);
            let fy = (((v - v.floor()) * SUB as f32) as usize).min(SUB - 1);
            let wx = &table[fx * span..(fx + 1) * span];
            let wy = &table[fy * span..(fy + 1) * span];
            let r_lo = (cy - reach).max(0);
            let r_hi = (cy + reach).min(self.rows as i64 - 1);
            let c_lo = (cx - reach).max(0);
            let c_hi = (cx + reach).min(self.cols as i64 - 1);
            if r_lo > r_hi || c_lo > c_hi {
                continue;
            }
            let k0 = (c_lo - cx + reach) as usize;
            let w_cols = &wx[k0..k0 + (c_hi - c_lo + 1) as usize];
            for r in r_lo..=r_hi {
                let w_r = wy[(r - cy + reach) as usize];
                let start = r as usize * self.cols + c_lo as usize;
                let row = &mut density[start..start + w_cols.len()];
                for (d, w) in row.iter_mut().zip(w_cols) {
                    *d += w_r * w;
                }
            }
        }
    }

    /// Shrinks the raster to the cells within `[lo, hi]` (mm; cells wholly outside
    /// are dropped).
    pub fn clip_to(&mut self, [lo, hi]: [[f32; 2]; 2]) {
        let c0 = (((lo[0] - self.origin_mm[0]) / self.cell_mm)
            .floor()
            .max(0.0) as usize)
            .min(self.cols);
        let r0 = (((lo[1] - self.origin_mm[1]) / self.cell_mm)
            .floor()
            .max(0.0) as usize)
            .min(self.rows);
        let c1 = (((hi[0] - self.origin_mm[0]) / self.cell_mm).ceil().max(0.0) as usize)
            .clamp(c0, self.cols);
        let r1 = (((hi[1] - self.origin_mm[1]) / self.cell_mm).ceil().max(0.0) as usize)
            .clamp(r0, self.rows);
        if (c0, r0, c1, r1) == (0, 0, self.cols, self.rows) {
            return;
        }
        let (cols, rows) = ((c1 - c0).max(1), (r1 - r0).max(1));
        let take = |v: &[f32]| -> Vec<f32> {
            let mut out = vec![0.0; cols * rows];
            for r in 0..rows.min(r1 - r0) {
                let src = (r0 + r) * self.cols + c0;
                out[r * cols..r * cols + (c1 - c0)].copy_from_slice(&v[src..src + (c1 - c0)]);
            }
            out
        };
        self.occ = take(&self.occ);
        self.free = take(&self.free);
        self.origin_mm = [
            self.origin_mm[0] + c0 as f32 * self.cell_mm,
            self.origin_mm[1] + r0 as f32 * self.cell_mm,
        ];
        self.cols = cols;
        self.rows = rows;
    }

    /// `(occ, free)` at a point, mm; 0 outside the raster.
    pub fn at(&self, q: [f32; 2]) -> (f32, f32) {
        let c = ((q[0] - self.origin_mm[0]) / self.cell_mm).floor();
        let r = ((q[1] - self.origin_mm[1]) / self.cell_mm).floor();
        if c < 0.0 || r < 0.0 || c >= self.cols as f32 || r >= self.rows as f32 {
            return (0.0, 0.0);
        }
        let i = r as usize * self.cols + c as usize;
        (self.occ[i], self.free[i])
    }
}
