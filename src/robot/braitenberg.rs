//! Braitenberg obstacle avoidance with seeded wandering (paper §VI, ref. 14; README, exploration).
//!
//! Wheel speeds come from Webots' khepera controller matrix applied to (1 − s/512), so
//! an obstacle on one side speeds up the wheel on that side and slows the other. To
//! cover an arena in 1000 stops we add (our choice): Gaussian jitter on each wheel,
//! random wander turns that start now and then and last a few steps, and an escape
//! manoeuvre (back off, then spin a random angle) after a bump or when the robot has
//! not got anywhere for a while (see [`ExploreParams::stuck_window_steps`]).
//!
//! This wanderer gets trapped in some worlds (it sat in a 94 mm gap between a small
//! circle and a wall for a fifth of its stops, and never passes a 95 mm pinch); the
//! default explorer is [`crate::robot::frontier`], which uses the same matrix. This one
//! stays for comparison (`--explorer braitenberg`); its stuck detection parameters are
//! shared by both.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::constants::N_SENSORS;

/// Webots' Braitenberg matrix: per sensor, (left wheel, right wheel) weight.
pub const WEBOTS_MATRIX: [[f64; 2]; N_SENSORS] = [
    [-2.0, 4.0],
    [-3.0, 5.0],
    [-7.0, 7.0],
    [7.0, -6.0],
    [5.0, -4.0],
    [4.0, -2.0],
    [-0.5, -0.5],
    [-0.5, -0.5],
];

/// Exploration parameters. Speeds are in Braitenberg units; one unit moves a wheel
/// `counts_per_unit` encoder counts per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExploreParams {
    /// Encoder counts per speed unit per step (20 counts = 1.67 mm).
    pub counts_per_unit: f64,
    /// Largest |speed| in units.
    pub max_speed: f64,
    /// σ of the per-step jitter on each wheel, units.
    pub jitter: f64,
    /// Probability per step that a wander turn starts.
    pub wander_prob: f64,
    /// Wander turn strength, units (added to one wheel, taken from the other).
    pub wander_strength: f64,
    /// Longest wander turn, steps.
    pub wander_max_steps: u32,
    /// Stuck detection: when the position dead-reckoned from the raw encoder counts moved
    /// less than `stuck_mm` over
    /// the last `stuck_window_steps` steps (a Braitenberg trap, e.g. between a wall and
    /// an obstacle where both sides cancel), the escape manoeuvre runs as after a bump.
    pub stuck_window_steps: usize,
    /// See `stuck_window_steps`, mm.
    pub stuck_mm: f64,
}

impl Default for ExploreParams {
    fn default() -> Self {
        ExploreParams {
            counts_per_unit: 20.0,
            max_speed: 6.0,
            jitter: 0.4,
            wander_prob: 0.05,
            wander_strength: 3.0,
            wander_max_steps: 12,
            stuck_window_steps: 40,
            stuck_mm: 20.0,
        }
    }
}

/// The explorer's state between steps.
#[derive(Debug, Clone, Default)]
pub struct Explorer {
    /// The coefficients and wandering parameters.
    pub params: ExploreParams,
    wander: f64,
    wander_left: u32,
    escape: Vec<(f64, f64)>,
}

impl Explorer {
    /// A fresh explorer.
    pub fn new(params: ExploreParams) -> Self {
        Explorer {
            params,
            ..Default::default()
        }
    }

    /// Wheel speeds for the next step from one reading, as encoder counts `(left, right)`.
    pub fn step<R: Rng + ?Sized>(&mut self, reading: &[u16; N_SENSORS], rng: &mut R) -> (i32, i32) {
        let p = self.params;
        let (l, r) = if let Some(m) = self.escape.pop() {
            m
        } else {
            let mut l = 0.0;
            let mut r = 0.0;
            for i in 0..N_SENSORS {
                let s = 1.0 - reading[i] as f64 / 512.0;
                l += WEBOTS_MATRIX[i][0] * s;
                r += WEBOTS_MATRIX[i][1] * s;
            }
            if self.wander_left > 0 {
                self.wander_left -= 1;
            } else if rng.gen::<f64>() < p.wander_prob {
                self.wander_left = rng.gen_range(1..=p.wander_max_steps);
                let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
                self.wander = sign * p.wander_strength * rng.gen_range(0.5..1.0);
            } else {
                self.wander = 0.0;
            }
            let n = Normal::new(0.0, p.jitter.max(1e-12)).expect("valid σ");
            (
                l - self.wander + n.sample(rng),
                r + self.wander + n.sample(rng),
            )
        };
        let c = |v: f64| (v.clamp(-p.max_speed, p.max_speed) * p.counts_per_unit).round() as i32;
        (c(l), c(r))
    }

    /// After a bump: back off for two steps, then spin in a random direction for a
    /// random number of steps (up to about 180°).
    pub fn bumped<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let spin = if rng.gen_bool(0.5) { 3.0 } else { -3.0 };
        let n = rng.gen_range(2..=9);
        self.escape.clear();
        // Popped from the back: the backing-off steps go last into the vector.
        for _ in 0..n {
            self.escape.push((-spin, spin));
        }
        self.escape.push((-2.0, -2.0));
        self.escape.push((-2.0, -2.0));
        self.wander_left = 0;
    }
}
