//! `gridfuse fuse`: map a recorded run (simulated, or from a real robot).

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use crate::cli::map::map_log_bytes;
use crate::cli::map_args::MapArgs;
use crate::limits::{self, MemoryBudget};
use crate::output::{check_not_input, AtomicDir};
use crate::pipeline::header_world::{header_world, HeaderWorlds};
use crate::pipeline::Backend;
use crate::runlog::RunLog;
use crate::world::World;
use crate::Result;

/// Maps a run log. The world (for the map's extent and the metrics against its ground
/// truth) is --world, else the one the log's header names when it is built in or a file
/// that exists; without one the map follows the run's poses.
#[derive(Debug, ClapArgs)]
#[command(after_help = crate::cli::common::ENV_HELP)]
pub struct Args {
    /// Run log (JSON Lines, gridfuse-log/1, docs/FORMATS.md); `-` reads standard input.
    #[arg(long)]
    pub log: PathBuf,
    /// World file or builtin:NAME (default: the world the log's header names, if it is
    /// built in or a file that exists).
    #[arg(long, conflicts_with = "no_world")]
    pub world: Option<PathBuf>,
    /// Ignore the world the log's header names: no metrics, the map follows the run
    /// (or --size / --extent-mm).
    #[arg(long)]
    pub no_world: bool,
    #[command(flatten)]
    pub map: MapArgs,
    /// GPU memory the maps may take, MB: a map beyond it (or beyond the adapter's
    /// storage-buffer limit) is made on the CPU with `--backend auto`, refused with
    /// `--backend gpu`.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_gpu_mb: u64,
    /// Output folder (written atomically).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let mut world = match &a.world {
        Some(p) => Some(World::load_or_builtin(Some(p))?),
        None => None,
    };
    // Options, limits and the output first: a refused job allocates nothing.
    let spec = a.map.spec()?;
    let options = spec.options(world.as_ref())?;
    let model = spec.load_model()?;
    let inputs: Vec<&Path> = [
        Some(a.log.as_path()),
        a.world.as_deref(),
        a.map.model.as_deref(),
    ]
    .into_iter()
    .flatten()
    .collect();
    check_not_input("--out", &a.out, &inputs)?;
    AtomicDir::check_target(&a.out)?;
    // The log and the maps share the budget (a map that follows the run is sized, and
    // checked, once the log is read).
    let map_bytes = if !spec.follows_run(world.as_ref()) {
        spec.check_memory(&options, world.is_some(), 0)?;
        limits::map_job_bytes(
            options.cols,
            options.rows,
            options.variants.len(),
            world.is_some(),
        )
    } else {
        0
    };
    let left = MemoryBudget::new(spec.max_memory_bytes.saturating_sub(map_bytes).max(1));
    let (log, bytes) = RunLog::load_with_bytes(&a.log, left)?;
    if let Some(w) = log.unit_warning() {
        eprintln!("gridfuse: warning: {}: {w}", a.log.display());
    }
    if world.is_none() && !a.no_world {
        if let Some((w, from)) = header_world(&log.header, &HeaderWorlds::FilesAndBuiltins)? {
            eprintln!(
                "gridfuse: using the world {from} named in the log's header (--world to choose another, --no-world for none)"
            );
            world = Some(w);
        }
    }
    // The model for the log's robot (the early load checked the file).
    let robot = log.robot_name(&a.log)?;
    let model = if robot == crate::robot_description::DEFAULT_ROBOT {
        model
    } else {
        spec.load_model_for(&robot)?
    };
    let options = spec.options_for_log(world.as_ref(), &log, &a.log, model.radius_mm())?;
    spec.check_memory(&options, world.is_some(), bytes.len() as u64)?;
    let mut backend = Backend::open_for(
        spec.backend,
        a.map.verbose,
        options.cols,
        options.rows,
        a.max_gpu_mb.saturating_mul(1 << 20),
    )?;
    map_log_bytes(
        &log,
        Some(&a.log),
        Some(&bytes),
        world.as_ref(),
        &a.map,
        &mut backend,
        &a.out,
    )
}
