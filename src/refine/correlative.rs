//! Correlative scan matching (Olson, "Real-time correlative scan matching", ICRA 2009):
//! every candidate rigid motion of a window's points on a regular grid of (dθ, dx, dy)
//! is scored against a [`MatchField`], exhaustively — the CPU reference of the kernel
//! in `shaders/correlative_match.wgsl`, in the same loop shape and operation order.
//!
//! A candidate `(k, iy, ix)` turns the points about the pivot c by
//! dθ_k = (k − n_θ)·step_θ and shifts them by `(ix − n, iy − n)` cells of the field:
//! q' = R(dθ_k)(q − c) + c + (ix − n, iy − n)·cell. Point q' contributes
//! `a·occ + b·free` of the field cell it falls in (nothing outside the field). The
//! cell of q' is the cell of R(dθ_k)(q − c) + c offset by whole cells, so the
//! translation steps are exact.

use bytemuck::{Pod, Zeroable};

use crate::refine::match_field::MatchField;

/// A point to score, in the field's frame: it adds `a·occ + b·free` at the cell it lands
/// in. Hits carry `a = 1, b = −λ_free`; free points `a = −λ_hit, b = 0`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct MatchPoint {
    /// x, mm.
    pub x: f32,
    /// y, mm.
    pub y: f32,
    /// Weight of the cell's occupied strength.
    pub a: f32,
    /// Weight of the cell's free strength.
    pub b: f32,
}

/// The candidates of one search (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidateGrid {
    /// The pivot the rotations turn about, mm (field frame).
    pub pivot_mm: [f32; 2],
    /// Translations span −n..=n cells along each axis.
    pub half_cells: u32,
    /// Rotations span −n_θ..=n_θ steps.
    pub half_steps_theta: u32,
    /// Rotation step, radians.
    pub theta_step_rad: f32,
}

impl CandidateGrid {
    /// Translations per axis, 2n + 1.
    pub fn side(&self) -> usize {
        2 * self.half_cells as usize + 1
    }

    /// Rotations, 2n_θ + 1.
    pub fn thetas(&self) -> usize {
        2 * self.half_steps_theta as usize + 1
    }

    /// Candidates in all.
    pub fn len(&self) -> usize {
        self.thetas() * self.side() * self.side()
    }

    /// Whether the grid is empty (never: it holds at least the identity).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// dθ of rotation index `k`, radians.
    pub fn dtheta(&self, k: usize) -> f32 {
        (k as f32 - self.half_steps_theta as f32) * self.theta_step_rad
    }

    /// `(cos, sin)` of every rotation, in index order (the kernel reads the same table).
    pub fn rotations(&self) -> Vec<[f32; 2]> {
        (0..self.thetas())
            .map(|k| {
                let (s, c) = self.dtheta(k).sin_cos();
                [c, s]
            })
            .collect()
    }

    /// `(k, iy, ix)` of candidate index `i` (index = (k·side + iy)·side + ix).
    pub fn unpack(&self, i: usize) -> (usize, usize, usize) {
        let s = self.side();
        (i / (s * s), (i / s) % s, i % s)
    }

    /// The motion of candidate `(k, iy, ix)` for a field of cell `cell_mm`:
    /// `(dθ, shift)`, the shift in mm.
    pub fn motion(&self, i: usize, cell_mm: f32) -> (f32, [f32; 2]) {
        let (k, iy, ix) = self.unpack(i);
        let n = self.half_cells as f32;
        (
            self.dtheta(k),
            [(ix as f32 - n) * cell_mm, (iy as f32 - n) * cell_mm],
        )
    }
}

/// The field cell (column, row) a point falls in after rotation by `(cos, sin)` about
/// `pivot`, before any shift; may lie outside the field.
#[inline]
pub fn rotated_cell(field: &MatchField, p: &MatchPoint, pivot: [f32; 2], cs: [f32; 2]) -> [i32; 2] {
    let dx = p.x - pivot[0];
    let dy = p.y - pivot[1];
    let x = cs[0] * dx - cs[1] * dy + pivot[0];
    let y = cs[1] * dx + cs[0] * dy + pivot[1];
    [
        ((x - field.origin_mm[0]) / field.cell_mm).floor() as i32,
        ((y - field.origin_mm[1]) / field.cell_mm).floor() as i32,
    ]
}

/// Scores every candidate of `grid`: `scores[(k·side + iy)·side + ix]`, each the sum
/// over `points`, in order, of `a·occ + b·free` at the point's cell.
pub fn score_grid(field: &MatchField, points: &[MatchPoint], grid: &CandidateGrid) -> Vec<f32> {
    let side = grid.side();
    let n = grid.half_cells as i32;
    let (cols, rows) = (field.cols as i32, field.rows as i32);
    let rot = grid.rotations();
    let mut scores = vec![0.0f32; grid.len()];
    for (k, &cs) in rot.iter().enumerate() {
        let plane = &mut scores[k * side * side..(k + 1) * side * side];
        for p in points {
            let [c0, r0] = rotated_cell(field, p, grid.pivot_mm, cs);
            // The shifts that keep the point on the field.
            let iy_lo = (n - r0).max(0);
            let iy_hi = (rows - 1 - r0 + n).min(2 * n);
            let ix_lo = (n - c0).max(0);
            let ix_hi = (cols - 1 - c0 + n).min(2 * n);
            if iy_lo > iy_hi || ix_lo > ix_hi {
                continue;
            }
            for iy in iy_lo..=iy_hi {
                let row = (r0 + iy - n) as usize * field.cols;
                let out = &mut plane[iy as usize * side..(iy as usize + 1) * side];
                for ix in ix_lo..=ix_hi {
                    let cell = row + (c0 + ix - n) as usize;
                    out[ix as usize] += p.a * field.occ[cell] + p.b * field.free[cell];
                }
            }
        }
    }
    scores
}
