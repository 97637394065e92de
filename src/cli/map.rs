//! `gridfuse map`: simulate a run and map it (the main job).

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use crate::cli::common::progress_bar;
use crate::cli::map_args::MapArgs;
use crate::cli::simulate::{summary_line, RunSpec};
use crate::limits;
use crate::output::{check_not_input, AtomicDir};
use crate::pipeline::map_job::{metrics_markdown, write_outputs, RunInfo};
use crate::pipeline::refinement::needs_refinement;
use crate::pipeline::MapPlan;
use crate::pipeline::{Backend, MapJob};
use crate::robot::simulator::simulate_with_progress;
use crate::runlog::RunLog;
use crate::world::World;
use crate::Result;

/// Simulate (with UMBmark-calibrated odometry and periodic correction by default) and
/// map; writes map.png, map.pgm/.yaml, map.npy, metrics.json and run.jsonl into --out.
#[derive(Debug, ClapArgs)]
#[command(after_help = crate::cli::common::ENV_HELP)]
pub struct Args {
    #[command(flatten)]
    pub run: RunSpec,
    #[command(flatten)]
    pub map: MapArgs,
    /// GPU memory the maps may take, MB: a map beyond it (or beyond the adapter's
    /// storage-buffer limit) is made on the CPU with `--backend auto`, refused with
    /// `--backend gpu`.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_gpu_mb: u64,
    /// Output folder (written atomically: complete or not at all).
    #[arg(long)]
    pub out: PathBuf,
}

/// Maps a log into `out` and prints what it did. Shared by `map` and `fuse`.
/// `backend` is opened by the caller before any long work, so that `--backend gpu`
/// without an adapter fails at once.
pub fn map_log(
    log: &RunLog,
    log_file: Option<&Path>,
    world: Option<&World>,
    m: &MapArgs,
    backend: &mut Backend,
    out: &Path,
) -> Result<()> {
    map_log_bytes(log, log_file, None, world, m, backend, out)
}

/// [`map_log`] with the exact bytes the log was read from (copied into the output as
/// `run.jsonl`, so that a pipe or standard input works like a file).
pub fn map_log_bytes(
    log: &RunLog,
    log_file: Option<&Path>,
    log_bytes: Option<&[u8]>,
    world: Option<&World>,
    m: &MapArgs,
    backend: &mut Backend,
    out: &Path,
) -> Result<()> {
    let spec = m.spec()?;
    let log_path = log_file.unwrap_or(Path::new("(simulated run)"));
    let robot = log.robot_name(log_path)?;
    let model = spec.load_model_for(&robot)?;
    // The refiner's scorer only when refined poses are to be computed (on the GPU it
    // compiles a kernel).
    let mut scorer = match spec.poses {
        crate::pipeline::PoseSource::Refined if needs_refinement(log) => Some(backend.scorer()?),
        _ => None,
    };
    let plan = spec.plan(
        world,
        log,
        log_path,
        &model,
        scorer
            .as_mut()
            .map(|s| &mut **s as &mut dyn crate::refine::Scorer),
    )?;
    if let Some(r) = plan.refinement() {
        eprintln!("gridfuse: {}", r.summary_line());
    }
    let MapPlan {
        options,
        selected,
        extent,
        outside,
        ..
    } = &plan;
    let (options, selected, extent, outside) = (options.clone(), selected, extent, outside);
    let log = plan.log(log);
    if outside.outside > 0 {
        eprintln!("gridfuse: warning: {}", outside.describe(extent));
    }
    if plan.follows_run {
        eprintln!(
            "gridfuse: the map follows the run: x {}..{}, y {}..{} mm ({}x{} cells of {} mm; --extent-mm or --world to choose)",
            extent.min_mm[0], extent.max_mm[0], extent.min_mm[1], extent.max_mm[1],
            options.cols, options.rows, options.cell_mm
        );
    }
    if m.verbose {
        eprintln!(
            "gridfuse: mapping {} stops on {}",
            selected.stops.len(),
            backend.describe_for(&model)
        );
    }
    let job = MapJob {
        model: &model,
        options: options.clone(),
        world,
    };
    let t0 = std::time::Instant::now();
    let bar = progress_bar(
        (selected.stops.len() * options.variants.len()) as u64,
        m.quiet.quiet,
        "fusing stops",
    );
    let maps = job.fuse_with_progress(&selected.stops, backend, &bar)?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let results = job.finish(&selected.stops, maps)?;
    let metrics_s = t1.elapsed().as_secs_f64();
    let info = RunInfo {
        log_file,
        log_bytes,
        log,
        selected,
        backend: backend.describe_for(&model),
        options: &options,
        model_source: spec.model_source_for(&robot),
        refinement: plan.refinement(),
    };
    let t2 = std::time::Instant::now();
    write_outputs(out, &results, &info, world)?;
    if m.verbose {
        eprintln!(
            "gridfuse: fusion {secs:.2} s, metrics {metrics_s:.2} s, output files {:.2} s",
            t2.elapsed().as_secs_f64()
        );
    }
    println!(
        "fused {} of {} stops ({} skipped: saturated, {} repeats) into {}x{} cells of {} mm on {} in {:.2} s -> {}",
        selected.stops.len(),
        selected.total,
        selected.skipped_saturated,
        selected.skipped_repeats,
        options.cols,
        options.rows,
        options.cell_mm,
        backend.describe_for(&model),
        secs,
        out.display()
    );
    if world.is_some() {
        print!("{}", metrics_markdown(&results));
    }
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    let world = World::load_or_builtin(a.run.world.as_deref())?;
    // Check the mapping options, the limits and the output before spending time on
    // the simulation (or opening a GPU).
    let spec = a.map.spec()?;
    let options = spec.options(Some(&world))?;
    limits::check_run(a.run.stops, a.run.steps_per_stop)?;
    spec.check_memory(
        &options,
        true,
        limits::simulation_bytes(a.run.stops, a.run.steps_per_stop)
            .saturating_add(crate::eval::coverage::coverage_bytes(&world)),
    )?;
    spec.load_model()?;
    let inputs: Vec<&Path> = [
        a.run.world.as_deref(),
        a.map.model.as_deref(),
        a.run.calibration.as_deref(),
    ]
    .into_iter()
    .flatten()
    .collect();
    check_not_input("--out", &a.out, &inputs)?;
    AtomicDir::check_target(&a.out)?;
    let mut backend = Backend::open_for(
        spec.backend,
        a.map.verbose,
        options.cols,
        options.rows,
        a.max_gpu_mb.saturating_mul(1 << 20),
    )?;
    let cfg = a.run.config()?;
    let bar = progress_bar(cfg.stops as u64, a.map.quiet.quiet, "simulating stops");
    let (log, summary) = simulate_with_progress(&world, &a.run.ir_model()?, &cfg, &bar);
    bar.finish_and_clear();
    println!("{}", summary_line(&world, &log, &summary));
    map_log(&log, None, Some(&world), &a.map, &mut backend, &a.out)
}
