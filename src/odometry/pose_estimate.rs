//! The "sample model" of paper §IV-A: one most likely pose, tracked by odometry, and its
//! quality measure — the travel since the last calibration, split into a translational
//! part Σ|Δc_r + Δc_l| and a rotational part Σ|Δc_r − Δc_l| (raw encoder counts).

use serde::{Deserialize, Serialize};

use crate::geometry::pose::Pose;
use crate::odometry::calibration::Calibration;
use crate::odometry::kinematics::Kinematics;
use crate::odometry::wheel_model::odometry_step_with;

/// Travel since the last calibration, in raw encoder counts (paper §IV-A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Travel {
    /// Σ|Δc_r + Δc_l| over the steps since the last calibration, counts
    /// (twice the centre's path length in counts).
    pub translation_counts: u64,
    /// Σ|Δc_r − Δc_l| over the steps since the last calibration, counts
    /// (b·Σ|Δθ| in counts).
    pub rotation_counts: u64,
    /// Steps since the last calibration.
    pub steps: u64,
}

impl Travel {
    /// Adds one step of counts (Δc_l, Δc_r).
    pub fn add(&mut self, dc_l: i32, dc_r: i32) {
        let (l, r) = (i64::from(dc_l), i64::from(dc_r));
        self.translation_counts += (r + l).unsigned_abs();
        self.rotation_counts += (r - l).unsigned_abs();
        self.steps += 1;
    }
}

/// The robot's own pose estimate: the calibrated wheel model integrated from a start
/// pose, plus the travel since the last calibration (the estimate's quality measure).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Correction applied to every step (paper (4)–(6)); nominal = none.
    pub calibration: Calibration,
    /// Current estimate, mm / rad (world frame, θ CCW from +x).
    pub pose: Pose,
    /// Travel since the last calibration (or since the start).
    pub travel: Travel,
    /// The nominal drive geometry the counts are integrated with.
    pub kinematics: Kinematics,
}

impl Odometry {
    /// Starts at `start` (known exactly, as at the start of a run) with zero travel.
    pub fn new(calibration: Calibration, start: Pose) -> Self {
        Odometry::with_kinematics(calibration, start, Kinematics::KHEPERA)
    }

    /// [`Odometry::new`] for a robot with drive geometry `kinematics`.
    pub fn with_kinematics(calibration: Calibration, start: Pose, kinematics: Kinematics) -> Self {
        Odometry {
            calibration,
            pose: start,
            travel: Travel::default(),
            kinematics,
        }
    }

    /// Integrates one step of encoder counts (Δc_l, Δc_r) and adds it to the travel.
    pub fn step(&mut self, dc_l: i32, dc_r: i32) {
        self.pose = odometry_step_with(self.pose, dc_l, dc_r, &self.calibration, &self.kinematics);
        self.travel.add(dc_l, dc_r);
    }

    /// Sets the estimate to `pose` (a pose calibration, paper §VI) and zeroes the travel.
    pub fn reset_pose(&mut self, pose: Pose) {
        self.pose = pose;
        self.travel = Travel::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn travel_counts_translation_and_rotation() {
        let mut o = Odometry::new(Calibration::nominal(), Pose::default());
        o.step(60, 60);
        o.step(-30, 30);
        o.step(-10, -20);
        assert_eq!(o.travel.translation_counts, 120 + 30);
        assert_eq!(o.travel.rotation_counts, 60 + 10);
        assert_eq!(o.travel.steps, 3);
        o.reset_pose(Pose::new(1.0, 2.0, 0.0));
        assert_eq!(o.travel, Travel::default());
        assert_eq!(o.pose, Pose::new(1.0, 2.0, 0.0));
    }
}
