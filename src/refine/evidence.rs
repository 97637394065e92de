//! What one stop's readings say about the world near the robot, as points for scan
//! matching: **hits** (a surface at the range the reading stands for) and **free**
//! points (the robot's own footprint, and the part of each sensor's axis in front of
//! what it sees).
//!
//! Ranges come from the sensors' calibration curves through the analytic model
//! ([`AnalyticIsm::range_mm`]): the distance at which a perpendicular wood wall on the
//! sensor's axis gives the averaged reading. A turned, off-axis or dark surface reads
//! weaker and so lands farther than it is; a bright one nearer. That bias is the same
//! whenever a surface is seen the same way, which is what matching needs; the blur of
//! the match fields ([`crate::refine::MatchField`]) absorbs the rest.
//!
//! A saturated reading (1023) gives no hit: the surface lies somewhere inside the
//! sensor's first ~20 mm. A reading at or below the floor gives free points along the
//! axis up to [`EvidenceParams::free_beam_mm`] (less than the ~60 mm a wood wall
//! would still be seen at: a dark surface reads nothing from closer).

use crate::constants::{N_SENSORS, ROBOT_RADIUS_MM};
use crate::ism::analytic::AnalyticIsm;
use crate::robot_description::RobotDescription;

/// How readings become points (defaults: [`EvidenceParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvidenceParams {
    /// Readings above this detect a surface, counts (default 20: well above the noise
    /// floor of an empty reading, σ < 1 count).
    pub detect_counts: f32,
    /// Free points along the axis of a sensor that detects nothing reach this far from
    /// the sensor, mm (default 30).
    pub free_beam_mm: f32,
    /// Free points stop this far in front of a detected range, mm (default 6).
    pub free_margin_mm: f32,
    /// Spacing of free points along an axis and over the footprint, mm (default 6).
    pub free_step_mm: f32,
    /// Footprint points lie within this radius of the robot's centre, mm (default 26:
    /// the 29 mm body less a margin for the pose's own error).
    pub footprint_mm: f32,
}

impl Default for EvidenceParams {
    fn default() -> Self {
        EvidenceParams {
            detect_counts: 20.0,
            free_beam_mm: 30.0,
            free_margin_mm: 6.0,
            free_step_mm: 6.0,
            footprint_mm: (ROBOT_RADIUS_MM as f32) - 3.0,
        }
    }
}

/// One stop's evidence in its robot frame (x forward, y left, mm).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StopEvidence {
    /// Surface points, one per detecting sensor.
    pub hits: Vec<[f32; 2]>,
    /// Points the stop shows to be free.
    pub free: Vec<[f32; 2]>,
}

/// Turns readings into [`StopEvidence`].
#[derive(Debug, Clone)]
pub struct EvidenceModel {
    /// Settings.
    pub params: EvidenceParams,
    /// Readings at or above this are saturated (the robot's largest reading), counts.
    saturated: f32,
    /// Readings above this detect a surface: the robot's baseline plus
    /// [`EvidenceParams::detect_counts`], counts.
    detect: f32,
    ranges: AnalyticIsm,
    mounts: [([f32; 2], [f32; 2]); N_SENSORS],
    footprint: Vec<[f32; 2]>,
}

impl EvidenceModel {
    /// The model on the simulator's calibration curves.
    pub fn new(params: EvidenceParams) -> EvidenceModel {
        EvidenceModel::for_robot(&RobotDescription::khepera(), params)
    }

    /// The model on a described robot's mounts and calibration curves. The footprint
    /// follows its body: `footprint_mm` less the Khepera's 29 mm plus the robot's radius.
    pub fn for_robot(robot: &RobotDescription, mut params: EvidenceParams) -> EvidenceModel {
        params.footprint_mm += robot.radius_mm as f32 - ROBOT_RADIUS_MM as f32;
        let mounts = std::array::from_fn(|i| {
            let (p, d) = robot.mount(i);
            ([p[0] as f32, p[1] as f32], [d[0] as f32, d[1] as f32])
        });
        // A square lattice over the footprint disc.
        let step = params.free_step_mm.max(1.0);
        let n = (params.footprint_mm / step).floor() as i32;
        let mut footprint = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                let (x, y) = (i as f32 * step, j as f32 * step);
                if x * x + y * y <= params.footprint_mm * params.footprint_mm {
                    footprint.push([x, y]);
                }
            }
        }
        EvidenceModel {
            params,
            saturated: robot.reading_max(),
            detect: robot.readings.baseline as f32 + params.detect_counts,
            ranges: AnalyticIsm::for_robot(robot),
            mounts,
            footprint,
        }
    }

    /// The evidence of one stop's averaged readings.
    pub fn stop(&self, sensors: &[f32; N_SENSORS]) -> StopEvidence {
        let p = &self.params;
        let mut ev = StopEvidence {
            hits: Vec::new(),
            free: self.footprint.clone(),
        };
        for i in 0..N_SENSORS {
            let s = sensors[i];
            let (pos, dir) = self.mounts[i];
            let free_to = if s >= self.saturated {
                0.0
            } else if s > self.detect {
                let r = self.ranges.range_mm(i, s);
                ev.hits.push([pos[0] + r * dir[0], pos[1] + r * dir[1]]);
                r - p.free_margin_mm
            } else {
                p.free_beam_mm
            };
            let mut d = p.free_step_mm;
            while d <= free_to {
                ev.free.push([pos[0] + d * dir[0], pos[1] + d * dir[1]]);
                d += p.free_step_mm;
            }
        }
        ev
    }
}

impl Default for EvidenceModel {
    fn default() -> Self {
        EvidenceModel::new(EvidenceParams::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::IrModel;

    #[test]
    fn a_wall_ahead_gives_hits_at_its_distance_and_free_points_before_it() {
        let ir = IrModel::default();
        let m = EvidenceModel::default();
        let mut s = [0.0f32; N_SENSORS];
        s[2] = ir.response_curve(2, 35.0) as f32;
        s[3] = ir.response_curve(3, 35.0) as f32;
        let ev = m.stop(&s);
        assert_eq!(ev.hits.len(), 2);
        for h in &ev.hits {
            // Front sensors sit at ±13° on the 29 mm body and point forward.
            assert!(
                (h[0] - (29.0 * 13f32.to_radians().cos() + 35.0)).abs() < 0.5,
                "{h:?}"
            );
        }
        assert!(ev
            .free
            .iter()
            .all(|f| f[0] < 29.0 + 35.0 - 5.0 || f[1].abs() > 20.0));
        // Nothing under a saturated sensor.
        s[2] = 1023.0;
        assert_eq!(m.stop(&s).hits.len(), 1);
    }
}
