//! The CPU fusion reference: neutral updates, order (in)dependence, clipping.

use gridfuse::fusion::cpu_mapper::{fuse_stop, fuse_stops, observed_mask};
use gridfuse::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use gridfuse::ism::Network;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_network(seed: u64) -> Network {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = || rng.gen_range(-3.0f32..3.0);
    Network {
        w1: std::array::from_fn(|_| std::array::from_fn(|_| g())),
        b1: std::array::from_fn(|_| g()),
        w2: std::array::from_fn(|_| g()),
        b2: g(),
        reading_max: 1023.0,
    }
}

/// A network whose output is exactly `p` everywhere (all weights 0, b2 = logit p).
fn constant_network(p: f32) -> Network {
    Network {
        w1: [[0.0; 12]; 10],
        b1: [0.0; 10],
        w2: [0.0; 10],
        b2: (p / (1.0 - p)).ln(),
        reading_max: 1023.0,
    }
}

fn random_stops(n: usize, seed: u64) -> Vec<MapStop> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| MapStop {
            x_mm: rng.gen_range(0.0..200.0),
            y_mm: rng.gen_range(0.0..150.0),
            theta_rad: rng.gen_range(-3.2..3.2),
            sensors: std::array::from_fn(|_| rng.gen_range(0.0..1023.0)),
        })
        .collect()
}

#[test]
fn fusing_one_half_changes_nothing() {
    let net = constant_network(0.5);
    for rule in FusionRule::all(2.0) {
        let params = FusionParams::new(rule, PriorMode::None, 0.07, 0.001, None, 85.0);
        let mut map = GlobalMap::new(200, 150, 1.0, [0.0, 0.0]);
        map.sum
            .iter_mut()
            .enumerate()
            .for_each(|(i, s)| *s = (i % 7) as f32 - 3.0);
        let before = map.clone();
        fuse_stops(&mut map, &net, &params, &random_stops(20, 1));
        for (a, b) in map.sum.iter().zip(&before.sum) {
            assert!((a - b).abs() < 1e-5, "{rule}: {a} vs {b}");
        }
    }
}

#[test]
fn output_equal_to_model_prior_changes_nothing() {
    let net = constant_network(0.06);
    let params = FusionParams::new(FusionRule::Bayes, PriorMode::Model, 0.06, 0.001, None, 85.0);
    let mut map = GlobalMap::new(100, 100, 1.0, [0.0, 0.0]);
    fuse_stops(&mut map, &net, &params, &random_stops(10, 2));
    assert!(map.sum.iter().all(|s| s.abs() < 1e-5));
    // With the plain prior the same outputs read as "free".
    let plain = FusionParams::new(FusionRule::Bayes, PriorMode::None, 0.06, 0.001, None, 85.0);
    fuse_stops(&mut map, &net, &plain, &random_stops(10, 2));
    assert!(map
        .probabilities(FusionRule::Bayes)
        .iter()
        .any(|&p| p < 0.1));
}

#[test]
fn order_does_not_matter_without_the_belief_clamp() {
    let net = random_network(3);
    let stops = random_stops(40, 4);
    let mut reversed = stops.clone();
    reversed.reverse();
    for rule in FusionRule::all(2.0) {
        let params = FusionParams::new(rule, PriorMode::Model, 0.05, 0.001, None, 85.0);
        let mut a = GlobalMap::new(200, 150, 1.0, [0.0, 0.0]);
        let mut b = a.clone();
        fuse_stops(&mut a, &net, &params, &stops);
        fuse_stops(&mut b, &net, &params, &reversed);
        let pa = a.probabilities(rule);
        let pb = b.probabilities(rule);
        let max = pa
            .iter()
            .zip(&pb)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(max < 1e-4, "{rule}: max |Δp| {max}");
    }
}

#[test]
fn order_matters_with_the_belief_clamp() {
    // Two stops on the same spot: one strongly occupied, one strongly free.
    let occ = constant_network(0.99);
    let free = constant_network(0.2);
    let params = FusionParams::new(
        FusionRule::Bayes,
        PriorMode::None,
        0.5,
        0.001,
        Some((0.12, 0.97)),
        85.0,
    );
    let stop = MapStop {
        x_mm: 50.0,
        y_mm: 50.0,
        theta_rad: 0.0,
        sensors: [0.0; 8],
    };
    let mut a = GlobalMap::new(100, 100, 1.0, [0.0, 0.0]);
    let mut b = a.clone();
    fuse_stop(&mut a, &occ, &params, &stop);
    fuse_stop(&mut a, &free, &params, &stop);
    fuse_stop(&mut b, &free, &params, &stop);
    fuse_stop(&mut b, &occ, &params, &stop);
    let i = 50 * 100 + 50;
    let (pa, pb) = (
        a.probabilities(FusionRule::Bayes)[i],
        b.probabilities(FusionRule::Bayes)[i],
    );
    assert!((pa - pb).abs() > 0.05, "{pa} vs {pb}");
    // Occupied-then-free saturates at 0.97 first, then drops.
    assert!(
        (pa - (0.97f32 * 0.2 / (0.97 * 0.2 + 0.03 * 0.8))).abs() < 1e-3,
        "{pa}"
    );
}

#[test]
fn discs_are_clipped_at_the_map_edges_and_exact_at_any_resolution() {
    let net = random_network(5);
    let params = FusionParams::new(FusionRule::Bayes, PriorMode::Model, 0.05, 0.001, None, 85.0);
    let corner = MapStop {
        x_mm: 0.0,
        y_mm: 0.0,
        theta_rad: 0.5,
        sensors: [100.0; 8],
    };
    let mut map = GlobalMap::new(50, 50, 2.0, [0.0, 0.0]);
    fuse_stop(&mut map, &net, &params, &corner);
    let seen = observed_mask(&map, 85.0, &[corner]);
    let touched = seen.iter().filter(|&&s| s).count();
    // A quarter disc of radius 85 mm in 2 mm cells ≈ π·42.5²/4 ≈ 1419 cells.
    assert!((1300..1550).contains(&touched), "{touched}");
    // Every touched cell equals the network evaluated at its centre in the robot frame.
    for row in 0..50 {
        for col in 0..50 {
            let i = row * 50 + col;
            let c = map.cell_center(col, row);
            let (s, co) = corner.theta_rad.sin_cos();
            let (lx, ly) = (co * c[0] + s * c[1], -s * c[0] + co * c[1]);
            if seen[i] {
                let p = net
                    .predict(&corner.sensors, lx, ly, 85.0)
                    .clamp(0.001, 0.999);
                let want = FusionRule::Bayes.j(p) - params.j_prior;
                assert!((map.sum[i] - want).abs() < 1e-4, "cell {col},{row}");
            } else {
                assert_eq!(map.sum[i], 0.0);
            }
        }
    }
    // A stop far outside the map touches nothing.
    let mut m2 = GlobalMap::new(50, 50, 2.0, [0.0, 0.0]);
    fuse_stop(
        &mut m2,
        &net,
        &params,
        &MapStop {
            x_mm: -500.0,
            ..corner
        },
    );
    assert!(m2.sum.iter().all(|&s| s == 0.0));
}

#[test]
fn split_first_layer_equals_the_plain_forward_pass() {
    let net = random_network(6);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..1000 {
        let s: [f32; 8] = std::array::from_fn(|_| rng.gen_range(0.0..1023.0));
        let (x, y) = (rng.gen_range(-85.0..85.0), rng.gen_range(-85.0..85.0));
        let pre = net.stop_pre(&s);
        let a = net.eval_cell(&pre, x, y, 85.0);
        let b = net.predict(&s, x, y, 85.0);
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}
