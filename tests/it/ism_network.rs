//! The 12-10-1 forward pass against a hand-computed case, and the backpropagation against
//! finite differences; one SGD step lowers the loss; training is deterministic.

use gridfuse::constants::{ISM_HIDDEN, ISM_INPUTS};
use gridfuse::ism::features;
use gridfuse::ism::trainer::{apply_gradient, backprop, initial_network, train, TrainConfig};
use gridfuse::ism::training_set::{self, SetConfig, TargetMode, TrainingSet};
use gridfuse::ism::Network;
use indicatif::ProgressBar;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn zero_net() -> Network {
    Network {
        w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
        b1: [0.0; ISM_HIDDEN],
        w2: [0.0; ISM_HIDDEN],
        b2: 0.0,
        reading_max: 1023.0,
    }
}

/// Two active hidden units, by hand:
/// f = features(s0 = 511.5, point (0, −85), R = 85) = [0.5, 0…0, 0.5, 0, 1, 0.25];
/// z0 = b1[0] + 2·f0 − 1·f10 = 0.5 + 1 − 1 = 0.5,   h0 = σ(0.5)  = 0.6224593312
/// z1 = b1[1] + 1·f11       = −1 + 0.25 = −0.75,    h1 = σ(−0.75) = 0.3208213008
/// out = σ(b2 + 3·h0 − 2·h1) = σ(−1 + 1.8673780 − 0.6416426) = σ(0.2257354) = 0.5561954237
#[test]
fn forward_matches_a_hand_computed_case() {
    let mut n = zero_net();
    n.w1[0][0] = 2.0;
    n.w1[0][10] = -1.0;
    n.b1[0] = 0.5;
    n.w1[1][11] = 1.0;
    n.b1[1] = -1.0;
    n.w2[0] = 3.0;
    n.w2[1] = -2.0;
    n.b2 = -1.0;
    let mut s = [0.0f32; 8];
    s[0] = 511.5;
    let f = features::features(&s, 1023.0, 0.0, -85.0, 85.0);
    let want_f = [0.5, 0., 0., 0., 0., 0., 0., 0., 0.5, 0.0, 1.0, 0.25];
    for k in 0..ISM_INPUTS {
        assert!((f[k] - want_f[k]).abs() < 1e-6, "f{k} = {}", f[k]);
    }
    let (h, out) = n.forward(&f);
    assert!((h[0] - 0.622_459_3).abs() < 1e-6, "h0 = {}", h[0]);
    assert!((h[1] - 0.320_821_3).abs() < 1e-6, "h1 = {}", h[1]);
    for (j, v) in h.iter().enumerate().skip(2) {
        assert_eq!(*v, 0.5, "h{j}: σ(0)");
    }
    assert!((out - 0.556_195_4).abs() < 1e-6, "out = {out}");
    // The shader-order path (per-stop half + per-cell half) and predict agree.
    let pre = n.stop_pre(&s);
    assert!((n.eval_cell(&pre, 0.0, -85.0, 85.0) - out).abs() < 1e-6);
    assert!((n.predict(&s, 0.0, -85.0, 85.0) - out).abs() < 1e-7);
}

fn random_net(rng: &mut ChaCha8Rng) -> Network {
    let mut n = zero_net();
    for row in n.w1.iter_mut() {
        for w in row.iter_mut() {
            *w = rng.gen_range(-2.0..2.0);
        }
    }
    for j in 0..ISM_HIDDEN {
        n.b1[j] = rng.gen_range(-1.0..1.0);
        n.w2[j] = rng.gen_range(-3.0..3.0);
    }
    n.b2 = rng.gen_range(-1.0..1.0);
    n
}

/// L = ½(O − T)² in f64, from f32 weights (an independent forward pass).
fn loss64(n: &Network, f: &[f32; ISM_INPUTS], t: f64) -> f64 {
    let s = |z: f64| 1.0 / (1.0 + (-z).exp());
    let mut out = f64::from(n.b2);
    for j in 0..ISM_HIDDEN {
        let mut z = f64::from(n.b1[j]);
        for (w, x) in n.w1[j].iter().zip(f) {
            z += f64::from(*w) * f64::from(*x);
        }
        out += f64::from(n.w2[j]) * s(z);
    }
    let o = s(out);
    0.5 * (o - t) * (o - t)
}

/// Central difference of loss64 in one weight (`get` picks it), over the step actually
/// taken in f32.
fn fd(n: &Network, f: &[f32; ISM_INPUTS], t: f64, get: impl Fn(&mut Network) -> &mut f32) -> f64 {
    let h = 1e-3f32;
    let mut a = n.clone();
    let mut b = n.clone();
    let w = *get(&mut a);
    *get(&mut a) = w + h;
    *get(&mut b) = w - h;
    let step = f64::from(*get(&mut a)) - f64::from(*get(&mut b));
    (loss64(&a, f, t) - loss64(&b, f, t)) / step
}

#[test]
fn backprop_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst = 0.0f64;
    for case in 0..20 {
        let n = random_net(&mut rng);
        let f: [f32; ISM_INPUTS] = std::array::from_fn(|_| rng.gen_range(0.0..1.0));
        let t = if case % 2 == 0 { 1.0f32 } else { 0.0 };
        let (_, g) = backprop(&n, &f, t);
        let t64 = f64::from(t);
        let mut check = |name: String, analytic: f32, numeric: f64| {
            let err = (f64::from(analytic) - numeric).abs();
            worst = worst.max(err);
            assert!(
                err <= 1e-6 + 1e-3 * numeric.abs(),
                "case {case} {name}: backprop {analytic} vs finite difference {numeric}"
            );
        };
        for j in 0..ISM_HIDDEN {
            for k in 0..ISM_INPUTS {
                let num = fd(&n, &f, t64, |m| &mut m.w1[j][k]);
                check(format!("w1[{j}][{k}]"), g.w1[j][k], num);
            }
            let num = fd(&n, &f, t64, |m| &mut m.b1[j]);
            check(format!("b1[{j}]"), g.b1[j], num);
            let num = fd(&n, &f, t64, |m| &mut m.w2[j]);
            check(format!("w2[{j}]"), g.w2[j], num);
        }
        let num = fd(&n, &f, t64, |m| &mut m.b2);
        check("b2".into(), g.b2, num);
    }
    eprintln!("worst |backprop − finite difference| = {worst:e}");
}

#[test]
fn a_small_step_against_the_gradient_lowers_the_loss() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20 {
        let mut n = random_net(&mut rng);
        let f: [f32; ISM_INPUTS] = std::array::from_fn(|_| rng.gen_range(0.0..1.0));
        let t = 1.0f32;
        let before = loss64(&n, &f, 1.0);
        let (_, g) = backprop(&n, &f, t);
        apply_gradient(&mut n, &g, 0.05);
        let after = loss64(&n, &f, 1.0);
        assert!(after < before, "loss {before} -> {after}");
    }
}

#[test]
fn initial_network_starts_at_the_prior() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = initial_network(&mut rng, 1.0, 0.08);
    assert!(n.is_finite());
    let sig = 1.0 / (1.0 + (-n.b2).exp());
    assert!((sig - 0.08).abs() < 1e-6);
    let a = 1.0 / (ISM_INPUTS as f32).sqrt();
    assert!(n.w1.iter().flatten().all(|w| w.abs() <= a));
}

fn short_set() -> TrainingSet {
    let world = training_set::default_world();
    let cfg = SetConfig {
        seed: 2,
        mode: TargetMode::Truth,
        headings: 12,
        points_per_pattern: 30,
        ..SetConfig::default()
    };
    TrainingSet::build(&world, &training_set::default_positions(), cfg)
}

#[test]
fn training_is_seeded_and_deterministic_and_learns() {
    let set = short_set();
    let cfg = TrainConfig {
        seed: 4,
        max_samples: 300_000,
        min_samples: 300_000,
        block: 1000,
        ..TrainConfig::default()
    };
    let a = train(&set, &cfg, &ProgressBar::hidden());
    let b = train(&set, &cfg, &ProgressBar::hidden());
    assert_eq!(a, b, "same seed, same result, bit for bit");
    let c = train(
        &set,
        &TrainConfig { seed: 5, ..cfg },
        &ProgressBar::hidden(),
    );
    assert_ne!(a.network, c.network, "another seed, other weights");
    assert_eq!(a.samples_trained, 300_000);
    assert_eq!(a.curve.len(), 300);
    // Better than a network that only knows its prior.
    let p0 = set.occupied_share();
    assert!(
        a.set_mse < 0.9 * p0 * (1.0 - p0),
        "set MSE {} vs prior-only {}",
        a.set_mse,
        p0 * (1.0 - p0)
    );
}

#[test]
fn training_stops_at_the_target_once_past_the_minimum() {
    let set = short_set();
    let cfg = TrainConfig {
        seed: 4,
        target_mse: 1.0, // any block reaches it
        min_samples: 5_000,
        max_samples: 100_000,
        block: 1000,
        ..TrainConfig::default()
    };
    let out = train(&set, &cfg, &ProgressBar::hidden());
    assert!(out.reached_target);
    assert_eq!(out.samples_trained, 5_000);
}
