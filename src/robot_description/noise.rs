//! The IR reading noise of a robot description: the Khepera's model fitted to the
//! paper's Table I, or a table of σ against the mean reading (e.g. from a datasheet or
//! a simulator's lookup table).

use serde::{Deserialize, Serialize};

/// Noise parameters of the Khepera model (counts). The Gaussian part has
/// σ_g(m) = (σ₀ + Σ bumps)·(1 − e^(−m/m₀)) + σ_floor, with Gaussian bumps of σ around
/// low (m ≈ 40), mid (m ≈ 620) and near-saturated (m ≈ 1000) readings, all from Table I;
/// and a spike of ±(spike_sigmas ± ½)·σ_g is added with probability `spike_prob`, which
/// makes the total σ about 1.3 σ_g and the min..max span of 100 readings 6–8 σ (Table I).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IrNoise {
    /// σ₀, counts.
    pub sigma: f64,
    /// Extra σ around mid-range readings (Table I: σ ≈ 12.5–13 near 620), counts.
    pub sigma_mid: f64,
    /// Extra σ at low readings (Table I: σ ≈ 9.4–9.8 at 55–60 mm for sensor 2), counts.
    pub sigma_low: f64,
    /// Extra σ just below saturation (Table I: sensor 7 at 20 mm, 1012.4 ± 14.1), counts.
    pub sigma_sat: f64,
    /// m₀ of σ's fall-off near 0, counts.
    pub sigma_m0: f64,
    /// σ floor near 0, counts.
    pub sigma_floor: f64,
    /// Probability that a reading carries a spike.
    pub spike_prob: f64,
    /// Spike size in σ_g.
    pub spike_sigmas: f64,
}

impl Default for IrNoise {
    fn default() -> Self {
        IrNoise {
            sigma: 5.5,
            sigma_mid: 4.0,
            sigma_sat: 6.0,
            sigma_low: 3.0,
            sigma_m0: 4.0,
            sigma_floor: 0.22,
            spike_prob: 0.06,
            spike_sigmas: 4.0,
        }
    }
}

impl IrNoise {
    /// σ_g of the Gaussian part at mean reading `m`, counts.
    pub fn sigma_at(&self, m: f64) -> f64 {
        let m = m.max(0.0);
        let mid = ((m - 620.0) / 150.0).powi(2);
        let low = ((m - 40.0) / 40.0).powi(2);
        let sat = ((m - 1000.0) / 60.0).powi(2);
        (self.sigma
            + self.sigma_low * (-low).exp()
            + self.sigma_mid * (-mid).exp()
            + self.sigma_sat * (-sat).exp())
            * (1.0 - (-m / self.sigma_m0).exp())
            + self.sigma_floor
    }
}

/// σ of the reading noise as a table: `sigma = [[mean reading, σ], …]` (counts),
/// interpolated linearly in the mean reading and held at the ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseTable {
    /// `[mean reading, σ]` pairs, counts, in increasing mean reading.
    pub sigma: Vec<[f64; 2]>,
    /// Probability that a reading carries a spike of ±(spike_sigmas ± ½)·σ (default 0).
    #[serde(default)]
    pub spike_prob: f64,
    /// Spike size in σ (default 4).
    #[serde(default = "default_spike_sigmas")]
    pub spike_sigmas: f64,
}

fn default_spike_sigmas() -> f64 {
    4.0
}

impl NoiseTable {
    /// σ at mean reading `m`, counts.
    pub fn sigma_at(&self, m: f64) -> f64 {
        let t = &self.sigma;
        if m <= t[0][0] {
            return t[0][1];
        }
        let last = t[t.len() - 1];
        if m >= last[0] {
            return last[1];
        }
        let k = t.partition_point(|e| e[0] <= m) - 1;
        let (a, b) = (t[k], t[k + 1]);
        a[1] + (m - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
    }
}

/// A description's noise model (`[noise]`, told apart by `model`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
pub enum NoiseSpec {
    /// `model = "table-i"`: the Khepera's model fitted to the paper's Table I.
    TableI(IrNoise),
    /// `model = "table"`: σ against the mean reading.
    Table(NoiseTable),
}

impl NoiseSpec {
    /// σ of the Gaussian part at mean reading `m`, counts.
    pub fn sigma_at(&self, m: f64) -> f64 {
        match self {
            NoiseSpec::TableI(n) => n.sigma_at(m),
            NoiseSpec::Table(t) => t.sigma_at(m),
        }
    }

    /// (spike probability, spike size in σ).
    pub fn spikes(&self) -> (f64, f64) {
        match self {
            NoiseSpec::TableI(n) => (n.spike_prob, n.spike_sigmas),
            NoiseSpec::Table(t) => (t.spike_prob, t.spike_sigmas),
        }
    }
}
