//! Calibrating a network's fusion reference p_ref on generated worlds.
//!
//! With `--prior model` each update adds J(p) − J(p_ref). The default choice p_ref = p0 (the
//! prior) is right when the stops' views are independent; they are not — neighbouring
//! stops see the same face through the same blur, and Bayes counts that blur again and
//! again, painting a band of "occupied" in front of every face. A higher reference asks
//! more of a view before it counts as evidence of "occupied". Which reference maps best
//! is measured, not assumed: the calibration worlds (generated, apart from the training
//! and the suite's worlds) are simulated as `gridfuse map` would, fused once with Bayes
//! keeping Σ J(p) and the number of updates n per cell, so that every candidate's map
//! S = Σ J(p) − n·J(p_ref) comes from one fusion; the candidate with the best mean
//! IoU of the occupied class plus mean accuracy margin over the all-free map wins.

use rayon::prelude::*;
use serde::Serialize;

use crate::eval::quality::{score_map, Grid};
use crate::eval::world_gen::{generate, GenConfig, WorldKind};
use crate::fusion::cpu_mapper::{for_each_disc_cell, fuse_stops, observed_mask};
use crate::fusion::rule::{logit, sigmoid};
use crate::fusion::{FusionParams, FusionRule, GlobalMap, PriorMode};
use crate::ism::Model;
use crate::pipeline::stop_selection::StopPolicy;
use crate::pipeline::{PoseSource, RepeatPolicy, SaturationPolicy};
use crate::robot::simulator::{simulate, SimConfig};
use crate::robot::IrModel;
use crate::{Error, Result};

/// How to calibrate.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    /// Generated worlds (world i: seed + i).
    pub worlds: usize,
    /// Base seed of the worlds and their runs.
    pub seed: u64,
    /// Kind of worlds.
    pub kind: WorldKind,
    /// Stops per run.
    pub stops: usize,
    /// Cell edge, mm (2 by default: the decision does not depend on it much, and it is 4×
    /// cheaper than 1 mm).
    pub cell_mm: f32,
    /// Input clamp ε.
    pub eps: f32,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            worlds: 8,
            seed: 2_000_000,
            kind: WorldKind::Mixed,
            stops: crate::constants::DEFAULT_STOPS,
            cell_mm: 2.0,
            eps: crate::constants::FUSION_EPS,
        }
    }
}

/// One candidate's score.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    /// The reference p_ref.
    pub reference: f32,
    /// Mean IoU of the occupied class.
    pub mean_iou: f64,
    /// Mean accuracy − all-free accuracy.
    pub mean_margin: f64,
}

/// What calibration found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// The chosen reference.
    pub reference: f32,
    /// Every candidate, in increasing p_ref.
    pub candidates: Vec<Candidate>,
}

/// The candidates: p0 and a geometric ladder above it, up to 0.45.
fn candidates(p0: f32) -> Vec<f32> {
    let mut v = vec![p0];
    let mut r = p0;
    while r * 1.2 < 0.45 {
        r *= 1.2;
        v.push(r);
    }
    v
}

/// Calibrates `model`'s fusion reference (see the module docs).
pub fn calibrate_reference(model: &Model, cfg: &CalibrationConfig) -> Result<Calibration> {
    if cfg.worlds == 0 {
        return Err(Error::Usage("calibration needs at least one world".into()));
    }
    let refs = candidates(model.prior);
    let rule = FusionRule::Bayes;
    let per_world: Vec<Vec<(f64, f64)>> = (0..cfg.worlds)
        .into_par_iter()
        .map(|i| -> Result<Vec<(f64, f64)>> {
            let seed = cfg.seed.wrapping_add(i as u64);
            let g = generate(&GenConfig {
                kind: cfg.kind,
                seed,
                ..GenConfig::default()
            })?;
            let world = g.world;
            let sim = SimConfig {
                stops: cfg.stops,
                seed,
                ..SimConfig::default()
            }
            .with_umbmark_for(&model.robot)?;
            let (log, _) = simulate(&world, &IrModel::for_robot(&model.robot), &sim);
            let policy = StopPolicy {
                poses: PoseSource::Odometry,
                saturation: SaturationPolicy::Skip,
                repeats: RepeatPolicy::default(),
            };
            let stops = crate::pipeline::stop_selection::select_stops_for(
                &log,
                &policy,
                model.robot.reading_max(),
                std::path::Path::new("(calibration)"),
            )?
            .stops;
            let true_poses: Vec<_> = log.stops.iter().filter_map(|s| s.true_pose).collect();
            let grid = Grid {
                cols: (world.size_mm[0] / f64::from(cfg.cell_mm)).ceil() as usize,
                rows: (world.size_mm[1] / f64::from(cfg.cell_mm)).ceil() as usize,
                cell_mm: f64::from(cfg.cell_mm),
                origin_mm: [0.0, 0.0],
            };
            let mut map = GlobalMap::new(grid.cols, grid.rows, cfg.cell_mm, [0.0, 0.0]);
            let plain =
                FusionParams::new(rule, PriorMode::None, 0.5, cfg.eps, None, model.radius_mm);
            fuse_stops(&mut map, &model.network, &plain, &stops);
            let mut n = vec![0.0f32; grid.cols * grid.rows];
            for s in &stops {
                for_each_disc_cell(&map, s, model.radius_mm, |k, _, _| n[k] += 1.0);
            }
            let observed = observed_mask(&map, model.radius_mm, &stops);
            refs.iter()
                .map(|&r| {
                    let j = logit(r.clamp(cfg.eps, 1.0 - cfg.eps));
                    let probs: Vec<f32> = map
                        .sum
                        .iter()
                        .zip(&n)
                        .map(|(s, k)| sigmoid(s - k * j))
                        .collect();
                    let q = score_map(&world, &grid, &probs, &observed, &true_poses)?;
                    Ok(q.map_or((0.0, 0.0), |q| {
                        (
                            q.metrics.iou_occupied.unwrap_or(0.0),
                            q.metrics.accuracy.unwrap_or(0.0) - q.all_free_accuracy.unwrap_or(1.0),
                        )
                    }))
                })
                .collect()
        })
        .collect::<Result<_>>()?;
    let nw = per_world.len() as f64;
    let table: Vec<Candidate> = refs
        .iter()
        .enumerate()
        .map(|(k, &r)| Candidate {
            reference: r,
            mean_iou: per_world.iter().map(|w| w[k].0).sum::<f64>() / nw,
            mean_margin: per_world.iter().map(|w| w[k].1).sum::<f64>() / nw,
        })
        .collect();
    let best = table
        .iter()
        .max_by(|a, b| (a.mean_iou + a.mean_margin).total_cmp(&(b.mean_iou + b.mean_margin)))
        .expect("at least one candidate");
    Ok(Calibration {
        reference: best.reference,
        candidates: table,
    })
}
