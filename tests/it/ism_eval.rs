//! Held-out evaluation and the local-map figures of the shipped model.

use std::path::Path;

use gridfuse::constants::ROBOT_RADIUS_MM;
use gridfuse::ism::evaluate::{evaluate, EvalConfig};
use gridfuse::ism::local_maps::{ascii_map, fig5, fig7, network_map, pick_test_poses};
use gridfuse::ism::training_set;
use gridfuse::ism::Model;
use gridfuse::robot::{IrModel, Pose};
use gridfuse::world::World;

fn four_boxes() -> World {
    World::load(Path::new("fixtures/worlds/four_boxes.toml")).unwrap()
}

#[test]
fn the_shipped_model_beats_its_prior_on_a_world_it_was_not_trained_on() {
    let m = Model::default_model();
    let cfg = EvalConfig {
        poses: 200,
        points_per_pose: 100,
        seed: 3,
    };
    let r = evaluate(&m, &four_boxes(), &cfg).unwrap();
    assert_eq!(r.all.points, 200 * 100);
    assert!(r.near_poses > 50 && r.near_poses < 200, "{}", r.near_poses);
    for (name, s) in [
        ("all", &r.all),
        ("near", &r.near_obstacles),
        ("visible", &r.visible),
    ] {
        assert!(
            s.mse < 0.85 * s.prior_mse,
            "{name}: MSE {} vs prior-only {}",
            s.mse,
            s.prior_mse
        );
        assert!(
            s.mean_output_occupied > 2.0 * s.mean_output_free,
            "{name}: {s:?}"
        );
    }
    assert!(r.all.accuracy > 0.93, "accuracy {}", r.all.accuracy);
    assert_eq!(r, evaluate(&m, &four_boxes(), &cfg).unwrap(), "seeded");
    assert_ne!(
        r,
        evaluate(&m, &four_boxes(), &EvalConfig { seed: 4, ..cfg }).unwrap()
    );
}

#[test]
fn evaluation_refuses_empty_settings_and_worlds_without_room() {
    let m = Model::default_model();
    assert!(evaluate(
        &m,
        &four_boxes(),
        &EvalConfig {
            poses: 0,
            ..EvalConfig::default()
        }
    )
    .is_err());
    let tiny = World::from_shapes("tiny", [40.0, 40.0], Pose::default(), vec![]);
    let e = evaluate(
        &m,
        &tiny,
        &EvalConfig {
            poses: 1,
            points_per_pose: 1,
            seed: 1,
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("no room"), "{e}");
}

/// Mean network output over robot-frame points with forward distance in [x0, x1] mm and
/// |lateral| ≤ 15 mm.
fn band(m: &Model, s: &[f32; 8], x0: f32, x1: f32) -> f32 {
    let pre = m.network.stop_pre(s);
    let (mut sum, mut n) = (0.0, 0);
    let mut x = x0;
    while x <= x1 {
        let mut y = -15.0;
        while y <= 15.0 {
            if (x * x + y * y).sqrt() <= m.radius_mm {
                sum += m.network.eval_cell(&pre, x, y, m.radius_mm);
                n += 1;
            }
            y += 1.0;
        }
        x += 1.0;
    }
    sum / n as f32
}

#[test]
fn a_wall_ahead_shows_as_occupied_ahead_and_free_behind() {
    let m = Model::default_model();
    let p_ref = m.reference();
    let world = training_set::default_world();
    let ir = IrModel::default();
    for d in [45.0, 55.0] {
        // The bottom wall's face is at y = 10; the robot faces it (heading −90°).
        let pose = Pose::new(310.0, 10.0 + d, -std::f64::consts::FRAC_PI_2);
        let s = ir
            .expected_all(&world, pose)
            .map(|v| v.clamp(0.0, 1023.0) as f32);
        let ahead = band(&m, &s, d as f32 + 2.0, d as f32 + 12.0);
        let near = band(&m, &s, ROBOT_RADIUS_MM as f32 + 2.0, d as f32 - 10.0);
        let behind = band(&m, &s, -(d as f32) - 12.0, -(d as f32) - 2.0);
        eprintln!(
            "wall at {d} mm: ahead {ahead:.3}, between {near:.3}, behind {behind:.3} \
             (fusion reference {p_ref:.3})"
        );
        // "Occupied" and "free" are judged against the model's fusion reference: the
        // output the maps treat as no evidence either way (Model::reference).
        assert!(ahead > 2.0 * p_ref, "wall at {d} mm: p ahead {ahead}");
        assert!(
            near < 0.5 * p_ref,
            "wall at {d} mm: p between robot and wall {near}"
        );
        assert!(behind < 0.5 * p_ref, "wall at {d} mm: p behind {behind}");
        // Turned round, the rear sensors see it: occupied behind, free ahead.
        let back = Pose::new(310.0, 10.0 + d, std::f64::consts::FRAC_PI_2);
        let s = ir
            .expected_all(&world, back)
            .map(|v| v.clamp(0.0, 1023.0) as f32);
        let behind = band(&m, &s, -(d as f32) - 12.0, -(d as f32) - 2.0);
        let ahead = band(&m, &s, d as f32 + 2.0, d as f32 + 12.0);
        assert!(
            behind > 2.0 * ahead,
            "wall behind at {d} mm: behind {behind}, ahead {ahead}"
        );
    }
    // Nothing in range: free around the robot.
    let s = [0.0f32; 8];
    assert!(band(&m, &s, 30.0, 60.0) < 0.1 && band(&m, &s, -60.0, -30.0) < 0.1);
}

#[test]
fn figures_have_the_paper_layout() {
    let m = Model::default_model();
    let world = four_boxes();
    let poses = pick_test_poses(&world, 10, 1);
    assert_eq!(poses, pick_test_poses(&world, 10, 1), "seeded");
    assert_eq!(poses.len(), 10);
    for p in &poses {
        assert!(world.disc_fits(p.x, p.y, ROBOT_RADIUS_MM));
        let d = training_set::nearest_surface_mm(&world, p.x, p.y);
        assert!((31.0..72.0).contains(&d), "{p:?}: {d}");
    }
    let img = fig7(&m, &world, &poses, 1, 1.0);
    // Two rows of five pairs of 175-pixel discs.
    assert!(
        img.width > 5 * 2 * 175 && img.height > 2 * 175,
        "{}x{}",
        img.width,
        img.height
    );
    assert!(img.pixels.contains(&0), "true obstacles are black");

    // Fig. 5, forward up: the saturated rear sensors (paper 7, 8) put the dark part below.
    let s = [59.0, 0.0, 0.0, 1.0, 2.0, 1.0, 1023.0, 1023.0];
    let map = network_map(&m, &s, std::f64::consts::FRAC_PI_2, 1.0);
    let half = map.height / 2;
    let mean = |rows: std::ops::Range<usize>| {
        let v: Vec<f64> = rows
            .flat_map(|y| (0..map.width).map(move |x| (x, y)))
            .map(|(x, y)| f64::from(map.pixels[y * map.width + x]))
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!(
        mean(half + 10..map.height) < mean(0..half - 10) - 10.0,
        "rear darker than front"
    );
    let f = fig5(&m, &s, std::f64::consts::FRAC_PI_2, 2.0);
    assert!(f.width >= map.width * 2 && f.height > map.height * 2);

    let text = ascii_map(&m, &s, 5.0);
    assert_eq!(text.lines().count(), 35);
    assert!(text.lines().all(|l| l.chars().count() == 35));
}
