//! The `gridfuse` command line. One file per command; each defines `Args` and `run`.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

pub mod batch;
pub mod batch_merge;
pub mod bench;
pub mod common;
pub mod compare;
pub mod eval;
pub mod fuse;
pub mod import_bag;
pub mod ir_table;
pub mod ism_eval;
pub mod local_maps;
pub mod map;
pub mod map_args;
pub mod refine;
pub mod robot;
#[cfg(feature = "serve")]
pub mod serve;
pub mod simulate;
pub mod train;
pub mod umbmark;
pub mod world_gen;
pub mod world_png;

/// Occupancy-grid mapping for Khepera-class robots from 8 IR proximity sensors.
#[derive(Debug, Parser)]
#[command(name = "gridfuse", version, about, after_help = common::ENV_HELP)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a run and map it: the main job.
    Map(map::Args),
    /// Map a recorded run log (simulated or from a real robot).
    Fuse(fuse::Args),
    /// Map every job of a manifest (runs × variants) on one backend; resumable, shardable.
    Batch(batch::Args),
    /// Join the summaries of a sharded batch's shards.
    BatchMerge(batch_merge::Args),
    /// Refine a run's poses from its own readings (no true poses needed); writes the
    /// log with `refined_pose` per stop (docs/poses.md).
    Refine(refine::Args),
    /// Explore a world and record a run log (JSON Lines).
    Simulate(simulate::Args),
    /// Render a world's ground truth as a PNG.
    WorldPng(world_png::Args),
    /// Generate a valid world from a seed (room, clutter, corridor or mixed) as TOML.
    WorldGen(world_gen::Args),
    /// The simulator's Table I: one sensor facing a flat wall at each distance (CSV).
    IrTable(ir_table::Args),
    /// Import a rosbag2 recording (MCAP or SQLite: Range topics and odometry or tf) as
    /// a run log, stops chosen from the continuous data (docs/ros.md).
    ImportBag(import_bag::Args),
    /// Print a robot description (builtin:khepera, builtin:epuck or a file) as TOML.
    RobotShow(robot::ShowArgs),
    /// Fit a robot description's response curves and noise from a calibration table
    /// (distance_mm, sensor, reading), as the paper's Table I was measured.
    CalibrateIr(robot::CalibrateArgs),
    /// Maps side by side with a table of their metrics (PNG figure + Markdown on stdout).
    Compare(compare::Args),
    /// UMBmark on simulated wheels: estimate E_d, E_b; E_max,syst before/after.
    Umbmark(umbmark::Args),
    /// Trains the 12-10-1 inverse sensor model online (paper §V); writes the model JSON and its MSE curve.
    Train(train::Args),
    /// Held-out MSE and accuracy of an inverse sensor model at random poses of a world.
    IsmEval(ism_eval::Args),
    /// The network's local maps: Fig. 7 (beside the true local world) or Fig. 5 (--sensors).
    LocalMaps(local_maps::Args),
    /// The paper's mapping workload on the GPU and the CPU (--batch B: many maps at once).
    Bench(bench::Args),
    /// The map-quality suite: generated worlds × every rule × both sensor models.
    Eval(eval::Args),
    /// The HTTP mapping service: upload runs, ask for maps, fetch them (docs/service.md).
    #[cfg(feature = "serve")]
    Serve(serve::Args),
}

/// The command line's definition: every command accepts negative numbers as values
/// (`--heading-deg -90`, `--origin-mm -100,-50`).
pub fn command() -> clap::Command {
    Cli::command().mut_subcommands(|c| c.allow_negative_numbers(true))
}

/// Parses `args` (the program name first) with [`command`]'s settings.
pub fn parse_from<I, T>(args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let mut cmd = command();
    let matches = cmd.try_get_matches_from_mut(args)?;
    Cli::from_arg_matches(&matches).map_err(|e| e.format(&mut cmd))
}

/// Prints a clap error in gridfuse's style (`gridfuse: error: …`, usage after it) and
/// returns its exit code: 0 for --help and --version (printed as they are), 2 otherwise.
fn report_parse_error(e: &clap::Error) -> i32 {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        let _ = e.print();
        return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
            2
        } else {
            0
        };
    }
    let text = e.render().to_string();
    let text = text.strip_prefix("error: ").unwrap_or(&text);
    eprint!("gridfuse: error: {text}");
    2
}

/// Runs the command line; returns the process exit code.
pub fn main() -> i32 {
    let cli = match parse_from(std::env::args_os()) {
        Ok(cli) => cli,
        Err(e) => return report_parse_error(&e),
    };
    let result: crate::Result<()> = match cli.command {
        Command::Batch(a) => match batch::run(a) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
        Command::BatchMerge(a) => batch_merge::run(a),
        Command::Map(a) => map::run(a),
        Command::Fuse(a) => fuse::run(a),
        Command::Refine(a) => refine::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::WorldPng(a) => world_png::run(a),
        Command::WorldGen(a) => world_gen::run(a),
        Command::IrTable(a) => ir_table::run(a),
        Command::ImportBag(a) => import_bag::run(a),
        Command::RobotShow(a) => robot::show(a),
        Command::CalibrateIr(a) => robot::calibrate(a),
        Command::Compare(a) => compare::run(a),
        Command::Umbmark(a) => umbmark::run(a),
        Command::Train(a) => train::run(a),
        Command::IsmEval(a) => ism_eval::run(a),
        Command::LocalMaps(a) => local_maps::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Eval(a) => eval::run(a),
        #[cfg(feature = "serve")]
        Command::Serve(a) => serve::run(a),
    };
    let code = match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("gridfuse: error: {e}");
            1
        }
    };
    if std::env::var_os(PEAK_MEMORY_ENV).is_some() {
        report_peak_memory();
    }
    code
}

/// Set (to anything) to have gridfuse print its peak resident memory on standard
/// error as it ends: `gridfuse: peak memory: N kB` (Linux; what `/usr/bin/time -v`
/// calls the maximum resident set size).
pub const PEAK_MEMORY_ENV: &str = "GRIDFUSE_PEAK_MEMORY";

fn report_peak_memory() {
    let hwm = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:").map(|v| v.trim().to_string()))
        });
    if let Some(v) = hwm {
        eprintln!("gridfuse: peak memory: {v}");
    }
}
