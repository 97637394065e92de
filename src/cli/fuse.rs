//! `gridfuse fuse`: map a recorded run (simulated, or from a real robot).

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use crate::cli::map::map_log_bytes;
use crate::cli::map_args::MapArgs;
use crate::limits::{self, MemoryBudget};
use crate::output::{check_not_input, AtomicDir};
use crate::pipeline::Backend;
use crate::runlog::{LogHeader, RunLog};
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

/// The world a log's header names, when it is a file that exists (`world_path`) or a
/// built-in world (`world`), with how it was found; `None` otherwise.
pub fn header_world(header: &LogHeader) -> Result<Option<(World, String)>> {
    if let Some(p) = &header.world_path {
        if Path::new(p).is_file() {
            return Ok(Some((World::load(Path::new(p))?, p.clone())));
        }
    }
    if let Some(name) = &header.world {
        let name = name.strip_prefix("builtin:").unwrap_or(name);
        if crate::world::world::BUILTIN_WORLDS
            .iter()
            .any(|(n, _)| *n == name)
        {
            return Ok(Some((World::builtin(name)?, format!("builtin:{name}"))));
        }
    }
    Ok(None)
}

pub fn run(a: Args) -> Result<()> {
    let mut world = match &a.world {
        Some(p) => Some(World::load_or_builtin(Some(p))?),
        None => None,
    };
    // Options, limits and the output first: a refused job allocates nothing.
    let options = a.map.options(world.as_ref())?;
    let model = a.map.load_model()?;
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
    let map_bytes = if a.map.size.is_some() || a.map.extent_mm.is_some() || world.is_some() {
        a.map.check_memory(&options, world.is_some(), 0)?;
        limits::map_job_bytes(
            options.cols,
            options.rows,
            options.variants.len(),
            world.is_some(),
        )
    } else {
        0
    };
    let left = MemoryBudget::new(a.map.memory.max_memory.saturating_sub(map_bytes).max(1));
    let (log, bytes) = RunLog::load_with_bytes(&a.log, left)?;
    if let Some(w) = log.unit_warning() {
        eprintln!("gridfuse: warning: {}: {w}", a.log.display());
    }
    if world.is_none() && !a.no_world {
        if let Some((w, from)) = header_world(&log.header)? {
            eprintln!(
                "gridfuse: using the world {from} named in the log's header (--world to choose another, --no-world for none)"
            );
            world = Some(w);
        }
    }
    let options = a
        .map
        .options_for_log(world.as_ref(), &log, &a.log, model.radius_mm())?;
    a.map
        .check_memory(&options, world.is_some(), bytes.len() as u64)?;
    let mut backend = Backend::open_for(
        a.map.backend,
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
