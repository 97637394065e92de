//! `gridfuse fuse`: map a recorded run (simulated, or from a real robot).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::cli::map::map_log;
use crate::cli::map_args::MapArgs;
use crate::pipeline::Backend;
use crate::runlog::RunLog;
use crate::world::World;
use crate::Result;

/// Maps a run log; metrics only when --world is given.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Run log (JSON Lines, gridfuse-log/1).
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
    let log = RunLog::load(&a.log)?;
    let world = match &a.world {
        Some(p) => Some(World::load_or_builtin(Some(p))?),
        None => None,
    };
    let mut backend = Backend::open(a.map.backend, a.map.verbose)?;
    map_log(
        &log,
        Some(&a.log),
        world.as_ref(),
        &a.map,
        &mut backend,
        &a.out,
    )
}
