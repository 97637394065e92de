//! Exploration coverage and trapping over worlds and seeds: the table in the README.
//!
//! `cargo run --release --example explorer_table -- [--stops N] [--seeds A..B]
//! [--explorer frontier|braitenberg] [--odometry nominal|umbmark|nominal+periodic|umbmark+periodic]
//! [--set NAME=VALUE]… WORLD.toml…` (a world may be `builtin:NAME`; `--set` changes a
//! frontier-explorer parameter).

use std::path::Path;

use gridfuse::eval::coverage::{explore_report_in, ReachableSpace};
use gridfuse::robot::simulator::{simulate, ExplorerKind, SimConfig};
use gridfuse::robot::IrModel;
use gridfuse::world::World;

fn main() -> gridfuse::Result<()> {
    let mut stops = 1000usize;
    let mut seeds = 1..=5u64;
    let mut explorer = ExplorerKind::Frontier;
    let mut frontier = gridfuse::robot::frontier::FrontierParams::default();
    let mut odometry = "umbmark+periodic".to_string();
    let mut worlds = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--stops" => stops = args.next().and_then(|v| v.parse().ok()).expect("--stops N"),
            "--seeds" => {
                let v = args.next().expect("--seeds A..B");
                let (a, b) = v.split_once("..").expect("--seeds A..B");
                seeds = a.parse().expect("seed")..=b.parse().expect("seed");
            }
            "--odometry" => {
                odometry = args
                    .next()
                    .expect("--odometry nominal|umbmark|umbmark+periodic|nominal+periodic")
            }
            "--explorer" => {
                explorer = match args.next().as_deref() {
                    Some("frontier") => ExplorerKind::Frontier,
                    Some("braitenberg") => ExplorerKind::Braitenberg,
                    other => panic!("--explorer frontier|braitenberg, got {other:?}"),
                }
            }
            "--set" => {
                let kv = args.next().expect("--set NAME=VALUE");
                let (k, v) = kv.split_once('=').expect("--set NAME=VALUE");
                let v: f64 = v.parse().expect("a number");
                let p = &mut frontier;
                match k {
                    "cell_mm" => p.cell_mm = v,
                    "explore_mm" => p.explore_mm = v,
                    "heading_gain" => p.heading_gain = v,
                    "max_heading_turn" => p.max_heading_turn = v,
                    "revisit_heading_turn" => p.revisit_heading_turn = v,
                    "heading_off_reading" => p.heading_off_reading = v,
                    "min_forward" => p.min_forward = v,
                    "cruise" => p.cruise = v,
                    "front_clear_reading" => p.front_clear_reading = v,
                    "diagonal_clear_reading" => p.diagonal_clear_reading = v,
                    "mark_reading" => p.mark_reading = v,
                    "mark_behind_mm" => p.mark_behind_mm = v,
                    "visit_weight" => p.visit_weight = v,
                    "dwell_weight" => p.dwell_weight = v,
                    "min_marks" => p.min_marks = v as u32,
                    "fail_penalty" => p.fail_penalty = v as u32,
                    "give_up_penalty" => p.give_up_penalty = v as u32,
                    "stuck_hardness" => p.stuck_hardness = v as u32,
                    "bump_hardness" => p.bump_hardness = v as u32,
                    "cost_noise" => p.cost_noise = v,
                    "lookahead_cells" => p.lookahead_cells = v as usize,
                    "replan_steps" => p.replan_steps = v as u32,
                    "budget_base" => p.budget_base = v as u32,
                    "budget_per_cell" => p.budget_per_cell = v as u32,
                    "commit_steps" => p.commit_steps = v as u32,
                    "fade_steps" => p.fade_steps = v as u64,
                    "repeat_escape_steps" => p.repeat_escape_steps = v as u64,
                    "oscillation_flips" => p.oscillation_flips = v as usize,
                    "oscillation_damping" => p.oscillation_damping = v,
                    "near_budget" => p.near_budget = v as u32,
                    "jitter" => p.jitter = v,
                    _ => panic!("unknown parameter {k}"),
                }
            }
            _ => worlds.push(a),
        }
    }
    let ir = IrModel::default();
    println!("| world | seed | coverage | max cell share | barely moved | bumps | escapes | coverage at 250/500/750 | stops by clearance <10/10–30/30–60/>60 mm |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for w in &worlds {
        let world = World::load_or_builtin(Some(Path::new(w)))?;
        // Generated worlds share names across sizes: label rows by the file's stem.
        let label = Path::new(w)
            .file_stem()
            .map_or(world.name.clone(), |s| s.to_string_lossy().into_owned());
        let space = ReachableSpace::of_world(&world);
        let (mut cov, mut share, mut barely, mut bumps) = (Vec::new(), Vec::new(), 0, 0);
        for seed in seeds.clone() {
            let mut cfg = SimConfig {
                stops,
                seed,
                explorer,
                frontier,
                ..SimConfig::default()
            };
            if odometry.starts_with("umbmark") {
                cfg = cfg.with_umbmark()?;
            }
            if !odometry.ends_with("+periodic") {
                cfg.recalibration = None;
            }
            let (log, s) = simulate(&world, &ir, &cfg);
            let poses: Vec<_> = log.stops.iter().filter_map(|s| s.true_pose).collect();
            let r = explore_report_in(&space, world.start, &poses);
            let partial: Vec<String> = [4, 2, 4]
                .iter()
                .zip([1, 1, 3])
                .map(|(&d, m)| {
                    let n = poses.len() * m / d;
                    format!(
                        "{:.2}",
                        explore_report_in(&space, world.start, &poses[..n]).coverage
                    )
                })
                .collect();
            let mut bins = [0usize; 4];
            for p in &poses {
                let mut c =
                    p.x.min(p.y)
                        .min(world.size_mm[0] - p.x)
                        .min(world.size_mm[1] - p.y);
                for sh in &world.shapes {
                    c = c.min(sh.kind.signed_distance([p.x, p.y]));
                }
                let c = c - 29.0;
                bins[if c < 10.0 {
                    0
                } else if c < 30.0 {
                    1
                } else if c < 60.0 {
                    2
                } else {
                    3
                }] += 1;
            }
            println!(
                "| {} | {seed} | {:.3} | {:.3} {:?} | {} | {} | {} | {} | {}/{}/{}/{} |",
                label,
                r.coverage,
                r.max_cell_share,
                r.max_cell,
                r.barely_moved,
                s.bumps,
                s.escapes,
                partial.join("/"),
                bins[0],
                bins[1],
                bins[2],
                bins[3]
            );
            cov.push(r.coverage);
            share.push(r.max_cell_share);
            barely += r.barely_moved;
            bumps += s.bumps;
        }
        let n = cov.len() as f64;
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
        println!(
            "| **{}** | mean (min) | **{:.3}** ({:.3}) | {:.3} (max {:.3}) | {:.0} | {:.0} | | | |",
            label,
            cov.iter().sum::<f64>() / n,
            min(&cov),
            share.iter().sum::<f64>() / n,
            max(&share),
            barely as f64 / n,
            bumps as f64 / n
        );
    }
    Ok(())
}
