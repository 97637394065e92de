//! The GPU mapper against the CPU reference on a real run: 1000 stops of four_boxes
//! with the shipped model, every rule, both priors, with and without the belief
//! clamp, plus stops at the map's edges and corners.

use crate::common;
use crate::gpu_support;

use gridfuse::fusion::cpu_mapper::{fuse_stops, observed_mask};
use gridfuse::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use gridfuse::gpu::GpuMapper;
use gridfuse::ism::Model;

fn run_stops() -> Vec<MapStop> {
    let (_, log) = common::default_four_boxes_run();
    let mut stops: Vec<MapStop> = log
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
    // The run's own readings replayed at the corners and edges of the map (clipped discs).
    let edge_points = [
        (0.0, 0.0),
        (800.0, 0.0),
        (0.0, 800.0),
        (800.0, 800.0),
        (400.0, 0.0),
        (0.0, 400.0),
        (800.0, 417.5),
        (233.3, 800.0),
        (-40.0, 300.0),
        (830.0, 830.0),
    ];
    for (k, (x, y)) in edge_points.into_iter().enumerate() {
        let src = stops[k * 37 % stops.len()];
        stops.push(MapStop {
            x_mm: x,
            y_mm: y,
            theta_rad: 0.7 * k as f32 - 3.0,
            ..src
        });
    }
    stops
}

#[test]
fn four_boxes_maps_equal_the_cpu_reference() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let model = Model::default_model();
    let stops = run_stops();
    assert!(stops.len() > 900);
    let mut gpu = GpuMapper::new(ctx).unwrap();
    let template = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    let observed = observed_mask(&template, model.radius_mm, &stops);
    let n_observed = observed.iter().filter(|&&o| o).count();
    for rule in FusionRule::all(2.0) {
        for prior in [PriorMode::Model, PriorMode::None] {
            for clamp in [None, Some((0.12, 0.97))] {
                let params = FusionParams::new(
                    rule,
                    prior,
                    model.reference(),
                    0.001,
                    clamp,
                    model.radius_mm,
                );
                let mut cpu_map = template.clone();
                fuse_stops(&mut cpu_map, &model.network, &params, &stops);
                let mut gpu_map = template.clone();
                gpu.fuse(&mut gpu_map, &model.network, &params, &stops)
                    .unwrap();
                let pc = cpu_map.probabilities(rule);
                let pg = gpu_map.probabilities(rule);
                let mut max = 0.0f32;
                let mut sum = 0.0f64;
                let mut disagree = 0usize;
                for i in 0..pc.len() {
                    let d = (pc[i] - pg[i]).abs();
                    max = max.max(d);
                    if observed[i] {
                        sum += d as f64;
                        if (pc[i] > 0.5) != (pg[i] > 0.5) {
                            disagree += 1;
                        }
                    }
                }
                // Over observed cells: the rest are untouched (S = 0) on both paths.
                let mean = sum / n_observed as f64;
                let agree = 1.0 - disagree as f64 / n_observed as f64;
                let what = format!("{rule} prior {prior:?} clamp {clamp:?}");
                eprintln!("{what}: max |Δp| {max:.2e}, mean {mean:.2e}, agreement {agree:.6}");
                assert!(max <= 1e-3, "{what}: max |Δp| {max}");
                assert!(mean <= 1e-5, "{what}: mean |Δp| {mean}");
                assert!(agree >= 0.9999, "{what}: decisions agree on {agree}");
            }
        }
    }
}
