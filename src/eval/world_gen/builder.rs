//! The placement engine: obstacles are proposed by a layout and kept only if the world
//! stays valid (inside the map, the passage rule, one connected reachable space that
//! is a large share of the free space); otherwise they are dropped and redrawn.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::gaps::{closest_points, scan_facing, FacingRule, CREVICE_MAX_MM};
use crate::eval::reachable::flood;
use crate::world::ShapeKind;

/// Clearance of the reachable space, mm (the robot's radius plus a hair).
pub(crate) const CLEARANCE_MM: f64 = 30.0;
/// Cell of the reachable-space raster, mm.
pub(crate) const CELL_MM: f64 = 5.0;
/// The generator keeps crevices below this (mm): a margin under [`CREVICE_MAX_MM`] for
/// checkers that sample distances.
const CREVICE_KEEP_MM: f64 = CREVICE_MAX_MM - 0.5;
/// Grid step of the facing-surface scan while placing, mm.
const SCAN_CELL_MM: f64 = 3.0;

/// What an obstacle is made of: an index into [`Palette`].
pub(crate) type Material = usize;

/// One obstacle as it is written to the file (mm, degrees).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Spec {
    Wall {
        from: [f64; 2],
        to: [f64; 2],
        thickness: f64,
        material: Material,
        outer: bool,
    },
    Rect {
        center: [f64; 2],
        size: [f64; 2],
        angle_deg: f64,
        material: Material,
    },
    Circle {
        center: [f64; 2],
        radius: f64,
        material: Material,
    },
}

impl Spec {
    /// The shape exactly as `World::parse` builds it from the file's numbers.
    pub fn kind(&self) -> ShapeKind {
        match *self {
            Spec::Wall {
                from,
                to,
                thickness,
                ..
            } => ShapeKind::wall(from, to, thickness),
            Spec::Rect {
                center,
                size,
                angle_deg,
                ..
            } => ShapeKind::Box {
                center,
                half: [size[0] / 2.0, size[1] / 2.0],
                angle: angle_deg.to_radians(),
            },
            Spec::Circle { center, radius, .. } => ShapeKind::Circle { center, radius },
        }
    }

    pub fn material(&self) -> Material {
        match *self {
            Spec::Wall { material, .. }
            | Spec::Rect { material, .. }
            | Spec::Circle { material, .. } => material,
        }
    }

    /// The extent `World::parse` requires inside the map: a wall without its caps.
    fn core_bounds(&self) -> [f64; 4] {
        match *self {
            Spec::Wall {
                from,
                to,
                thickness,
                ..
            } => match ShapeKind::wall(from, to, 0.0) {
                ShapeKind::Box {
                    center,
                    half,
                    angle,
                } => ShapeKind::Box {
                    center,
                    half: [half[0], thickness / 2.0],
                    angle,
                }
                .bounds(),
                other => other.bounds(),
            },
            _ => self.kind().bounds(),
        }
    }
}

/// The materials a world may use: wood, polystyrene, then generated ones `m0`, `m1`, …
#[derive(Debug, Clone)]
pub(crate) struct Palette {
    pub names: Vec<String>,
    pub reflectivity: Vec<f64>,
}

impl Palette {
    /// Wood and polystyrene (built in) and 1–4 generated materials with reflectivity
    /// in [0.3, 2.5] (two decimals).
    pub fn draw(rng: &mut ChaCha8Rng) -> Palette {
        let mut names = vec!["wood".to_string(), "polystyrene".to_string()];
        let mut reflectivity = vec![1.0, 1.7];
        for k in 0..rng.gen_range(1..=4) {
            names.push(format!("m{k}"));
            reflectivity.push((rng.gen_range(30..=250) as f64) / 100.0);
        }
        Palette {
            names,
            reflectivity,
        }
    }

    /// A material for one obstacle: wood half the time, polystyrene sometimes, else a
    /// generated one.
    pub fn pick(&self, rng: &mut ChaCha8Rng) -> Material {
        let r: f64 = rng.gen();
        if r < 0.5 {
            0
        } else if r < 0.58 {
            1
        } else {
            rng.gen_range(2..self.names.len())
        }
    }
}

/// The reachable-space raster kept up to date as obstacles are added: the same cells
/// and test as [`crate::eval::reachable::clear_space`] at 5 mm and 30 mm.
struct Grid {
    cols: usize,
    rows: usize,
    clear: Vec<bool>,
    free: Vec<bool>,
    n_clear: usize,
    n_free: usize,
    scratch: Vec<bool>,
}

/// A cell that an addition changed: index, was clear, was free.
type Change = (usize, bool, bool);

impl Grid {
    fn new(size: [f64; 2], arena: [f64; 4]) -> Grid {
        let cols = (size[0] / CELL_MM).ceil() as usize;
        let rows = (size[1] / CELL_MM).ceil() as usize;
        let c = CLEARANCE_MM;
        let mut clear = vec![false; cols * rows];
        let mut free = vec![false; cols * rows];
        for row in 0..rows {
            let y = (row as f64 + 0.5) * CELL_MM;
            for col in 0..cols {
                let x = (col as f64 + 0.5) * CELL_MM;
                let i = row * cols + col;
                clear[i] = !(y < c || size[1] - y < c || x < c || size[0] - x < c);
                free[i] = x > arena[0] && x < arena[2] && y > arena[1] && y < arena[3];
            }
        }
        let n_clear = clear.iter().filter(|v| **v).count();
        let n_free = free.iter().filter(|v| **v).count();
        Grid {
            cols,
            rows,
            clear,
            free,
            n_clear,
            n_free,
            scratch: vec![false; cols * rows],
        }
    }

    /// Takes the cells a shape covers out of the clear (within 30 mm) and free sets.
    fn apply(&mut self, kind: &ShapeKind, changes: &mut Vec<Change>) {
        let c = CLEARANCE_MM;
        let b = kind.bounds();
        let col0 = ((b[0] - c) / CELL_MM - 0.5).floor().max(0.0) as usize;
        let col1 = (((b[2] + c) / CELL_MM - 0.5).ceil().max(0.0) as usize).min(self.cols - 1);
        let row0 = ((b[1] - c) / CELL_MM - 0.5).floor().max(0.0) as usize;
        let row1 = (((b[3] + c) / CELL_MM - 0.5).ceil().max(0.0) as usize).min(self.rows - 1);
        for row in row0..=row1 {
            let y = (row as f64 + 0.5) * CELL_MM;
            for col in col0..=col1 {
                let x = (col as f64 + 0.5) * CELL_MM;
                let i = row * self.cols + col;
                if !(self.clear[i] || self.free[i]) {
                    continue;
                }
                // The same skip as clear_space, so both agree to the last cell.
                if x <= b[0] - c || x >= b[2] + c || y <= b[1] - c || y >= b[3] + c {
                    continue;
                }
                let d = kind.signed_distance([x, y]);
                let lose_clear = self.clear[i] && d < c;
                let lose_free = self.free[i] && d < 0.0;
                if lose_clear || lose_free {
                    changes.push((i, self.clear[i], self.free[i]));
                    if lose_clear {
                        self.clear[i] = false;
                        self.n_clear -= 1;
                    }
                    if lose_free {
                        self.free[i] = false;
                        self.n_free -= 1;
                    }
                }
            }
        }
    }

    fn revert(&mut self, changes: &[Change]) {
        for &(i, was_clear, was_free) in changes.iter().rev() {
            if was_clear && !self.clear[i] {
                self.clear[i] = true;
                self.n_clear += 1;
            }
            if was_free && !self.free[i] {
                self.free[i] = true;
                self.n_free += 1;
            }
        }
    }

    /// Is the clear set one 4-connected piece (and not empty)?
    fn connected(&mut self) -> bool {
        let Some(seed) = self.clear.iter().position(|v| *v) else {
            return false;
        };
        self.scratch.iter_mut().for_each(|v| *v = false);
        flood(&self.clear, self.cols, self.rows, seed, &mut self.scratch) == self.n_clear
    }

    /// Clear cells over free cells.
    fn share(&self) -> f64 {
        self.n_clear as f64 / self.n_free.max(1) as f64
    }
}

/// A world under construction.
pub(crate) struct Builder {
    /// Map extent, mm.
    pub size: [f64; 2],
    /// The free rectangle inside the outer walls `[xmin, ymin, xmax, ymax]`, mm.
    pub arena: [f64; 4],
    /// The world's passage width P, mm.
    pub passage: f64,
    pub rng: ChaCha8Rng,
    pub palette: Palette,
    /// Placed obstacles, in placement order.
    pub specs: Vec<Spec>,
    kinds: Vec<ShapeKind>,
    bounds: Vec<[f64; 4]>,
    grid: Grid,
    facing: FacingRule,
    /// The smallest share of clear cells among free cells an addition may leave. The
    /// free cells here are all of the arena's (sealed pockets too), so the final share
    /// over the free space connected to the start is at least this.
    pub min_share: f64,
}

impl Builder {
    pub fn new(
        size: [f64; 2],
        arena: [f64; 4],
        passage: f64,
        rng: ChaCha8Rng,
        palette: Palette,
    ) -> Builder {
        Builder {
            size,
            arena,
            passage,
            rng,
            palette,
            specs: Vec::new(),
            kinds: Vec::new(),
            bounds: Vec::new(),
            grid: Grid::new(size, arena),
            facing: FacingRule::with_margin(passage, SCAN_CELL_MM),
            min_share: 0.55,
        }
    }

    /// Does `spec` touch or overlap a placed obstacle (the outer walls not counted
    /// when `inner_only`)?
    pub fn touches(&self, spec: &Spec, inner_only: bool) -> bool {
        let k = spec.kind();
        self.specs.iter().zip(&self.kinds).any(|(s, other)| {
            !(inner_only && matches!(s, Spec::Wall { outer: true, .. }))
                && closest_points(&k, other).0 <= 0.0
        })
    }

    /// Obstacles placed after the outer walls.
    pub fn inner_count(&self) -> usize {
        self.specs
            .iter()
            .filter(|s| !matches!(s, Spec::Wall { outer: true, .. }))
            .count()
    }

    /// Adds a group of obstacles if the world stays valid with all of them; otherwise
    /// changes nothing. Returns whether they were added.
    pub fn try_add(&mut self, group: &[Spec]) -> bool {
        let n0 = self.kinds.len();
        let tol = 1e-9;
        let mut new_kinds = Vec::with_capacity(group.len());
        for spec in group {
            let b = spec.core_bounds();
            if b[0] < -tol || b[1] < -tol || b[2] > self.size[0] + tol || b[3] > self.size[1] + tol
            {
                return false;
            }
            new_kinds.push(spec.kind());
        }
        // Rule 1 on every pair with a new shape: a crevice, or at least P (stricter
        // than the rule, which lets a third obstacle block a pinch).
        for (a, ka) in new_kinds.iter().enumerate() {
            for kb in self.kinds.iter().chain(&new_kinds[..a]) {
                let d = closest_points(ka, kb).0;
                if d >= CREVICE_KEEP_MM && d < self.passage - 1e-6 {
                    return false;
                }
            }
        }
        self.kinds.extend(new_kinds.iter().copied());
        self.bounds.extend(new_kinds.iter().map(|k| k.bounds()));
        // Rule 2 near the new shapes: gaps with a new shape lie within P/2 of it.
        let reach = self.passage / 2.0 + 2.0 * SCAN_CELL_MM;
        let mut region = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for b in &self.bounds[n0..] {
            region = [
                region[0].min(b[0] - reach),
                region[1].min(b[1] - reach),
                region[2].max(b[2] + reach),
                region[3].max(b[3] + reach),
            ];
        }
        let mut facing = false;
        scan_facing(
            &self.kinds,
            &self.bounds,
            region,
            &self.facing,
            Some(n0),
            |_| {
                facing = true;
                false
            },
        );
        let mut changes = Vec::new();
        let ok = !facing && {
            for k in &new_kinds {
                self.grid.apply(k, &mut changes);
            }
            self.grid.share() >= self.min_share && self.grid.connected()
        };
        if !ok {
            self.grid.revert(&changes);
            self.kinds.truncate(n0);
            self.bounds.truncate(n0);
            return false;
        }
        self.specs.extend_from_slice(group);
        true
    }

    /// Tries `propose` up to `tries` times until an addition succeeds.
    pub fn place(
        &mut self,
        tries: usize,
        mut propose: impl FnMut(&mut Builder) -> Option<Vec<Spec>>,
    ) -> bool {
        for _ in 0..tries {
            if let Some(group) = propose(self) {
                if self.try_add(&group) {
                    return true;
                }
            }
        }
        false
    }

    /// The clearance of a point from every placed shape, mm.
    pub fn clearance(&self, p: [f64; 2]) -> f64 {
        self.kinds
            .iter()
            .map(|k| k.signed_distance(p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Is the raster cell holding `p` clear?
    pub fn cell_clear(&self, p: [f64; 2]) -> bool {
        let c = (p[0] / CELL_MM).floor();
        let r = (p[1] / CELL_MM).floor();
        c >= 0.0
            && r >= 0.0
            && (c as usize) < self.grid.cols
            && (r as usize) < self.grid.rows
            && self.grid.clear[r as usize * self.grid.cols + c as usize]
    }
}
