//! `gridfuse batch-merge`: join the shards' summaries of a sharded batch.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::batch::manifest::Manifest;
use crate::batch::merge_shards;
use crate::Result;

/// Joins DIR/summary-shard-I-of-N.jsonl (every I of one N) into DIR/summary.jsonl and
/// DIR/summary.csv, in manifest order; a missing, unfinished or tampered shard is an
/// error (each shard's rows are checked against its .done marker: its jobs only, no
/// row twice, the count it wrote; with --manifest, exactly its jobs × variants).
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The batch's output folder (every shard's --out).
    pub dir: PathBuf,
    /// The batch's manifest: check that every shard's summary holds exactly its jobs ×
    /// variants.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let manifest = a.manifest.as_deref().map(Manifest::load).transpose()?;
    let r = merge_shards(&a.dir, manifest.as_ref())?;
    println!(
        "merged {} shard summaries: {} rows ({} failed) -> {}, {}",
        r.shards,
        r.rows,
        r.failed,
        a.dir.join("summary.jsonl").display(),
        a.dir.join("summary.csv").display()
    );
    Ok(())
}
