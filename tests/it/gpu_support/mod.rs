//! Shared by the GPU tests: one context per test binary, seeded random inputs, and
//! the CI rule (with `CI=true` or `GRIDFUSE_REQUIRE_GPU=1`, as scripts/test.sh sets,
//! a missing adapter fails the run; elsewhere the GPU tests print a notice and pass
//! without running).

#![allow(dead_code)]

use std::sync::OnceLock;

use gridfuse::constants::{IR_MAX, ISM_HIDDEN, ISM_INPUTS, N_SENSORS};
use gridfuse::fusion::MapStop;
use gridfuse::gpu::GpuContext;
use gridfuse::ism::Network;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Whether an environment flag is set to something other than empty, `0` or `false`.
fn flag(name: &str) -> bool {
    std::env::var(name).is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// Whether a missing adapter must fail the GPU tests.
fn gpu_required() -> bool {
    flag("CI") || flag("GRIDFUSE_REQUIRE_GPU")
}

/// The process-wide GPU context, or `None` (with a notice) outside CI when no
/// adapter exists. In CI a missing adapter panics: the GPU tests must really run.
pub fn gpu() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        if std::env::var_os("NODEVICE_SELECT").is_none() {
            // Silences Mesa's device-select layer ("XDG_RUNTIME_DIR is invalid").
            std::env::set_var("NODEVICE_SELECT", "1");
        }
        match GpuContext::new(false) {
            Ok(ctx) => {
                eprintln!("GPU tests on: {}", ctx.adapter_description());
                Some(ctx)
            }
            Err(e) if gpu_required() => {
                panic!("CI / GRIDFUSE_REQUIRE_GPU set but the GPU tests cannot run: {e}")
            }
            Err(e) => {
                eprintln!("NOTICE: GPU tests skipped, {e} (with CI=true they fail)");
                None
            }
        }
    })
    .as_ref()
}

/// A network with N(0, 2²) weights and biases, as trained networks have.
pub fn random_network(rng: &mut ChaCha8Rng) -> Network {
    let n = Normal::new(0.0f32, 2.0).expect("valid normal");
    let mut net = Network {
        w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
        b1: [0.0; ISM_HIDDEN],
        w2: [0.0; ISM_HIDDEN],
        b2: n.sample(rng),
        reading_max: 1023.0,
    };
    for j in 0..ISM_HIDDEN {
        for k in 0..ISM_INPUTS {
            net.w1[j][k] = n.sample(rng);
        }
        net.b1[j] = n.sample(rng);
        net.w2[j] = n.sample(rng);
    }
    net
}

/// Averaged readings 0..1023: some all near zero (free space), some with a few hot
/// sensors, some saturated or exactly zero.
pub fn random_sensors(rng: &mut ChaCha8Rng) -> [f32; N_SENSORS] {
    let mut s = [0.0f32; N_SENSORS];
    let kind = rng.gen_range(0..4);
    for v in s.iter_mut() {
        *v = match kind {
            0 => 0.0,
            1 => {
                if rng.gen_bool(0.25) {
                    rng.gen_range(0.0..IR_MAX as f32)
                } else {
                    0.0
                }
            }
            2 => rng.gen_range(0.0..IR_MAX as f32),
            _ => [0.0, 0.1, 3.0, 1023.0][rng.gen_range(0..4)],
        };
    }
    s
}

/// `n` stops over a `w_mm × h_mm` map at the origin: uniform inside (a margin of
/// `margin_mm` beyond the edges), plus every corner and edge midpoint.
pub fn random_stops(
    rng: &mut ChaCha8Rng,
    n: usize,
    w_mm: f32,
    h_mm: f32,
    margin_mm: f32,
) -> Vec<MapStop> {
    let special = [
        (0.0, 0.0),
        (w_mm, 0.0),
        (0.0, h_mm),
        (w_mm, h_mm),
        (w_mm * 0.5, 0.0),
        (w_mm * 0.5, h_mm),
        (0.0, h_mm * 0.5),
        (w_mm, h_mm * 0.5),
    ];
    (0..n)
        .map(|i| {
            let (x, y) = if i % 10 == 0 {
                special[(i / 10) % special.len()]
            } else {
                (
                    rng.gen_range(-margin_mm..w_mm + margin_mm),
                    rng.gen_range(-margin_mm..h_mm + margin_mm),
                )
            };
            MapStop {
                x_mm: x,
                y_mm: y,
                theta_rad: rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI),
                sensors: random_sensors(rng),
            }
        })
        .collect()
}
