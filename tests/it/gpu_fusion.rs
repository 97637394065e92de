//! The GPU mapper (shaders/fuse.wgsl) against the CPU reference
//! (`fusion::cpu_mapper::fuse_stops`): whole maps for every rule, both priors, with
//! and without the belief clamp; odd map sizes; one stop; zero stops; batching.
//!
//! Until the simulator lands, stops are seeded random poses over the map (corners,
//! edge midpoints and points beyond the edges included) with random readings, and
//! the networks are seeded random with N(0, 2²) weights.

use crate::gpu_support;

use gridfuse::constants::{FUSION_EPS, ISM_RADIUS_MM};
use gridfuse::fusion::cpu_mapper::{fuse_stops, observed_mask};
use gridfuse::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use gridfuse::gpu::{GpuContext, GpuMapper};
use gridfuse::ism::Network;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The model prior p0 used with `PriorMode::Model` (a trained network's is 0.04–0.07).
const P0: f32 = 0.05;
/// The belief clamp of the tests, OctoMap's [0.12, 0.97].
const CLAMP: (f32, f32) = (0.12, 0.97);

struct Diff {
    /// max |ΔS| / (1 + |S|) over observed cells (J-sums do not saturate like p).
    sum_rel: f32,
    max: f32,
    mean: f32,
    agree: f64,
    observed: usize,
}

/// |Δp| over the cells some stop observed, and the share of them on which both maps
/// make the same occupied (p > 0.5) / not-occupied decision.
fn diff(cpu: &GlobalMap, gpu: &GlobalMap, rule: FusionRule, r: f32, stops: &[MapStop]) -> Diff {
    let seen = observed_mask(cpu, r, stops);
    let (pc, pg) = (cpu.probabilities(rule), gpu.probabilities(rule));
    let (mut max, mut sum, mut same, mut n) = (0.0f32, 0.0f64, 0usize, 0usize);
    let mut sum_rel = 0.0f32;
    for i in 0..seen.len() {
        if !seen[i] {
            assert_eq!(cpu.sum[i], gpu.sum[i], "unobserved cell {i} changed");
            continue;
        }
        let d = (pc[i] - pg[i]).abs();
        assert!(!d.is_nan(), "cell {i}: CPU p {} GPU p {}", pc[i], pg[i]);
        max = max.max(d);
        sum += f64::from(d);
        sum_rel = sum_rel.max((cpu.sum[i] - gpu.sum[i]).abs() / (1.0 + cpu.sum[i].abs()));
        same += usize::from((pc[i] > 0.5) == (pg[i] > 0.5));
        n += 1;
    }
    Diff {
        sum_rel,
        max,
        mean: if n > 0 { (sum / n as f64) as f32 } else { 0.0 },
        agree: if n > 0 { same as f64 / n as f64 } else { 1.0 },
        observed: n,
    }
}

fn assert_close(what: &str, d: &Diff) {
    eprintln!(
        "{what}: observed {} max|Δp| {:.2e} mean|Δp| {:.2e} agree {:.6} max|ΔS|/(1+|S|) {:.2e}",
        d.observed, d.max, d.mean, d.agree, d.sum_rel
    );
    assert!(d.max <= 1e-3, "{what}: max |Δp| = {} > 1e-3", d.max);
    // J-sums do not saturate like p: a looser check that still catches a wrong update.
    assert!(
        d.sum_rel <= 1e-3,
        "{what}: max |ΔS|/(1+|S|) = {} > 1e-3",
        d.sum_rel
    );
    assert!(d.mean <= 1e-5, "{what}: mean |Δp| = {} > 1e-5", d.mean);
    assert!(
        d.agree >= 0.9999,
        "{what}: decisions agree on {} < 99.99%",
        d.agree
    );
}

fn params(rule: FusionRule, prior: PriorMode, clamp: bool) -> FusionParams {
    FusionParams::new(
        rule,
        prior,
        P0,
        FUSION_EPS,
        clamp.then_some(CLAMP),
        ISM_RADIUS_MM,
    )
}

/// Fuses `stops` into copies of `start` on both paths and compares.
fn check(
    what: &str,
    mapper: &mut GpuMapper,
    start: &GlobalMap,
    net: &Network,
    p: &FusionParams,
    stops: &[MapStop],
) {
    let mut cpu = start.clone();
    fuse_stops(&mut cpu, net, p, stops);
    let mut gpu = start.clone();
    let stats = mapper.fuse(&mut gpu, net, p, stops).expect("GPU fusion");
    let seen = observed_mask(&cpu, p.radius_mm, stops);
    assert!(stats.cell_updates >= seen.iter().filter(|&&s| s).count() as u64);
    assert_close(what, &diff(&cpu, &gpu, p.rule, p.radius_mm, stops));
}

fn mapper(ctx: &GpuContext) -> GpuMapper {
    GpuMapper::new(ctx).expect("fusion pipeline")
}

/// The paper's workload: 1000 stops on 800 × 800 cells of 1 mm, for every rule and
/// prior, without the belief clamp.
#[test]
fn whole_maps_every_rule_and_prior() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let net = gpu_support::random_network(&mut rng);
    let stops = gpu_support::random_stops(&mut rng, 1000, 800.0, 800.0, 100.0);
    let start = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    for rule in FusionRule::all(2.0) {
        for prior in [PriorMode::Model, PriorMode::None] {
            let p = params(rule, prior, false);
            check(
                &format!("{rule} prior {prior:?}"),
                &mut m,
                &start,
                &net,
                &p,
                &stops,
            );
        }
    }
}

/// The same with the belief clamp, where the order of the stops matters per cell.
#[test]
fn whole_maps_every_rule_and_prior_with_belief_clamp() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(2025);
    let net = gpu_support::random_network(&mut rng);
    let stops = gpu_support::random_stops(&mut rng, 1000, 800.0, 800.0, 100.0);
    let start = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    for rule in FusionRule::all(2.0) {
        for prior in [PriorMode::Model, PriorMode::None] {
            let p = params(rule, prior, true);
            check(
                &format!("{rule} prior {prior:?} clamped"),
                &mut m,
                &start,
                &net,
                &p,
                &stops,
            );
        }
    }
}

/// With the belief clamp, the GPU follows log order: reversing the stops changes the
/// map on both paths, and the GPU still equals the CPU.
#[test]
fn belief_clamp_follows_log_order() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let net = gpu_support::random_network(&mut rng);
    // Many stops on a small map: every cell sees dozens, the clamp bites often.
    let stops = gpu_support::random_stops(&mut rng, 300, 200.0, 200.0, 0.0);
    let start = GlobalMap::new(200, 200, 1.0, [0.0, 0.0]);
    let p = params(FusionRule::Bayes, PriorMode::None, true);
    let mut rev = stops.clone();
    rev.reverse();
    let mut fwd_gpu = start.clone();
    m.fuse(&mut fwd_gpu, &net, &p, &stops).expect("GPU fusion");
    let mut rev_gpu = start.clone();
    m.fuse(&mut rev_gpu, &net, &p, &rev).expect("GPU fusion");
    let changed = fwd_gpu
        .sum
        .iter()
        .zip(&rev_gpu.sum)
        .filter(|(a, b)| (*a - *b).abs() > 1e-3)
        .count();
    assert!(
        changed > 1000,
        "order should matter with the clamp ({changed} cells differ)"
    );
    check("clamped, forward", &mut m, &start, &net, &p, &stops);
    check("clamped, reversed", &mut m, &start, &net, &p, &rev);
}

/// Splitting the stops into several submits changes nothing, clamp included.
#[test]
fn many_small_batches_equal_one() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let net = gpu_support::random_network(&mut rng);
    let stops = gpu_support::random_stops(&mut rng, 120, 300.0, 250.0, 20.0);
    let start = GlobalMap::new(300, 250, 1.0, [0.0, 0.0]);
    let p = params(FusionRule::PimTan, PriorMode::Model, true);
    let mut one = mapper(ctx);
    let mut a = start.clone();
    let sa = one.fuse(&mut a, &net, &p, &stops).expect("GPU fusion");
    let mut many = mapper(ctx);
    many.steps_per_submit = 7;
    let mut b = start.clone();
    let sb = many.fuse(&mut b, &net, &p, &stops).expect("GPU fusion");
    assert_eq!(sa.submits, 1);
    assert_eq!(sb.submits, 120usize.div_ceil(7) as u32);
    assert_eq!(sa.cell_updates, sb.cell_updates);
    assert_eq!(a.sum, b.sum, "batching must not change a single bit");
}

/// A map whose size is not a multiple of the tile, with non-unit cells and an
/// offset origin; stops at and beyond its edges and corners.
#[test]
fn odd_map_size_cell_and_origin() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let net = gpu_support::random_network(&mut rng);
    for (cols, rows, cell, origin) in [
        (203usize, 157usize, 2.5f32, [-120.0f32, 37.5f32]),
        (17, 33, 1.0, [0.0, 0.0]),
        (801, 799, 1.0, [0.0, 0.0]),
        (1, 1, 0.7, [3.0, 3.0]),
    ] {
        let (w, h) = (cols as f32 * cell, rows as f32 * cell);
        let mut stops = gpu_support::random_stops(&mut rng, 200, w, h, 60.0);
        for s in &mut stops {
            s.x_mm += origin[0];
            s.y_mm += origin[1];
        }
        let start = GlobalMap::new(cols, rows, cell, origin);
        for rule in [FusionRule::Bayes, FusionRule::PimPower { k: 0.5 }] {
            let p = params(rule, PriorMode::Model, false);
            check(
                &format!("{cols}x{rows} cell {cell} {rule}"),
                &mut m,
                &start,
                &net,
                &p,
                &stops,
            );
        }
    }
}

/// One stop: its disc, and nothing else, changes — as on the CPU.
#[test]
fn one_stop() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let net = gpu_support::random_network(&mut rng);
    let start = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    for (x, y) in [
        (400.0f32, 400.0f32),
        (0.0, 0.0),
        (800.0, 800.0),
        (400.5, 0.25),
    ] {
        let stops = [MapStop {
            x_mm: x,
            y_mm: y,
            theta_rad: 0.7,
            sensors: [12.0, 0.0, 0.0, 600.0, 1023.0, 3.5, 0.0, 80.0],
        }];
        for rule in FusionRule::all(2.0) {
            let p = params(rule, PriorMode::Model, false);
            check(
                &format!("one stop at ({x}, {y}) {rule}"),
                &mut m,
                &start,
                &net,
                &p,
                &stops,
            );
        }
    }
}

/// Zero stops: the map comes back bit for bit, also when it is not empty; and a GPU
/// fusion on top of a CPU-made map continues it like the CPU.
#[test]
fn zero_stops_and_continuing_a_map() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let net = gpu_support::random_network(&mut rng);
    let stops = gpu_support::random_stops(&mut rng, 200, 400.0, 300.0, 0.0);
    let p = params(FusionRule::PimOdds, PriorMode::Model, false);
    let mut start = GlobalMap::new(400, 300, 1.0, [0.0, 0.0]);
    fuse_stops(&mut start, &net, &p, &stops[..100]);
    let mut same = start.clone();
    let stats = m
        .fuse(&mut same, &net, &p, &[])
        .expect("GPU fusion of nothing");
    assert_eq!(stats.cell_updates, 0);
    assert_eq!(
        same.sum, start.sum,
        "zero stops must leave the map as it was"
    );
    check(
        "continuing a CPU map",
        &mut m,
        &start,
        &net,
        &p,
        &stops[100..],
    );
}

/// Inputs the GPU cannot reproduce the CPU on are refused with an error.
#[test]
fn non_finite_stop_is_refused() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut m = mapper(ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let net = gpu_support::random_network(&mut rng);
    let mut map = GlobalMap::new(50, 50, 1.0, [0.0, 0.0]);
    let p = params(FusionRule::Bayes, PriorMode::Model, false);
    let bad = [MapStop {
        x_mm: f32::NAN,
        y_mm: 1.0,
        theta_rad: 0.0,
        sensors: [0.0; 8],
    }];
    let e = m
        .fuse(&mut map, &net, &p, &bad)
        .expect_err("NaN pose refused");
    assert!(e.to_string().contains("stop 0"), "{e}");
}
