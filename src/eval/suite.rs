//! The map-quality suite: many worlds × every rule × every sensor model, each world
//! explored by the simulator as `gridfuse map` would, scored by [`score_map`].
//!
//! World `i` of a suite with seed `S` is simulated with seed `S + i` (and, when the
//! worlds are generated, generated with seed `S + i` too), so one world of a suite can be
//! rerun alone. Worlds are simulated in parallel; maps are fused on the GPU when the
//! backend has one (network models), else on the CPU in parallel over worlds, every rule
//! of a model from one network evaluation per (cell, stop).

use rayon::prelude::*;
use serde::Serialize;

use crate::eval::quality::{score_map, Grid, MapQuality};
use crate::fusion::cpu_mapper::{fuse_stops_multi, observed_mask};
use crate::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use crate::ism::SensorModel;
use crate::pipeline::{
    stop_selection::select_stops, Backend, PoseSource, RepeatPolicy, SaturationPolicy, StopPolicy,
};
use crate::robot::simulator::{simulate, SimConfig};
use crate::robot::{IrModel, Pose};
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
    /// `odometry` or `truth`.
    pub poses: String,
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
        ..SimConfig::default()
    }
    .with_umbmark()?;
    let (log, summary) = simulate(&w.world, &IrModel::default(), &sim);
    let policy = StopPolicy {
        poses: cfg.poses,
        saturation: SaturationPolicy::Skip,
        repeats: cfg.repeats,
    };
    let selected = select_stops(&log, &policy, std::path::Path::new("(simulated run)"))?;
    let true_poses = log.stops.iter().filter_map(|s| s.true_pose).collect();
    let facts = RunFacts {
        stops: log.stops.len(),
        stops_fused: selected.stops.len(),
        skipped_saturated: selected.skipped_saturated,
        skipped_repeats: selected.skipped_repeats,
        bumps: summary.bumps,
        mean_pose_error_mm: summary.mean_pose_error_mm,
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

/// Maps one world with every model and rule and scores the maps. `gpu`: a GPU backend
/// for the network models (else everything runs on the CPU).
fn map_world(
    w: &SuiteWorld,
    sim: &Simulated,
    models: &[SuiteModel],
    cfg: &SuiteConfig,
    mut gpu: Option<&mut Backend>,
) -> Result<Vec<MapEntry>> {
    let grid = grid_of(&w.world, cfg.cell_mm);
    let new_map = || GlobalMap::new(grid.cols, grid.rows, cfg.cell_mm, [0.0, 0.0]);
    let mut out = Vec::new();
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
        let mut maps: Vec<GlobalMap> = params.iter().map(|_| new_map()).collect();
        match (&mut gpu, &m.model) {
            (Some(backend), SensorModel::Learned(_)) => {
                for (map, p) in maps.iter_mut().zip(&params) {
                    backend.fuse(map, &m.model, p, &sim.stops)?;
                }
            }
            (_, SensorModel::Learned(net)) => {
                fuse_stops_multi(&mut maps, &net.network, &params, &sim.stops)
            }
            (_, SensorModel::Analytic(a)) => fuse_stops_multi(&mut maps, a, &params, &sim.stops),
        }
        let observed = observed_mask(&maps[0], m.model.radius_mm(), &sim.stops);
        for (map, rule) in maps.iter().zip(&cfg.rules) {
            let probs = map.probabilities(*rule);
            if let Some(quality) = score_map(&w.world, &grid, &probs, &observed, &sim.true_poses)? {
                out.push(MapEntry {
                    model: m.name.clone(),
                    rule: rule.name().to_string(),
                    quality,
                });
            }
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
    let maps: Vec<Vec<MapEntry>> = match backend {
        #[cfg(feature = "gpu")]
        Backend::Gpu(_) => worlds
            .iter()
            .zip(&sims)
            .map(|(w, s)| {
                let r = map_world(w, s, models, cfg, Some(&mut *backend));
                tick();
                r
            })
            .collect::<Result<_>>()?,
        Backend::Cpu => worlds
            .par_iter()
            .zip(&sims)
            .map(|(w, s)| {
                let r = map_world(w, s, models, cfg, None);
                tick();
                r
            })
            .collect::<Result<_>>()?,
    };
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
        poses: match cfg.poses {
            PoseSource::Odometry => "odometry".into(),
            PoseSource::Truth => "truth".into(),
        },
        backend: backend.describe(),
        worlds: results,
    })
}
