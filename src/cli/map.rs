//! `gridfuse map`: simulate a run and map it (the main job).

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use crate::cli::map_args::MapArgs;
use crate::cli::simulate::{summary_line, RunArgs};
use crate::pipeline::map_job::{metrics_markdown, select_stops, write_outputs, RunInfo};
use crate::pipeline::{Backend, MapJob};
use crate::robot::simulator::simulate;
use crate::robot::IrModel;
use crate::runlog::RunLog;
use crate::world::World;
use crate::Result;

/// Simulate (with UMBmark-calibrated odometry and periodic correction by default) and
/// map; writes map.png, map.pgm/.yaml, map.npy, metrics.json and run.jsonl into --out.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub map: MapArgs,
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
    let model = m.load_model()?;
    let options = m.options(world)?;
    let selected = select_stops(
        log,
        &options.stop_policy(),
        log_file.unwrap_or(Path::new("(simulated run)")),
    )?;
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
    let maps = job.fuse(&selected.stops, backend)?;
    let secs = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let results = job.finish(&selected.stops, maps)?;
    let metrics_s = t1.elapsed().as_secs_f64();
    let info = RunInfo {
        log_file,
        log,
        selected: &selected,
        backend: backend.describe_for(&model),
        options: &options,
        model_source: m.model_source(),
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
    // Check the mapping options before spending time on the simulation.
    a.map.options(Some(&world))?;
    a.map.load_model()?;
    let mut backend = Backend::open(a.map.backend, a.map.verbose)?;
    let cfg = a.run.config()?;
    let (log, summary) = simulate(&world, &IrModel::default(), &cfg);
    println!("{}", summary_line(&world, &summary));
    map_log(&log, None, Some(&world), &a.map, &mut backend, &a.out)
}
