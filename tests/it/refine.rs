//! Pose refinement: the correlative scorer's GPU kernel against its CPU twin on seeded
//! random inputs, a known rigid offset recovered on a synthetic pair of point sets (CPU
//! and GPU), a run with injected drift straightened (CPU and GPU within a stated
//! distance of each other), a log without true poses refined through the command
//! line, and bad or empty logs refused with the usual errors.

use crate::common;
use crate::gpu_support;

use common::gridfuse;
use gridfuse::pipeline::refinement::{refine_log, PathError};
use gridfuse::pipeline::PoseSource;
use gridfuse::refine::correlative::{score_grid, CandidateGrid, MatchPoint};
use gridfuse::refine::match_field::{FieldParams, MatchField};
use gridfuse::refine::scorer::ScoreJob;
use gridfuse::refine::{CpuScorer, RefineParams, Scorer};
use gridfuse::robot::pose::wrap_angle;
use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::{IrModel, Pose};
use gridfuse::runlog::RunLog;
use gridfuse::world::World;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

/// GPU and CPU scores agree within this share of the sum of the points' |weights|
/// (both sum the points in the same order; the GPU may fuse multiply-adds).
const SCORE_TOL: f32 = 1e-5;

fn random_field(rng: &mut ChaCha8Rng) -> MatchField {
    let cols = rng.gen_range(8..90);
    let rows = rng.gen_range(8..90);
    MatchField {
        origin_mm: [rng.gen_range(-200.0..200.0), rng.gen_range(-200.0..200.0)],
        cell_mm: [1.0, 2.0, 4.0, 12.0][rng.gen_range(0..4)],
        cols,
        rows,
        occ: (0..cols * rows).map(|_| rng.gen_range(0.0..1.0)).collect(),
        free: (0..cols * rows).map(|_| rng.gen_range(0.0..1.0)).collect(),
    }
}

fn random_job(rng: &mut ChaCha8Rng, fields: &[MatchField]) -> ScoreJob {
    let field = rng.gen_range(0..fields.len());
    let f = &fields[field];
    let (w, h) = (f.cols as f32 * f.cell_mm, f.rows as f32 * f.cell_mm);
    // Points on the field and some beyond its edges (they score nothing there).
    let points = (0..rng.gen_range(1..400))
        .map(|_| MatchPoint {
            x: f.origin_mm[0] + rng.gen_range(-0.2 * w..1.2 * w),
            y: f.origin_mm[1] + rng.gen_range(-0.2 * h..1.2 * h),
            a: rng.gen_range(-1.0..1.0),
            b: rng.gen_range(-1.0..1.0),
        })
        .collect();
    ScoreJob {
        field,
        points,
        grid: CandidateGrid {
            pivot_mm: [f.origin_mm[0] + 0.5 * w, f.origin_mm[1] + 0.5 * h],
            half_cells: rng.gen_range(0..14),
            half_steps_theta: rng.gen_range(0..6),
            theta_step_rad: rng.gen_range(0.001..0.05),
        },
    }
}

#[test]
fn gpu_scores_equal_the_cpu_twin_on_seeded_random_inputs() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut gpu = gridfuse::gpu::GpuScorer::new(ctx).unwrap();
    for seed in 0..4u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let fields: Vec<MatchField> = (0..rng.gen_range(1..4))
            .map(|_| random_field(&mut rng))
            .collect();
        let jobs: Vec<ScoreJob> = (0..rng.gen_range(1..9))
            .map(|_| random_job(&mut rng, &fields))
            .collect();
        let want = CpuScorer.score(&fields, &jobs).unwrap();
        let got = gpu.score(&fields, &jobs).unwrap();
        assert_eq!(want.len(), got.len());
        for (j, (w, g)) in want.iter().zip(&got).enumerate() {
            assert_eq!(w.len(), jobs[j].grid.len());
            assert_eq!(w.len(), g.len());
            let scale: f32 = jobs[j].points.iter().map(|p| p.a.abs() + p.b.abs()).sum();
            for (i, (a, b)) in w.iter().zip(g).enumerate() {
                assert!(
                    (a - b).abs() <= SCORE_TOL * scale.max(1.0),
                    "seed {seed} job {j} candidate {i}: cpu {a} gpu {b}"
                );
            }
        }
    }
}

/// The outline of a room with a box in it, sampled every `step` mm from `phase`.
fn outline(step: f32, phase: f32) -> Vec<[f32; 2]> {
    let segs: [([f32; 2], [f32; 2]); 6] = [
        ([0.0, 0.0], [300.0, 0.0]),
        ([300.0, 0.0], [300.0, 220.0]),
        ([0.0, 0.0], [0.0, 220.0]),
        ([120.0, 90.0], [180.0, 90.0]),
        ([180.0, 90.0], [180.0, 140.0]),
        ([120.0, 90.0], [120.0, 140.0]),
    ];
    let mut pts = Vec::new();
    for (a, b) in segs {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let mut t = phase;
        while t <= len {
            let u = t / len;
            pts.push([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]);
            t += step;
        }
    }
    pts
}

/// The best candidate of a grid: (dθ rad, shift mm).
fn best(scores: &[f32], grid: &CandidateGrid, cell_mm: f32) -> (f32, [f32; 2]) {
    let i = scores
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    grid.motion(i, cell_mm)
}

#[test]
fn a_known_rigid_offset_is_recovered_on_a_synthetic_pair() {
    // The field: the outline sampled every 2 mm; the moving set: sampled every 3 mm
    // from another phase, then turned by 2.5° about its centroid and shifted.
    let p = FieldParams {
        cell_mm: 1.0,
        hit_sigma_mm: 3.0,
        free_sigma_mm: 3.0,
        margin_mm: 30.0,
    };
    let field = MatchField::build(&outline(2.0, 0.0), &[], &p).unwrap();
    let moving = outline(3.0, 1.3);
    let c = moving
        .iter()
        .fold([0.0f32; 2], |s, q| [s[0] + q[0], s[1] + q[1]]);
    let c = [c[0] / moving.len() as f32, c[1] / moving.len() as f32];
    let (theta, t) = (2.5f32.to_radians(), [7.0f32, -4.0]);
    let (s, co) = theta.sin_cos();
    let points: Vec<MatchPoint> = moving
        .iter()
        .map(|q| {
            let (dx, dy) = (q[0] - c[0], q[1] - c[1]);
            MatchPoint {
                x: co * dx - s * dy + c[0] + t[0],
                y: s * dx + co * dy + c[1] + t[1],
                a: 1.0,
                b: 0.0,
            }
        })
        .collect();
    // The moved centroid is the pivot; undoing the motion is a turn of −θ about it and
    // a shift of −t.
    let grid = CandidateGrid {
        pivot_mm: [c[0] + t[0], c[1] + t[1]],
        half_cells: 12,
        half_steps_theta: 16,
        theta_step_rad: 0.25f32.to_radians(),
    };
    let cpu = score_grid(&field, &points, &grid);
    let (dth, shift) = best(&cpu, &grid, field.cell_mm);
    assert!(
        (dth + theta).abs() <= 0.26f32.to_radians(),
        "turn {}° (want {}°)",
        dth.to_degrees(),
        -theta.to_degrees()
    );
    assert!(
        (shift[0] + t[0]).abs() <= 1.0 && (shift[1] + t[1]).abs() <= 1.0,
        "shift {shift:?} (want {:?})",
        [-t[0], -t[1]]
    );
    if let Some(ctx) = gpu_support::gpu() {
        let mut gpu = gridfuse::gpu::GpuScorer::new(ctx).unwrap();
        let job = ScoreJob {
            field: 0,
            points: points.clone(),
            grid,
        };
        let g = gpu.score(std::slice::from_ref(&field), &[job]).unwrap();
        assert_eq!(best(&g[0], &grid, field.cell_mm), (dth, shift));
        let scale = points.len() as f32;
        for (a, b) in cpu.iter().zip(&g[0]) {
            assert!((a - b).abs() <= SCORE_TOL * scale);
        }
    }
}

/// The injected drift: extra turn to the left per metre travelled, degrees, and the
/// share every step is too long (about what UMBmark-corrected odometry leaves; a
/// robot drifting twice as much is only partly straightened, docs/poses.md).
const DRIFT_DEG_PER_M: f64 = 0.8;
const SCALE_ERROR: f64 = 0.005;

/// A 500-stop run of four_boxes with its odometry replaced by the true path plus a
/// drift ([`DRIFT_DEG_PER_M`], [`SCALE_ERROR`]) and seeded heading noise.
fn drifted_run() -> RunLog {
    let world = World::builtin("four_boxes").unwrap();
    let cfg = SimConfig {
        stops: 500,
        seed: 3,
        ..SimConfig::default()
    };
    let (mut log, _) = simulate(&world, &IrModel::default(), &cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let truth: Vec<Pose> = log.stops.iter().map(|s| s.true_pose.unwrap()).collect();
    let mut odo = truth[0];
    for (k, s) in log.stops.iter_mut().enumerate() {
        if k > 0 {
            let (a, b) = (truth[k - 1], truth[k]);
            let local = a.to_local([b.x, b.y]);
            let d = local[0].hypot(local[1]);
            let dtheta = wrap_angle(b.theta - a.theta)
                + d * DRIFT_DEG_PER_M.to_radians() / 1000.0
                + rng.gen_range(-0.002..0.002);
            let (l0, l1) = (
                local[0] * (1.0 + SCALE_ERROR),
                local[1] * (1.0 + SCALE_ERROR),
            );
            let p = odo.to_world([l0, l1]);
            odo = Pose::new(p[0], p[1], wrap_angle(odo.theta + dtheta));
        }
        s.odom_pose = odo;
        s.calibrated = false;
        s.correction = None;
    }
    log
}

#[test]
fn a_run_with_injected_drift_is_straightened() {
    let log = drifted_run();
    let path = std::path::Path::new("(drifted run)");
    let before = PathError::of(&log, PoseSource::Odometry).unwrap();
    let (cpu_log, r) = refine_log(&log, path, RefineParams::default(), &mut CpuScorer).unwrap();
    let after = r.refined_error.unwrap();
    assert!(before.rmse_mm > 20.0, "the drift is real: {before:?}");
    assert!(
        after.rmse_mm < 0.3 * before.rmse_mm && after.rmse_mm < 15.0,
        "{before:?} -> {after:?}"
    );
    assert!(r.report.matches_accepted > 0 && r.report.loop_closures > 0);
    // The odometric poses are kept beside the refined ones.
    for (a, b) in log.stops.iter().zip(&cpu_log.stops) {
        assert_eq!(a.odom_pose, b.odom_pose);
        assert!(b.refined_pose.is_some());
    }
    // The same run with the GPU scorer: the same matches, poses within 0.5 mm.
    if let Some(ctx) = gpu_support::gpu() {
        let mut gpu = gridfuse::gpu::GpuScorer::new(ctx).unwrap();
        let (gpu_log, g) = refine_log(&log, path, RefineParams::default(), &mut gpu).unwrap();
        assert_eq!(g.report.matches_accepted, r.report.matches_accepted);
        let d = cpu_log
            .stops
            .iter()
            .zip(&gpu_log.stops)
            .map(|(a, b)| a.refined_pose.unwrap().distance(b.refined_pose.unwrap()))
            .fold(0.0, f64::max);
        assert!(d < 0.5, "CPU and GPU refined poses {d} mm apart");
    }
}

#[test]
fn a_log_without_true_poses_is_refined_and_mapped() {
    let dir = tempfile::tempdir().unwrap();
    let mut log = drifted_run();
    log.stops.truncate(300);
    for s in &mut log.stops {
        s.true_pose = None;
    }
    log.header.world = None;
    let input = dir.path().join("robot.jsonl");
    log.save(&input).unwrap();
    let out = dir.path().join("refined.jsonl");
    let report = dir.path().join("report.json");
    let (code, stdout, stderr) = gridfuse(&[
        "refine",
        "--log",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--backend",
        "cpu",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("refined 300 stops"), "{stdout}");
    let refined = RunLog::load(&out).unwrap();
    assert_eq!(refined.stops.len(), 300);
    for (a, b) in log.stops.iter().zip(&refined.stops) {
        assert!(a.odom_pose.distance(b.odom_pose) < 1e-2);
        assert!(b.refined_pose.is_some() && b.true_pose.is_none());
    }
    let rep: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(rep["stops"], 300);
    assert!(rep["odometry_error"].is_null() && rep["refined_error"].is_null());
    // Mapped at the refined poses: from the file's refined_pose, and computed on the fly.
    for (src, name) in [(&out, "m1"), (&input, "m2")] {
        let m = dir.path().join(name);
        let (code, _, stderr) = gridfuse(&[
            "fuse",
            "--log",
            src.to_str().unwrap(),
            "--poses",
            "refined",
            "--backend",
            "cpu",
            "--out",
            m.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{stderr}");
        let metrics: Value =
            serde_json::from_str(&std::fs::read_to_string(m.join("metrics.json")).unwrap())
                .unwrap();
        assert_eq!(metrics["poses"], "refined");
        assert_eq!(metrics["refinement"].is_object(), name == "m2", "{metrics}");
    }
}

#[test]
fn bad_and_empty_logs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let empty = d("empty.jsonl");
    std::fs::write(&empty, "{\"format\": \"gridfuse-log/1\"}\n").unwrap();
    let (code, _, err) = gridfuse(&[
        "refine",
        "--log",
        empty.to_str().unwrap(),
        "--out",
        d("o.jsonl").to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("empty.jsonl") && err.contains("no stops"),
        "{err}"
    );
    assert!(!d("o.jsonl").exists());
    let bad = d("bad.jsonl");
    std::fs::write(
        &bad,
        "{\"format\": \"gridfuse-log/1\"}\n{\"stop\": 0, \"odom_pose\": [0, 0, 0], \"sensors\": [0,0,0,0,0,0,0,0], \"refined_pose\": [1, 2]}\n",
    )
    .unwrap();
    let (code, _, err) = gridfuse(&[
        "refine",
        "--log",
        bad.to_str().unwrap(),
        "--out",
        d("o.jsonl").to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("bad.jsonl:2:") && err.contains("refined_pose"),
        "{err}"
    );
    // The output may not be the input.
    let (code, _, err) = gridfuse(&[
        "refine",
        "--log",
        bad.to_str().unwrap(),
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("--out"), "{err}");
    // fuse --poses refined on an empty log: the usual refusal.
    let (code, _, err) = gridfuse(&[
        "fuse",
        "--log",
        empty.to_str().unwrap(),
        "--poses",
        "refined",
        "--out",
        d("m").to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("no stops"), "{err}");
    // A log of one stop refines to itself.
    let one = d("one.jsonl");
    std::fs::write(
        &one,
        "{\"format\": \"gridfuse-log/1\"}\n{\"stop\": 0, \"odom_pose\": [10, 20, 30], \"sensors\": [0,0,0,0,0,0,0,0]}\n",
    )
    .unwrap();
    let (code, _, err) = gridfuse(&[
        "refine",
        "--log",
        one.to_str().unwrap(),
        "--out",
        d("one.ref.jsonl").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let r = RunLog::load(&d("one.ref.jsonl")).unwrap();
    assert!(
        r.stops[0]
            .refined_pose
            .unwrap()
            .distance(r.stops[0].odom_pose)
            < 1e-9
    );
}
