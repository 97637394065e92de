//! `gridfuse batch-merge`: join the shards' summaries of a sharded batch.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::batch::merge_shards;
use crate::Result;

/// Joins DIR/summary-shard-I-of-N.jsonl (every I of one N) into DIR/summary.jsonl and
/// DIR/summary.csv, in manifest order; a missing shard is an error.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The batch's output folder (every shard's --out).
    pub dir: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let r = merge_shards(&a.dir)?;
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
