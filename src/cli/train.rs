//! `gridfuse train`: trains the 12-10-1 inverse sensor model online (paper §V) and
//! writes the model file (docs/FORMATS.md, inverse sensor model) with its training curve beside it.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args as ClapArgs;
use indicatif::ProgressBar;

use crate::constants::{TARGET_MSE, TRAINING_HEADINGS};
use crate::eval::generated_training::{train_in_generated_worlds, GeneratedTraining};
use crate::eval::world_gen::WorldKind;
use crate::ism::trainer::{
    self, Provenance, TrainConfig, DEFAULT_BLOCK, DEFAULT_MAX_SAMPLES, DEFAULT_MIN_SAMPLES,
};
use crate::ism::training_curve;
use crate::ism::training_set::{
    self, SetConfig, TargetMode, DEFAULT_POINTS_PER_PATTERN, TRAINING_POSITIONS_PATH,
    TRAINING_WORLD_PATH,
};
use crate::robot_description::{RobotDescription, DEFAULT_ROBOT};
use crate::world::World;
use crate::{Error, Result};

/// Trains the inverse sensor model and writes `--out` (JSON), `<out>_curve.csv` and
/// `<out>_curve.png` (or `--curve STEM`.csv/.png).
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Training world (TOML) [default: fixtures/worlds/training.toml, built in].
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Training positions (CSV x_mm,y_mm,kind) [default: fixtures/training_positions.csv, built in].
    #[arg(long)]
    pub positions: Option<PathBuf>,
    /// Train on recorded runs instead of simulated readings: run logs (comma-separated)
    /// whose stops carry true poses (`true_pose`, e.g. from motion capture) in the
    /// measured arena given with --world; the targets come from that world.
    #[arg(
        long,
        value_delimiter = ',',
        requires = "world",
        conflicts_with = "positions"
    )]
    pub logs: Vec<PathBuf>,
    /// Train in this many generated worlds (world i: `gridfuse world-gen --seed
    /// GEN_SEED+i --kind GEN_KIND`) at the stops of a simulated run and at random poses,
    /// instead of the paper's one world and 78 positions (0, the default).
    #[arg(long, default_value_t = 0)]
    pub gen_worlds: usize,
    /// Base seed of the generated training worlds (kept apart from `gridfuse eval`'s
    /// default worlds 1..N).
    #[arg(long, default_value_t = 1_000_000)]
    pub gen_seed: u64,
    /// Kind of generated training worlds.
    #[arg(long, default_value = "mixed")]
    pub gen_kind: WorldKind,
    /// Generated worlds: stops of a simulated run per world used as training poses.
    #[arg(long, default_value_t = 200)]
    pub run_stops: usize,
    /// Generated worlds: uniform random valid poses per world.
    #[arg(long, default_value_t = 50)]
    pub random_poses: usize,
    /// Generated worlds: random valid poses per world 29–90 mm from a surface.
    #[arg(long, default_value_t = 100)]
    pub near_poses: usize,
    /// Generated worlds: share of the poses where no sensor reads anything that is kept.
    #[arg(long, default_value_t = 0.3)]
    pub silent_keep: f64,
    /// With --gen-worlds: calibrate the fusion reference on this many generated worlds
    /// (seeds CALIBRATE_SEED+i, apart from the training worlds and `gridfuse eval`'s); 0:
    /// none (the file's prior is the reference) [default: 8].
    #[arg(long)]
    pub calibrate: Option<usize>,
    /// Base seed of the calibration worlds.
    #[arg(long, default_value_t = 2_000_000)]
    pub calibrate_seed: u64,
    /// The robot to train for: builtin:khepera (the default), builtin:epuck, or a
    /// robot description file (docs/robots.md). Its reading range scales the sensor
    /// features and its local-map radius is the model's.
    #[arg(long, value_name = "ROBOT", default_value = "builtin:khepera")]
    pub robot: String,
    /// Training targets: every sampled point (truth), only the visible ones (visible),
    /// or the truth where the sensors can tell and the prior elsewhere (sensed).
    #[arg(long, default_value = "truth")]
    pub targets: TargetMode,
    /// Seed of readings, target points, initial weights and sample order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop at the first block MSE at or below this.
    #[arg(long, default_value_t = TARGET_MSE)]
    pub target_mse: f64,
    /// Do not stop at the target before this many samples (a network that outputs its
    /// prior already scores p0·(1 − p0), below 0.03 for the visible targets).
    #[arg(long, default_value_t = DEFAULT_MIN_SAMPLES)]
    pub min_samples: u64,
    /// Stop after this many training samples at the latest.
    #[arg(long, default_value_t = DEFAULT_MAX_SAMPLES)]
    pub max_samples: u64,
    /// D: an MSE over D random samples is measured every D samples.
    #[arg(long, default_value_t = DEFAULT_BLOCK)]
    pub block: usize,
    /// Headings per position, evenly spaced from 0° (72: 5° steps, paper §V; 36 gives
    /// the paper's stated M = 2808 patterns).
    #[arg(long, default_value_t = TRAINING_HEADINGS)]
    pub headings: usize,
    /// Target points drawn per pattern.
    #[arg(long, default_value_t = DEFAULT_POINTS_PER_PATTERN)]
    pub points_per_pattern: usize,
    /// Initial learning rate η0 [default: 0.5].
    #[arg(long)]
    pub lr0: Option<f64>,
    /// τ of the learning rate η0/(1 + t/τ), samples [default: 2000000].
    #[arg(long)]
    pub lr_tau: Option<f64>,
    /// The model file to write (JSON; atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Stem of the curve files (STEM.csv, STEM.png) [default: beside --out, `OUT_curve`].
    #[arg(long)]
    pub curve: Option<PathBuf>,
    #[command(flatten)]
    pub quiet: crate::cli::common::QuietArg,
}

/// The curve stem for a model path: `dir/name.json` → `dir/name_curve`.
pub fn default_curve_stem(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    out.with_file_name(format!("{stem}_curve"))
}

fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Runs the command.
pub fn run(a: Args) -> Result<()> {
    if a.block == 0 {
        return Err(Error::Usage("--block must be at least 1".into()));
    }
    if a.headings == 0 {
        return Err(Error::Usage("--headings must be at least 1".into()));
    }
    if a.points_per_pattern == 0 {
        return Err(Error::Usage(
            "--points-per-pattern must be at least 1".into(),
        ));
    }
    // The training set holds positions × headings × points patterns.
    crate::limits::check_count("--headings", a.headings as u64, 3600)?;
    crate::limits::check_count("--points-per-pattern", a.points_per_pattern as u64, 100_000)?;
    crate::limits::check_count("--block", a.block as u64, 100_000_000)?;
    if !(a.target_mse.is_finite() && a.target_mse >= 0.0) {
        return Err(Error::Usage(format!(
            "--target-mse must be a number >= 0, got {}",
            a.target_mse
        )));
    }
    let mut cfg = TrainConfig {
        seed: a.seed,
        target_mse: a.target_mse,
        min_samples: a.min_samples,
        max_samples: a.max_samples,
        block: a.block,
        ..TrainConfig::default()
    };
    if let Some(v) = a.lr0 {
        cfg.lr0 = v;
    }
    if let Some(v) = a.lr_tau {
        cfg.lr_tau = v;
    }
    if !(cfg.lr0.is_finite() && cfg.lr0 > 0.0 && cfg.lr_tau.is_finite() && cfg.lr_tau > 0.0) {
        return Err(Error::Usage(
            "--lr0 and --lr-tau must be positive numbers".into(),
        ));
    }

    let progress =
        crate::cli::common::progress_bar(cfg.max_samples, a.quiet.quiet, "training (samples)");
    let robot = RobotDescription::resolve(&a.robot)?;
    let set_cfg = SetConfig {
        seed: a.seed,
        mode: a.targets,
        headings: a.headings,
        points_per_pattern: a.points_per_pattern,
        radius_mm: robot.local_map_radius_mm,
    };
    if robot.name != DEFAULT_ROBOT && a.logs.is_empty() && a.gen_worlds == 0 {
        return Err(Error::Usage(format!(
            "--robot {}: the paper's one-world setup (78 positions) is the Khepera's; train in generated worlds (--gen-worlds N) or on recorded runs (--logs)",
            a.robot
        )));
    }
    let start = Instant::now();
    if a.gen_worlds == 0 && a.calibrate.is_some() {
        return Err(Error::Usage(
            "--calibrate goes with --gen-worlds (the paper's training keeps its prior)".into(),
        ));
    }
    if !a.logs.is_empty() && a.gen_worlds > 0 {
        return Err(Error::Usage(
            "--logs trains on recorded runs: it does not go with --gen-worlds".into(),
        ));
    }
    let (model, outcome) = if !a.logs.is_empty() {
        train_recorded(&a, &robot, set_cfg, &cfg, &progress)?
    } else if a.gen_worlds > 0 {
        train_generated(&a, &robot, set_cfg, &cfg, &progress)?
    } else {
        train_paper(&a, set_cfg, &cfg, &progress)?
    };
    progress.finish_and_clear();
    if let Some(r) = model.fusion_reference {
        eprintln!(
            "calibrated the fusion reference: p_ref = {r:.4} (prior {:.4})",
            model.prior
        );
    }
    let secs = start.elapsed().as_secs_f64();
    write_results(&a, &cfg, &model, &outcome, secs)
}

fn train_generated(
    a: &Args,
    robot: &RobotDescription,
    set_cfg: SetConfig,
    cfg: &TrainConfig,
    progress: &ProgressBar,
) -> Result<(crate::ism::Model, trainer::TrainOutcome)> {
    if a.world.is_some() || a.positions.is_some() {
        return Err(Error::Usage(
            "--gen-worlds trains in generated worlds: it does not go with --world or --positions"
                .into(),
        ));
    }
    let g = GeneratedTraining {
        worlds: a.gen_worlds,
        seed: a.gen_seed,
        kind: a.gen_kind,
        sampling: training_set::PoseSampling {
            run_stops: a.run_stops,
            random_poses: a.random_poses,
            near_poses: a.near_poses,
            silent_keep: a.silent_keep,
            seed: a.gen_seed,
        },
        calibrate: a.calibrate.unwrap_or(8),
        calibrate_seed: a.calibrate_seed,
        robot: robot.clone(),
    };
    train_in_generated_worlds(&g, set_cfg, cfg, progress)
}

/// Most recorded stops one training takes (each gives `--points-per-pattern` samples).
const MAX_RECORDED_STOPS: u64 = 1_000_000;

fn train_recorded(
    a: &Args,
    robot: &RobotDescription,
    set_cfg: SetConfig,
    cfg: &TrainConfig,
    progress: &ProgressBar,
) -> Result<(crate::ism::Model, trainer::TrainOutcome)> {
    let world_path = a.world.as_deref().expect("clap: --logs requires --world");
    let world = World::load_or_builtin(Some(world_path))?;
    let mut stops = Vec::new();
    let mut without_truth = 0usize;
    for p in &a.logs {
        let log = crate::runlog::RunLog::load(p)?;
        let name = log.robot_name(p)?;
        if name != robot.name {
            return Err(Error::invalid(
                p,
                format!(
                    "the log's robot is {name:?}, but the training is for {:?} (--robot)",
                    robot.name
                ),
            ));
        }
        crate::pipeline::map_spec::check_readings(&log, p, robot)?;
        for s in &log.stops {
            match s.true_pose {
                Some(pose) => stops.push((pose, s.sensors)),
                None => without_truth += 1,
            }
        }
        crate::limits::check_count("the recorded stops", stops.len() as u64, MAX_RECORDED_STOPS)?;
    }
    if stops.is_empty() {
        return Err(Error::Usage(format!(
            "--logs: none of the {without_truth} stops has a true pose (`true_pose`, e.g. from motion capture in the arena): nothing to train on"
        )));
    }
    if without_truth > 0 {
        eprintln!(
            "gridfuse: {without_truth} stops without a true pose left out; training on {}",
            stops.len()
        );
    }
    let set = training_set::TrainingSet::build_recorded_for(robot, &world, &stops, set_cfg);
    let record = serde_json::json!({
        "logs": a.logs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "world": world_path.display().to_string(),
        "world_name": world.name,
        "stops_used": stops.len(),
        "stops_without_true_pose": without_truth,
    });
    trainer::train_set_model(&set, record, cfg, progress)
}

fn train_paper(
    a: &Args,
    set_cfg: SetConfig,
    cfg: &TrainConfig,
    progress: &ProgressBar,
) -> Result<(crate::ism::Model, trainer::TrainOutcome)> {
    let (world, world_label) = match &a.world {
        Some(p) => (World::load_or_builtin(Some(p))?, p.display().to_string()),
        None => (
            training_set::default_world(),
            TRAINING_WORLD_PATH.to_string(),
        ),
    };
    let (positions, pos_label, pos_path) = match &a.positions {
        Some(p) => (
            training_set::load_positions(p)?,
            p.display().to_string(),
            p.clone(),
        ),
        None => (
            training_set::default_positions(),
            TRAINING_POSITIONS_PATH.to_string(),
            PathBuf::from(TRAINING_POSITIONS_PATH),
        ),
    };
    training_set::check_positions(&world, &positions, &pos_path)?;
    let prov = Provenance {
        world: world_label,
        positions: pos_label,
    };
    trainer::train_model(&world, &positions, &prov, set_cfg, cfg, progress)
}

fn write_results(
    a: &Args,
    cfg: &TrainConfig,
    model: &crate::ism::Model,
    outcome: &trainer::TrainOutcome,
    secs: f64,
) -> Result<()> {
    model.save(&a.out)?;
    let stem = a
        .curve
        .clone()
        .unwrap_or_else(|| default_curve_stem(&a.out));
    let (csv, png) = (with_ext(&stem, "csv"), with_ext(&stem, "png"));
    training_curve::write_curve_csv(&csv, &outcome.curve)?;
    let title = format!(
        "12-10-1 ISM, targets {}, seed {}, D = {}: block MSE {:.4} after {} samples",
        a.targets, a.seed, cfg.block, outcome.final_block_mse, outcome.samples_trained
    );
    let p0 = f64::from(model.prior);
    training_curve::write_curve_png(
        &png,
        &outcome.curve,
        cfg.target_mse,
        Some(p0 * (1.0 - p0)),
        &title,
    )?;

    let reached = if outcome.reached_target {
        "reached"
    } else {
        "NOT reached"
    };
    println!(
        "targets {}: {} patterns, prior p0 = {:.4} (prior-only MSE {:.4}); block MSE {:.4} after {} samples (target {} {reached}); training-set MSE {:.4}; {:.1} s",
        a.targets,
        model.trained["patterns"],
        model.prior,
        p0 * (1.0 - p0),
        outcome.final_block_mse,
        outcome.samples_trained,
        cfg.target_mse,
        outcome.set_mse,
        secs
    );
    println!(
        "wrote {}, {}, {}",
        a.out.display(),
        csv.display(),
        png.display()
    );
    Ok(())
}
