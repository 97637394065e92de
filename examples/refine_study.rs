//! Development study of pose refinement: simulate runs without manual correction,
//! refine, and compare path error and map quality with odometry, refined and true poses.
//!
//! `cargo run --release --example refine_study -- [--world W] [--seeds 1-5] [--gen KIND]`

use gridfuse::fusion::{FusionRule, PriorMode};
use gridfuse::ism::{Model, SensorModel};
use gridfuse::pipeline::stop_selection::select_stops;
use gridfuse::pipeline::{Backend, MapJob, MapOptions, PoseSource, RepeatPolicy, SaturationPolicy};
use gridfuse::refine::{CpuScorer, PoseRefiner, RefineParams};
use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::{IrModel, Pose};
use gridfuse::runlog::RunLog;
use gridfuse::world::World;

fn path_error(est: &[Pose], truth: &[Pose]) -> (f64, f64) {
    let n = est.len() as f64;
    let se: f64 = est
        .iter()
        .zip(truth)
        .map(|(a, b)| a.distance(*b).powi(2))
        .sum();
    let he: f64 = est
        .iter()
        .zip(truth)
        .map(|(a, b)| a.heading_error(*b).to_degrees())
        .sum();
    ((se / n).sqrt(), he / n)
}

/// Best rigid fit of est onto truth: (rotation deg, translation mm, residual rms mm).
fn rigid_fit(est: &[Pose], truth: &[Pose]) -> (f64, f64, f64) {
    let n = est.len() as f64;
    let (mut ex, mut ey, mut tx, mut ty) = (0.0, 0.0, 0.0, 0.0);
    for (a, b) in est.iter().zip(truth) {
        ex += a.x / n;
        ey += a.y / n;
        tx += b.x / n;
        ty += b.y / n;
    }
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (a, b) in est.iter().zip(truth) {
        let (ax, ay, bx, by) = (a.x - ex, a.y - ey, b.x - tx, b.y - ty);
        sxx += ax * bx + ay * by;
        sxy += ax * by - ay * bx;
    }
    let th = sxy.atan2(sxx);
    let (s, c) = th.sin_cos();
    let mut r = 0.0;
    for (a, b) in est.iter().zip(truth) {
        let (ax, ay) = (a.x - ex, a.y - ey);
        let px = c * ax - s * ay + tx;
        let py = s * ax + c * ay + ty;
        r += (px - b.x).powi(2) + (py - b.y).powi(2);
    }
    let t = (tx - (c * ex - s * ey)).hypot(ty - (s * ex + c * ey));
    (th.to_degrees(), t, (r / n).sqrt())
}

fn iou(world: &World, log: &RunLog, model: &SensorModel, poses: PoseSource) -> f64 {
    let cols = (world.size_mm[0]).ceil() as usize;
    let rows = (world.size_mm[1]).ceil() as usize;
    let options = MapOptions {
        variants: vec![(FusionRule::Bayes, PriorMode::Model)],
        eps: 0.001,
        clamp_belief: None,
        saturation: SaturationPolicy::Skip,
        poses,
        repeats: RepeatPolicy::default(),
        cell_mm: 1.0,
        cols,
        rows,
        origin_mm: [0.0, 0.0],
    };
    let sel = select_stops(log, &options.stop_policy(), std::path::Path::new("x")).unwrap();
    let job = MapJob {
        model,
        options,
        world: Some(world),
    };
    let mut b = Backend::Cpu;
    let r = job.run(&sel.stops, &mut b).unwrap();
    r[0].metrics
        .as_ref()
        .and_then(|m| m.iou_occupied)
        .unwrap_or(f64::NAN)
}

fn trial_stats(trials: &[gridfuse::refine::refiner::MatchTrial], truth: &[Pose]) {
    use gridfuse::refine::se2::{between, inverse3};
    for pass in 0..3 {
        let ts: Vec<_> = trials.iter().filter(|t| t.pass == pass).collect();
        if ts.is_empty() {
            continue;
        }
        let mut acc_err = Vec::new();
        let mut chi = Vec::new();
        let mut t0_acc = Vec::new();
        let (mut border, mut score, mut big) = (0, 0, 0);
        let mut refused_t0 = Vec::new();
        for t in &ts {
            let zt = between(truth[t.anchor_i], truth[t.anchor_j]);
            let e0 = (t.t0.x - zt.x).hypot(t.t0.y - zt.y);
            match t.accepted {
                Some((z, cov)) => {
                    let (s, c) = z.theta.sin_cos();
                    let (dx, dy) = (zt.x - z.x, zt.y - z.y);
                    let e = [
                        c * dx + s * dy,
                        -s * dx + c * dy,
                        gridfuse::robot::pose::wrap_angle(zt.theta - z.theta),
                    ];
                    let info = inverse3(&cov).unwrap();
                    let q: f64 = (0..3)
                        .map(|r| e[r] * (0..3).map(|k| info[r][k] * e[k]).sum::<f64>())
                        .sum();
                    let err = dx.hypot(dy);
                    if err > 10.0 {
                        big += 1;
                    }
                    acc_err.push(err);
                    chi.push(q);
                    t0_acc.push(e0);
                }
                None => {
                    if t.refused == Some("border") {
                        border += 1
                    } else {
                        score += 1
                    }
                    refused_t0.push(e0);
                }
            }
        }
        let med = |v: &mut Vec<f64>| {
            if v.is_empty() {
                return f64::NAN;
            }
            v.sort_by(|a, b| a.partial_cmp(b).unwrap());
            v[v.len() / 2]
        };
        let mean = |v: &Vec<f64>| v.iter().sum::<f64>() / v.len().max(1) as f64;
        println!("  pass {pass}: tried {} accepted {} (err median {:.1} mean {:.1} mm, >10mm {big}; chi2 median {:.1} mean {:.1}; t0 err median {:.1}); refused border {border} score {score} (t0 err median {:.1})",
            ts.len(), acc_err.len(), med(&mut acc_err.clone()), mean(&acc_err), med(&mut chi.clone()), mean(&chi), med(&mut t0_acc), med(&mut refused_t0));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .map(|i| args[i + 1].clone())
    };
    let seeds: Vec<u64> = match get("--seeds") {
        Some(s) => {
            let (a, b) = s.split_once('-').unwrap();
            (a.parse().unwrap()..=b.parse().unwrap()).collect()
        }
        None => (1..=5).collect(),
    };
    let recal: f64 = get("--recal").map(|s| s.parse().unwrap()).unwrap_or(0.0);
    let model = SensorModel::Learned(Model::default_model());
    let mut tot = [0.0f64; 7];
    use rayon::prelude::*;
    let results: Vec<(String, [f64; 7])> = seeds.par_iter().map(|&seed| {
        let mut o = String::new();
        macro_rules! outln { ($($t:tt)*) => {{ o.push_str(&format!($($t)*)); o.push('\n'); }} }
        let world = match get("--gen") {
            Some(kind) => {
                let cfg = gridfuse::eval::world_gen::GenConfig { seed, kind: kind.parse().unwrap(), ..Default::default() };
                gridfuse::eval::world_gen::generate(&cfg).unwrap().world
            }
            None => World::load_or_builtin(get("--world").as_deref().map(std::path::Path::new)).unwrap(),
        };
        let cfg = SimConfig {
            seed,
            recalibration: if recal > 0.0 { Some(gridfuse::odometry::RecalibrationPolicy::with_threshold_mm(recal)) } else { None },
            ..SimConfig::default()
        }
        .with_umbmark()
        .unwrap();
        let (log, _) = simulate(&world, &IrModel::default(), &cfg);
        let mut odom: Vec<Pose> = log.stops.iter().map(|s| s.odom_pose).collect();
        let truth: Vec<Pose> = log.stops.iter().map(|s| s.true_pose.unwrap()).collect();
        if let Some(k) = get("--oracle-start") {
            // Perfect odometry for the first k stops (the rest follows its own increments).
            use gridfuse::refine::se2::{between, compose};
            let k: usize = k.parse().unwrap();
            let mut fixed = odom.clone();
            for s in 0..odom.len() {
                fixed[s] = if s < k.max(1) { if k == 0 { odom[s] } else { truth[s] } } else { compose(fixed[s - 1], between(odom[s - 1], odom[s])) };
            }
            odom = fixed;
        }
        if args.iter().any(|a| a == "--oracle-calib") {
            let c = gridfuse::refine::self_calibration::HeadingCalibration::fit(&odom, &truth).unwrap();
            let before = path_error(&odom, &truth);
            odom = c.apply(&odom);
            outln!("  oracle calibration alpha {:.3}°/m beta {:.4}: odometry {:.1} mm -> {:.1} mm", c.alpha_rad_per_mm.to_degrees() * 1000.0, c.beta, before.0, path_error(&odom, &truth).0);
        }
        let mut cpu = CpuScorer;
        let mut gpu_s;
        let scorer: &mut dyn gridfuse::refine::Scorer = if args.iter().any(|a| a == "--gpu") {
            let ctx = gridfuse::gpu::GpuContext::new(false).unwrap();
            gpu_s = gridfuse::gpu::GpuScorer::new(&ctx).unwrap();
            &mut gpu_s
        } else {
            &mut cpu
        };
        let mut params = RefineParams::default();
        if let Some(v) = get("--min-score") { params.min_score = v.parse().unwrap(); }
        if let Some(v) = get("--tau") { params.temperature = v.parse().unwrap(); }
        if let Some(v) = get("--win") { params.window_stops = v.parse().unwrap(); }
        if let Some(v) = get("--pairs") { params.max_pairs = v.parse().unwrap(); }
        if let Some(v) = get("--rounds") { params.final_rounds = v.parse().unwrap(); }
        if let Some(v) = get("--overlap") { params.min_overlap = v.parse().unwrap(); }
        if let Some(v) = get("--lf") { params.points.hit_on_free = v.parse().unwrap(); }
        if let Some(v) = get("--lh") { params.points.free_on_hit = v.parse().unwrap(); }
        if let Some(v) = get("--damp") { params.align.damping = v.parse().unwrap(); }
        if let Some(v) = get("--fine-cell") { params.fine.cell_mm = v.parse().unwrap(); }
        if let Some(v) = get("--fine-half") { params.search.fine_half_cells = v.parse().unwrap(); }
        if let Some(v) = get("--max-range") { let (a, b) = v.split_once(',').unwrap(); params.search.range_mm.1 = a.parse().unwrap(); params.search.range_deg.1 = b.parse().unwrap(); }
        if let Some(v) = get("--l0") { let f: Vec<f32> = v.split(',').map(|x| x.parse().unwrap()).collect(); params.decimated.cell_mm = f[0]; params.decimated.hit_sigma_mm = f[1]; params.decimated.free_sigma_mm = f[1]; params.search.decimated_step_deg = f[2]; params.search.peaks = f[3] as usize; }
        if let Some(v) = get("--w0") { params.first_window_stops = v.parse().unwrap(); }
        if let Some(v) = get("--align-iters") { params.align.iterations = v.parse().unwrap(); }
        if let Some(v) = get("--excl") { params.align.exclude_stops = v.parse().unwrap(); }
        if let Some(v) = get("--psig") { params.align.point_sigma_mm = v.parse().unwrap(); }
        if let Some(v) = get("--s0") { params.align.sigma_start_mm = v.parse().unwrap(); }
        if let Some(v) = get("--s1") { params.align.sigma_end_mm = v.parse().unwrap(); }
        let mut refiner = PoseRefiner::new(params, scorer);
        let mut log = log;
        for (s, p) in log.stops.iter_mut().zip(&odom) {
            s.odom_pose = *p;
        }
        let r = refiner.refine(&gridfuse::refine::refiner::RefineInput::from_log(&log)).unwrap();
        let mut refined_log = log.clone();
        for (s, p) in refined_log.stops.iter_mut().zip(&r.poses) {
            s.odom_pose = *p;
        }
        let (e0, h0) = path_error(&odom, &truth);
        let (e1, h1) = path_error(&r.poses, &truth);
        if args.iter().any(|a| a == "--early") {
            let w = |a: f64| gridfuse::robot::pose::wrap_angle(a).to_degrees();
            for s in (0..60).step_by(3) {
                outln!("   stop {s}: refined-truth {:.2}° odom-truth {:.2}°  pos err ref {:.1} odo {:.1}", w(r.poses[s].theta - truth[s].theta), w(odom[s].theta - truth[s].theta), r.poses[s].distance(truth[s]), odom[s].distance(truth[s]));
            }
        }
        if args.iter().any(|a| a == "--profile") {
            let w = |a: f64| gridfuse::robot::pose::wrap_angle(a).to_degrees();
            for s in (0..odom.len()).step_by(50) {
                outln!("   stop {s}: refined err {:.1} mm {:.2}°  odom err {:.1} mm {:.2}°", r.poses[s].distance(truth[s]), w(r.poses[s].theta - truth[s].theta), odom[s].distance(truth[s]), w(odom[s].theta - truth[s].theta));
            }
        }
        for (name, ps) in &r.stages {
            let (e, h) = path_error(ps, &truth);
            let (fr, _, fres) = rigid_fit(ps, &truth);
            outln!("  stage {name:>10}: path {e:5.1} mm / {h:.2}°, rigid fit rot {fr:5.2}° residual {fres:.1} mm");
        }
        let (fr, ft, fres) = rigid_fit(&r.poses, &truth);
        {
            let w = |a: f64| gridfuse::robot::pose::wrap_angle(a).to_degrees();
            let firsts: Vec<usize> = (0..odom.len()).filter(|&s| log.stops[s].sensors.iter().filter(|&&v| v > 20.0 && v < 1023.0).count() >= 2).take(3).collect();
            let h: Vec<String> = firsts.iter().map(|&s| format!("{s}:{:.2}", w(odom[s].theta - truth[s].theta))).collect();
            outln!("  first stops with 2+ hits, odometric heading error: {}", h.join(" "));
        }
        outln!("  rigid fit of refined: rot {fr:.2}° shift {ft:.1} mm residual {fres:.1} mm");
        let i_odo = iou(&world, &log, &model, PoseSource::Odometry);
        let i_ref = iou(&world, &refined_log, &model, PoseSource::Odometry);
        let i_tru = iou(&world, &log, &model, PoseSource::Truth);
        outln!(
            "seed {seed}: path {e0:.1} mm / {h0:.2}° -> {e1:.1} mm / {h1:.2}°  IoU odo {i_odo:.3} ref {i_ref:.3} truth {i_tru:.3}  | win {} tried {} acc {} loops {} rms {:.2} out {} {:.2}s (fields {:.2} scores {:.2} align {:.2})",
            r.report.windows, r.report.matches_tried, r.report.matches_accepted, r.report.loop_closures, r.report.rms_match_residual, r.report.outlier_edges, r.report.seconds, r.report.field_seconds, r.report.score_seconds, r.report.align_seconds
        );
        if let Some(w) = get("--distortion") {
            let w: usize = w.parse().unwrap();
            use gridfuse::refine::se2::between;
            let mut tot = 0.0; let mut n = 0.0; let mut mx: f64 = 0.0;
            for start in (0..odom.len()).step_by(w) {
                let end = (start + w).min(odom.len());
                let a = (start + end - 1) / 2;
                for s in start..end {
                    let ro = between(odom[a], odom[s]);
                    let rt = between(truth[a], truth[s]);
                    let e = (ro.x - rt.x).hypot(ro.y - rt.y);
                    tot += e * e; n += 1.0; mx = mx.max(e);
                }
            }
            outln!("  window {w}: internal distortion rms {:.2} mm max {:.1}", (tot / n).sqrt(), mx);
        }
        if args.iter().any(|a| a == "--maptrials") {
            for t in r.trials.iter().filter(|t| t.anchor_i == usize::MAX) {
                let tr = truth[t.anchor_j];
                let e0 = t.t0.distance(tr);
                let h0 = t.t0.heading_error(tr).to_degrees();
                match (t.accepted, t.refused) {
                    (Some((x, cov)), _) => outln!("   pass {} anchor {:4}: x0 err {e0:5.1} mm {h0:4.1}° -> {:5.1} mm {:4.1}°  sd {:.1} {:.1} {:.2}° score {:.1}", t.pass, t.anchor_j, x.distance(tr), x.heading_error(tr).to_degrees(), cov[0][0].sqrt(), cov[1][1].sqrt(), cov[2][2].sqrt().to_degrees(), t.score),
                    (None, r) => outln!("   pass {} anchor {:4}: x0 err {e0:5.1} mm {h0:4.1}° refused {:?} score {:.1}", t.pass, t.anchor_j, r, t.score),
                }
            }
        }
        if args.iter().any(|a| a == "--trials") {
            trial_stats(&r.trials, &truth);
        }
        let vals = [e0, h0, e1, h1, i_odo, i_ref, i_tru];
        (o, vals)
    }).collect();
    for (o, vals) in results {
        print!("{o}");
        for (t, v) in tot.iter_mut().zip(vals) {
            *t += v / seeds.len() as f64;
        }
    }
    println!(
        "mean: path {:.1} mm / {:.2}° -> {:.1} mm / {:.2}°  IoU odo {:.3} ref {:.3} truth {:.3}",
        tot[0], tot[1], tot[2], tot[3], tot[4], tot[5], tot[6]
    );
}
