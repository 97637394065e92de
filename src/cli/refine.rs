//! `gridfuse refine`: a run's poses estimated again from its own readings, written as
//! the same log with `refined_pose` on every stop (docs/poses.md).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::limits::{MemoryArg, MemoryBudget};
use crate::output::{check_file_target, check_not_input};
use crate::pipeline::refinement::refine_log;
use crate::pipeline::{Backend, BackendChoice};
use crate::refine::RefineParams;
use crate::runlog::RunLog;
use crate::Result;

/// Refines a run's poses without true poses: windows of stops matched against the map
/// of the others, a pose graph over odometry, matches and the log's pose corrections,
/// and a per-stop alignment. Writes the log again with each stop's `refined_pose`
/// beside its `odom_pose`, and a report.
#[derive(Debug, ClapArgs)]
#[command(after_help = crate::cli::common::ENV_HELP)]
pub struct Args {
    /// Run log (JSON Lines, gridfuse-log/1, docs/FORMATS.md); `-` reads standard input.
    #[arg(long)]
    pub log: PathBuf,
    /// Output log: the input with `refined_pose` added to each stop (written
    /// atomically; never the input itself).
    #[arg(long)]
    pub out: PathBuf,
    /// The report as JSON (matches tried and accepted, loop closures, residuals, times
    /// and, when the log has true poses, the path error before and after).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Where candidate poses are scored: gpu (the kernel), cpu, or auto (the GPU when
    /// an adapter exists). cpu-ref is the same as cpu here.
    #[arg(long, default_value = "auto")]
    pub backend: BackendChoice,
    /// Name the GPU adapter.
    #[arg(long, short)]
    pub verbose: bool,
    #[command(flatten)]
    pub memory: MemoryArg,
}

pub fn run(a: Args) -> Result<()> {
    let inputs = [a.log.as_path()];
    check_not_input("--out", &a.out, &inputs)?;
    check_file_target(&a.out)?;
    if let Some(r) = &a.report {
        check_not_input("--report", r, &[a.log.as_path(), a.out.as_path()])?;
        check_file_target(r)?;
    }
    let budget: MemoryBudget = a.memory.budget();
    let (log, _) = RunLog::load_with_bytes(&a.log, budget)?;
    if let Some(w) = log.unit_warning() {
        eprintln!("gridfuse: warning: {}: {w}", a.log.display());
    }
    let backend = Backend::open(a.backend, a.verbose)?;
    let mut scorer = backend.scorer()?;
    let (refined, r) = refine_log(&log, &a.log, RefineParams::default(), &mut *scorer)?;
    // Everything that can fail comes before anything is written.
    let report = serde_json::to_string_pretty(&r).expect("JSON of plain values") + "\n";
    refined.save(&a.out)?;
    if let Some(p) = &a.report {
        crate::output::atomic::write_file(p, |w| w.write_all(report.as_bytes()))?;
    }
    println!("{} -> {}", r.summary_line(), a.out.display());
    Ok(())
}
