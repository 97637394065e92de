//! The network kernel (shaders/ism_eval.wgsl) against the CPU network, on seeded
//! random weights, readings, poses and points.

use crate::gpu_support;

use gridfuse::constants::ISM_RADIUS_MM;
use gridfuse::fusion::cpu_mapper::to_robot_frame;
use gridfuse::gpu::GpuIsm;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn network_kernel_matches_cpu() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut ism = GpuIsm::new(ctx).expect("network pipeline");
    let mut worst = 0.0f32;
    for seed in 0..8u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let net = gpu_support::random_network(&mut rng);
        let stops = gpu_support::random_stops(&mut rng, 50, 800.0, 800.0, 0.0);
        let r = ISM_RADIUS_MM;
        let mut points = Vec::new();
        for (si, s) in stops.iter().enumerate() {
            // The stop's own position (ρ = 0), points on and inside the circle, and beyond.
            points.push((si, [s.x_mm, s.y_mm]));
            for _ in 0..400 {
                let rho = if rng.gen_bool(0.1) {
                    r
                } else {
                    rng.gen_range(0.0..1.2 * r)
                };
                let a = rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI);
                points.push((si, [s.x_mm + rho * a.cos(), s.y_mm + rho * a.sin()]));
            }
        }
        let got = ism.eval(&net, r, &stops, &points).expect("GPU evaluation");
        assert_eq!(got.len(), points.len());
        for (&(si, [x, y]), &g) in points.iter().zip(&got) {
            let s = &stops[si];
            let d = gridfuse::glam::Vec2::new(x - s.x_mm, y - s.y_mm);
            let (lx, ly) = to_robot_frame(d, s.cos_sin()).into();
            let want = net.eval_cell(&net.stop_pre(&s.sensors), lx, ly, r);
            let d = (g - want).abs();
            assert!(
                d <= 1e-5,
                "seed {seed} stop {si} point ({x}, {y}) local ({lx}, {ly}): GPU {g} CPU {want}"
            );
            worst = worst.max(d);
        }
    }
    eprintln!("network kernel: max |Δp| = {worst:e}");
}

#[test]
fn network_kernel_with_no_points_returns_nothing() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let mut ism = GpuIsm::new(ctx).expect("network pipeline");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let net = gpu_support::random_network(&mut rng);
    let got = ism
        .eval(&net, ISM_RADIUS_MM, &[], &[])
        .expect("empty evaluation");
    assert!(got.is_empty());
    let err = ism.eval(&net, ISM_RADIUS_MM, &[], &[(0, [0.0, 0.0])]);
    assert!(
        err.is_err(),
        "a point naming a missing stop must be refused"
    );
}

/// The cheap probe agrees with opening a context.
#[test]
fn adapter_probe_agrees_with_the_context() {
    let Some(_ctx) = gpu_support::gpu() else {
        return;
    };
    assert!(gridfuse::gpu::adapter_available());
}
