//! The `gridfuse` command line. One file per command; each defines `Args` and `run`.

use clap::{Parser, Subcommand};

/// Occupancy-grid mapping for Khepera-class robots from 8 IR proximity sensors.
#[derive(Debug, Parser)]
#[command(name = "gridfuse", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
}

/// Runs the command line; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    let result: crate::Result<()> = match cli.command {
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("gridfuse: error: {e}");
            1
        }
    }
}
