//! The simulator: safe paths, coverage, determinism, odometry variants.

use std::path::Path;

use gridfuse::eval::coverage::explore_report;
use gridfuse::odometry::{Calibration, RecalibrationPolicy};
use gridfuse::robot::simulator::{replay_odometry, simulate, ExplorerKind, SimConfig};
use gridfuse::robot::{IrModel, Pose};
use gridfuse::runlog::RunLog;
use gridfuse::world::World;

fn true_poses(log: &RunLog) -> Vec<Pose> {
    log.stops.iter().map(|s| s.true_pose.unwrap()).collect()
}

fn four_boxes() -> World {
    World::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/worlds/four_boxes.toml"
    )))
    .unwrap()
}

fn log_bytes(world: &World, cfg: &SimConfig) -> Vec<u8> {
    let (log, _) = simulate(world, &IrModel::default(), cfg);
    let mut v = Vec::new();
    log.write_to(&mut v).unwrap();
    v
}

#[test]
fn thousand_stops_stay_clear_and_cover_the_arena() {
    let world = four_boxes();
    let cfg = SimConfig {
        seed: 3,
        ..SimConfig::default()
    };
    let (log, summary) = simulate(&world, &IrModel::default(), &cfg);
    assert_eq!(log.stops.len(), 1000);
    for p in &summary.path {
        assert!(
            world.disc_fits(p.x, p.y, 29.0),
            "body overlaps an obstacle at {p:?}"
        );
    }
    // Exploration coverage (eval::coverage: reachable 5 mm cells within R of a stop).
    // The frontier explorer sees all of it; the old Braitenberg wanderer 1.000 too here.
    let r = explore_report(&world, &true_poses(&log));
    assert!(r.coverage >= 0.95, "{r:?}");
    assert!(r.max_cell_share <= 0.05, "{r:?}");
}

#[test]
fn passage_world_is_explored_through_the_gap() {
    let world = World::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/worlds/passage.toml"
    )))
    .unwrap();
    let (_, summary) = simulate(
        &world,
        &IrModel::default(),
        &SimConfig {
            seed: 5,
            ..SimConfig::default()
        },
    );
    for p in &summary.path {
        assert!(world.disc_fits(p.x, p.y, 29.0));
    }
    // Both halves of the split arena are reached.
    assert!(summary.path.iter().any(|p| p.y < 400.0) && summary.path.iter().any(|p| p.y > 440.0));
}

#[test]
fn same_seed_same_bytes_different_seed_differs() {
    let world = four_boxes();
    let cfg = SimConfig {
        stops: 200,
        seed: 42,
        ..SimConfig::default()
    };
    let a = log_bytes(&world, &cfg);
    let b = log_bytes(&world, &cfg);
    assert_eq!(a, b);
    let c = log_bytes(&world, &SimConfig { seed: 43, ..cfg });
    assert_ne!(a, c);
}

#[test]
fn pose_error_falls_with_umbmark_and_periodic_correction() {
    let world = four_boxes();
    let ir = IrModel::default();
    let periodic_policy = Some(RecalibrationPolicy::with_threshold_mm(500.0));
    let cfg = SimConfig {
        seed: 9,
        recalibration: periodic_policy,
        ..SimConfig::default()
    }
    .with_umbmark()
    .unwrap();
    let (_, run) = simulate(&world, &ir, &cfg);
    // The frontier explorer steers by its odometric estimate, so each odometry gives
    // its own path; the variants are compared on the run's one true path by replaying
    // its encoder counts. Replaying the run's own configuration gives its own figures.
    let replay = |calibration: Calibration, recalibration: Option<RecalibrationPolicy>| {
        replay_odometry(world.start, &run, calibration, recalibration, cfg.seed)
    };
    let own = replay(cfg.calibration, periodic_policy);
    assert_eq!(own, (run.mean_pose_error_mm, run.mean_heading_error_deg));
    let nominal = replay(Calibration::nominal(), None);
    let corrected = replay(cfg.calibration, None);
    let periodic = own;
    assert!(nominal.0 > corrected.0, "{nominal:?} vs {corrected:?}");
    assert!(corrected.0 > periodic.0, "{corrected:?} vs {periodic:?}");
    assert!(nominal.1 > corrected.1, "{nominal:?} vs {corrected:?}");
    assert!(corrected.1 > periodic.1, "{corrected:?} vs {periodic:?}");
}

#[test]
fn the_frontier_explorer_steers_by_its_estimate_the_wanderer_does_not() {
    let world = four_boxes();
    let ir = IrModel::default();
    let base = SimConfig {
        stops: 200,
        seed: 2,
        ..SimConfig::default()
    };
    let run = |explorer: ExplorerKind, calibration: Calibration| {
        simulate(
            &world,
            &ir,
            &SimConfig {
                explorer,
                calibration,
                recalibration: None,
                ..base.clone()
            },
        )
        .1
        .path
    };
    let cal = base.clone().with_umbmark().unwrap().calibration;
    let frontier = ExplorerKind::Frontier;
    assert_ne!(run(frontier, Calibration::nominal()), run(frontier, cal));
    let wanderer = ExplorerKind::Braitenberg;
    assert_eq!(run(wanderer, Calibration::nominal()), run(wanderer, cal));
}

#[test]
fn smaller_recalibration_threshold_calibrates_more_and_errs_less() {
    let world = four_boxes();
    let ir = IrModel::default();
    let base = SimConfig {
        seed: 4,
        stops: 500,
        ..SimConfig::default()
    };
    let run = |t: f64| {
        simulate(
            &world,
            &ir,
            &SimConfig {
                recalibration: Some(RecalibrationPolicy::with_threshold_mm(t)),
                ..base.clone()
            },
        )
        .1
    };
    let small = run(200.0);
    let large = run(1500.0);
    assert!(
        small.calibrations > large.calibrations,
        "{} vs {}",
        small.calibrations,
        large.calibrations
    );
    assert!(
        small.mean_pose_error_mm < large.mean_pose_error_mm,
        "{} vs {}",
        small.mean_pose_error_mm,
        large.mean_pose_error_mm
    );
    // The log marks the calibrated stops.
    let (log, s) = simulate(
        &world,
        &ir,
        &SimConfig {
            recalibration: Some(RecalibrationPolicy::with_threshold_mm(200.0)),
            ..base.clone()
        },
    );
    let marked = log.stops.iter().filter(|st| st.calibrated).count();
    assert!(marked > 0 && marked <= s.calibrations);
    assert!(log
        .stops
        .iter()
        .filter(|st| st.calibrated)
        .all(|st| st.correction.is_some()));
}

#[test]
fn a_step_into_a_wall_is_cut_short_and_never_overlaps() {
    use gridfuse::robot::simulator::move_with_collisions;
    use gridfuse::robot::wheels::WheelParams;
    use gridfuse::robot::Pose;
    use rand::SeedableRng;
    let world = four_boxes();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    // Facing the right wall (inner face at x = 775), body edge 10 mm from it.
    let mut pose = Pose::new(775.0 - 29.0 - 10.0, 400.0, 0.0);
    let mut bumps = 0;
    for _ in 0..20 {
        let (p, dl, dr, bumped) =
            move_with_collisions(&world, &WheelParams::default(), pose, 60, 60, 8, &mut rng);
        assert!(world.disc_fits(p.x, p.y, 29.0), "{p:?}");
        assert!(dl <= 60 && dr <= 60);
        if bumped {
            bumps += 1;
            assert!(
                dl < 60 || dr < 60,
                "a bumped step reports the counts actually turned"
            );
        }
        pose = p;
    }
    assert!(bumps >= 15, "{bumps}");
    assert!(
        pose.x > 775.0 - 29.0 - 1.5,
        "stopped {} mm short of the wall",
        775.0 - 29.0 - pose.x
    );
}

/// A long arena with a cylinder 100 mm below the top wall: without stuck detection the
/// Braitenberg wanderer sat between them for 958 of 1000 stops (its two sides cancel).
/// Both explorers get out here (this world is `tests/fixtures/worlds/long_room.toml`
/// less two obstacles; there the wanderer still piles up to 15.5 % of its stops in one
/// 50 mm cell over seeds 1–40, the frontier explorer at most 3.0 %).
#[test]
fn the_explorer_escapes_braitenberg_traps() {
    let text = r#"
size_mm = [1200.0, 500.0]
start = { pose = [100.0, 250.0, -30.0] }
[[wall]]
from = [0.0, 5.0]
to = [1200.0, 5.0]
[[wall]]
from = [0.0, 495.0]
to = [1200.0, 495.0]
[[wall]]
from = [5.0, 0.0]
to = [5.0, 500.0]
[[wall]]
from = [1195.0, 0.0]
to = [1195.0, 500.0]
[[circle]]
center = [300.0, 350.0]
radius_mm = 40.0
"#;
    let world = World::parse(text, Path::new("trap.toml")).unwrap();
    for explorer in [ExplorerKind::Frontier, ExplorerKind::Braitenberg] {
        let (log, _) = simulate(
            &world,
            &IrModel::default(),
            &SimConfig {
                seed: 1,
                explorer,
                ..SimConfig::default()
            },
        );
        let mut counts = std::collections::HashMap::new();
        for s in &log.stops {
            let t = s.true_pose.unwrap();
            *counts
                .entry(((t.x / 100.0) as i32, (t.y / 100.0) as i32))
                .or_insert(0usize) += 1;
        }
        let worst = counts.values().copied().max().unwrap();
        assert!(
            worst < 250,
            "{explorer:?}: {worst} of 1000 stops in one 100 mm cell"
        );
        let r = explore_report(&world, &true_poses(&log));
        assert!(r.coverage > 0.9, "{explorer:?}: {r:?}");
    }
}
