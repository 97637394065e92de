//! Input features of the inverse sensor model, all scaled to [0, 1] (docs/FORMATS.md, inverse sensor model).

use crate::constants::{ISM_INPUTS, N_SENSORS};

/// f0..f7 = s_i / reading_max (the robot's largest reading: 1023 for the Khepera).
#[inline]
pub fn sensor_features(sensors: &[f32; N_SENSORS], reading_max: f32) -> [f32; N_SENSORS] {
    let mut f = [0.0f32; N_SENSORS];
    for k in 0..N_SENSORS {
        f[k] = sensors[k] / reading_max;
    }
    f
}

/// f8..f11 for a robot-frame point (x, y) mm: (x/R+1)/2, (y/R+1)/2, ρ/R, (φ/π+1)/2.
#[inline]
pub fn position_features(x: f32, y: f32, r_mm: f32) -> [f32; 4] {
    let rho = (x * x + y * y).sqrt();
    let phi = y.atan2(x);
    [
        (x / r_mm + 1.0) * 0.5,
        (y / r_mm + 1.0) * 0.5,
        rho / r_mm,
        (phi / std::f32::consts::PI + 1.0) * 0.5,
    ]
}

/// All 12 features.
pub fn features(
    sensors: &[f32; N_SENSORS],
    reading_max: f32,
    x: f32,
    y: f32,
    r_mm: f32,
) -> [f32; ISM_INPUTS] {
    let s = sensor_features(sensors, reading_max);
    let p = position_features(x, y, r_mm);
    let mut f = [0.0f32; ISM_INPUTS];
    f[..N_SENSORS].copy_from_slice(&s);
    f[N_SENSORS..].copy_from_slice(&p);
    f
}
