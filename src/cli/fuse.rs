//! `gridfuse fuse`: map a recorded run (simulated, or from a real robot).

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use crate::cli::map::map_log_bytes;
use crate::cli::map_args::MapArgs;
use crate::limits::{self, MemoryBudget};
use crate::output::{check_not_input, AtomicDir};
use crate::pipeline::Backend;
use crate::runlog::RunLog;
use crate::world::World;
use crate::Result;

/// Maps a run log; metrics only when --world is given.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Run log (JSON Lines, gridfuse-log/1); `-` reads standard input.
    #[arg(long)]
    pub log: PathBuf,
    /// World file, for the metrics against its ground truth (optional).
    #[arg(long)]
    pub world: Option<PathBuf>,
    #[command(flatten)]
    pub map: MapArgs,
    /// Output folder (written atomically).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let world = match &a.world {
        Some(p) => Some(World::load_or_builtin(Some(p))?),
        None => None,
    };
    // Options, limits and the output first: a refused job allocates nothing.
    let options = a.map.options(world.as_ref())?;
    a.map.check_memory(&options, world.is_some(), 0)?;
    a.map.load_model()?;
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
    // The log and the maps share the budget.
    let map_bytes = limits::map_job_bytes(
        options.cols,
        options.rows,
        options.variants.len(),
        world.is_some(),
    );
    let left = MemoryBudget::new(a.map.memory.max_memory.saturating_sub(map_bytes).max(1));
    let (log, bytes) = RunLog::load_with_bytes(&a.log, left)?;
    let mut backend = Backend::open_for(a.map.backend, a.map.verbose, options.cols, options.rows)?;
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
