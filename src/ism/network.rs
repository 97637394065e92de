//! The 12-10-1 perceptron of the inverse sensor model (docs/FORMATS.md, inverse sensor model), in f32.
//!
//! This is the CPU reference that the WGSL kernels (`shaders/fuse.wgsl`,
//! `shaders/ism.wgsl`) are diffed against: the operation order below is the shader's. The first layer
//! is split in two: the sensor half (inputs f0..f7) is the same for every cell
//! of a stop and is computed once per stop ([`Network::stop_pre`]); the position
//! half (f8..f11) is per cell ([`Network::eval_cell`]).

use crate::constants::{ISM_HIDDEN, ISM_INPUTS, N_SENSORS};
use crate::ism::features;

/// Weights of the 12-10-1 network: `hidden_j = σ(Σ_k w1[j][k]·f_k + b1[j])`,
/// `output = σ(Σ_j w2[j]·hidden_j + b2)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// First-layer weights, `w1[hidden][input]`.
    pub w1: [[f32; ISM_INPUTS]; ISM_HIDDEN],
    /// Hidden-unit biases.
    pub b1: [f32; ISM_HIDDEN],
    /// Output weights, one per hidden unit.
    pub w2: [f32; ISM_HIDDEN],
    /// Output bias.
    pub b2: f32,
    /// The reading that scales to feature 1: the robot's largest reading (1023 for the
    /// Khepera), from the model's robot description.
    pub reading_max: f32,
}

/// The logistic function 1 / (1 + e^(−z)), as the shader writes it.
#[inline]
pub fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + (-z).exp())
}

/// Its inverse, ln(p / (1 − p)).
#[inline]
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

impl Network {
    /// Sensor half of the first layer for one stop: `pre_j = b1[j] + Σ_{k<8} w1[j][k]·f_k`,
    /// summed in k order, with f_k = s_k / reading_max (1023 for the Khepera).
    pub fn stop_pre(&self, sensors: &[f32; N_SENSORS]) -> [f32; ISM_HIDDEN] {
        let f = features::sensor_features(sensors, self.reading_max);
        let mut pre = [0.0f32; ISM_HIDDEN];
        for j in 0..ISM_HIDDEN {
            let mut acc = self.b1[j];
            for k in 0..N_SENSORS {
                acc += self.w1[j][k] * f[k];
            }
            pre[j] = acc;
        }
        pre
    }

    /// The output for one point given the stop's `pre` and the point's position
    /// features `pf = [f8, f9, f10, f11]`. Order: z_j = pre_j + (w·f8 + w·f9 + w·f10 + w·f11),
    /// summed left to right as the generated WGSL writes it; the GPU tolerance covers
    /// fused multiply-adds.
    #[inline]
    pub fn eval_with_pre(&self, pre: &[f32; ISM_HIDDEN], pf: &[f32; 4]) -> f32 {
        let mut out = self.b2;
        for j in 0..ISM_HIDDEN {
            let w = &self.w1[j];
            let d = w[8] * pf[0] + w[9] * pf[1] + w[10] * pf[2] + w[11] * pf[3];
            let h = sigmoid(pre[j] + d);
            out += self.w2[j] * h;
        }
        sigmoid(out)
    }

    /// The output at robot-frame point (x, y) mm for a stop's `pre`, radius `r_mm`.
    #[inline]
    pub fn eval_cell(&self, pre: &[f32; ISM_HIDDEN], x: f32, y: f32, r_mm: f32) -> f32 {
        self.eval_with_pre(pre, &features::position_features(x, y, r_mm))
    }

    /// Plain forward pass on a full 12-input feature vector; returns (hidden, output).
    pub fn forward(&self, f: &[f32; ISM_INPUTS]) -> ([f32; ISM_HIDDEN], f32) {
        let mut h = [0.0f32; ISM_HIDDEN];
        let mut out = self.b2;
        for j in 0..ISM_HIDDEN {
            let mut z = self.b1[j];
            for k in 0..ISM_INPUTS {
                z += self.w1[j][k] * f[k];
            }
            h[j] = sigmoid(z);
            out += self.w2[j] * h[j];
        }
        (h, sigmoid(out))
    }

    /// Probability that robot-frame point (x, y) mm is occupied, given averaged readings.
    pub fn predict(&self, sensors: &[f32; N_SENSORS], x: f32, y: f32, r_mm: f32) -> f32 {
        self.forward(&features::features(sensors, self.reading_max, x, y, r_mm))
            .1
    }

    /// All weights finite?
    pub fn is_finite(&self) -> bool {
        self.w1.iter().flatten().all(|v| v.is_finite())
            && self.b1.iter().all(|v| v.is_finite())
            && self.w2.iter().all(|v| v.is_finite())
            && self.b2.is_finite()
            && self.reading_max.is_finite()
    }
}
