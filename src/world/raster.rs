//! Ground-truth rasters of a world at any cell size.

use super::world::World;

/// Occupancy of each cell centre: 1 inside an obstacle, 0 free; row-major, row 0 = lowest y.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRaster {
    /// Columns (along x).
    pub cols: usize,
    /// Rows (along y).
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
        // Callers bound the size first (crate::limits::check_map_cells); a size that
        // overflows is a bug, not an input.
        let n = cols
            .checked_mul(rows)
            .expect("raster size bounded by the caller (limits::check_map_cells)");
        let mut cells = vec![0u8; n];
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
    ///
    /// # Panics
    /// When that is more than [`crate::limits::MAX_MAP_CELLS`] cells: check with
    /// [`TruthRaster::world_cells`] first.
    pub fn of_world(world: &World, cell_mm: f64) -> Self {
        let (cols, rows) = TruthRaster::world_cells(world, cell_mm)
            .expect("world raster size checked by the caller (TruthRaster::world_cells)");
        TruthRaster::new(world, cols, rows, cell_mm, [0.0, 0.0])
    }

    /// The size of [`TruthRaster::of_world`] in cells, or an error naming the world
    /// and the cell size when it would exceed [`crate::limits::MAX_MAP_CELLS`].
    pub fn world_cells(world: &World, cell_mm: f64) -> crate::Result<(usize, usize)> {
        let too_big = || {
            crate::Error::Usage(format!(
                "{} ({} x {} mm) at {cell_mm} mm cells is more than the limit of {} cells (use larger cells)",
                world.name,
                world.size_mm[0],
                world.size_mm[1],
                crate::limits::MAX_MAP_CELLS
            ))
        };
        let cols = crate::limits::cells_along(world.size_mm[0], cell_mm).ok_or_else(too_big)?;
        let rows = crate::limits::cells_along(world.size_mm[1], cell_mm).ok_or_else(too_big)?;
        crate::limits::check_map_cells(
            &format!("{} at {cell_mm} mm cells", world.name),
            cols,
            rows,
        )?;
        Ok((cols, rows))
    }

    /// The cell holding world point `p`, if inside the raster.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let c = ((p[0] - self.origin_mm[0]) / self.cell_mm).floor();
        let r = ((p[1] - self.origin_mm[1]) / self.cell_mm).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then_some((c as usize, r as usize))
    }
}
