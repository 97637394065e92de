//! `gridfuse simulate`: explore a world, stop N times, write the run log.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::eval::coverage::explore_report;
use crate::limits::MemoryArg;
use crate::odometry::{Calibration, RecalibrationPolicy};
use crate::output::{check_file_target, check_not_input};
use crate::robot::simulator::{simulate_with_progress, SimConfig, SimSummary};
use crate::runlog::RunLog;
use crate::world::World;
use crate::{Error, Result};

pub use crate::pipeline::run_spec::{ExplorerChoice, RunSpec};

/// Explore, stop N times, record per stop the readings, their average, the true and the
/// odometric pose.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(flatten)]
    pub run: RunSpec,
    /// Output log (JSON Lines); `-` writes it to standard output (the summary then
    /// goes to standard error).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub memory: MemoryArg,
    #[command(flatten)]
    pub quiet: crate::cli::common::QuietArg,
}

/// The one-line summary of a run: stops, collisions, escapes, corrections, exploration
/// coverage and trapping ([`crate::eval::coverage`], on the stops' true poses) and the
/// mean pose error.
pub fn summary_line(world: &World, log: &RunLog, s: &SimSummary) -> String {
    let poses: Vec<_> = log.stops.iter().filter_map(|st| st.true_pose).collect();
    let report = explore_report(world, &poses);
    format!(
        "{}: {} stops, {} collisions avoided (steps cut short at an obstacle), {} escapes from traps, {} pose corrections, {}, mean pose error {:.1} mm / {:.2} deg",
        world.name,
        s.stops,
        s.bumps,
        s.escapes,
        s.calibrations,
        report.summary(),
        s.mean_pose_error_mm,
        s.mean_heading_error_deg
    )
}

/// The pose errors of three odometry variants on the run's own true path (its encoder
/// counts replayed, [`crate::robot::simulator::replay_odometry_with`]): nominal, UMBmark-corrected, and corrected plus
/// periodic correction. The corrected variants use the run's own calibration (from
/// `--calibration` or UMBmark), or UMBmark when the run is nominal.
pub fn odometry_comparison(
    world: &World,
    summary: &SimSummary,
    cfg: &SimConfig,
    kin: &crate::odometry::Kinematics,
) -> Result<String> {
    let umb = if cfg.calibration == Calibration::nominal() {
        crate::robot::simulator::umbmark_calibration_with(kin, &cfg.wheels, cfg.seed)?
    } else {
        cfg.calibration
    };
    let policy = cfg.recalibration.unwrap_or_else(|| {
        RecalibrationPolicy::with_threshold_mm(crate::odometry::DEFAULT_RECALIBRATE_MM)
    });
    let variants = [
        ("nominal", Calibration::nominal(), None),
        ("umbmark", umb, None),
        ("umbmark+periodic", umb, Some(policy)),
    ];
    let mut out = String::from("mean pose error on this path:");
    for (name, calibration, recalibration) in variants {
        let (mm, deg) = crate::robot::simulator::replay_odometry_with(
            kin,
            world.start,
            summary,
            calibration,
            recalibration,
            cfg.seed,
        );
        out.push_str(&format!(" {name} {mm:.1} mm / {deg:.2} deg;"));
    }
    out.pop();
    Ok(out)
}

pub fn run(a: Args) -> Result<()> {
    let world = World::load_or_builtin(a.run.world.as_deref())?;
    crate::limits::check_run(a.run.stops, a.run.steps_per_stop)?;
    // The run, one more for the odometry comparison beside it, and the coverage raster.
    let est = crate::limits::BASE_BYTES
        .saturating_add(
            crate::limits::simulation_bytes(a.run.stops, a.run.steps_per_stop).saturating_mul(2),
        )
        .saturating_add(crate::eval::coverage::coverage_bytes(&world));
    a.memory.budget().check(
        &format!(
            "--stops {} --steps-per-stop {} in the world {} ({} x {} mm, its coverage raster included)",
            a.run.stops, a.run.steps_per_stop, world.name, world.size_mm[0], world.size_mm[1]
        ),
        est,
        "record fewer stops",
    )?;
    let to_stdout = a.out.as_os_str() == "-";
    if !to_stdout {
        let inputs: Vec<&std::path::Path> = [a.run.world.as_deref(), a.run.calibration.as_deref()]
            .into_iter()
            .flatten()
            .collect();
        check_not_input("--out", &a.out, &inputs)?;
        check_file_target(&a.out)?;
    }
    let cfg = a.run.config()?;
    let ir = a.run.ir_model()?;
    let bar = crate::cli::common::progress_bar(cfg.stops as u64, a.quiet.quiet, "simulating stops");
    let (log, summary) = simulate_with_progress(&world, &ir, &cfg, &bar);
    bar.finish_and_clear();
    // Everything that can fail comes before the log is written.
    let comparison = odometry_comparison(&world, &summary, &cfg, &ir.robot().kinematics())?;
    let text = format!("{}\n{comparison}", summary_line(&world, &log, &summary));
    if to_stdout {
        let mut out = std::io::stdout().lock();
        log.write_to(&mut out)
            .and_then(|_| std::io::Write::flush(&mut out))
            .map_err(|e| Error::io("(standard output)", e))?;
        eprintln!("{text}");
    } else {
        log.save(&a.out)?;
        println!("{text}");
    }
    Ok(())
}
