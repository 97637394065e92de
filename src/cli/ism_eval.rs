//! `gridfuse ism-eval`: held-out MSE and accuracy of an inverse sensor model at random
//! valid poses of a world (one it was not trained on, e.g. four_boxes.toml).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::ism::evaluate::{evaluate, EvalConfig, Scores};
use crate::ism::Model;
use crate::world::World;
use crate::Result;

/// Evaluates a model at N random poses × random headings × points in the disc.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Model file, or builtin:default / builtin:paper [default: the shipped fixtures/ism_12_10_1.json].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The world to evaluate in: a world file or builtin:NAME (default: builtin:four_boxes).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Number of random valid poses.
    #[arg(long, default_value_t = 1000)]
    pub count: usize,
    /// Points per pose, uniform in the local disc.
    #[arg(long, default_value_t = 200)]
    pub points: usize,
    /// Seed of poses, readings and points.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(a: Args) -> Result<()> {
    crate::limits::check_count("--count", a.count as u64, 1_000_000)?;
    crate::limits::check_count("--points", a.points as u64, 100_000)?;
    crate::limits::check_count(
        "--count × --points",
        (a.count as u64).saturating_mul(a.points as u64),
        100_000_000,
    )?;
    let model = Model::load_or_default(a.model.as_deref())?;
    let world = World::load_or_builtin(a.world.as_deref())?;
    let cfg = EvalConfig {
        poses: a.count,
        points_per_pose: a.points,
        seed: a.seed,
    };
    let rep = evaluate(&model, &world, &cfg)?;
    if a.json {
        let v =
            serde_json::to_string_pretty(&rep).map_err(|e| crate::Error::Usage(e.to_string()))?;
        println!("{v}");
        return Ok(());
    }
    let name = a.model.as_ref().map_or_else(
        || "default (fixtures/ism_12_10_1.json)".to_string(),
        |p| p.display().to_string(),
    );
    println!(
        "model {name} (targets {}, prior {:.4}); world {}; {} poses × {} points, seed {}",
        model.target_mode().unwrap_or("?"),
        model.prior,
        rep.world,
        rep.poses,
        a.points,
        a.seed
    );
    println!("| points | n | MSE | accuracy | prior-only MSE | occupied share | mean p (occupied) | mean p (free) | recall (occupied) |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let row = |label: &str, s: &Scores| {
        println!(
            "| {label} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {:.3} |",
            s.points,
            s.mse,
            s.accuracy,
            s.prior_mse,
            s.occupied_share,
            s.mean_output_occupied,
            s.mean_output_free,
            s.recall_occupied
        )
    };
    row("all", &rep.all);
    row("visible", &rep.visible);
    row(
        &format!("near ({} poses)", rep.near_poses),
        &rep.near_obstacles,
    );
    Ok(())
}
