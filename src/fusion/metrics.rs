//! Map quality against the ground truth (docs/quality.md).
//!
//! The **evaluation region** is what the robot could ever sense: the free cells
//! 4-connected to the start cell (a flood fill over the truth raster) plus the occupied
//! cells within [`WALL_FACE_MM`] of them (the faces of walls and obstacles; distance
//! between cell centres, by an exact Euclidean distance transform). The metrics are
//! taken over the region's *observed* cells (touched by some fused local map);
//! coverage is the observed share of the region.
//!
//! All grids are row-major with row 0 = lowest y, like [`crate::fusion::GlobalMap`].

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Occupied cells within this distance (mm, centre to centre) of a reachable free
/// cell belong to the evaluation region ("within 10 mm", docs/quality.md). With cells
/// coarser than this, the distance is one cell, so wall faces are never dropped.
pub const WALL_FACE_MM: f64 = 10.0;

/// Quality of a map over the observed evaluation region (docs/quality.md). Metrics that are
/// undefined for the cells at hand (e.g. AUC with only one class) are `None` (`null`
/// in JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMetrics {
    /// Share of observed region cells classified right, occupied iff p > 0.5.
    pub accuracy: Option<f64>,
    /// Brier score: mean (p − g)² (0 best, 1 worst).
    pub brier: Option<f64>,
    /// ROC AUC of p against g (rank-based, ties count ½); 1 perfect, 0.5 no skill.
    pub roc_auc: Option<f64>,
    /// IoU of the occupied class: |{p > 0.5} ∩ {g = 1}| / |{p > 0.5} ∪ {g = 1}|.
    pub iou_occupied: Option<f64>,
    /// Martin–Moravec score: Σ (p − g)² over the cells where p or g is not ½
    /// (lower is better; a sum, so it grows with the observed area).
    pub martin_moravec: f64,
    /// Baron's cross-correlation (E\[pg\] − E\[p\]E\[g\]) / (σ_p σ_g), in [−1, 1].
    pub baron_correlation: Option<f64>,
    /// Observed share of the evaluation region, in [0, 1].
    pub coverage: f64,
    /// Cells in the evaluation region.
    pub region_cells: usize,
    /// Observed cells of the region (the cells the metrics are taken over).
    pub observed_cells: usize,
    /// Observed region cells that are occupied in the truth.
    pub observed_occupied_cells: usize,
    /// Observed region cells that are free in the truth.
    pub observed_free_cells: usize,
    /// Observed region cells the map calls occupied (p > 0.5).
    pub predicted_occupied_cells: usize,
}

/// The evaluation region: `truth` is row-major (row 0 = lowest y), nonzero = occupied;
/// `start_cell` is (col, row) of the robot's start; `cell_mm` the cell edge (mm).
///
/// Returns a mask of the region: reachable free cells (4-connected flood fill from
/// `start_cell`) and the occupied cells whose centre lies within
/// max([`WALL_FACE_MM`], one cell) of a reachable free cell's centre.
///
/// Errors (`Usage`) if the start cell is outside the grid or occupied.
///
/// # Panics
/// If `truth.len() != cols·rows` (a bug in the caller).
pub fn evaluation_region(
    truth: &[u8],
    cols: usize,
    rows: usize,
    start_cell: (usize, usize),
    cell_mm: f32,
) -> Result<Vec<bool>> {
    assert_eq!(truth.len(), cols * rows, "evaluation_region: size mismatch");
    let (sc, sr) = start_cell;
    if sc >= cols || sr >= rows {
        return Err(Error::Usage(format!(
            "metrics: start cell ({sc}, {sr}) lies outside the {cols}×{rows} map"
        )));
    }
    if truth[sr * cols + sc] != 0 {
        return Err(Error::Usage(format!(
            "metrics: start cell ({sc}, {sr}) is occupied in the ground truth"
        )));
    }
    if !(cell_mm.is_finite() && cell_mm > 0.0) {
        return Err(Error::Usage(format!(
            "metrics: cell size {cell_mm} mm is not positive"
        )));
    }

    let mut region = reachable_free(truth, cols, rows, start_cell);

    // Occupied cells near the reachable free space.
    let d2 = squared_distance_to(&region, cols, rows);
    let radius_cells = (WALL_FACE_MM / f64::from(cell_mm)).max(1.0);
    let limit = radius_cells * radius_cells * (1.0 + 1e-9);
    for (i, cell) in region.iter_mut().enumerate() {
        if truth[i] != 0 && d2[i] <= limit {
            *cell = true;
        }
    }
    Ok(region)
}

/// The free cells (truth 0) 4-connected to `start_cell` (col, row), by flood fill; all
/// `false` when the start cell is outside the grid or occupied.
pub fn reachable_free(
    truth: &[u8],
    cols: usize,
    rows: usize,
    start_cell: (usize, usize),
) -> Vec<bool> {
    let mut region = vec![false; cols * rows];
    let (sc, sr) = start_cell;
    if sc >= cols || sr >= rows || truth[sr * cols + sc] != 0 {
        return region;
    }
    let mut stack = vec![sr * cols + sc];
    region[sr * cols + sc] = true;
    while let Some(i) = stack.pop() {
        let (c, r) = (i % cols, i / cols);
        let mut visit = |j: usize| {
            if !region[j] && truth[j] == 0 {
                region[j] = true;
                stack.push(j);
            }
        };
        if c > 0 {
            visit(i - 1);
        }
        if c + 1 < cols {
            visit(i + 1);
        }
        if r > 0 {
            visit(i - cols);
        }
        if r + 1 < rows {
            visit(i + cols);
        }
    }
    region
}

/// Squared Euclidean distance (in cells²) from every cell's centre to the nearest
/// `true` cell's centre (∞ if there is none): Felzenszwalb–Huttenlocher's exact
/// distance transform, separable, O(cols·rows).
///
/// Hand-written on purpose: `imageproc`'s `euclidean_squared_distance_transform` is the
/// same algorithm, but it takes and returns `image` buffers (a copy of the map each
/// way) and brings `nalgebra` and some 25 crates for these 60 lines; here "no site at
/// all" is ∞, which the metrics rely on.
pub fn squared_distance_to(sites: &[bool], cols: usize, rows: usize) -> Vec<f64> {
    assert_eq!(
        sites.len(),
        cols * rows,
        "squared_distance_to: size mismatch"
    );
    let mut d: Vec<f64> = sites
        .iter()
        .map(|&s| if s { 0.0 } else { f64::INFINITY })
        .collect();
    let n = cols.max(rows);
    let mut f = vec![0.0; n];
    let mut out = vec![0.0; n];
    let mut v = Vec::with_capacity(n);
    let mut z = Vec::with_capacity(n);
    // Along y (each column), then along x (each row).
    for c in 0..cols {
        for r in 0..rows {
            f[r] = d[r * cols + c];
        }
        distance_1d(&f[..rows], &mut out[..rows], &mut v, &mut z);
        for r in 0..rows {
            d[r * cols + c] = out[r];
        }
    }
    for r in 0..rows {
        let line = &mut d[r * cols..(r + 1) * cols];
        f[..cols].copy_from_slice(line);
        distance_1d(&f[..cols], &mut out[..cols], &mut v, &mut z);
        line.copy_from_slice(&out[..cols]);
    }
    d
}

/// 1-D squared distance transform of sampled function `f` (∞ = no site): out[q] =
/// min_p (q − p)² + f[p], by the lower envelope of parabolas over the finite sites.
fn distance_1d(f: &[f64], out: &mut [f64], v: &mut Vec<usize>, z: &mut Vec<f64>) {
    v.clear();
    z.clear();
    for (q, &fq) in f.iter().enumerate() {
        if !fq.is_finite() {
            continue;
        }
        let qf = q as f64;
        let s = loop {
            let Some(&p) = v.last() else {
                break f64::NEG_INFINITY;
            };
            let pf = p as f64;
            let s = ((fq + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
            if s <= z[z.len() - 1] {
                v.pop();
                z.pop();
            } else {
                break s;
            }
        };
        v.push(q);
        z.push(s);
    }
    if v.is_empty() {
        out.fill(f64::INFINITY);
        return;
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        let qf = q as f64;
        while k + 1 < v.len() && z[k + 1] < qf {
            k += 1;
        }
        let dq = qf - v[k] as f64;
        *o = dq * dq + f[v[k]];
    }
}

/// The metrics of map `probs` against `truth` over the cells where both `region` and
/// `observed` are true (all four row-major, same geometry; truth nonzero = occupied).
///
/// # Panics
/// If the four slices differ in length.
pub fn region_metrics(
    probs: &[f32],
    truth: &[u8],
    region: &[bool],
    observed: &[bool],
) -> MapMetrics {
    let n_all = probs.len();
    assert!(
        truth.len() == n_all && region.len() == n_all && observed.len() == n_all,
        "region_metrics: size mismatch"
    );
    let region_cells = region.iter().filter(|&&r| r).count();
    let cells: Vec<(f64, bool)> = (0..n_all)
        .filter(|&i| region[i] && observed[i])
        .map(|i| (f64::from(probs[i]), truth[i] != 0))
        .collect();
    let n = cells.len();
    let n_occ = cells.iter().filter(|c| c.1).count();
    let n_free = n - n_occ;

    let mut correct = 0usize;
    let mut sq_sum = 0.0f64;
    let mut mm = 0.0f64;
    let (mut tp, mut fp, mut fnn) = (0usize, 0usize, 0usize);
    for &(p, occ) in &cells {
        let g = if occ { 1.0 } else { 0.0 };
        let pred = p > 0.5;
        if pred == occ {
            correct += 1;
        }
        match (pred, occ) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fnn += 1,
            (false, false) => {}
        }
        let e = (p - g) * (p - g);
        sq_sum += e;
        if p != 0.5 || g != 0.5 {
            mm += e;
        }
    }
    let nf = n as f64;
    let union = tp + fp + fnn;
    MapMetrics {
        accuracy: (n > 0).then(|| correct as f64 / nf),
        brier: (n > 0).then(|| sq_sum / nf),
        roc_auc: roc_auc(&cells),
        iou_occupied: (union > 0).then(|| tp as f64 / union as f64),
        martin_moravec: mm,
        baron_correlation: baron_correlation(&cells),
        coverage: if region_cells > 0 {
            n as f64 / region_cells as f64
        } else {
            0.0
        },
        region_cells,
        observed_cells: n,
        observed_occupied_cells: n_occ,
        observed_free_cells: n_free,
        predicted_occupied_cells: tp + fp,
    }
}

/// Region and metrics in one call: [`evaluation_region`] then [`region_metrics`].
/// `probs`, `truth` and `observed` are row-major (row 0 = lowest y), `cols × rows`;
/// `start_cell` is (col, row); `cell_mm` the cell edge in mm.
///
/// # Panics
/// If a slice is not `cols·rows` long.
pub fn map_metrics(
    probs: &[f32],
    truth: &[u8],
    cols: usize,
    rows: usize,
    start_cell: (usize, usize),
    cell_mm: f32,
    observed: &[bool],
) -> Result<MapMetrics> {
    assert_eq!(probs.len(), cols * rows, "map_metrics: size mismatch");
    let region = evaluation_region(truth, cols, rows, start_cell, cell_mm)?;
    Ok(region_metrics(probs, truth, &region, observed))
}

/// ROC AUC by the rank-sum (Mann–Whitney) formula with mid-ranks for ties:
/// (R₊ − n₊(n₊+1)/2) / (n₊ n₋). O(n log n). `None` without both classes.
pub fn roc_auc(cells: &[(f64, bool)]) -> Option<f64> {
    let n_pos = cells.iter().filter(|c| c.1).count();
    let n_neg = cells.len() - n_pos;
    if n_pos == 0 || n_neg == 0 {
        return None;
    }
    let mut sorted: Vec<(f64, bool)> = cells.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum_pos = 0.0f64;
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i + 1;
        while j < sorted.len() && sorted[j].0 == sorted[i].0 {
            j += 1;
        }
        // Ranks i+1 ..= j share their mean.
        let mid_rank = (i + 1 + j) as f64 / 2.0;
        let pos_in_group = sorted[i..j].iter().filter(|c| c.1).count();
        rank_sum_pos += mid_rank * pos_in_group as f64;
        i = j;
    }
    let np = n_pos as f64;
    Some((rank_sum_pos - np * (np + 1.0) / 2.0) / (np * n_neg as f64))
}

/// Baron's cross-correlation (E\[pg\] − E\[p\]E\[g\]) / (σ_p σ_g) with population σ,
/// computed around the means. `None` if either σ is 0 or there are no cells.
pub fn baron_correlation(cells: &[(f64, bool)]) -> Option<f64> {
    if cells.is_empty() {
        return None;
    }
    let n = cells.len() as f64;
    let g = |c: &(f64, bool)| if c.1 { 1.0 } else { 0.0 };
    let mp = cells.iter().map(|c| c.0).sum::<f64>() / n;
    let mg = cells.iter().map(g).sum::<f64>() / n;
    let (mut cov, mut vp, mut vg) = (0.0, 0.0, 0.0);
    for c in cells {
        let (dp, dg) = (c.0 - mp, g(c) - mg);
        cov += dp * dg;
        vp += dp * dp;
        vg += dg * dg;
    }
    (vp > 0.0 && vg > 0.0).then(|| cov / (vp.sqrt() * vg.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid from text rows, top row first (as drawn): '#' occupied, '.' free.
    fn grid(rows_top_first: &[&str]) -> (Vec<u8>, usize, usize) {
        let rows = rows_top_first.len();
        let cols = rows_top_first[0].len();
        let mut t = vec![0u8; cols * rows];
        for (k, line) in rows_top_first.iter().enumerate() {
            let row = rows - 1 - k;
            for (col, ch) in line.bytes().enumerate() {
                t[row * cols + col] = u8::from(ch == b'#');
            }
        }
        (t, cols, rows)
    }

    fn cells(p: &[f64], g: &[u8]) -> Vec<(f64, bool)> {
        p.iter().zip(g).map(|(&p, &g)| (p, g != 0)).collect()
    }

    const ROOM: [&str; 7] = [
        "#######", "#.....#", "#.###.#", "#.#.#.#", "#.###.#", "#.....#", "#######",
    ];

    #[test]
    fn perfect_map_scores_one() {
        let (t, c, r) = grid(&ROOM);
        let probs: Vec<f32> = t
            .iter()
            .map(|&g| if g != 0 { 0.99 } else { 0.01 })
            .collect();
        let m = map_metrics(&probs, &t, c, r, (1, 1), 10.0, &vec![true; c * r]).unwrap();
        assert_eq!(m.accuracy, Some(1.0));
        assert_eq!(m.roc_auc, Some(1.0));
        assert_eq!(m.iou_occupied, Some(1.0));
        assert!((m.brier.unwrap() - 1e-4).abs() < 1e-9);
        assert!((m.baron_correlation.unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(m.coverage, 1.0);
    }

    #[test]
    fn all_half_map_has_auc_half_and_no_occupied() {
        let (t, c, r) = grid(&ROOM);
        let probs = vec![0.5f32; c * r];
        let m = map_metrics(&probs, &t, c, r, (1, 1), 10.0, &vec![true; c * r]).unwrap();
        assert_eq!(m.roc_auc, Some(0.5));
        assert_eq!(m.iou_occupied, Some(0.0));
        assert_eq!(m.predicted_occupied_cells, 0);
        assert_eq!(m.brier, Some(0.25));
        assert_eq!(m.baron_correlation, None, "σ_p = 0");
        // p = ½ calls every cell free: accuracy is the free share.
        let free = m.observed_free_cells as f64 / m.observed_cells as f64;
        assert_eq!(m.accuracy, Some(free));
    }

    #[test]
    fn brier_and_auc_known_values() {
        let c = cells(&[0.2, 0.8, 0.6, 0.4], &[0, 1, 0, 1]);
        let probs: Vec<f32> = c.iter().map(|x| x.0 as f32).collect();
        let truth = [0u8, 1, 0, 1];
        let all = [true; 4];
        let m = region_metrics(&probs, &truth, &all, &all);
        assert!((m.brier.unwrap() - 0.2).abs() < 1e-7, "{:?}", m.brier);
        assert!((m.martin_moravec - 0.8).abs() < 1e-6);
        assert_eq!(m.accuracy, Some(0.5));
        // Positives 0.8, 0.4 vs negatives 0.2, 0.6: 3 of 4 pairs ordered right.
        assert_eq!(roc_auc(&c), Some(0.75));
        // Ties count half.
        assert_eq!(roc_auc(&cells(&[0.3, 0.3], &[0, 1])), Some(0.5));
        assert_eq!(
            roc_auc(&cells(&[0.1, 0.3, 0.3, 0.9], &[0, 0, 1, 1])),
            Some(0.875)
        );
        assert_eq!(roc_auc(&cells(&[0.1, 0.2], &[0, 0])), None);
        // IoU: predicted {0.8, 0.6}, truth {0.8, 0.4}: 1 / 3.
        assert!((m.iou_occupied.unwrap() - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn baron_is_plus_and_minus_one_for_affine_maps() {
        let g = [0u8, 1, 1, 0, 1];
        let up: Vec<f64> = g.iter().map(|&g| 0.25 + 0.5 * f64::from(g)).collect();
        let down: Vec<f64> = g.iter().map(|&g| 0.75 - 0.5 * f64::from(g)).collect();
        assert!((baron_correlation(&cells(&up, &g)).unwrap() - 1.0).abs() < 1e-12);
        assert!((baron_correlation(&cells(&down, &g)).unwrap() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn flood_fill_does_not_leak_through_walls_or_diagonal_gaps() {
        // The inner room's free cell (3,3) is walled off; the right pocket touches the
        // corridor only diagonally.
        let (t, c, r) = grid(&[
            "#########",
            "#.....#.#",
            "#.###.#.#",
            "#.#.#..##",
            "#.###.###",
            "#.......#",
            "#########",
        ]);
        let region = evaluation_region(&t, c, r, (1, 1), 10.0).unwrap();
        let at = |col: usize, row: usize| region[row * c + col];
        assert!(at(1, 1) && at(5, 5), "corridor cells are in");
        assert!(!at(3, 3), "walled-off cell is out");
        assert!(!at(7, 5) && !at(7, 4), "diagonal-only pocket is out");
        // Walls next to the corridor (1 cell = 10 mm away) are in.
        assert!(at(0, 1) && at(2, 3));
    }

    #[test]
    fn occupied_cells_beyond_10_mm_are_excluded() {
        // A 1-row corridor above a 30-cell-thick block, 1 mm cells: occupied cells up
        // to 10 mm below the corridor are in, from 11 mm on they are out.
        let cols = 5;
        let rows = 32;
        let mut t = vec![1u8; cols * rows];
        for col in 0..cols {
            t[31 * cols + col] = 0; // free top row
        }
        let region = evaluation_region(&t, cols, rows, (2, 31), 1.0).unwrap();
        for row in 0..31 {
            let dist_mm = (31 - row) as f64;
            assert_eq!(
                region[row * cols + 2],
                dist_mm <= 10.0,
                "row {row}, {dist_mm} mm"
            );
        }
        // With 0.5 mm cells the same 10 mm is 20 cells.
        let region = evaluation_region(&t, cols, rows, (2, 31), 0.5).unwrap();
        assert!(region[11 * cols + 2] && !region[10 * cols + 2]);
    }

    #[test]
    fn wall_face_uses_euclidean_distance() {
        // Single free cell at the centre of a 25×25 block with 1 mm cells: an occupied
        // cell at offset (6, 8) is 10 mm away (in), at (7, 8) ≈ 10.6 mm (out).
        let n = 25;
        let mut t = vec![1u8; n * n];
        t[12 * n + 12] = 0;
        let region = evaluation_region(&t, n, n, (12, 12), 1.0).unwrap();
        assert!(region[(12 + 8) * n + 12 + 6]);
        assert!(!region[(12 + 8) * n + 12 + 7]);
        assert!(region[12 * n + 12 + 10] && !region[12 * n + 12 + 11]);
    }

    #[test]
    fn coarse_cells_keep_adjacent_wall_faces() {
        let (t, c, r) = grid(&ROOM);
        let region = evaluation_region(&t, c, r, (1, 1), 50.0).unwrap();
        assert!(
            region[c],
            "wall (0, 1) next to the start is in at 50 mm cells"
        );
        assert!(
            !region[0],
            "the corner touches free space only diagonally (70 mm)"
        );
    }

    #[test]
    fn coverage_and_counts_follow_the_observed_mask() {
        let (t, c, r) = grid(&ROOM);
        let region = evaluation_region(&t, c, r, (1, 1), 10.0).unwrap();
        let region_cells = region.iter().filter(|&&x| x).count();
        // Observe the bottom half (rows 0..=2) only.
        let observed: Vec<bool> = (0..c * r).map(|i| i / c <= 2).collect();
        let probs = vec![0.3f32; c * r];
        let m = region_metrics(&probs, &t, &region, &observed);
        let expect = (0..c * r).filter(|&i| region[i] && observed[i]).count();
        assert_eq!(m.region_cells, region_cells);
        assert_eq!(m.observed_cells, expect);
        assert_eq!(m.observed_occupied_cells + m.observed_free_cells, expect);
        assert!((m.coverage - expect as f64 / region_cells as f64).abs() < 1e-12);
        let none = region_metrics(&probs, &t, &region, &vec![false; c * r]);
        assert_eq!(
            (none.accuracy, none.roc_auc, none.coverage),
            (None, None, 0.0)
        );
    }

    #[test]
    fn start_cell_must_be_free_and_inside() {
        let (t, c, r) = grid(&ROOM);
        assert!(evaluation_region(&t, c, r, (0, 0), 1.0).is_err());
        assert!(evaluation_region(&t, c, r, (7, 1), 1.0).is_err());
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        let (c, r) = (13, 9);
        let sites: Vec<bool> = (0..c * r).map(|i| (i * 7919) % 23 == 0).collect();
        let d = squared_distance_to(&sites, c, r);
        for (i, &di) in d.iter().enumerate() {
            let (x, y) = ((i % c) as i64, (i / c) as i64);
            let brute = (0..c * r)
                .filter(|&j| sites[j])
                .map(|j| {
                    let (u, v) = ((j % c) as i64, (j / c) as i64);
                    ((x - u).pow(2) + (y - v).pow(2)) as f64
                })
                .fold(f64::INFINITY, f64::min);
            assert_eq!(di, brute, "cell {i}");
        }
        assert!(squared_distance_to(&[false; 4], 2, 2)
            .iter()
            .all(|v| v.is_infinite()));
    }
}
