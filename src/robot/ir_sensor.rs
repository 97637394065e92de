//! The IR proximity model, calibrated to the paper's Table I (README, the simulator).
//!
//! Each sensor emits a cone of rays; ray k at angle α_k off the axis carries weight
//! w_k = exp(−α_k²/2σ_c²) and, where it first meets a surface at distance d with
//! incidence angle γ and reflectivity ρ, returns ρ·w_k·cos γ·g(d) with g(d) = 1/(d + d₀)².
//! The summed intensity I is turned into the distance d_eq at which an on-axis,
//! perpendicular wood wall gives the same intensity, and the sensor's response curve
//! (Table I, one per sensor) gives the mean reading at d_eq. So a perpendicular wall
//! reproduces Table I by construction; turned walls, walls off the axis, corners,
//! materials and obstacles follow from the ray model.
//!
//! Noise: Gaussian with a σ that follows Table I (about 8 over most of the range,
//! 12–14 near 620 and just below saturation, falling to ~0.3 near 0), plus spikes of
//! a few σ (Table I's min..max spans 6–8 σ); rounded, clamped to 0..1023. Readings
//! are independent in time (Table II). See [`IrNoise`].

use std::sync::Arc;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::constants::{N_SENSORS, READINGS_PER_STOP};
use crate::geometry::Pose;
pub use crate::robot_description::description::{
    KHEPERA_CONE_RAYS_DEG as CONE_RAYS_DEG, KHEPERA_CONE_SIGMA_DEG as CONE_SIGMA_DEG,
    KHEPERA_INTENSITY_D0_MM as INTENSITY_D0_MM, KHEPERA_MAX_RANGE_MM as MAX_RANGE_MM, SENSOR_MIX,
};
pub use crate::robot_description::IrNoise;
use crate::robot_description::NoiseSpec;
use crate::robot_description::RobotDescription;
use crate::world::World;

/// The 8-sensor IR model of one robot (its description: mounts, cone, response curves,
/// reading range, noise).
#[derive(Debug, Clone)]
pub struct IrModel {
    robot: Arc<RobotDescription>,
    /// Intensity of a perpendicular wood wall vs distance, on a fine grid (step `EQ_STEP_MM`).
    perp_intensity: Vec<f64>,
    cone: Vec<(f64, f64)>,
}

const EQ_STEP_MM: f64 = 0.05;

impl Default for IrModel {
    fn default() -> Self {
        IrModel::new(IrNoise::default())
    }
}

impl IrModel {
    /// The Khepera's model with the given noise.
    pub fn new(noise: IrNoise) -> Self {
        let mut robot = RobotDescription::khepera();
        robot.noise = NoiseSpec::TableI(noise);
        IrModel::for_robot(&robot)
    }

    /// The model of a described robot.
    pub fn for_robot(robot: &RobotDescription) -> Self {
        let c = &robot.cone;
        let cone: Vec<(f64, f64)> = c
            .rays_deg
            .iter()
            .map(|a| {
                let w = (-(a * a) / (2.0 * c.sigma_deg * c.sigma_deg)).exp();
                (a.to_radians(), w)
            })
            .collect();
        let (max_range, d0) = (c.max_range_mm, c.d0_mm);
        let n = (max_range / EQ_STEP_MM) as usize + 1;
        let perp_intensity = (0..n)
            .map(|i| {
                let d = i as f64 * EQ_STEP_MM;
                cone.iter()
                    .map(|&(a, w)| {
                        let c = a.cos();
                        let dist = d / c;
                        if dist > max_range {
                            0.0
                        } else {
                            w * c * g(dist, d0)
                        }
                    })
                    .sum()
            })
            .collect();
        IrModel {
            robot: Arc::new(robot.clone()),
            perp_intensity,
            cone,
        }
    }

    /// The robot it models.
    pub fn robot(&self) -> &RobotDescription {
        &self.robot
    }

    /// Mean (noise-free, unclamped) response of sensor `i` at distance `d_mm` from a
    /// perpendicular wood wall on its axis: the description's table, interpolated
    /// linearly ([`RobotDescription::response_curve`]).
    pub fn response_curve(&self, i: usize, d_mm: f64) -> f64 {
        self.robot.response_curve(i, d_mm)
    }

    /// Summed cone intensity of sensor `i` at `pose`.
    pub fn intensity(&self, world: &World, pose: Pose, i: usize) -> f64 {
        let (p, _) = self.robot.mount(i);
        let origin = pose.to_world(p);
        let dir = pose.theta + self.robot.direction_rad(i);
        let (max_range, d0) = (self.robot.cone.max_range_mm, self.robot.cone.d0_mm);
        let mut total = 0.0;
        for &(a, w) in &self.cone {
            let (s, c) = (dir + a).sin_cos();
            let ray = [c, s];
            if let Some(hit) = world.ray_cast(origin, ray, max_range) {
                let cos_inc = -(ray[0] * hit.normal[0] + ray[1] * hit.normal[1]);
                if cos_inc > 0.0 {
                    total += hit.reflectivity * w * cos_inc * g(hit.distance_mm, d0);
                }
            }
        }
        total
    }

    /// The perpendicular-wood-wall distance with the same intensity, mm (∞ for none).
    pub fn equivalent_distance(&self, intensity: f64) -> f64 {
        let t = &self.perp_intensity;
        if intensity <= 0.0 {
            return f64::INFINITY;
        }
        if intensity >= t[0] {
            return 0.0;
        }
        // perp_intensity decreases with distance: find the first index below.
        let k = t.partition_point(|&v| v > intensity);
        if k >= t.len() {
            return f64::INFINITY;
        }
        let (hi, lo) = (t[k - 1], t[k]);
        let f = (hi - intensity) / (hi - lo);
        (k as f64 - 1.0 + f) * EQ_STEP_MM
    }

    /// Noise-free mean reading of sensor `i` at `pose` (unclamped), counts.
    pub fn expected(&self, world: &World, pose: Pose, i: usize) -> f64 {
        let d = self.equivalent_distance(self.intensity(world, pose, i));
        if d.is_infinite() {
            self.robot.readings.baseline
        } else {
            self.response_curve(i, d)
        }
    }

    /// Noise-free means of all sensors.
    pub fn expected_all(&self, world: &World, pose: Pose) -> [f64; N_SENSORS] {
        std::array::from_fn(|i| self.expected(world, pose, i))
    }

    /// One noisy reading from a noise-free mean `m`.
    pub fn sample<R: Rng + ?Sized>(&self, m: f64, rng: &mut R) -> u16 {
        let n = &self.robot.noise;
        let sigma = n.sigma_at(m);
        let (spike_prob, spike_sigmas) = n.spikes();
        let z: f64 = StandardNormal.sample(rng);
        let mut v = m + sigma * z;
        let u: f64 = rng.gen();
        if u < spike_prob {
            let size: f64 = spike_sigmas + rng.gen_range(-0.5..0.5);
            let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
            v += sign * size * sigma;
        }
        v.round().clamp(0.0, f64::from(self.robot.readings.max)) as u16
    }

    /// One reading of all 8 sensors at `pose`.
    pub fn read_all<R: Rng + ?Sized>(
        &self,
        world: &World,
        pose: Pose,
        rng: &mut R,
    ) -> [u16; N_SENSORS] {
        let m = self.expected_all(world, pose);
        std::array::from_fn(|i| self.sample(m[i], rng))
    }

    /// `n` readings of all 8 sensors at a standing pose (the robot is still).
    pub fn read_many<R: Rng + ?Sized>(
        &self,
        world: &World,
        pose: Pose,
        n: usize,
        rng: &mut R,
    ) -> Vec<[u16; N_SENSORS]> {
        let m = self.expected_all(world, pose);
        (0..n)
            .map(|_| std::array::from_fn(|i| self.sample(m[i], rng)))
            .collect()
    }

    /// The paper's stop: 10 readings and their average per sensor.
    pub fn read_stop<R: Rng + ?Sized>(
        &self,
        world: &World,
        pose: Pose,
        rng: &mut R,
    ) -> (Vec<[u16; N_SENSORS]>, [f32; N_SENSORS]) {
        let readings = self.read_many(world, pose, READINGS_PER_STOP, rng);
        let avg = average(&readings);
        (readings, avg)
    }
}

/// Per-sensor average of readings (the run log's `sensors`).
pub use crate::runlog::log::average;

#[inline]
fn g(d: f64, d0: f64) -> f64 {
    1.0 / ((d + d0) * (d + d0))
}
