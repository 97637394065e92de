//! Ground-truth rasters of a world at any cell size.

use super::world::World;

/// Occupancy of each cell centre: 1 inside an obstacle, 0 free; row-major, row 0 = lowest y.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRaster {
    pub cols: usize,
    pub rows: usize,
    /// Cell edge, mm.
    pub cell_mm: f64,
    /// World position of the lower-left corner of cell (0, 0), mm.
    pub origin_mm: [f64; 2],
    /// 1 = occupied, 0 = free.
    pub cells: Vec<u8>,
}

impl TruthRaster {
    /// Samples the world at cell centres (as `GlobalMap::cell_center` places them).
    pub fn new(world: &World, cols: usize, rows: usize, cell_mm: f64, origin_mm: [f64; 2]) -> Self {
        let mut cells = vec![0u8; cols * rows];
        for row in 0..rows {
            let y = origin_mm[1] + (row as f64 + 0.5) * cell_mm;
            for col in 0..cols {
                let x = origin_mm[0] + (col as f64 + 0.5) * cell_mm;
                cells[row * cols + col] = world.in_obstacle([x, y]) as u8;
            }
        }
        TruthRaster {
            cols,
            rows,
            cell_mm,
            origin_mm,
            cells,
        }
    }

    /// The whole world at `cell_mm` (cells = ceil(size / cell)).
    pub fn of_world(world: &World, cell_mm: f64) -> Self {
        let cols = (world.size_mm[0] / cell_mm).ceil() as usize;
        let rows = (world.size_mm[1] / cell_mm).ceil() as usize;
        TruthRaster::new(world, cols, rows, cell_mm, [0.0, 0.0])
    }

    /// The cell holding world point `p`, if inside the raster.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let c = ((p[0] - self.origin_mm[0]) / self.cell_mm).floor();
        let r = ((p[1] - self.origin_mm[1]) / self.cell_mm).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then_some((c as usize, r as usize))
    }
}
