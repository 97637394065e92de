//! The inverse sensor model's training set (paper §V; docs/FORMATS.md, inverse sensor model).
//!
//! N = 78 positions in the training world (`fixtures/worlds/training.toml`: a 600 × 600 mm
//! arena inside 10 mm walls, one 160 × 100 mm box), × 72 headings in 5° steps = 5616
//! patterns. (The paper writes M = 360/5 × N = 2808, an arithmetic slip: 2808 = 36 × 78.
//! We keep both stated inputs, 78 positions and 5° steps; `headings = 36` gives 2808.) A pattern's input is the average of 10 simulated readings per sensor
//! ([`IrModel::read_stop`]); its targets are the ground-truth occupancy (1 inside a wall or
//! obstacle, else 0) at points drawn uniformly in the local disc of radius R = 85 mm.
//!
//! The positions ([`designed_positions`], kept in `fixtures/training_positions.csv`) are
//! chosen by a rule, so that straight walls, concave corners (the arena's) and convex
//! corners (the box's) are seen at many distances, as the paper asks:
//! - 24 `wall`: 6 distances from each of the 4 arena walls (31, 38, 46, 55, 66, 80 mm from
//!   the centre to the wall face), spread along the wall, ≥ 120 mm from its ends;
//! - 20 `concave`: 5 per arena corner, offsets from the two faces (31, 31), (44, 44),
//!   (60, 60), (34, 70), (70, 34) mm;
//! - 20 `convex`: 5 per box corner: on the outward diagonal at 31, 48 and 66 mm from the
//!   corner, and beside each of its two faces (35 mm out, 20 mm back from the corner);
//! - 8 `box_side`: the middle of each box side at 34 and 55 mm;
//! - 6 `open`: the nearest surface 110 mm away or more, so that "all readings ≈ 0" is learnt as free.
//!
//! Every position is a valid robot pose (the 29 mm body fits). Random numbers: one
//! `ChaCha8Rng` seeded with the seed, stream 1 for the readings and stream 2 for the
//! points, so the `truth` and `visible` sets of one seed share readings and points
//! (`visible` is the subset of `truth` that the robot could see).

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::constants::{
    ISM_INPUTS, ISM_RADIUS_MM, N_SENSORS, ROBOT_RADIUS_MM, TRAINING_HEADINGS, TRAINING_POSITIONS,
};
use crate::geometry::Pose;
use crate::ism::features;
use crate::robot::IrModel;
use crate::robot_description::RobotDescription;
use crate::world::World;
use crate::{Error, Result};

/// Where the training world lives in the repository.
pub const TRAINING_WORLD_PATH: &str = "fixtures/worlds/training.toml";
/// Where the 78 training positions live in the repository.
pub const TRAINING_POSITIONS_PATH: &str = "fixtures/training_positions.csv";
#[cfg(feature = "world-files")]
const TRAINING_WORLD_TOML: &str = include_str!("../../fixtures/worlds/training.toml");
const TRAINING_POSITIONS_CSV: &str = include_str!("../../fixtures/training_positions.csv");

/// Depth, mm, to which a point inside an obstacle still counts as visible in the
/// `visible` mode (see [`World::line_of_sight`]): half the 10 mm wall thickness, so the
/// faces of walls and obstacles are trained as occupied, their insides and what lies
/// behind them not at all.
pub const VISIBLE_DEPTH_MM: f64 = 5.0;

/// Target points drawn per pattern (before the `visible` mode drops hidden ones).
pub const DEFAULT_POINTS_PER_PATTERN: usize = 100;

/// Which sampled points are training targets (docs/FORMATS.md, inverse sensor model).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TargetMode {
    /// Every sampled point, with its ground-truth occupancy (the paper's way).
    Truth,
    /// Only points the robot's centre can see: a point whose straight line from the
    /// centre meets another obstacle first (or enters its own obstacle deeper than
    /// [`VISIBLE_DEPTH_MM`]) is left out.
    Visible,
    /// What the sensors could tell: a point under the body, or inside some sensor's
    /// cone and no farther than that sensor can sense along the line to it (see
    /// [`sensed`]), gets its ground-truth occupancy; every other point (behind a face,
    /// between the cones, out of range) gets the prior, the share of occupied points
    /// among the sensed ones, so the network learns to say "nothing new" there.
    Sensed,
}

impl TargetMode {
    /// The name used on the command line and in model files.
    pub fn as_str(self) -> &'static str {
        match self {
            TargetMode::Truth => "truth",
            TargetMode::Visible => "visible",
            TargetMode::Sensed => "sensed",
        }
    }
}

impl fmt::Display for TargetMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for TargetMode {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "truth" => Ok(TargetMode::Truth),
            "visible" => Ok(TargetMode::Visible),
            "sensed" => Ok(TargetMode::Sensed),
            _ => Err(format!(
                "unknown target mode {s:?} (truth, visible, sensed)"
            )),
        }
    }
}

/// What a training position shows the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PositionKind {
    /// A straight arena wall.
    Wall,
    /// A concave corner (an arena corner).
    Concave,
    /// A convex corner (a corner of the box).
    Convex,
    /// A straight side of the box.
    BoxSide,
    /// Nothing in range.
    Open,
}

impl PositionKind {
    /// The name used in the positions file.
    pub fn as_str(self) -> &'static str {
        match self {
            PositionKind::Wall => "wall",
            PositionKind::Concave => "concave",
            PositionKind::Convex => "convex",
            PositionKind::BoxSide => "box_side",
            PositionKind::Open => "open",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "wall" => PositionKind::Wall,
            "concave" => PositionKind::Concave,
            "convex" => PositionKind::Convex,
            "box_side" => PositionKind::BoxSide,
            "open" => PositionKind::Open,
            _ => return None,
        })
    }
}

/// One training position (the robot is turned through 72 headings there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainingPosition {
    /// Robot centre x, mm (world frame).
    pub x_mm: f64,
    /// Robot centre y, mm.
    pub y_mm: f64,
    /// What it shows.
    pub kind: PositionKind,
}

/// The training world's geometry the positions are designed for (training.toml):
/// inner wall faces at 10 and 610 mm, the box spanning x 280..440, y 280..380 mm.
const ARENA_LO: f64 = 10.0;
const ARENA_HI: f64 = 610.0;
const BOX: [f64; 4] = [280.0, 280.0, 440.0, 380.0];

/// The 78 positions, by the rule in the module documentation.
pub fn designed_positions() -> Vec<TrainingPosition> {
    use PositionKind::*;
    let mut out = Vec::with_capacity(TRAINING_POSITIONS);
    // Coordinates rounded to 0.001 mm, so the CSV (3 decimals) holds them exactly.
    let r3 = |v: f64| (v * 1000.0).round() / 1000.0;
    let mut push = |x: f64, y: f64, kind| {
        out.push(TrainingPosition {
            x_mm: r3(x),
            y_mm: r3(y),
            kind,
        })
    };

    // Straight walls: distance d from the face, spread along the wall.
    let wall_d = [31.0, 38.0, 46.0, 55.0, 66.0, 80.0];
    for (i, d) in wall_d.iter().enumerate() {
        let along = 130.0 + 70.0 * i as f64;
        push(along, ARENA_LO + d, Wall); // bottom wall
        push(ARENA_HI - d, along, Wall); // right wall
        push(ARENA_HI + ARENA_LO - along, ARENA_HI - d, Wall); // top wall
        push(ARENA_LO + d, ARENA_HI + ARENA_LO - along, Wall); // left wall
    }

    // Concave corners: offsets (a, b) from the two faces of each arena corner.
    let concave = [
        (31.0, 31.0),
        (44.0, 44.0),
        (60.0, 60.0),
        (34.0, 70.0),
        (70.0, 34.0),
    ];
    for (cx, sx) in [(ARENA_LO, 1.0), (ARENA_HI, -1.0)] {
        for (cy, sy) in [(ARENA_LO, 1.0), (ARENA_HI, -1.0)] {
            for (a, b) in concave {
                push(cx + sx * a, cy + sy * b, Concave);
            }
        }
    }

    // Convex corners: the box corners, outward directions (sx, sy).
    let diag = [31.0, 48.0, 66.0];
    for (cx, sx) in [(BOX[0], -1.0), (BOX[2], 1.0)] {
        for (cy, sy) in [(BOX[1], -1.0), (BOX[3], 1.0)] {
            let r = std::f64::consts::FRAC_1_SQRT_2;
            for d in diag {
                push(cx + sx * d * r, cy + sy * d * r, Convex);
            }
            push(cx + sx * 35.0, cy - sy * 20.0, Convex); // beside the vertical face
            push(cx - sx * 20.0, cy + sy * 35.0, Convex); // beside the horizontal face
        }
    }

    // Box sides, at their middles.
    let (mx, my) = ((BOX[0] + BOX[2]) / 2.0, (BOX[1] + BOX[3]) / 2.0);
    for d in [34.0, 55.0] {
        push(mx, BOX[1] - d, BoxSide);
        push(BOX[2] + d, my, BoxSide);
        push(mx, BOX[3] + d, BoxSide);
        push(BOX[0] - d, my, BoxSide);
    }

    // Open floor.
    for (x, y) in [
        (150.0, 150.0),
        (130.0, 330.0),
        (360.0, 150.0),
        (360.0, 495.0),
        (150.0, 490.0),
        (500.0, 160.0),
    ] {
        push(x, y, Open);
    }
    out
}

/// Distance from (x, y) to the nearest obstacle surface, mm.
pub fn nearest_surface_mm(world: &World, x: f64, y: f64) -> f64 {
    world
        .shapes
        .iter()
        .map(|s| s.kind.signed_distance([x, y]))
        .fold(f64::INFINITY, f64::min)
}

/// The positions file's text: a `#` header documenting the rule, then
/// `x_mm,y_mm,kind,nearest_mm` (nearest_mm: to the nearest surface of `world`,
/// informative only).
pub fn positions_csv(positions: &[TrainingPosition], world: &World) -> String {
    let mut s = String::new();
    s.push_str("# Training positions of the inverse sensor model (paper §V: N = 78), in\n");
    s.push_str("# fixtures/worlds/training.toml; each is used at 72 headings (5° steps).\n");
    s.push_str("# Written by gridfuse::ism::training_set::designed_positions(); the rule:\n");
    s.push_str("#   wall     (24): 6 distances (31,38,46,55,66,80 mm centre-to-face) from each arena wall\n");
    s.push_str("#   concave  (20): 5 per arena corner, face offsets (31,31) (44,44) (60,60) (34,70) (70,34)\n");
    s.push_str("#   convex   (20): 5 per box corner: diagonal 31/48/66 mm; 35 mm beside each face, 20 mm back\n");
    s.push_str("#   box_side  (8): middle of each box side at 34 and 55 mm\n");
    s.push_str("#   open      (6): the nearest surface 110 mm away or more\n");
    s.push_str("# nearest_mm: robot centre to the nearest surface (informative). Every pose fits the 29 mm body.\n");
    s.push_str("x_mm,y_mm,kind,nearest_mm\n");
    for p in positions {
        let near = nearest_surface_mm(world, p.x_mm, p.y_mm);
        s.push_str(&format!(
            "{:.3},{:.3},{},{:.1}\n",
            p.x_mm,
            p.y_mm,
            p.kind.as_str(),
            near
        ));
    }
    s
}

/// Parses a positions file (see [`positions_csv`]); lines starting with `#` and blank
/// lines are skipped, the header row is required.
pub fn parse_positions(text: &str, path: &Path) -> Result<Vec<TrainingPosition>> {
    let mut header_seen = false;
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        if !header_seen {
            if cols.len() < 3 || cols[0] != "x_mm" || cols[1] != "y_mm" || cols[2] != "kind" {
                return Err(Error::parse(
                    path,
                    line,
                    "header",
                    format!("expected the header x_mm,y_mm,kind[,nearest_mm], got {l:?}"),
                ));
            }
            header_seen = true;
            continue;
        }
        if cols.len() < 3 {
            return Err(Error::parse(
                path,
                line,
                "row",
                format!("expected x_mm,y_mm,kind, got {l:?}"),
            ));
        }
        let num = |k: usize, field: &str| -> Result<f64> {
            cols[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    Error::parse(
                        path,
                        line,
                        field,
                        format!("expected a finite number, got {:?}", cols[k]),
                    )
                })
        };
        let x_mm = num(0, "x_mm")?;
        let y_mm = num(1, "y_mm")?;
        let kind = PositionKind::parse(cols[2]).ok_or_else(|| {
            Error::parse(
                path,
                line,
                "kind",
                format!(
                    "unknown kind {:?} (wall, concave, convex, box_side, open)",
                    cols[2]
                ),
            )
        })?;
        out.push(TrainingPosition { x_mm, y_mm, kind });
    }
    if !header_seen {
        return Err(Error::parse(
            path,
            1,
            "header",
            "no header row x_mm,y_mm,kind",
        ));
    }
    if out.is_empty() {
        return Err(Error::invalid(path, "no positions"));
    }
    Ok(out)
}

/// Loads a positions file.
pub fn load_positions(path: &Path) -> Result<Vec<TrainingPosition>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_positions(&text, path)
}

/// The shipped positions (`fixtures/training_positions.csv`, embedded).
pub fn default_positions() -> Vec<TrainingPosition> {
    parse_positions(TRAINING_POSITIONS_CSV, Path::new(TRAINING_POSITIONS_PATH))
        .expect("the embedded fixtures/training_positions.csv is valid")
}

/// The shipped training world (`fixtures/worlds/training.toml`, embedded).
#[cfg(feature = "world-files")]
pub fn default_world() -> World {
    World::parse(TRAINING_WORLD_TOML, Path::new(TRAINING_WORLD_PATH))
        .expect("the embedded fixtures/worlds/training.toml is valid")
}

/// Checks that every position is a valid robot pose in `world` (the body fits);
/// `path` names the positions file in the message.
pub fn check_positions(world: &World, positions: &[TrainingPosition], path: &Path) -> Result<()> {
    for (i, p) in positions.iter().enumerate() {
        if !world.disc_fits(p.x_mm, p.y_mm, ROBOT_RADIUS_MM) {
            return Err(Error::invalid(
                path,
                format!(
                    "position {} ({}, {}) is not a valid robot pose in world {:?}: the {} mm body does not fit",
                    i + 1,
                    p.x_mm,
                    p.y_mm,
                    world.name,
                    ROBOT_RADIUS_MM
                ),
            ));
        }
    }
    Ok(())
}

/// How to build a training set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetConfig {
    /// Seed of the readings and the target points.
    pub seed: u64,
    /// Which points are targets.
    pub mode: TargetMode,
    /// Headings per position (72: 5° steps, starting at 0°).
    pub headings: usize,
    /// Points drawn per pattern (the `visible` mode keeps only the visible ones).
    pub points_per_pattern: usize,
    /// Local-map radius R, mm.
    pub radius_mm: f32,
}

impl Default for SetConfig {
    fn default() -> Self {
        SetConfig {
            seed: 1,
            mode: TargetMode::Truth,
            headings: TRAINING_HEADINGS,
            points_per_pattern: DEFAULT_POINTS_PER_PATTERN,
            radius_mm: ISM_RADIUS_MM,
        }
    }
}

/// One pattern: a pose and its averaged readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pattern {
    /// Index of its world among the worlds the set was built in (0 for one world).
    pub world: u32,
    /// The robot's pose (world frame).
    pub pose: Pose,
    /// Average of 10 readings per sensor, counts.
    pub sensors: [f32; N_SENSORS],
}

/// One training sample: a point of a pattern's local map and its target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Index into [`TrainingSet::patterns`].
    pub pattern: u32,
    /// The point in the robot frame, mm (x forward, y left).
    pub local_mm: [f32; 2],
    /// The target: ground-truth occupancy (1.0 inside a wall or obstacle, else 0.0), or
    /// the prior for points the sensors cannot tell ([`TargetMode::Sensed`]).
    pub target: f32,
    /// The network's 12 inputs for this sample.
    pub features: [f32; ISM_INPUTS],
}

/// The patterns and their samples, in build order (position-major, then heading, then
/// point).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingSet {
    /// How it was built.
    pub config: SetConfig,
    /// positions × headings patterns (78 × 72 = 5616 by default).
    pub patterns: Vec<Pattern>,
    /// All samples.
    pub samples: Vec<Sample>,
    /// Points drawn but left out (hidden, in the `visible` mode).
    pub hidden_dropped: usize,
    /// The robot whose readings the patterns hold (its largest reading scales the
    /// sensor features).
    pub robot: RobotDescription,
}

impl TrainingSet {
    /// Builds the set: at each position, headings 0°, 5°, …; at each pose, one stop
    /// of 10 readings and `points_per_pattern` points uniform in the disc.
    pub fn build(world: &World, positions: &[TrainingPosition], cfg: SetConfig) -> TrainingSet {
        TrainingSet::build_for(&IrModel::default(), world, positions, cfg)
    }

    /// [`TrainingSet::build`] with the readings of `ir`'s robot.
    pub fn build_for(
        ir: &IrModel,
        world: &World,
        positions: &[TrainingPosition],
        cfg: SetConfig,
    ) -> TrainingSet {
        let poses: Vec<(u32, Pose)> = positions
            .iter()
            .flat_map(|p| {
                (0..cfg.headings).map(move |h| {
                    let theta = (h as f64 * 360.0 / cfg.headings as f64).to_radians();
                    (0, Pose::new(p.x_mm, p.y_mm, theta))
                })
            })
            .collect();
        TrainingSet::build_at_for(ir, std::slice::from_ref(world), &poses, cfg)
    }

    /// Builds the set at the given poses, each in `worlds[index]`: one stop of 10
    /// readings and `points_per_pattern` points uniform in the disc per pose, in order.
    ///
    /// # Panics
    /// If a pose names a world index out of range (a bug in the caller).
    pub fn build_at(worlds: &[World], poses: &[(u32, Pose)], cfg: SetConfig) -> TrainingSet {
        TrainingSet::build_at_for(&IrModel::default(), worlds, poses, cfg)
    }

    /// [`TrainingSet::build_at`] with the readings of `ir`'s robot.
    pub fn build_at_for(
        ir: &IrModel,
        worlds: &[World],
        poses: &[(u32, Pose)],
        cfg: SetConfig,
    ) -> TrainingSet {
        let mut read_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        read_rng.set_stream(1);
        TrainingSet::build_with(ir.robot(), worlds, poses, cfg, &mut |_, world, pose| {
            ir.read_stop(world, pose, &mut read_rng).1
        })
    }

    /// Builds the set from recorded stops in a measured arena: each stop's pose (its
    /// true pose, e.g. from motion capture) and its averaged readings as the robot
    /// recorded them, `points_per_pattern` points uniform in the disc per stop with
    /// their targets from `world`.
    pub fn build_recorded(
        world: &World,
        stops: &[(Pose, [f32; N_SENSORS])],
        cfg: SetConfig,
    ) -> TrainingSet {
        TrainingSet::build_recorded_for(&RobotDescription::khepera(), world, stops, cfg)
    }

    /// [`TrainingSet::build_recorded`] for readings of `robot`.
    pub fn build_recorded_for(
        robot: &RobotDescription,
        world: &World,
        stops: &[(Pose, [f32; N_SENSORS])],
        cfg: SetConfig,
    ) -> TrainingSet {
        let poses: Vec<(u32, Pose)> = stops.iter().map(|&(p, _)| (0, p)).collect();
        TrainingSet::build_with(
            robot,
            std::slice::from_ref(world),
            &poses,
            cfg,
            &mut |i, _, _| stops[i].1,
        )
    }

    /// The set at `poses` with the readings `read(i, world, pose)` gives for pose `i`.
    fn build_with(
        robot: &RobotDescription,
        worlds: &[World],
        poses: &[(u32, Pose)],
        cfg: SetConfig,
        read: &mut dyn FnMut(usize, &World, Pose) -> [f32; N_SENSORS],
    ) -> TrainingSet {
        let sensing = Sensing::of(robot);
        let reading_max = robot.reading_max();
        let mut point_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        point_rng.set_stream(2);
        let r = f64::from(cfg.radius_mm);
        let mut patterns = Vec::with_capacity(poses.len());
        let mut samples = Vec::with_capacity(poses.len() * cfg.points_per_pattern);
        // Sensed mode: which samples the sensors could not tell (their target is set to
        // the prior once all sensed points are counted).
        let mut unknown = Vec::new();
        let mut hidden_dropped = 0;
        for (pi, &(wi, pose)) in poses.iter().enumerate() {
            let world = &worlds[wi as usize];
            let sensors = read(pi, world, pose);
            let idx = patterns.len() as u32;
            patterns.push(Pattern {
                world: wi,
                pose,
                sensors,
            });
            for _ in 0..cfg.points_per_pattern {
                let local = uniform_in_disc(&mut point_rng, r);
                let w = pose.to_world(local);
                match cfg.mode {
                    TargetMode::Visible
                        if !world.line_of_sight([pose.x, pose.y], w, VISIBLE_DEPTH_MM) =>
                    {
                        hidden_dropped += 1;
                        continue;
                    }
                    TargetMode::Sensed if !sensing.sensed(world, pose, w) => {
                        unknown.push(samples.len())
                    }
                    _ => {}
                }
                let target = if world.in_obstacle(w) { 1.0 } else { 0.0 };
                let (lx, ly) = (local[0] as f32, local[1] as f32);
                samples.push(Sample {
                    pattern: idx,
                    local_mm: [lx, ly],
                    target,
                    features: features::features(&sensors, reading_max, lx, ly, cfg.radius_mm),
                });
            }
        }
        if !unknown.is_empty() {
            let known = samples.len() - unknown.len();
            let occupied = samples.iter().filter(|s| s.target > 0.5).count()
                - unknown.iter().filter(|&&i| samples[i].target > 0.5).count();
            let prior = if known > 0 {
                occupied as f32 / known as f32
            } else {
                0.5
            };
            for i in unknown {
                samples[i].target = prior;
            }
        }
        TrainingSet {
            config: cfg,
            patterns,
            samples,
            hidden_dropped,
            robot: robot.clone(),
        }
    }

    /// The occupied share of the targets (their mean, counting the prior targets of
    /// [`TargetMode::Sensed`] as they are): the network's prior p0.
    pub fn occupied_share(&self) -> f64 {
        if self.samples.is_empty() {
            return 0.0;
        }
        if self.config.mode != TargetMode::Sensed {
            let occ = self.samples.iter().filter(|s| s.target > 0.5).count();
            return occ as f64 / self.samples.len() as f64;
        }
        let sum: f64 = self.samples.iter().map(|s| f64::from(s.target)).sum();
        sum / self.samples.len() as f64
    }
}

/// Where to train in many worlds: the stops of a simulated run in each (where the
/// explorer actually stops: near faces at every distance, in corners and gaps) plus
/// uniform random valid poses (open floor, odd angles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSampling {
    /// Stops of a simulated run per world (its true poses are used).
    pub run_stops: usize,
    /// Random valid poses per world.
    pub random_poses: usize,
    /// Random valid poses per world whose centre lies 29–90 mm from a surface (the
    /// distances at which the sensors see something).
    pub near_poses: usize,
    /// Share of the run's and the random poses where no sensor would read anything
    /// (every noise-free reading ≤ 5 counts) that is kept: such poses teach only "the
    /// sensed cones are free", and too many of them drown the rest (0..=1).
    pub silent_keep: f64,
    /// Seed of the runs (world i: seed + i) and of the random poses.
    pub seed: u64,
}

/// The training poses in `worlds` (see [`PoseSampling`]): per world, in order, the run's
/// stops then the random poses; each tagged with its world's index.
pub fn poses_in_worlds(worlds: &[World], s: &PoseSampling) -> Result<Vec<(u32, Pose)>> {
    poses_in_worlds_for(&IrModel::default(), worlds, s)
}

/// [`poses_in_worlds`] for `ir`'s robot (its runs, its body, its silent readings).
pub fn poses_in_worlds_for(
    ir: &IrModel,
    worlds: &[World],
    s: &PoseSampling,
) -> Result<Vec<(u32, Pose)>> {
    use crate::robot::simulator::{simulate, SimConfig};
    let silent_at = ir.robot().readings.baseline + 5.0;
    let radius = ir.robot().radius_mm;
    let mut out = Vec::with_capacity(worlds.len() * (s.run_stops + s.random_poses + s.near_poses));
    for (i, world) in worlds.iter().enumerate() {
        let seed = s.seed.wrapping_add(i as u64);
        let mut keep_rng = ChaCha8Rng::seed_from_u64(seed);
        keep_rng.set_stream(7);
        let mut keep = |p: &Pose| {
            let silent = ir.expected_all(world, *p).iter().all(|&m| m <= silent_at);
            !silent || keep_rng.gen::<f64>() < s.silent_keep
        };
        let mut picked = Vec::new();
        if s.run_stops > 0 {
            let cfg = SimConfig {
                stops: s.run_stops,
                seed,
                ..SimConfig::default()
            };
            let (log, _) = simulate(world, ir, &cfg);
            picked.extend(log.stops.iter().filter_map(|st| st.true_pose));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(6);
        let none = || {
            Error::Usage(format!(
                "no valid robot pose found in training world {:?}",
                world.name
            ))
        };
        for _ in 0..s.random_poses {
            let p = crate::ism::evaluate::random_valid_pose_for(world, &mut rng, 10_000, radius)
                .ok_or_else(none)?;
            picked.push(p);
        }
        picked.retain(|p| keep(p));
        let mut near = 0;
        for _ in 0..s.near_poses.saturating_mul(1000) {
            if near == s.near_poses {
                break;
            }
            let p = crate::ism::evaluate::random_valid_pose_for(world, &mut rng, 10_000, radius)
                .ok_or_else(none)?;
            // 29–90 mm for the Khepera: the body plus the sensors' reach.
            if nearest_surface_mm(world, p.x, p.y) <= radius + (90.0 - ROBOT_RADIUS_MM) {
                picked.push(p);
                near += 1;
            }
        }
        out.extend(picked.into_iter().map(|p| (i as u32, p)));
    }
    Ok(out)
}

/// How deep into an obstacle a sensed face reaches, mm: the faces the map is scored on
/// (occupied cells within 10 mm of the free space).
pub const SENSED_FACE_MM: f64 = 10.0;
/// Half-angle of a sensor's cone for [`sensed`], degrees (the simulated cone's rays
/// reach ±45° with a Gaussian weight of σ 15°: beyond 30° they carry little).
pub const SENSED_CONE_DEG: f64 = 30.0;
/// How far a sensor senses a light-grey wood face, mm (Table I: about 10 counts at 60
/// mm); a face of reflectivity ρ is sensed to (60 + 10)·√ρ − 10 mm, as the intensity
/// falls with (d + 10)².
pub const SENSED_WOOD_RANGE_MM: f64 = 60.0;

/// Could the robot at `pose` tell whether world point `q` is occupied from its
/// readings? Yes under its body (the body is there: free); else when for some sensor
/// `q` lies within [`SENSED_CONE_DEG`] of its axis and, along the line from the sensor to
/// `q`, no farther than the first surface plus [`SENSED_FACE_MM`] if that surface is
/// within the sensor's range for its reflectivity (a face that gives a reading), or no
/// farther than the wood range and the first surface (free space a silent sensor vouches for).
pub fn sensed(world: &World, pose: Pose, q: [f64; 2]) -> bool {
    Sensing::of(&RobotDescription::khepera()).sensed(world, pose, q)
}

/// What [`sensed`] needs of a robot: its sensor mounts, body radius and wood range
/// (the Khepera's [`SENSED_WOOD_RANGE_MM`]; for another robot the distance at which a
/// wood wall still reads 10 counts above the baseline on sensor 0).
struct Sensing {
    mounts: [([f64; 2], f64); N_SENSORS],
    radius_mm: f64,
    wood_range_mm: f64,
}

impl Sensing {
    fn of(robot: &RobotDescription) -> Sensing {
        let wood_range_mm = if *robot == RobotDescription::khepera() {
            SENSED_WOOD_RANGE_MM
        } else {
            robot.invert_response(0, robot.readings.baseline + 10.0)
        };
        Sensing {
            mounts: std::array::from_fn(|i| (robot.mount(i).0, robot.direction_rad(i))),
            radius_mm: robot.radius_mm,
            wood_range_mm,
        }
    }

    /// [`sensed`] for this robot.
    fn sensed(&self, world: &World, pose: Pose, q: [f64; 2]) -> bool {
        if (q[0] - pose.x).hypot(q[1] - pose.y) <= self.radius_mm {
            return true;
        }
        let wood_range = self.wood_range_mm;
        let cos_cone = SENSED_CONE_DEG.to_radians().cos();
        (0..N_SENSORS).any(|i| {
            let (p, a) = self.mounts[i];
            let (origin, dir) = (pose.to_world(p), pose.theta + a);
            let v = [q[0] - origin[0], q[1] - origin[1]];
            let d = v[0].hypot(v[1]);
            if d < 1e-9 {
                return true;
            }
            let u = [v[0] / d, v[1] / d];
            if u[0] * dir.cos() + u[1] * dir.sin() < cos_cone {
                return false;
            }
            let reach = |refl: f64| (wood_range + 10.0) * refl.sqrt() - 10.0;
            match world.ray_cast(origin, u, d + SENSED_FACE_MM) {
                Some(hit) if hit.distance_mm <= reach(hit.reflectivity) => {
                    d <= hit.distance_mm + SENSED_FACE_MM
                }
                Some(hit) => d <= hit.distance_mm.min(wood_range),
                None => d <= wood_range,
            }
        })
    }
}

/// A point uniform in the disc of radius `r` (mm): ρ = r·√u, φ uniform.
pub fn uniform_in_disc<R: Rng + ?Sized>(rng: &mut R, r: f64) -> [f64; 2] {
    let u: f64 = rng.gen();
    let phi: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    let rho = r * u.sqrt();
    [rho * phi.cos(), rho * phi.sin()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_modes_parse() {
        assert_eq!("truth".parse::<TargetMode>(), Ok(TargetMode::Truth));
        assert_eq!("visible".parse::<TargetMode>(), Ok(TargetMode::Visible));
        assert!("seen".parse::<TargetMode>().is_err());
    }

    #[test]
    fn designed_positions_count_and_kinds() {
        let p = designed_positions();
        assert_eq!(p.len(), TRAINING_POSITIONS);
        let count = |k| p.iter().filter(|q| q.kind == k).count();
        assert_eq!(count(PositionKind::Wall), 24);
        assert_eq!(count(PositionKind::Concave), 20);
        assert_eq!(count(PositionKind::Convex), 20);
        assert_eq!(count(PositionKind::BoxSide), 8);
        assert_eq!(count(PositionKind::Open), 6);
    }
}
