//! The global map: a grid of J-sums (docs/quality.md).

use glam::Vec2;

use crate::fusion::rule::FusionRule;

/// A grid of J-sums S = Σ (J(p_i) − J(p0)); every cell starts at S = 0 (p = ½, "unknown").
///
/// Cell (col, row) covers x ∈ origin_x + [col, col+1)·cell_mm, y ∈ origin_y + [row, row+1)·cell_mm;
/// row 0 is the lowest y. `sum` is row-major: index = row·cols + col.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalMap {
    /// Columns (along x).
    pub cols: usize,
    /// Rows (along y).
    pub rows: usize,
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// World position of the lower-left corner of cell (0, 0), mm.
    pub origin_mm: [f32; 2],
    /// J-sums, row-major, row 0 = lowest y.
    pub sum: Vec<f32>,
}

impl GlobalMap {
    /// A map of `cols × rows` cells of `cell_mm`, all unknown.
    pub fn new(cols: usize, rows: usize, cell_mm: f32, origin_mm: [f32; 2]) -> Self {
        GlobalMap {
            cols,
            rows,
            cell_mm,
            origin_mm,
            sum: vec![0.0; cols * rows],
        }
    }

    /// The same grid with no J-sums (`sum` empty): for code that needs only the
    /// geometry.
    pub fn clone_empty(&self) -> Self {
        GlobalMap {
            cols: self.cols,
            rows: self.rows,
            cell_mm: self.cell_mm,
            origin_mm: self.origin_mm,
            sum: Vec::new(),
        }
    }

    /// World coordinates (mm) of the centre of cell (col, row), in the shader's f32
    /// order: origin + (index + ½)·cell, per axis.
    #[inline]
    pub fn cell_center(&self, col: usize, row: usize) -> Vec2 {
        Vec2::from(self.origin_mm) + (Vec2::new(col as f32, row as f32) + 0.5) * self.cell_mm
    }

    /// Probabilities p = J⁻¹(S), row-major, row 0 = lowest y.
    pub fn probabilities(&self, rule: FusionRule) -> Vec<f32> {
        self.sum.iter().map(|&s| rule.j_inv(s)).collect()
    }

    /// Inclusive cell-index range [lo, hi] along one axis that may hold centres within
    /// `r` mm of `c` mm (conservative by one cell; the disc test decides), clipped to the map.
    pub fn axis_range(&self, c: f32, r: f32, origin: f32, n: usize) -> Option<(usize, usize)> {
        // `as` saturates (NaN → 0) and the ±1 saturate too: no input wraps around.
        let lo = (((c - r - origin) / self.cell_mm).floor() as i64).saturating_sub(1);
        let hi = (((c + r - origin) / self.cell_mm).ceil() as i64).saturating_add(1);
        let lo = lo.max(0);
        let hi = hi.min(n as i64 - 1);
        (lo <= hi).then_some((lo as usize, hi as usize))
    }
}
