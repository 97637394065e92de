//! The `gridfuse` command line. One file per command; each defines `Args` and `run`.

use clap::{Parser, Subcommand};

pub mod compare;
pub mod ir_table;
pub mod umbmark;
pub mod simulate;
pub mod world_png;

/// Occupancy-grid mapping for Khepera-class robots from 8 IR proximity sensors.
#[derive(Debug, Parser)]
#[command(name = "gridfuse", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Explore a world and record a run log (JSON Lines).
    Simulate(simulate::Args),
    /// Render a world's ground truth as a PNG.
    WorldPng(world_png::Args),
    /// The simulator's Table I: one sensor facing a flat wall at each distance (CSV).
    IrTable(ir_table::Args),
    /// Maps side by side with a table of their metrics (PNG figure + Markdown on stdout).
    Compare(compare::Args),
    /// UMBmark on simulated wheels: estimate E_d, E_b; E_max,syst before/after.
    Umbmark(umbmark::Args),
}

/// Runs the command line; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    let result: crate::Result<()> = match cli.command {
        Command::Simulate(a) => simulate::run(a),
        Command::WorldPng(a) => world_png::run(a),
        Command::IrTable(a) => ir_table::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Umbmark(a) => umbmark::run(a),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("gridfuse: error: {e}");
            1
        }
    }
}
