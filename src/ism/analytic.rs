//! The analytic inverse sensor model: the classical baseline the learned network is
//! compared with (`--ism analytic`; CPU only).
//!
//! Built from the sensors' calibration curves (Table I, one per sensor, as the simulator
//! uses them): each averaged reading s_i is turned into a range r_i, the distance from
//! sensor i to a perpendicular light-grey wood wall that reads s_i on average. Then, for
//! a robot-frame point at distance d from sensor i and within the sensor's cone
//! (± [`AnalyticParams::cone_half_deg`] of its axis):
//! - d < r_i − front: free evidence;
//! - r_i − front ≤ d ≤ r_i + back: occupied evidence (the face and the first
//!   [`AnalyticParams::band_back_mm`] of the obstacle behind it: what the map is scored
//!   on, and where a range that came out short still finds the surface);
//! - beyond: nothing (the prior).
//!
//! A reading at or below [`AnalyticParams::floor_counts`] detects nothing: the cone is
//! free out to the sensor's range (where its curve falls to that floor). Points under
//! the robot's body are free. Each covering sensor adds its evidence as log-odds
//! (logit p − logit prior), so overlapping cones that agree count twice:
//! p = σ(logit(prior) + Σ_i l_i). The model knows nothing of materials: a dark obstacle
//! reads as a far one, a bright one as a near one — the limitation the learned model
//! can do better on.

use crate::constants::N_SENSORS;
use crate::ism::network::{logit, sigmoid};
use crate::ism::sensor_model::LocalModel;
use crate::robot::IrModel;

/// The analytic model's settings (defaults: [`AnalyticParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticParams {
    /// P(occupied) of one sensor's free evidence (default 0.3).
    pub p_free: f32,
    /// P(occupied) of one sensor's occupied evidence (default 0.7).
    pub p_occupied: f32,
    /// The prior: the output where no sensor says anything (default 0.5).
    pub prior: f32,
    /// How far in front of the range the occupied band starts, mm (default 2: about the
    /// range's noise where the curve is steep).
    pub band_front_mm: f32,
    /// How far behind the range the occupied band reaches, mm (default 10).
    pub band_back_mm: f32,
    /// Half-angle of a sensor's cone, degrees (default 20: where the simulated cone's
    /// ray weight falls to about 0.4).
    pub cone_half_deg: f32,
    /// Readings at or below this detect nothing, counts (default 5).
    pub floor_counts: f32,
}

impl Default for AnalyticParams {
    fn default() -> Self {
        AnalyticParams {
            p_free: 0.3,
            p_occupied: 0.7,
            prior: 0.5,
            band_front_mm: 2.0,
            band_back_mm: 10.0,
            cone_half_deg: 20.0,
            floor_counts: 5.0,
        }
    }
}

/// Step of the reading → range tables, counts.
const TABLE_STEP: f32 = 1.0;

/// The analytic inverse sensor model (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyticIsm {
    /// Settings.
    pub params: AnalyticParams,
    /// Local-map radius R, mm.
    pub radius_mm: f32,
    /// Sensor positions (mm) and unit directions in the robot frame.
    mounts: [([f32; 2], [f32; 2]); N_SENSORS],
    /// Per sensor: range (mm) for readings 0, 1, …, 1023 counts.
    ranges: Vec<[f32; N_SENSORS]>,
    /// Per sensor: the range at the floor reading, mm (how far "nothing seen" reaches).
    max_range_mm: [f32; N_SENSORS],
    /// Readings above this detect a surface: the robot's baseline plus
    /// [`AnalyticParams::floor_counts`], counts.
    floor: f32,
    /// The robot's body radius, mm (free under the body).
    body_mm: f32,
    /// The robot it models.
    pub robot: crate::robot_description::RobotDescription,
}

/// A stop, prepared: each sensor's range and whether it detected something.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticStop {
    /// Range from the sensor, mm (the free extent when nothing was detected).
    pub range_mm: [f32; N_SENSORS],
    /// Did the sensor detect a surface?
    pub detected: [bool; N_SENSORS],
}

impl AnalyticIsm {
    /// The model built from `ir`'s calibration curves, with radius R = 85 mm.
    pub fn new(ir: &IrModel, params: AnalyticParams) -> AnalyticIsm {
        let robot = ir.robot();
        let mounts = std::array::from_fn(|i| {
            let (p, d) = robot.mount(i);
            ([p[0] as f32, p[1] as f32], [d[0] as f32, d[1] as f32])
        });
        let n = (robot.reading_max() / TABLE_STEP) as usize + 1;
        let ranges = (0..n)
            .map(|k| std::array::from_fn(|i| invert_curve(ir, i, k as f64 * TABLE_STEP as f64)))
            .collect();
        let floor = robot.readings.baseline as f32 + params.floor_counts;
        let max_range_mm = std::array::from_fn(|i| invert_curve(ir, i, f64::from(floor)));
        AnalyticIsm {
            params,
            radius_mm: robot.local_map_radius_mm,
            mounts,
            ranges,
            max_range_mm,
            floor,
            body_mm: robot.radius_mm as f32,
            robot: robot.clone(),
        }
    }

    /// The model of a described robot with default settings.
    pub fn for_robot(robot: &crate::robot_description::RobotDescription) -> AnalyticIsm {
        AnalyticIsm::new(&IrModel::for_robot(robot), AnalyticParams::default())
    }

    /// The model with the simulator's calibration curves and default settings.
    pub fn default_model() -> AnalyticIsm {
        AnalyticIsm::new(&IrModel::default(), AnalyticParams::default())
    }

    /// Range of sensor `i` for an averaged reading `s`, mm (interpolated table).
    pub fn range_mm(&self, i: usize, s: f32) -> f32 {
        let x = (s / TABLE_STEP).clamp(0.0, (self.ranges.len() - 1) as f32);
        let k = (x.floor() as usize).min(self.ranges.len() - 2);
        let t = x - k as f32;
        self.ranges[k][i] * (1.0 - t) + self.ranges[k + 1][i] * t
    }
}

/// The distance (mm) at which sensor `i`'s mean response equals `s` (the curve falls
/// with distance; bisection over 0..80 mm for the Khepera, see
/// [`crate::robot_description::RobotDescription::invert_response`]).
fn invert_curve(ir: &IrModel, i: usize, s: f64) -> f32 {
    ir.robot().invert_response(i, s) as f32
}

impl LocalModel for AnalyticIsm {
    type Stop = AnalyticStop;

    fn prepare(&self, sensors: &[f32; N_SENSORS]) -> AnalyticStop {
        let floor = self.floor;
        AnalyticStop {
            range_mm: std::array::from_fn(|i| {
                if sensors[i] > floor {
                    self.range_mm(i, sensors[i])
                } else {
                    self.max_range_mm[i]
                }
            }),
            detected: std::array::from_fn(|i| sensors[i] > floor),
        }
    }

    fn eval(&self, stop: &AnalyticStop, x: f32, y: f32, _r_mm: f32) -> f32 {
        let p = &self.params;
        if x * x + y * y <= self.body_mm * self.body_mm {
            return p.p_free;
        }
        let l_prior = logit(p.prior);
        let l_free = logit(p.p_free) - l_prior;
        let l_occ = logit(p.p_occupied) - l_prior;
        let cos_half = p.cone_half_deg.to_radians().cos();
        let mut l = l_prior;
        for i in 0..N_SENSORS {
            let (pos, dir) = self.mounts[i];
            let (vx, vy) = (x - pos[0], y - pos[1]);
            let d = (vx * vx + vy * vy).sqrt();
            if d <= 0.0 || vx * dir[0] + vy * dir[1] < cos_half * d {
                continue;
            }
            let r = stop.range_mm[i];
            if stop.detected[i] {
                if d < r - p.band_front_mm {
                    l += l_free;
                } else if d <= r + p.band_back_mm {
                    l += l_occ;
                }
            } else if d < r {
                l += l_free;
            }
        }
        sigmoid(l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_follow_the_calibration_curve() {
        let ir = IrModel::default();
        let a = AnalyticIsm::default_model();
        for i in 0..N_SENSORS {
            for d in [26.0f64, 30.0, 40.0, 50.0] {
                let s = ir.response_curve(i, d) as f32;
                if s > 20.0 && s < 1000.0 {
                    assert!((a.range_mm(i, s) - d as f32).abs() < 0.3, "sensor {i} {d}");
                }
            }
        }
    }

    #[test]
    fn free_before_the_range_occupied_at_it_prior_beyond() {
        let a = AnalyticIsm::default_model();
        let ir = IrModel::default();
        // Sensors 2 and 3 (front) see a wall 30 mm ahead of them.
        let mut s = [0.0f32; N_SENSORS];
        s[2] = ir.response_curve(2, 30.0) as f32;
        s[3] = ir.response_curve(3, 30.0) as f32;
        let st = a.prepare(&s);
        let front = |x: f32| a.eval(&st, x, 0.0, 85.0);
        assert!(
            front(50.0) < 0.5,
            "free in front of the wall: {}",
            front(50.0)
        );
        assert!(front(29.0 + 30.0) > 0.5, "occupied at the wall");
        assert!(
            front(29.0 + 30.0 + 8.0) > 0.5,
            "the face's first 10 mm: occupied"
        );
        assert!((front(80.0) - 0.5).abs() < 1e-6, "unknown behind it");
        assert!(a.eval(&st, 0.0, 10.0, 85.0) < 0.5, "under the body: free");
    }
}
