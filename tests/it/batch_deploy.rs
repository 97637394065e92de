//! The deploy examples stay valid: their gridfuse command lines parse with the CLI,
//! and the Kubernetes Job's shard count equals its completions.

use clap::Parser;
use gridfuse::cli::{Cli, Command};

fn read(rel: &str) -> String {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel))
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn parse(argv: &[String]) -> gridfuse::cli::batch::Args {
    match Cli::try_parse_from(argv) {
        Ok(Cli {
            command: Command::Batch(a),
        }) => a,
        Ok(other) => panic!("{argv:?} is not a batch command: {other:?}"),
        Err(e) => panic!("{argv:?} does not parse: {e}"),
    }
}

#[test]
fn the_sbatch_script_runs_a_valid_batch_command() {
    let text = read("deploy/slurm/gridfuse-batch.sbatch");
    let start = text.find("exec \"$GRIDFUSE\"").expect("the exec line");
    let mut cmd = String::new();
    for line in text[start..].lines() {
        let l = line.trim();
        cmd.push_str(l.trim_end_matches('\\'));
        cmd.push(' ');
        if !l.ends_with('\\') {
            break;
        }
    }
    let argv: Vec<String> = std::iter::once("gridfuse".to_string())
        .chain(cmd.split_whitespace().skip(2).map(|w| {
            w.trim_matches('"')
                .replace("$MANIFEST", "runs/manifest.jsonl")
                .replace("$OUT", "out/batch")
        }))
        .collect();
    let a = parse(&argv);
    assert_eq!(a.out, std::path::Path::new("out/batch"));
    assert!(
        a.shard.is_none() && a.shard_count.is_none(),
        "SLURM gives the shard"
    );
    assert!(text.contains("#SBATCH --array="));
}

#[test]
fn the_indexed_job_runs_a_valid_batch_command_with_its_completions() {
    let text = read("deploy/kubernetes/gridfuse-batch-job.yaml");
    let lines: Vec<&str> = text.lines().collect();
    let at = lines
        .iter()
        .position(|l| l.trim() == "command:")
        .expect("a command list");
    let argv: Vec<String> = lines[at + 1..]
        .iter()
        .map(|l| l.trim())
        .take_while(|l| l.starts_with("- "))
        .map(|l| l.trim_start_matches("- ").to_string())
        .collect();
    let a = parse(&argv);
    let completions: usize = lines
        .iter()
        .find_map(|l| l.trim().strip_prefix("completions:"))
        .expect("completions")
        .trim()
        .parse()
        .unwrap();
    assert_eq!(a.shard_count, Some(completions));
    assert!(text.contains("completionMode: Indexed"));
}
