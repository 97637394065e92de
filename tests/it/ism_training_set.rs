//! The training set of the inverse sensor model: the 78 positions fixture, valid poses,
//! 2808 patterns, targets and the two target modes.

use std::path::Path;

use gridfuse::constants::{ISM_RADIUS_MM, ROBOT_RADIUS_MM, TRAINING_HEADINGS, TRAINING_POSITIONS};
use gridfuse::ism::training_set::{
    self, designed_positions, positions_csv, PositionKind, SetConfig, TargetMode, TrainingSet,
};

const FIXTURE: &str = "fixtures/training_positions.csv";

#[test]
fn fixture_is_the_documented_rule() {
    let world = training_set::default_world();
    let want = positions_csv(&designed_positions(), &world);
    if std::env::var_os("GRIDFUSE_BLESS").is_some() {
        std::fs::write(FIXTURE, &want).unwrap();
    }
    let got = std::fs::read_to_string(FIXTURE).unwrap();
    assert_eq!(
        got, want,
        "{FIXTURE} differs from designed_positions() (GRIDFUSE_BLESS=1 rewrites it)"
    );
    assert_eq!(training_set::default_positions(), designed_positions());
}

#[test]
fn every_position_is_a_valid_pose_and_sees_what_its_kind_says() {
    let world = training_set::default_world();
    let pos = training_set::default_positions();
    assert_eq!(pos.len(), TRAINING_POSITIONS);
    training_set::check_positions(&world, &pos, Path::new(FIXTURE)).unwrap();
    for p in &pos {
        assert!(world.disc_fits(p.x_mm, p.y_mm, ROBOT_RADIUS_MM), "{p:?}");
        let near = training_set::nearest_surface_mm(&world, p.x_mm, p.y_mm);
        let close: Vec<usize> = world
            .shapes
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind.signed_distance([p.x_mm, p.y_mm]) < 85.0)
            .map(|(i, _)| i)
            .collect();
        match p.kind {
            PositionKind::Open => assert!(near > 109.9, "{p:?}: nearest {near}"),
            PositionKind::Wall => assert!(close.len() == 1 && close[0] < 4, "{p:?}: {close:?}"),
            // Two arena walls meet at an arena corner.
            PositionKind::Concave => {
                assert!(
                    close.len() == 2 && close.iter().all(|&i| i < 4),
                    "{p:?}: {close:?}"
                )
            }
            // The box (shape 4) is the nearest thing at a convex corner and a box side.
            PositionKind::Convex | PositionKind::BoxSide => {
                assert!(close.contains(&4), "{p:?}: {close:?}")
            }
        }
    }
}

#[test]
fn distances_span_the_sensor_range() {
    let world = training_set::default_world();
    let d: Vec<f64> = designed_positions()
        .iter()
        .filter(|p| p.kind != PositionKind::Open)
        .map(|p| training_set::nearest_surface_mm(&world, p.x_mm, p.y_mm))
        .collect();
    let lo = d.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = d.iter().cloned().fold(0.0, f64::max);
    assert!(
        lo < 32.0 && hi > 75.0,
        "nearest-surface distances {lo}..{hi}"
    );
}

#[test]
fn bad_positions_files_are_clear_errors() {
    let p = Path::new("bad.csv");
    let e =
        training_set::parse_positions("x_mm,y_mm,kind\n1,2,wall\n3,oops,wall\n", p).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("bad.csv:3") && m.contains("y_mm"), "{m}");
    let e = training_set::parse_positions("x_mm,y_mm,kind\n1,2,corner\n", p).unwrap_err();
    assert!(e.to_string().contains("kind"), "{e}");
    let e = training_set::parse_positions("x,y\n", p).unwrap_err();
    assert!(e.to_string().contains("header"), "{e}");
    // A pose inside the box is refused.
    let world = training_set::default_world();
    let inside = training_set::parse_positions("x_mm,y_mm,kind\n360,330,open\n", p).unwrap();
    let e = training_set::check_positions(&world, &inside, p).unwrap_err();
    assert!(e.to_string().contains("not a valid robot pose"), "{e}");
}

fn small_set(mode: TargetMode) -> TrainingSet {
    let world = training_set::default_world();
    let pos = designed_positions();
    TrainingSet::build(
        &world,
        &pos,
        SetConfig {
            seed: 3,
            mode,
            headings: TRAINING_HEADINGS,
            points_per_pattern: 20,
            radius_mm: ISM_RADIUS_MM,
        },
    )
}

#[test]
fn set_has_78_by_72_patterns_of_averaged_readings_and_true_targets() {
    let world = training_set::default_world();
    let set = small_set(TargetMode::Truth);
    // The paper's M = 360/5 × 78 "= 2808" is an arithmetic slip: 72 × 78 = 5616
    // (2808 = 36 × 78). We keep both stated inputs, 78 positions and 5° steps.
    assert_eq!(set.patterns.len(), 78 * 72);
    assert_eq!(set.samples.len(), 78 * 72 * 20);
    assert_eq!(set.hidden_dropped, 0);
    // Headings in 5° steps at each position.
    assert!((set.patterns[1].pose.theta - 5f64.to_radians()).abs() < 1e-12);
    assert_eq!(set.patterns[72].pose.x, designed_positions()[1].x_mm);
    assert_eq!(set.patterns[71].pose.x, designed_positions()[0].x_mm);
    for s in set.samples.iter().step_by(97) {
        let p = set.patterns[s.pattern as usize].pose;
        let [lx, ly] = s.local_mm;
        assert!((lx * lx + ly * ly).sqrt() <= ISM_RADIUS_MM + 1e-3);
        let w = p.to_world([f64::from(lx), f64::from(ly)]);
        assert_eq!(s.target, if world.in_obstacle(w) { 1.0 } else { 0.0 });
        // Averages of integer readings, ten per stop: multiples of 0.1.
        for v in set.patterns[s.pattern as usize].sensors {
            assert!((0.0..=1023.0).contains(&v));
            assert!(((v * 10.0).round() - v * 10.0).abs() < 1e-2, "{v}");
        }
    }
    let p0 = set.occupied_share();
    assert!(p0 > 0.02 && p0 < 0.3, "prior {p0}");
}

#[test]
fn visible_mode_is_the_seen_subset_of_truth() {
    let world = training_set::default_world();
    let truth = small_set(TargetMode::Truth);
    let vis = small_set(TargetMode::Visible);
    assert_eq!(truth.patterns, vis.patterns, "same seed: same readings");
    assert_eq!(vis.samples.len() + vis.hidden_dropped, truth.samples.len());
    assert!(vis.hidden_dropped > 0);
    // Every visible sample is a truth sample, in order.
    let mut it = truth.samples.iter();
    for v in &vis.samples {
        assert!(
            it.any(|t| t == v),
            "visible sample {v:?} missing from truth"
        );
    }
    // Hidden points are those whose line from the centre meets another obstacle.
    for v in vis.samples.iter().step_by(53) {
        let p = vis.patterns[v.pattern as usize].pose;
        let w = p.to_world([f64::from(v.local_mm[0]), f64::from(v.local_mm[1])]);
        assert!(world.line_of_sight([p.x, p.y], w, training_set::VISIBLE_DEPTH_MM));
    }
    // Only wall faces remain occupied: fewer occupied targets.
    assert!(vis.occupied_share() < truth.occupied_share());
}

#[test]
fn building_is_deterministic() {
    assert_eq!(small_set(TargetMode::Truth), small_set(TargetMode::Truth));
}
