//! The space a robot's centre can reach: a raster of cells far enough from every
//! obstacle and from the map's edge, flood-filled from the start pose.
//!
//! With a 5 mm cell and 30 mm clearance (the robot's 29 mm radius plus a hair) this is
//! the reachable space that exploration coverage is measured on; with clearance 0 it is
//! the free space connected to the start (the flood cannot cross walls).

use crate::world::World;

/// Cells whose centre is at least `clearance_mm` from every obstacle and from the map's
/// edge: row-major, row 0 = lowest y, cell (col, row) centred at
/// `((col + ½)·cell_mm, (row + ½)·cell_mm)`; `cols = ceil(width / cell_mm)`,
/// `rows = ceil(height / cell_mm)`. Returns `(clear, cols, rows)`.
pub fn clear_space(world: &World, cell_mm: f64, clearance_mm: f64) -> (Vec<bool>, usize, usize) {
    assert!(cell_mm > 0.0, "cell_mm must be positive");
    let cols = (world.size_mm[0] / cell_mm).ceil() as usize;
    let rows = (world.size_mm[1] / cell_mm).ceil() as usize;
    let c = clearance_mm;
    let bounds: Vec<[f64; 4]> = world.shapes.iter().map(|s| s.kind.bounds()).collect();
    let mut clear = vec![false; cols * rows];
    for row in 0..rows {
        let y = (row as f64 + 0.5) * cell_mm;
        if y < c || world.size_mm[1] - y < c {
            continue;
        }
        for col in 0..cols {
            let x = (col as f64 + 0.5) * cell_mm;
            if x < c || world.size_mm[0] - x < c {
                continue;
            }
            // A shape whose bounding box is at least `c` away is at least `c` away.
            clear[row * cols + col] = world.shapes.iter().zip(&bounds).all(|(s, b)| {
                x <= b[0] - c
                    || x >= b[2] + c
                    || y <= b[1] - c
                    || y >= b[3] + c
                    || s.kind.signed_distance([x, y]) >= c
            });
        }
    }
    (clear, cols, rows)
}

/// The reachable space: the cells of [`clear_space`] 4-connected to the start pose's
/// cell. If the start cell's centre is not clear itself (the start lies within a cell of
/// the clearance limit), the flood starts at the nearest clear cell within 2 cells.
/// Returns `(reachable, cols, rows)` in [`clear_space`]'s layout; all false when no
/// clear cell is near the start.
pub fn reachable_space(
    world: &World,
    cell_mm: f64,
    clearance_mm: f64,
) -> (Vec<bool>, usize, usize) {
    let (clear, cols, rows) = clear_space(world, cell_mm, clearance_mm);
    let mut reach = vec![false; cols * rows];
    if let Some(seed) = start_cell(world, &clear, cols, rows, cell_mm) {
        flood(&clear, cols, rows, seed, &mut reach);
    }
    (reach, cols, rows)
}

/// The clear cell the flood starts from: the start's own, else the nearest clear one
/// within 2 cells (nearest by centre distance; ties to the lowest row, then column).
fn start_cell(
    world: &World,
    clear: &[bool],
    cols: usize,
    rows: usize,
    cell_mm: f64,
) -> Option<usize> {
    let (sx, sy) = (world.start.x, world.start.y);
    let c0 = (sx / cell_mm).floor() as i64;
    let r0 = (sy / cell_mm).floor() as i64;
    let mut best: Option<(f64, usize)> = None;
    for r in r0 - 2..=r0 + 2 {
        for c in c0 - 2..=c0 + 2 {
            if r < 0 || c < 0 || r >= rows as i64 || c >= cols as i64 {
                continue;
            }
            let i = r as usize * cols + c as usize;
            if !clear[i] {
                continue;
            }
            let dx = (c as f64 + 0.5) * cell_mm - sx;
            let dy = (r as f64 + 0.5) * cell_mm - sy;
            let d = dx.hypot(dy);
            if (r, c) == (r0, c0) {
                return Some(i);
            }
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, i));
            }
        }
    }
    best.map(|(_, i)| i)
}

/// 4-connected flood fill over `open` from `seed`, marking `out`; returns the count.
pub(crate) fn flood(
    open: &[bool],
    cols: usize,
    rows: usize,
    seed: usize,
    out: &mut [bool],
) -> usize {
    let mut stack = vec![seed];
    out[seed] = true;
    let mut n = 1;
    while let Some(i) = stack.pop() {
        let (r, c) = (i / cols, i % cols);
        let mut visit = |j: usize, stack: &mut Vec<usize>| {
            if open[j] && !out[j] {
                out[j] = true;
                n += 1;
                stack.push(j);
            }
        };
        if c > 0 {
            visit(i - 1, &mut stack);
        }
        if c + 1 < cols {
            visit(i + 1, &mut stack);
        }
        if r > 0 {
            visit(i - cols, &mut stack);
        }
        if r + 1 < rows {
            visit(i + cols, &mut stack);
        }
    }
    n
}
