//! `gridfuse eval`: the map-quality suite over generated (or given) worlds.

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args as ClapArgs;
use indicatif::{ProgressBar, ProgressStyle};

use crate::eval::report::{aggregate, poses_table, summary_table, world_table, Floor};
use crate::eval::suite::{run_suite, SuiteConfig, SuiteModel, SuiteWorld};
use crate::eval::world_gen::{generate, GenConfig, WorldKind};
use crate::fusion::FusionRule;
use crate::ism::analytic::AnalyticIsm;
use crate::ism::{Model, SensorModel};
use crate::output::AtomicDir;
use crate::pipeline::{Backend, BackendChoice, PoseSource, RepeatPolicy};
use crate::robot_description::RobotDescription;
use crate::world::World;
use crate::{Error, Result};

/// Generates N worlds (or takes --world files), simulates a run in each, maps it with
/// every rule and every sensor model, and prints per-world and mean metrics beside the
/// all-free map's accuracy.
#[derive(Debug, ClapArgs)]
#[command(after_help = crate::cli::common::ENV_HELP)]
pub struct Args {
    /// Number of generated worlds (world i: `gridfuse world-gen --seed SEED+i`).
    #[arg(long, default_value_t = 20)]
    pub worlds: usize,
    /// Kind of generated worlds: room, clutter, corridor or mixed.
    #[arg(long, default_value = "mixed")]
    pub kind: WorldKind,
    /// Evaluate these world files (or builtin:NAME) instead of generated ones; repeatable.
    #[arg(long = "world", value_name = "FILE")]
    pub world_files: Vec<PathBuf>,
    /// Base seed: world i is generated and simulated with SEED + i.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stops per run.
    #[arg(long, default_value_t = crate::constants::DEFAULT_STOPS)]
    pub stops: usize,
    /// Cell edge, mm.
    #[arg(long, default_value_t = crate::constants::MAP_CELL_MM, value_parser = crate::limits::parse_cell_mm)]
    pub cell_mm: f32,
    /// Poses the maps are fused at: odometry, refined (from the run's own readings,
    /// docs/poses.md), truth, or several comma-separated (e.g. odometry,refined,truth:
    /// the same runs mapped at each, with a table side by side).
    #[arg(long, default_value = "odometry")]
    pub poses: String,
    /// The simulator's periodic pose correction (the paper's manual correction), mm of
    /// weighted travel; 0: never, as on a real robot.
    #[arg(long, default_value_t = crate::odometry::DEFAULT_RECALIBRATE_MM)]
    pub recalibrate_mm: f64,
    /// Repeated stops: skip (default) or fuse (the paper's rule).
    #[arg(long, default_value = "skip", value_parser = ["skip", "fuse"])]
    pub repeats: String,
    /// Network model files to evaluate (repeatable; default: the shipped model). The
    /// analytic baseline is always evaluated beside them.
    #[arg(long = "model", value_name = "FILE")]
    pub models: Vec<PathBuf>,
    /// The simulated robot: builtin:khepera (the default), builtin:epuck, or a robot
    /// description file; without --model its built-in model maps (builtin:default for
    /// the Khepera, builtin:epuck for the e-puck).
    #[arg(long, value_name = "ROBOT", default_value = "builtin:khepera")]
    pub robot: String,
    /// Leave out the analytic baseline.
    #[arg(long)]
    pub no_analytic: bool,
    /// Rules to map with (comma-separated; default all four).
    #[arg(long, default_value = "bayes,pim-tan,pim-odds,pim-power")]
    pub rules: String,
    /// gpu, cpu (all cores), cpu-ref (the single-threaded reference), or auto.
    #[arg(long, default_value = "auto")]
    pub backend: BackendChoice,
    /// Also write eval.json and eval.md into this folder (atomically).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the report as JSON instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Exit with status 2 when the default mapping (first model, Bayes) misses the
    /// quality floor.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub quiet: crate::cli::common::QuietArg,
}

fn suite_worlds(a: &Args) -> Result<Vec<SuiteWorld>> {
    if !a.world_files.is_empty() {
        return a
            .world_files
            .iter()
            .map(|p| {
                let world = World::load_or_builtin(Some(p))?;
                Ok(SuiteWorld {
                    name: world.name.clone(),
                    kind: "file".into(),
                    world,
                    min_passage_mm: None,
                })
            })
            .collect();
    }
    if a.worlds == 0 {
        return Err(Error::Usage("--worlds must be at least 1".into()));
    }
    (0..a.worlds)
        .map(|i| {
            let seed = a.seed.wrapping_add(i as u64);
            let g = generate(&GenConfig {
                kind: a.kind,
                seed,
                ..GenConfig::default()
            })?;
            Ok(SuiteWorld {
                name: format!("gen-{seed}"),
                kind: g.layout.to_string(),
                world: g.world,
                min_passage_mm: Some(g.min_passage_mm),
            })
        })
        .collect()
}

fn suite_models(a: &Args, robot: &RobotDescription) -> Result<Vec<SuiteModel>> {
    let mut models = Vec::new();
    if a.models.is_empty() {
        let name = crate::pipeline::map_spec::builtin_model_for(&robot.name)?;
        models.push(SuiteModel {
            name: "network".into(),
            model: SensorModel::Learned(Model::builtin(name)?),
        });
    }
    for p in &a.models {
        models.push(SuiteModel {
            name: p
                .to_str()
                .and_then(|s| s.strip_prefix("builtin:"))
                .map_or_else(
                    || {
                        p.file_stem()
                            .map_or("model".into(), |s| s.to_string_lossy().into_owned())
                    },
                    |n| format!("network-{n}"),
                ),
            model: SensorModel::Learned(Model::load_or_default(Some(p))?),
        });
    }
    if !a.no_analytic {
        models.push(SuiteModel {
            name: "analytic".into(),
            model: SensorModel::Analytic(AnalyticIsm::for_robot(robot)),
        });
    }
    for m in &models {
        crate::pipeline::map_spec::check_model_robot(&m.model, &robot.name, &m.name)?;
    }
    Ok(models)
}

/// Runs the command.
pub fn run(a: Args) -> Result<()> {
    let rules = a
        .rules
        .split(',')
        .map(|r| r.trim().parse::<FusionRule>().map_err(Error::Usage))
        .collect::<Result<Vec<_>>>()?;
    if rules.is_empty() {
        return Err(Error::Usage("--rules: name at least one rule".into()));
    }
    if !(a.cell_mm.is_finite() && a.cell_mm > 0.0) {
        return Err(Error::Usage(format!(
            "--cell-mm must be positive, got {}",
            a.cell_mm
        )));
    }
    let sources = a
        .poses
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<PoseSource>()
                .map_err(|e| Error::Usage(format!("--poses: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    if !(a.recalibrate_mm.is_finite() && a.recalibrate_mm >= 0.0) {
        return Err(Error::Usage(format!(
            "--recalibrate-mm must be >= 0, got {}",
            a.recalibrate_mm
        )));
    }
    let worlds = suite_worlds(&a)?;
    let robot = RobotDescription::resolve(&a.robot)?;
    let models = suite_models(&a, &robot)?;
    let cfg = SuiteConfig {
        seed: a.seed,
        stops: a.stops,
        cell_mm: a.cell_mm,
        poses: sources[0],
        recalibrate_mm: a.recalibrate_mm,
        repeats: if a.repeats == "fuse" {
            RepeatPolicy::Fuse
        } else {
            RepeatPolicy::default()
        },
        rules,
        robot: robot.clone(),
        ..SuiteConfig::default()
    };
    let mut backend = Backend::open(a.backend, false)?;
    let bar = if a.quiet.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new(2 * worlds.len() as u64);
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} eval [{bar:30}] {pos}/{len} (simulate, then map) {elapsed} eta {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        pb
    };
    bar.set_length(2 * (worlds.len() * sources.len()) as u64);
    let mut reports = Vec::new();
    for &poses in &sources {
        let cfg = SuiteConfig {
            poses,
            ..cfg.clone()
        };
        reports.push(run_suite(&worlds, &models, &cfg, &mut backend, &|| {
            bar.inc(1)
        })?);
    }
    bar.finish_and_clear();
    let report = &reports[0];

    let floor = Floor::default();
    let first = &models[0].name;
    let md = format!(
        "Suite: {} worlds ({}){}, seed {}, {} stops, {} mm cells, periodic pose correction {}, {} poses, backend {}\n\n\
         Default mapping ({first}, bayes) per world:\n\n{}\n\
         Means over worlds, every model and rule (floor: accuracy ≥ all-free + {:.2} on every world, mean IoU ≥ {:.2}, no world below {:.2}, qualifying obstacles' recall ≥ {:.1}):\n\n{}",
        worlds.len(),
        if a.world_files.is_empty() { a.kind.to_string() } else { "files".into() },
        if robot.name == crate::robot_description::DEFAULT_ROBOT { String::new() } else { format!(", robot {}", robot.name) },
        a.seed,
        a.stops,
        a.cell_mm,
        if a.recalibrate_mm > 0.0 { format!("every {} mm", a.recalibrate_mm) } else { "off".into() },
        report.poses,
        report.backend,
        world_table(report, first, "bayes"),
        floor.accuracy_margin,
        floor.mean_iou,
        floor.min_iou,
        floor.min_recall,
        summary_table(report, &floor),
    );
    let md = if reports.len() > 1 {
        format!(
            "{md}\nThe same runs fused at each pose source ({first}, bayes; path error: RMSE of position / mean heading error against the true poses):\n\n{}",
            poses_table(&reports, first, "bayes")
        )
    } else {
        md
    };
    let json = if reports.len() > 1 {
        serde_json::to_string_pretty(&serde_json::json!({ "by_poses": reports }))
    } else {
        serde_json::to_string_pretty(report)
    }
    .map_err(|e| Error::Usage(e.to_string()))?;
    if let Some(out) = &a.out {
        let dir = AtomicDir::create(out)?;
        crate::output::write_bytes(dir.join("eval.json"), format!("{json}\n").as_bytes())?;
        crate::output::write_bytes(dir.join("eval.md"), md.as_bytes())?;
        dir.commit()?;
    }
    if a.json {
        println!("{json}");
    } else {
        print!("{md}");
    }
    if a.check && !aggregate(report, first, "bayes", &floor).meets_floor {
        eprintln!("gridfuse: the default mapping misses the quality floor");
        std::process::exit(2);
    }
    Ok(())
}
