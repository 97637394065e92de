//! `gridfuse batch`: map every job of a manifest (recorded runs or simulations, each
//! with its variants) in one process on one backend; outputs per job and variant,
//! `summary.jsonl` / `summary.csv`; resumable and shardable (docs/batch.md).

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args as ClapArgs;
use indicatif::{ProgressBar, ProgressStyle};

use crate::batch::runner::DEFAULT_JOBS_AT_ONCE;
use crate::batch::summary::{remove_stale_temporaries, write_summary, Status};
use crate::batch::{BatchConfig, BatchRunner, Manifest, Shard};
use crate::pipeline::{Backend, BackendChoice};
use crate::{Error, Result};

/// Exit status when the batch ran but some jobs failed.
pub const EXIT_JOBS_FAILED: i32 = 2;

/// Maps every job of a manifest: each job's variants to `OUT/ID/VARIANT/` (the
/// folder `map --out` writes), one summary row per job × variant × map. Jobs whose
/// complete output exists are skipped, so a killed batch resumes; exit status 2
/// when some jobs failed (see the summary's `error` column).
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The manifest: JSON Lines (one job per line) or TOML (`.toml`, `[[job]]` tables).
    #[arg(long)]
    pub manifest: PathBuf,
    /// Output folder of the batch.
    #[arg(long)]
    pub out: PathBuf,
    /// gpu, cpu (all cores), cpu-ref (the single-threaded reference), or auto.
    #[arg(long, default_value = "auto")]
    pub backend: BackendChoice,
    /// GPU memory a batch of maps may take, MB (larger batches are split).
    #[arg(long, default_value_t = 1024)]
    pub max_gpu_mb: u64,
    /// Redo jobs whose complete output already exists.
    #[arg(long)]
    pub force: bool,
    /// Run shard I of N (every N-th job from job I, counted from 0). Default: from
    /// SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with
    /// --shard-count; else the whole manifest.
    #[arg(long, value_name = "I/N", value_parser = |s: &str| {
        crate::batch::shard::Shard::parse(s).map(|_| s.to_string()).map_err(|e| e.to_string())
    })]
    pub shard: Option<String>,
    /// Number of shards, for a Kubernetes Indexed Job (its completions).
    #[arg(long, value_name = "N")]
    pub shard_count: Option<usize>,
    /// Jobs loaded, fused and written together (their maps share GPU dispatches).
    #[arg(long, default_value_t = DEFAULT_JOBS_AT_ONCE)]
    pub jobs_at_once: usize,
    /// No progress bar or progress lines.
    #[arg(long, short)]
    pub quiet: bool,
    /// Name the GPU adapter.
    #[arg(long, short)]
    pub verbose: bool,
}

/// Runs the command; returns the exit status (0, or [`EXIT_JOBS_FAILED`]).
pub fn run(a: Args) -> Result<i32> {
    if a.jobs_at_once == 0 {
        return Err(Error::Usage("--jobs-at-once must be at least 1".into()));
    }
    if a.max_gpu_mb == 0 {
        return Err(Error::Usage("--max-gpu-mb must be at least 1".into()));
    }
    let manifest = Manifest::load(&a.manifest)?;
    let shard = Shard::resolve(a.shard.as_deref(), a.shard_count, &|k| {
        std::env::var(k).ok()
    })?;
    let jobs: Vec<_> = manifest
        .jobs
        .iter()
        .filter(|j| shard.is_none_or(|s| s.owns(j.index)))
        .collect();
    let stem = Shard::summary_stem(shard);
    remove_stale_temporaries(&a.out, &stem);
    // STEM.done says this run (or shard) went through every job: batch-merge needs it.
    let done_marker = a.out.join(format!("{stem}.done"));
    match std::fs::remove_file(&done_marker) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(Error::io(&done_marker, e)),
    }
    let mut backend = Backend::open(a.backend, a.verbose)?;
    backend.set_max_gpu_bytes(a.max_gpu_mb.saturating_mul(1 << 20));
    let backend_name = backend.describe();
    let mut runner = BatchRunner::new(
        backend,
        BatchConfig {
            out: a.out.clone(),
            force: a.force,
            jobs_at_once: a.jobs_at_once,
            cpu_fallback: a.backend == BackendChoice::Auto,
        },
    );
    let tty = std::io::stderr().is_terminal();
    let bar = if a.quiet || !tty {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new(jobs.len() as u64);
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} batch [{bar:30}] {pos}/{len} jobs {msg} {elapsed} eta {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        pb
    };
    let lines = !a.quiet && !tty;
    let out = a.out.clone();
    let report = runner.run(&jobs, &mut |rows, p| {
        write_summary(&out, &stem, rows)?;
        let rate = p.maps_done as f64 / p.elapsed_s.max(1e-9);
        bar.set_position(p.jobs_done as u64);
        bar.set_message(format!("({rate:.2} maps/s, {} failed)", p.jobs_failed));
        if lines && p.jobs_done > 0 {
            let left = p.jobs_total - p.jobs_done;
            let per_job = p.elapsed_s / p.jobs_done.max(1) as f64;
            eprintln!(
                "batch: {}/{} jobs, {} failed, {rate:.2} maps/s, {:.0} s elapsed, eta {:.0} s",
                p.jobs_done,
                p.jobs_total,
                p.jobs_failed,
                p.elapsed_s,
                left as f64 * per_job
            );
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    crate::output::write_bytes(
        &done_marker,
        format!(
            "{{\"jobs\": {}, \"failed\": {}, \"rows\": {}}}\n",
            report.jobs,
            report.jobs_failed,
            report.rows.len()
        )
        .as_bytes(),
    )?;
    println!(
        "batch{}: {} jobs ({} mapped, {} skipped, {} failed), {} maps in {:.1} s (fusion {:.1} s on {backend_name}) -> {} ({stem}.jsonl, {stem}.csv)",
        shard.map_or(String::new(), |s| format!(" shard {s}")),
        report.jobs,
        report.jobs_ok,
        report.jobs_skipped,
        report.jobs_failed,
        report.maps,
        report.wall_s,
        report.fusion_s,
        a.out.display()
    );
    if report.jobs_failed == 0 {
        return Ok(0);
    }
    let failed = report.rows.iter().filter(|r| r.status == Status::Failed);
    for (shown, r) in failed.enumerate() {
        if shown == 5 {
            eprintln!("gridfuse: … (see {stem}.jsonl)");
            break;
        }
        eprintln!(
            "gridfuse: job {:?} variant {}: {}",
            r.id,
            r.variant,
            r.error.as_deref().unwrap_or("failed")
        );
    }
    Ok(EXIT_JOBS_FAILED)
}
