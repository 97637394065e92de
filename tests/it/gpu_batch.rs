//! The GPU mapper's batches against the CPU reference: many map groups (runs) of
//! several variants each (every rule, both priors, belief clamps) fused from one
//! network evaluation per (cell, stop), stop k of every group in one dispatch;
//! batches split by the memory bound; groups of different grids and lengths.

use crate::common;
use crate::gpu_support;

use gridfuse::constants::{FUSION_EPS, ISM_RADIUS_MM};
use gridfuse::fusion::cpu_mapper::{fuse_stops, fuse_stops_multi_par, observed_mask};
use gridfuse::fusion::{FuseGroup, FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use gridfuse::gpu::GpuMapper;
use gridfuse::ism::{Model, Network};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const P0: f32 = 0.05;

/// The five maps of `map --fusion all`, the first `clamped` of them with OctoMap's
/// belief clamp.
fn variants(clamped: usize) -> Vec<FusionParams> {
    let mut v: Vec<(FusionRule, PriorMode)> = FusionRule::all(2.0)
        .into_iter()
        .map(|r| (r, PriorMode::Model))
        .collect();
    v.push((FusionRule::Bayes, PriorMode::None));
    v.into_iter()
        .enumerate()
        .map(|(i, (r, p))| {
            FusionParams::new(
                r,
                p,
                P0,
                FUSION_EPS,
                (i < clamped).then_some((0.12, 0.97)),
                ISM_RADIUS_MM,
            )
        })
        .collect()
}

/// One run: its stops, grid and the variants' params.
struct Run {
    stops: Vec<MapStop>,
    grid: GlobalMap,
    params: Vec<FusionParams>,
}

fn runs(rng: &mut ChaCha8Rng) -> Vec<Run> {
    let mut out = Vec::new();
    // Runs of different lengths (an empty one, one stop) on two grids; the clamp on
    // some variants: three classes of groups, so several batches.
    for (i, n) in [300usize, 0, 1, 250, 300, 120].into_iter().enumerate() {
        let (grid, clamped) = if i % 3 == 2 {
            (GlobalMap::new(203, 157, 2.5, [-120.0, 37.5]), 0)
        } else {
            (
                GlobalMap::new(300, 250, 1.0, [0.0, 0.0]),
                if i == 4 { 5 } else { 2 },
            )
        };
        let (w, h) = (
            grid.cols as f32 * grid.cell_mm,
            grid.rows as f32 * grid.cell_mm,
        );
        let mut stops = gpu_support::random_stops(rng, n, w, h, 40.0);
        for s in &mut stops {
            s.x_mm += grid.origin_mm[0];
            s.y_mm += grid.origin_mm[1];
        }
        out.push(Run {
            stops,
            grid,
            params: variants(clamped),
        });
    }
    out
}

fn fuse_all(
    mapper: &mut GpuMapper,
    net: &Network,
    runs: &[Run],
) -> (Vec<Vec<GlobalMap>>, gridfuse::gpu::FuseStats) {
    let mut maps: Vec<Vec<GlobalMap>> = runs
        .iter()
        .map(|r| vec![r.grid.clone(); r.params.len()])
        .collect();
    let mut groups: Vec<FuseGroup> = maps
        .iter_mut()
        .zip(runs)
        .map(|(m, r)| FuseGroup {
            maps: m,
            params: &r.params,
            stops: &r.stops,
        })
        .collect();
    let stats = mapper.fuse_groups(net, &mut groups).expect("GPU fusion");
    (maps, stats)
}

/// max |Δp|, mean |Δp| over observed cells, the decisions' agreement; unobserved
/// cells must be untouched.
fn compare(
    cpu: &GlobalMap,
    gpu: &GlobalMap,
    rule: FusionRule,
    stops: &[MapStop],
) -> (f32, f64, f64) {
    let seen = observed_mask(cpu, ISM_RADIUS_MM, stops);
    let (pc, pg) = (cpu.probabilities(rule), gpu.probabilities(rule));
    let (mut max, mut sum, mut same, mut n) = (0.0f32, 0.0f64, 0usize, 0usize);
    for i in 0..seen.len() {
        if !seen[i] {
            assert_eq!(cpu.sum[i], gpu.sum[i], "unobserved cell {i} changed");
            continue;
        }
        let d = (pc[i] - pg[i]).abs();
        assert!(!d.is_nan());
        max = max.max(d);
        sum += f64::from(d);
        same += usize::from((pc[i] > 0.5) == (pg[i] > 0.5));
        n += 1;
    }
    if n == 0 {
        return (0.0, 0.0, 1.0);
    }
    let n = n as f64;
    (max, sum / n, same as f64 / n)
}

#[test]
fn batched_groups_equal_the_cpu_reference() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let net = gpu_support::random_network(&mut rng);
    let runs = runs(&mut rng);
    let mut mapper = GpuMapper::new(ctx).unwrap();
    let (maps, stats) = fuse_all(&mut mapper, &net, &runs);
    // Three classes of groups (grid × variants' clamps): three batches; one dispatch
    // per stop index of each batch, not per map.
    assert_eq!(stats.batches, 3, "{stats:?}");
    assert!(stats.dispatches <= 300 + 250 + 300, "{stats:?}");
    let n_maps: usize = runs.iter().map(|r| r.params.len()).sum();
    assert_eq!(
        stats.cell_updates,
        stats.network_evals * 5,
        "{stats:?} ({n_maps} maps)"
    );
    for (ri, (run, got)) in runs.iter().zip(&maps).enumerate() {
        for (p, g) in run.params.iter().zip(got) {
            let mut cpu = run.grid.clone();
            fuse_stops(&mut cpu, &net, p, &run.stops);
            let (max, mean, agree) = compare(&cpu, g, p.rule, &run.stops);
            let what = format!(
                "run {ri} ({} stops) {} prior {:?} clamp {}",
                run.stops.len(),
                p.rule,
                p.j_prior != 0.0,
                p.clamp_sum.is_some()
            );
            eprintln!("{what}: max |Δp| {max:.2e} mean {mean:.2e} agree {agree:.6}");
            assert!(max <= 1e-3, "{what}: max |Δp| {max}");
            assert!(mean <= 1e-5, "{what}: mean |Δp| {mean}");
            assert!(agree >= 0.9999, "{what}: decisions agree on {agree}");
        }
    }
}

#[test]
fn split_batches_and_submits_change_nothing() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let net = gpu_support::random_network(&mut rng);
    let runs = runs(&mut rng);
    let mut one = GpuMapper::new(ctx).unwrap();
    let (a, sa) = fuse_all(&mut one, &net, &runs);
    // A bound that fits one group's maps (5 × 300 × 250 × 4 bytes) per batch.
    let mut split = GpuMapper::new(ctx).unwrap();
    split.max_gpu_bytes = 2 * 5 * 300 * 250 * 4 + 4096;
    split.steps_per_submit = 37;
    let (b, sb) = fuse_all(&mut split, &net, &runs);
    assert!(sb.batches > sa.batches, "{sa:?} vs {sb:?}");
    assert!(sb.submits > sa.submits, "{sa:?} vs {sb:?}");
    assert_eq!(sa.cell_updates, sb.cell_updates);
    for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
        assert!(
            x.sum == y.sum,
            "splitting a batch must not change a single bit"
        );
    }
}

#[test]
fn one_network_evaluation_for_many_rules_equals_each_rule_alone() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let net = gpu_support::random_network(&mut rng);
    let grid = GlobalMap::new(240, 200, 1.0, [0.0, 0.0]);
    let stops = gpu_support::random_stops(&mut rng, 200, 240.0, 200.0, 30.0);
    let params = variants(5);
    let mut mapper = GpuMapper::new(ctx).unwrap();
    let mut shared = vec![grid.clone(); params.len()];
    let st = mapper
        .fuse_groups(
            &net,
            &mut [FuseGroup {
                maps: &mut shared,
                params: &params,
                stops: &stops,
            }],
        )
        .unwrap();
    assert_eq!(st.cell_updates, st.network_evals * params.len() as u64);
    for (p, m) in params.iter().zip(&shared) {
        let mut alone = grid.clone();
        mapper.fuse(&mut alone, &net, p, &stops).unwrap();
        let max = alone
            .sum
            .iter()
            .zip(&m.sum)
            .map(|(a, b)| (a - b).abs() / (1.0 + a.abs()))
            .fold(0.0f32, f32::max);
        eprintln!("{}: max |ΔS|/(1+|S|) shared vs alone {max:.2e}", p.rule);
        assert!(max <= 1e-6, "{}: {max}", p.rule);
    }
}

#[test]
fn a_group_beyond_the_memory_bound_is_refused() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(34);
    let net = gpu_support::random_network(&mut rng);
    let stops = gpu_support::random_stops(&mut rng, 5, 800.0, 800.0, 0.0);
    let mut mapper = GpuMapper::new(ctx).unwrap();
    mapper.max_gpu_bytes = 1 << 20;
    let mut map = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    let p = variants(0)[0];
    let e = mapper
        .fuse(&mut map, &net, &p, &stops)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--max-gpu-mb"), "{e}");
}

/// The real workload: four_boxes' 1000-stop run with the shipped model, the five
/// maps of `map --fusion all` with the belief clamp (order matters) from one network
/// evaluation per (cell, stop), in a batch beside the same run reversed.
/// (tests/gpu_four_boxes.rs covers each rule alone, with and without the clamp.)
#[test]
fn four_boxes_fusion_all_in_a_batch_equals_the_cpu() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let model = Model::default_model();
    let (_, log) = common::default_four_boxes_run();
    let stops: Vec<MapStop> = log
        .stops
        .iter()
        .filter(|s| s.sensors.iter().all(|&v| v < 1023.0))
        .map(|s| MapStop {
            x_mm: s.odom_pose.x as f32,
            y_mm: s.odom_pose.y as f32,
            theta_rad: s.odom_pose.theta as f32,
            sensors: s.sensors,
        })
        .collect();
    let reversed: Vec<MapStop> = stops.iter().rev().copied().collect();
    let grid = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    let mut mapper = GpuMapper::new(ctx).unwrap();
    for clamp in [Some((0.12, 0.97))] {
        let mut v: Vec<(FusionRule, PriorMode)> = FusionRule::all(2.0)
            .into_iter()
            .map(|r| (r, PriorMode::Model))
            .collect();
        v.push((FusionRule::Bayes, PriorMode::None));
        let params: Vec<FusionParams> = v
            .into_iter()
            .map(|(r, p)| FusionParams::new(r, p, model.prior, FUSION_EPS, clamp, model.radius_mm))
            .collect();
        let mut a = vec![grid.clone(); params.len()];
        let mut b = vec![grid.clone(); params.len()];
        mapper
            .fuse_groups(
                &model.network,
                &mut [
                    FuseGroup {
                        maps: &mut a,
                        params: &params,
                        stops: &stops,
                    },
                    FuseGroup {
                        maps: &mut b,
                        params: &params,
                        stops: &reversed,
                    },
                ],
            )
            .unwrap();
        for (run, got) in [(&stops, &a), (&reversed, &b)] {
            let mut cpu = vec![grid.clone(); params.len()];
            fuse_stops_multi_par(&mut cpu, &model.network, &params, run);
            for ((p, c), g) in params.iter().zip(&cpu).zip(got) {
                let (max, mean, agree) = compare(c, g, p.rule, run);
                let what = format!(
                    "four_boxes {} prior {} clamp {clamp:?}",
                    p.rule,
                    p.j_prior != 0.0
                );
                eprintln!("{what}: max |Δp| {max:.2e} mean {mean:.2e} agree {agree:.6}");
                assert!(max <= 1e-3, "{what}: max |Δp| {max}");
                assert!(mean <= 1e-5, "{what}: mean |Δp| {mean}");
                assert!(agree >= 0.9999, "{what}: decisions agree on {agree}");
            }
        }
    }
}

/// `gridfuse batch` on the GPU with a memory bound that one variant's map exceeds:
/// with `--backend auto` that variant is made on the CPU and every job succeeds; with
/// `--backend gpu` only that variant fails, not the jobs fused beside it.
#[test]
fn a_map_too_large_for_the_gpu_fails_or_falls_back_alone() {
    if gpu_support::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // --max-gpu-mb 1: maps may take 0.5 MiB, so 200x200 (156 KiB) fits and 500x500
    // (977 KiB) does not.
    let job = |id: &str, seed: u64| {
        format!(
            "{{\"id\": \"{id}\", \"world\": \"builtin:four_boxes\", \"seed\": {seed}, \"stops\": 30, \
             \"nominal_odometry\": true, \"variants\": [{{\"cell_mm\": 4, \"label\": \"small\"}}, \
             {{\"cell_mm\": 1.6, \"label\": \"big\"}}]}}\n"
        )
    };
    std::fs::write(d.join("m.jsonl"), job("a", 1) + &job("b", 2)).unwrap();
    let run = |backend: &str, out: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_gridfuse"))
            .current_dir(d)
            .env("NODEVICE_SELECT", "1")
            .args([
                "batch",
                "--manifest",
                "m.jsonl",
                "--out",
                out,
                "--backend",
                backend,
                "--max-gpu-mb",
                "1",
                "--quiet",
            ])
            .output()
            .unwrap()
    };
    let o = run("auto", "auto");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = |path: &str| -> Vec<serde_json::Value> {
        std::fs::read_to_string(d.join(path))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let auto = rows("auto/summary.jsonl");
    assert_eq!(auto.len(), 4);
    for j in &auto {
        assert_eq!(j["status"], "ok", "{j}");
        let on_cpu = j["backend"].as_str().unwrap().starts_with("cpu");
        assert_eq!(on_cpu, j["variant"] == "big", "{j}");
    }
    let o = run("gpu", "gpu");
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let gpu = rows("gpu/summary.jsonl");
    assert_eq!(gpu.len(), 4);
    for j in &gpu {
        let want = if j["variant"] == "big" {
            "failed"
        } else {
            "ok"
        };
        assert_eq!(j["status"], want, "{j}");
        if want == "failed" {
            assert!(j["error"].as_str().unwrap().contains("--max-gpu-mb"), "{j}");
        }
    }
    // The small maps are the same either way.
    assert_eq!(
        std::fs::read(d.join("auto/a/small/map.npy")).unwrap(),
        std::fs::read(d.join("gpu/a/small/map.npy")).unwrap()
    );
}

/// Requests that vary the input clamp, the prior and the belief clamp's bounds reuse
/// one compiled pipeline per (network, rules, clamps on); each map still equals the
/// CPU reference's.
#[test]
fn varied_clamps_and_priors_compile_one_pipeline_per_shape() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let net = gpu_support::random_network(&mut rng);
    let stops = gpu_support::random_stops(&mut rng, 60, 240.0, 200.0, 30.0);
    let grid = GlobalMap::new(240, 200, 1.0, [0.0, 0.0]);
    let mut mapper = GpuMapper::new(ctx).unwrap();
    // 20 requests: ε, prior and the clamp's bounds differ in each; rule Bayes, clamp on.
    let requests: Vec<FusionParams> = (0..20)
        .map(|i| {
            let lo = 0.05 + 0.01 * i as f32;
            FusionParams::new(
                FusionRule::Bayes,
                if i % 2 == 0 {
                    PriorMode::Model
                } else {
                    PriorMode::None
                },
                P0,
                FUSION_EPS * (1.0 + i as f32),
                Some((lo, 0.99 - 0.005 * i as f32)),
                ISM_RADIUS_MM,
            )
        })
        .collect();
    for p in &requests {
        let mut g = grid.clone();
        mapper.fuse(&mut g, &net, p, &stops).unwrap();
        let mut cpu = grid.clone();
        fuse_stops(&mut cpu, &net, p, &stops);
        let (max, mean, agree) = compare(&cpu, &g, p.rule, &stops);
        assert!(
            max <= 1e-3 && mean <= 1e-5 && agree >= 0.9999,
            "{p:?}: {max} {mean} {agree}"
        );
    }
    assert_eq!(mapper.pipelines_compiled, 1, "one shape, compiled once");
    // Other rules are other shapes, each compiled once however often it is used.
    for _ in 0..3 {
        for rule in [FusionRule::PimTan, FusionRule::PimOdds] {
            let p = FusionParams::new(rule, PriorMode::Model, P0, FUSION_EPS, None, ISM_RADIUS_MM);
            let mut g = grid.clone();
            mapper.fuse(&mut g, &net, &p, &stops).unwrap();
        }
    }
    assert_eq!(mapper.pipelines_compiled, 3);
}
