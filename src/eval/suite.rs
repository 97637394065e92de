//! The map-quality suite: many worlds × every rule × every sensor model, each world
//! explored by the simulator as `gridfuse map` would, scored by [`score_map`].
//!
//! World `i` of a suite with seed `S` is simulated with seed `S + i` (and, when the
//! worlds are generated, generated with seed `S + i` too), so one world of a suite can be
//! rerun alone. Worlds are simulated in parallel; maps are fused with
//! `Backend::fuse_groups`, one map group per world (every rule of a model from one
//! network evaluation per (cell, stop)): batched on the GPU for network models, on all
//! cores of the CPU otherwise.

use rayon::prelude::*;
use serde::Serialize;

use crate::eval::quality::{score_map, Grid, MapQuality};
use crate::fusion::cpu_mapper::observed_mask;
use crate::fusion::{FuseGroup, FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use crate::geometry::Pose;
use crate::ism::SensorModel;
use crate::odometry::RecalibrationPolicy;
use crate::pipeline::refinement::{refine_if_needed, PathError};
use crate::pipeline::{Backend, PoseSource, RepeatPolicy, SaturationPolicy, StopPolicy};
use crate::robot::simulator::{simulate, SimConfig};
use crate::robot::IrModel;
use crate::world::World;
use crate::Result;

/// One world of the suite.
#[derive(Debug, Clone)]
pub struct SuiteWorld {
    /// A name for tables (`gen-017-clutter`, a file stem, …).
    pub name: String,
    /// What made it (`room`, `clutter`, …, or `file`).
    pub kind: String,
    /// The world.
    pub world: World,
    /// Its narrowest passable passage, mm, when known (generated worlds).
    pub min_passage_mm: Option<f64>,
}

/// One sensor model of the suite, with the name it goes by in tables.
#[derive(Debug, Clone)]
pub struct SuiteModel {
    /// `network`, `analytic`, a model file's stem, …
    pub name: String,
    /// The model.
    pub model: SensorModel,
}

/// How the suite runs.
#[derive(Debug, Clone)]
pub struct SuiteConfig {
    /// Base seed (world i: seed + i).
    pub seed: u64,
    /// Stops per run.
    pub stops: usize,
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// Which poses the maps are fused at.
    pub poses: PoseSource,
    /// Repeated stops.
    pub repeats: RepeatPolicy,
    /// The rules (all with the model prior).
    pub rules: Vec<FusionRule>,
    /// Input clamp ε.
    pub eps: f32,
    /// The simulator's periodic pose correction, mm of weighted travel (0: never, as
    /// on a real robot).
    pub recalibrate_mm: f64,
    /// The simulated robot (default: the Khepera).
    pub robot: crate::robot_description::RobotDescription,
}

impl Default for SuiteConfig {
    fn default() -> Self {
        SuiteConfig {
            seed: 1,
            stops: crate::constants::DEFAULT_STOPS,
            cell_mm: crate::constants::MAP_CELL_MM,
            poses: PoseSource::Odometry,
            repeats: RepeatPolicy::default(),
            rules: FusionRule::all(2.0).to_vec(),
            eps: crate::constants::FUSION_EPS,
            recalibrate_mm: crate::odometry::DEFAULT_RECALIBRATE_MM,
            robot: Default::default(),
        }
    }
}

/// One map of one world.
#[derive(Debug, Clone, Serialize)]
pub struct MapEntry {
    /// The sensor model's name.
    pub model: String,
    /// The rule's name.
    pub rule: String,
    /// Its quality.
    pub quality: MapQuality,
}

/// How the run explored the world.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RunFacts {
    /// Stops in the run.
    pub stops: usize,
    /// Stops fused (after the saturation and repeat rules).
    pub stops_fused: usize,
    /// Skipped as saturated.
    pub skipped_saturated: usize,
    /// Skipped as repeats.
    pub skipped_repeats: usize,
    /// Steps cut short at an obstacle.
    pub bumps: usize,
    /// Mean odometric position error at the stops, mm.
    pub mean_pose_error_mm: f64,
    /// The odometric path's error (RMSE of position, mm; mean heading error, degrees).
    pub odometry_path_error: Option<PathError>,
    /// The error of the poses the maps were fused at.
    pub path_error: Option<PathError>,
    /// Seconds the pose refinement took (`refined` poses only).
    pub refine_seconds: Option<f64>,
}

/// One world's results.
#[derive(Debug, Clone, Serialize)]
pub struct WorldResult {
    /// Index in the suite.
    pub index: usize,
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: String,
    /// The seed it was simulated (and generated) with.
    pub seed: u64,
    /// Obstacles (walls included).
    pub obstacles: usize,
    /// Narrowest passage, mm, when known.
    pub min_passage_mm: Option<f64>,
    /// The run.
    pub run: RunFacts,
    /// Every (model, rule) map.
    pub maps: Vec<MapEntry>,
}

/// The suite's results.
#[derive(Debug, Clone, Serialize)]
pub struct SuiteReport {
    /// Base seed.
    pub seed: u64,
    /// Stops per run.
    pub stops: usize,
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// `odometry`, `refined` or `truth`.
    pub poses: String,
    /// The simulator's periodic pose correction, mm (0: none).
    pub recalibrate_mm: f64,
    /// Where the maps were fused.
    pub backend: String,
    /// Per world.
    pub worlds: Vec<WorldResult>,
}

struct Simulated {
    stops: Vec<MapStop>,
    true_poses: Vec<Pose>,
    facts: RunFacts,
}

fn simulate_world(w: &SuiteWorld, seed: u64, cfg: &SuiteConfig) -> Result<Simulated> {
    let sim = SimConfig {
        stops: cfg.stops,
        seed,
        recalibration: (cfg.recalibrate_mm > 0.0)
            .then(|| RecalibrationPolicy::with_threshold_mm(cfg.recalibrate_mm)),
        ..SimConfig::default()
    }
    .with_umbmark_for(&cfg.robot)?;
    let (log, summary) = simulate(&w.world, &IrModel::for_robot(&cfg.robot), &sim);
    let run = std::path::Path::new("(simulated run)");
    let (log, refine_seconds) = match refine_if_needed(&log, run, cfg.poses, &cfg.robot, None)? {
        Some((refined, r)) => (refined, Some(r.report.seconds)),
        None => (log, None),
    };
    let policy = StopPolicy {
        poses: cfg.poses,
        saturation: SaturationPolicy::Skip,
        repeats: cfg.repeats,
    };
    let selected = crate::pipeline::stop_selection::select_stops_for(
        &log,
        &policy,
        cfg.robot.reading_max(),
        run,
    )?;
    let true_poses = log.stops.iter().filter_map(|s| s.true_pose).collect();
    let facts = RunFacts {
        stops: log.stops.len(),
        stops_fused: selected.stops.len(),
        skipped_saturated: selected.skipped_saturated,
        skipped_repeats: selected.skipped_repeats,
        bumps: summary.bumps,
        mean_pose_error_mm: summary.mean_pose_error_mm,
        odometry_path_error: PathError::of(&log, PoseSource::Odometry),
        path_error: PathError::of(&log, cfg.poses),
        refine_seconds,
    };
    Ok(Simulated {
        stops: selected.stops,
        true_poses,
        facts,
    })
}

fn grid_of(world: &World, cell_mm: f32) -> Grid {
    Grid {
        cols: (world.size_mm[0] / f64::from(cell_mm)).ceil() as usize,
        rows: (world.size_mm[1] / f64::from(cell_mm)).ceil() as usize,
        cell_mm: f64::from(cell_mm),
        origin_mm: [0.0, 0.0],
    }
}

/// Map memory one chunk of worlds may take at once (all rules of one model), bytes.
const CHUNK_BYTES: usize = 512 << 20;

/// Consecutive runs of world indices whose maps (one per rule) fit [`CHUNK_BYTES`].
fn world_chunks(worlds: &[SuiteWorld], cfg: &SuiteConfig) -> Vec<Vec<usize>> {
    let mut chunks: Vec<Vec<usize>> = Vec::new();
    let mut bytes = 0usize;
    for (i, w) in worlds.iter().enumerate() {
        let g = grid_of(&w.world, cfg.cell_mm);
        let b = g.cols * g.rows * 4 * cfg.rules.len().max(1);
        match chunks.last_mut() {
            Some(c) if bytes + b <= CHUNK_BYTES => c.push(i),
            _ => {
                chunks.push(vec![i]);
                bytes = 0;
            }
        }
        bytes += b;
    }
    chunks
}

/// Maps every world with every model and rule and scores the maps. Per model, a
/// chunk of worlds goes to the backend at once, one map group per world (every rule
/// from one network evaluation per (cell, stop)): batched on the GPU, in parallel on
/// the CPU. `tick` is called once per world mapped.
fn map_worlds(
    worlds: &[SuiteWorld],
    sims: &[Simulated],
    models: &[SuiteModel],
    cfg: &SuiteConfig,
    backend: &mut Backend,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<Vec<MapEntry>>> {
    let mut out: Vec<Vec<MapEntry>> = vec![Vec::new(); worlds.len()];
    for chunk in world_chunks(worlds, cfg) {
        for m in models {
            let params: Vec<FusionParams> = cfg
                .rules
                .iter()
                .map(|&rule| {
                    FusionParams::new(
                        rule,
                        PriorMode::Model,
                        m.model.prior(),
                        cfg.eps,
                        None,
                        m.model.radius_mm(),
                    )
                })
                .collect();
            let mut maps: Vec<Vec<GlobalMap>> = chunk
                .iter()
                .map(|&i| {
                    let g = grid_of(&worlds[i].world, cfg.cell_mm);
                    vec![GlobalMap::new(g.cols, g.rows, cfg.cell_mm, [0.0, 0.0]); params.len()]
                })
                .collect();
            let mut groups: Vec<FuseGroup> = maps
                .iter_mut()
                .zip(&chunk)
                .map(|(ms, &i)| FuseGroup {
                    maps: ms,
                    params: &params,
                    stops: &sims[i].stops,
                })
                .collect();
            backend.fuse_groups(&m.model, &mut groups)?;
            drop(groups);
            let scored: Vec<Result<Vec<MapEntry>>> = chunk
                .par_iter()
                .zip(&maps)
                .map(|(&i, ms)| {
                    let (w, sim) = (&worlds[i], &sims[i]);
                    let grid = grid_of(&w.world, cfg.cell_mm);
                    let observed = observed_mask(&ms[0], m.model.radius_mm(), &sim.stops);
                    let mut entries = Vec::new();
                    for (map, rule) in ms.iter().zip(&cfg.rules) {
                        let probs = map.probabilities(*rule);
                        if let Some(quality) =
                            score_map(&w.world, &grid, &probs, &observed, &sim.true_poses)?
                        {
                            entries.push(MapEntry {
                                model: m.name.clone(),
                                rule: rule.name().to_string(),
                                quality,
                            });
                        }
                    }
                    Ok(entries)
                })
                .collect();
            for (&i, e) in chunk.iter().zip(scored) {
                out[i].extend(e?);
            }
        }
        for _ in &chunk {
            tick();
        }
    }
    Ok(out)
}

/// Runs the suite. `backend`: where network maps are fused (a GPU backend is used for
/// them; the CPU otherwise, in parallel over worlds). `tick` is called once per world
/// simulated and once per world mapped (for a progress bar).
pub fn run_suite(
    worlds: &[SuiteWorld],
    models: &[SuiteModel],
    cfg: &SuiteConfig,
    backend: &mut Backend,
    tick: &(dyn Fn() + Sync),
) -> Result<SuiteReport> {
    let sims: Vec<Simulated> = worlds
        .par_iter()
        .enumerate()
        .map(|(i, w)| {
            let r = simulate_world(w, cfg.seed.wrapping_add(i as u64), cfg);
            tick();
            r
        })
        .collect::<Result<_>>()?;
    let maps = map_worlds(worlds, &sims, models, cfg, backend, tick)?;
    let results = worlds
        .iter()
        .zip(sims)
        .zip(maps)
        .enumerate()
        .map(|(i, ((w, s), maps))| WorldResult {
            index: i,
            name: w.name.clone(),
            kind: w.kind.clone(),
            seed: cfg.seed.wrapping_add(i as u64),
            obstacles: w.world.shapes.len(),
            min_passage_mm: w.min_passage_mm,
            run: s.facts,
            maps,
        })
        .collect();
    Ok(SuiteReport {
        seed: cfg.seed,
        stops: cfg.stops,
        cell_mm: cfg.cell_mm,
        poses: cfg.poses.name().into(),
        recalibrate_mm: cfg.recalibrate_mm,
        backend: backend.describe(),
        worlds: results,
    })
}
