// The 12-10-1 network, per cell. CPU twin: src/ism/network.rs and
// src/ism/features.rs; the operation order follows them. The network function
// itself, `ism_output`, is generated with the weights as overrides (src/gpu/layout.rs).

fn sigmoid(z: f32) -> f32 {
    return 1.0 / (1.0 + exp(-z));
}

// atan2 with IEEE results for a zero argument pair (like Rust's f32::atan2):
// (±0, +0) -> ±0, (±0, -0) -> ±π. WGSL leaves atan2(0, 0) undefined.
fn atan2_ieee(y: f32, x: f32) -> f32 {
    if (x == 0.0 && y == 0.0) {
        let y_neg = (bitcast<u32>(y) >> 31u) != 0u;
        let x_neg = (bitcast<u32>(x) >> 31u) != 0u;
        var a = 0.0;
        if (x_neg) {
            a = PI;
        }
        return select(a, -a, y_neg);
    }
    return atan2(y, x);
}

// f8..f11 of a robot-frame point (x, y) mm: (x/R+1)/2, (y/R+1)/2, ρ/R, (φ/π+1)/2.
fn position_features(x: f32, y: f32, r_mm: f32) -> vec4<f32> {
    let rho = sqrt(x * x + y * y);
    let phi = atan2_ieee(y, x);
    return vec4<f32>(
        (x / r_mm + 1.0) * 0.5,
        (y / r_mm + 1.0) * 0.5,
        rho / r_mm,
        (phi / PI + 1.0) * 0.5,
    );
}

// Robot-frame offset of a world offset d = point − position, heading (cos θ, sin θ).
// CPU twin: cpu_mapper::to_robot_frame.
fn to_robot_frame(d: vec2<f32>, cs: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(cs.x * d.x + cs.y * d.y, -cs.y * d.x + cs.x * d.y);
}
