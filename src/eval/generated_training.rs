//! Training the inverse sensor model in generated worlds, and calibrating its fusion
//! reference on others: how the shipped default model is made (`gridfuse train
//! --gen-worlds 80 …`, docs/quality.md). The paper's one-world training stays in
//! [`crate::ism::trainer::train_model`].

use crate::eval::calibration::{calibrate_reference, CalibrationConfig};
use crate::eval::world_gen::{generate, GenConfig, WorldKind};
use crate::ism::trainer::{train_set_model, TrainConfig, TrainOutcome};
use crate::ism::training_set::{poses_in_worlds_for, PoseSampling, SetConfig, TrainingSet};
use crate::ism::Model;
use crate::progress::Progress;
use crate::{Error, Result};

/// Where and how to train in generated worlds.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedTraining {
    /// Generated training worlds (world i: `world-gen --seed seed + i --kind kind`).
    pub worlds: usize,
    /// Base seed of the training worlds and their runs.
    pub seed: u64,
    /// Kind of worlds.
    pub kind: WorldKind,
    /// Which poses of each world become patterns.
    pub sampling: PoseSampling,
    /// Calibration worlds for the fusion reference (0: none).
    pub calibrate: usize,
    /// Base seed of the calibration worlds.
    pub calibrate_seed: u64,
    /// The robot trained for (default: the Khepera).
    pub robot: crate::robot_description::RobotDescription,
}

impl Default for GeneratedTraining {
    /// The shipped model's settings: 80 mixed worlds from seed 1 000 000, 200 run stops,
    /// 50 random and 100 near-surface poses per world, 30 % of silent poses kept,
    /// calibrated on 8 worlds from seed 2 000 000.
    fn default() -> Self {
        GeneratedTraining {
            worlds: 80,
            seed: 1_000_000,
            kind: WorldKind::Mixed,
            sampling: PoseSampling {
                run_stops: 200,
                random_poses: 50,
                near_poses: 100,
                silent_keep: 0.3,
                seed: 1_000_000,
            },
            calibrate: 8,
            calibrate_seed: 2_000_000,
            robot: Default::default(),
        }
    }
}

/// Builds the training set in the generated worlds, trains, and calibrates the fusion
/// reference; the model's training record says all of it.
pub fn train_in_generated_worlds(
    g: &GeneratedTraining,
    set_cfg: SetConfig,
    cfg: &TrainConfig,
    progress: &dyn Progress,
) -> Result<(Model, TrainOutcome)> {
    if g.worlds == 0 {
        return Err(Error::Usage("--gen-worlds must be at least 1".into()));
    }
    let worlds = (0..g.worlds)
        .map(|i| {
            generate(&GenConfig {
                kind: g.kind,
                seed: g.seed.wrapping_add(i as u64),
                ..GenConfig::default()
            })
            .map(|w| w.world)
        })
        .collect::<Result<Vec<_>>>()?;
    let ir = crate::robot::IrModel::for_robot(&g.robot);
    let poses = poses_in_worlds_for(&ir, &worlds, &g.sampling)?;
    let set = TrainingSet::build_at_for(&ir, &worlds, &poses, set_cfg);
    let s = &g.sampling;
    let record = serde_json::json!({
        "worlds": format!(
            "generated: {} {} worlds, seeds {}..{}",
            g.worlds,
            g.kind,
            g.seed,
            g.seed.wrapping_add(g.worlds as u64 - 1)
        ),
        "world_generator": {"kind": g.kind.to_string(), "seed": g.seed, "count": g.worlds},
        "run_stops_per_world": s.run_stops,
        "random_poses_per_world": s.random_poses,
        "near_poses_per_world": s.near_poses,
        "silent_keep": s.silent_keep,
    });
    let (mut model, outcome) = train_set_model(&set, record, cfg, progress)?;
    if g.calibrate > 0 {
        let c = calibrate_reference(
            &model,
            &CalibrationConfig {
                worlds: g.calibrate,
                seed: g.calibrate_seed,
                kind: g.kind,
                ..CalibrationConfig::default()
            },
        )?;
        model.fusion_reference = Some(c.reference);
        model.trained["calibration"] = serde_json::json!({
            "worlds": format!(
                "generated: {} {} worlds, seeds {}..{}",
                g.calibrate,
                g.kind,
                g.calibrate_seed,
                g.calibrate_seed.wrapping_add(g.calibrate as u64 - 1)
            ),
            "objective": "mean IoU_occ + mean (accuracy - all-free accuracy), Bayes, 1000 stops, 2 mm cells",
            "candidates": c.candidates,
            "fusion_reference": c.reference,
        });
    }
    Ok((model, outcome))
}
