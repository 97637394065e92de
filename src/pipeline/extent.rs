//! What part of the world a map covers: a rectangle in mm, and the grid of cells over it.
//!
//! A map follows its run unless told otherwise: with no world and no explicit size, the
//! extent is the bounding box of the fused poses grown by the local map's radius R and
//! [`AUTO_MARGIN_MM`], its lower-left corner snapped down to a multiple of the cell size
//! (so re-renders at the same cell size share one lattice).

use crate::fusion::MapStop;
use crate::limits;
use crate::{Error, Result};

/// Margin beyond R around the poses of an automatic extent, mm.
pub const AUTO_MARGIN_MM: f64 = 15.0;

/// An axis-aligned rectangle of the world frame, mm: `min` is the lower-left corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapExtent {
    /// Lower-left corner `[x, y]`, mm.
    pub min_mm: [f64; 2],
    /// Upper-right corner `[x, y]`, mm.
    pub max_mm: [f64; 2],
}

/// A grid over an extent: what a [`crate::fusion::GlobalMap`] is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapGrid {
    /// Columns (along x).
    pub cols: usize,
    /// Rows (along y).
    pub rows: usize,
    /// World position of the lower-left corner of cell (0, 0), mm.
    pub origin_mm: [f32; 2],
}

/// Fused stops that lie outside a map, and where.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopsOutside {
    /// Stops whose position lies outside the map.
    pub outside: usize,
    /// Stops whose whole local map (disc of radius R) misses the map: they add nothing.
    pub missed: usize,
    /// Stops checked.
    pub total: usize,
    /// The bounding box of the outside stops' positions (`None` when there are none).
    pub span: Option<MapExtent>,
}

impl MapExtent {
    /// A rectangle from its corners; both must be finite, within ±[`limits::MAX_COORD_MM`],
    /// and `min` below and left of `max`.
    pub fn new(min_mm: [f64; 2], max_mm: [f64; 2]) -> Result<MapExtent> {
        let m = limits::MAX_COORD_MM;
        let ok = |v: f64| v.is_finite() && v.abs() <= m;
        if !(min_mm.iter().chain(&max_mm).all(|&v| ok(v))) {
            return Err(Error::Usage(format!(
                "an extent's corners must be finite numbers within ±{m:e} mm, got {min_mm:?}..{max_mm:?}"
            )));
        }
        if !(min_mm[0] < max_mm[0] && min_mm[1] < max_mm[1]) {
            return Err(Error::Usage(format!(
                "an extent needs X0 < X1 and Y0 < Y1, got X0,Y0,X1,Y1 = {},{},{},{}",
                min_mm[0], min_mm[1], max_mm[0], max_mm[1]
            )));
        }
        Ok(MapExtent { min_mm, max_mm })
    }

    /// Parses `X0,Y0,X1,Y1` (mm), as `--extent-mm` takes it.
    pub fn parse(s: &str) -> Result<MapExtent> {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .ok()
            .filter(|v: &Vec<f64>| v.len() == 4)
            .ok_or_else(|| {
                Error::Usage(format!(
                    "--extent-mm: expected four numbers X0,Y0,X1,Y1 (mm), got {s:?}"
                ))
            })?;
        MapExtent::new([v[0], v[1]], [v[2], v[3]])
            .map_err(|e| Error::Usage(format!("--extent-mm: {e}")))
    }

    /// The bounding box of `points` grown by `grow_mm` on every side; `None` without points.
    pub fn around(points: impl IntoIterator<Item = [f64; 2]>, grow_mm: f64) -> Option<MapExtent> {
        let mut it = points.into_iter();
        let first = it.next()?;
        let (mut lo, mut hi) = (first, first);
        for p in it {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some(MapExtent {
            min_mm: [lo[0] - grow_mm, lo[1] - grow_mm],
            max_mm: [hi[0] + grow_mm, hi[1] + grow_mm],
        })
    }

    /// The automatic extent of a run: its stops' positions grown by `radius_mm` (R) and
    /// [`AUTO_MARGIN_MM`]; `None` without stops.
    pub fn around_stops(stops: &[MapStop], radius_mm: f32) -> Option<MapExtent> {
        MapExtent::around(
            stops.iter().map(|s| [s.x_mm as f64, s.y_mm as f64]),
            radius_mm as f64 + AUTO_MARGIN_MM,
        )
    }

    /// Width and height, mm.
    pub fn size_mm(&self) -> [f64; 2] {
        [
            self.max_mm[0] - self.min_mm[0],
            self.max_mm[1] - self.min_mm[1],
        ]
    }

    /// Whether a point lies inside (edges included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| self.min_mm[k] <= p[k] && p[k] <= self.max_mm[k])
    }

    /// Whether a disc of `radius_mm` around `c` overlaps the rectangle.
    pub fn touches_disc(&self, c: [f64; 2], radius_mm: f64) -> bool {
        let dx = (self.min_mm[0] - c[0]).max(0.0).max(c[0] - self.max_mm[0]);
        let dy = (self.min_mm[1] - c[1]).max(0.0).max(c[1] - self.max_mm[1]);
        dx * dx + dy * dy < radius_mm * radius_mm
    }

    /// The grid of `cell_mm` cells covering the rectangle from its lower-left corner
    /// (the last row and column may reach past `max`). `what` names the options that
    /// made the extent, for errors; the grid must fit [`limits::MAX_MAP_CELLS`].
    pub fn grid(&self, cell_mm: f32, what: &str) -> Result<MapGrid> {
        self.grid_from(self.min_mm, cell_mm, what)
    }

    /// Like [`MapExtent::grid`], but with the lower-left corner snapped down to a
    /// multiple of `cell_mm` (an automatic extent: re-renders share one lattice).
    pub fn snapped_grid(&self, cell_mm: f32, what: &str) -> Result<MapGrid> {
        let c = cell_mm as f64;
        let origin = [
            (self.min_mm[0] / c).floor() * c,
            (self.min_mm[1] / c).floor() * c,
        ];
        self.grid_from(origin, cell_mm, what)
    }

    fn grid_from(&self, origin: [f64; 2], cell_mm: f32, what: &str) -> Result<MapGrid> {
        let too_big = || {
            Error::Usage(format!(
                "{what} gives more than the limit of {} cells per map (a fixed limit: use larger cells with --cell-mm or a smaller extent)",
                limits::MAX_MAP_CELLS
            ))
        };
        let c = cell_mm as f64;
        let cols = limits::cells_along(self.max_mm[0] - origin[0], c).ok_or_else(too_big)?;
        let rows = limits::cells_along(self.max_mm[1] - origin[1], c).ok_or_else(too_big)?;
        limits::check_map_cells(what, cols, rows)?;
        Ok(MapGrid {
            cols,
            rows,
            origin_mm: [origin[0] as f32, origin[1] as f32],
        })
    }
}

impl MapGrid {
    /// The rectangle the grid's cells cover, mm.
    pub fn extent(&self, cell_mm: f32) -> MapExtent {
        let (o, c) = (self.origin_mm, cell_mm as f64);
        MapExtent {
            min_mm: [o[0] as f64, o[1] as f64],
            max_mm: [
                o[0] as f64 + self.cols as f64 * c,
                o[1] as f64 + self.rows as f64 * c,
            ],
        }
    }
}

impl StopsOutside {
    /// Counts the stops of `stops` outside `extent`, and those whose disc of
    /// `radius_mm` misses it altogether.
    pub fn count(stops: &[MapStop], extent: &MapExtent, radius_mm: f32) -> StopsOutside {
        let mut out = Vec::new();
        let mut missed = 0;
        for s in stops {
            let p = [s.x_mm as f64, s.y_mm as f64];
            if !extent.contains(p) {
                out.push(p);
                if !extent.touches_disc(p, radius_mm as f64) {
                    missed += 1;
                }
            }
        }
        StopsOutside {
            outside: out.len(),
            missed,
            total: stops.len(),
            span: MapExtent::around(out, 0.0),
        }
    }

    /// A one-line description, e.g. `3 of 30 stops lie outside the map (x 4800..5200,
    /// y 4900..5100 mm; the map covers x 0..800, y 0..800 mm), 2 of them entirely`.
    pub fn describe(&self, map: &MapExtent) -> String {
        let span = self.span.map_or(String::new(), |s| {
            format!(
                "x {}..{}, y {}..{} mm; ",
                num(s.min_mm[0]),
                num(s.max_mm[0]),
                num(s.min_mm[1]),
                num(s.max_mm[1])
            )
        });
        format!(
            "{} of {} fused stops lie outside the map ({span}the map covers x {}..{}, y {}..{} mm){}",
            self.outside,
            self.total,
            num(map.min_mm[0]),
            num(map.max_mm[0]),
            num(map.min_mm[1]),
            num(map.max_mm[1]),
            if self.missed > 0 {
                format!(
                    ", {} of them so far off that their local maps miss it",
                    self.missed
                )
            } else {
                String::new()
            }
        )
    }
}

fn num(v: f64) -> String {
    let r = (v * 10.0).round() / 10.0;
    if r == r.trunc() {
        format!("{}", r as i64)
    } else {
        format!("{r:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(x: f32, y: f32) -> MapStop {
        MapStop {
            x_mm: x,
            y_mm: y,
            theta_rad: 0.0,
            sensors: [0.0; 8],
        }
    }

    #[test]
    fn auto_extent_grows_by_radius_and_margin_and_snaps_to_cells() {
        let e =
            MapExtent::around_stops(&[stop(5000.0, 5000.0), stop(5100.0, 4950.0)], 85.0).unwrap();
        assert_eq!(e.min_mm, [4900.0, 4850.0]);
        assert_eq!(e.max_mm, [5200.0, 5100.0]);
        let g = MapExtent::new([-3.5, 1.0], [10.0, 10.0])
            .unwrap()
            .snapped_grid(2.0, "t")
            .unwrap();
        assert_eq!(g.origin_mm, [-4.0, 0.0]);
        assert_eq!((g.cols, g.rows), (7, 5));
    }

    #[test]
    fn parse_needs_four_ordered_numbers() {
        let e = MapExtent::parse("-100,-50,700,750").unwrap();
        assert_eq!(e.size_mm(), [800.0, 800.0]);
        assert!(MapExtent::parse("0,0,10").is_err());
        assert!(MapExtent::parse("10,0,0,10").is_err());
        assert!(MapExtent::parse("0,0,nan,10").is_err());
    }

    #[test]
    fn outside_stops_are_counted_and_located() {
        let e = MapExtent::new([0.0, 0.0], [800.0, 800.0]).unwrap();
        let stops = [stop(400.0, 400.0), stop(850.0, 400.0), stop(5000.0, 5000.0)];
        let o = StopsOutside::count(&stops, &e, 85.0);
        assert_eq!((o.outside, o.missed, o.total), (2, 1, 3));
        let d = o.describe(&e);
        assert!(d.contains("2 of 3") && d.contains("x 850..5000"), "{d}");
    }
}
