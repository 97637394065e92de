//! Periodic pose calibration (paper §VI): when a linear combination of the
//! translational and rotational travel since the last calibration passes a threshold,
//! the robot stops and its pose estimate is "corrected manually" — in simulation, set to
//! the true pose plus a small, seeded placement error.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use crate::constants::MM_PER_COUNT;
use crate::geometry::pose::{wrap_angle, Pose};
use crate::odometry::pose_estimate::{Odometry, Travel};

/// Default threshold, mm of travel (our choice: the paper gives none). With the
/// default wheels' 1 % slip the heading random-walks by about 0.75° (σ) per 500 mm
/// driven straight, so the estimate is put right before the random error grows past a
/// few mm; `gridfuse simulate --recalibrate-mm` changes it.
pub const DEFAULT_RECALIBRATE_MM: f64 = 500.0;
/// Default placement error of a manual correction: σ per position axis, mm.
pub const DEFAULT_PLACEMENT_SIGMA_MM: f64 = 1.0;
/// Default placement error of a manual correction: σ of the heading, degrees.
pub const DEFAULT_PLACEMENT_SIGMA_DEG: f64 = 1.0;

/// When to recalibrate and how well the pose is then put right.
///
/// The criterion (paper §VI) is
/// `MM_PER_COUNT · (a·Σ|Δc_r + Δc_l| + c·Σ|Δc_r − Δc_l|) ≥ threshold_mm`, sums in raw
/// counts since the last calibration. With the defaults a = c = ½ each step adds
/// `max(|Δc_l|, |Δc_r|)` counts, i.e. the criterion is the distance in mm rolled by the
/// busier wheel: 1 mm driven straight and 1 mm of wheel arc turned in place
/// (1/26.5 rad) count the same.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RecalibrationPolicy {
    /// Weight on the translational travel Σ|Δc_r + Δc_l| (dimensionless; default ½).
    pub a: f64,
    /// Weight on the rotational travel Σ|Δc_r − Δc_l| (dimensionless; default ½).
    pub c: f64,
    /// Threshold, mm; 0 (or less) = never recalibrate. Default
    /// [`DEFAULT_RECALIBRATE_MM`].
    pub threshold_mm: f64,
    /// σ of the placement error per position axis, mm (default 1).
    pub placement_sigma_mm: f64,
    /// σ of the placement error of the heading, radians (default 1°).
    pub placement_sigma_rad: f64,
}

impl Default for RecalibrationPolicy {
    fn default() -> Self {
        RecalibrationPolicy::with_threshold_mm(DEFAULT_RECALIBRATE_MM)
    }
}

/// One manual pose correction, for the run log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseCorrection {
    /// The odometry's estimate just before the correction.
    pub before: Pose,
    /// The estimate set by the correction (true pose + placement error).
    pub after: Pose,
    /// The true pose at the correction.
    pub truth: Pose,
    /// The travel that triggered it.
    pub travel: Travel,
    /// The criterion's value at the correction, mm.
    pub measure_mm: f64,
}

impl PoseCorrection {
    /// The correction applied, `after − before`: `[Δx_mm, Δy_mm, Δθ_deg]`, Δθ wrapped to
    /// (−180, 180] (the form of the run log's poses).
    pub fn delta_file(&self) -> [f64; 3] {
        [
            self.after.x - self.before.x,
            self.after.y - self.before.y,
            wrap_angle(self.after.theta - self.before.theta).to_degrees(),
        ]
    }
}

impl RecalibrationPolicy {
    /// a = c = ½, the given threshold (mm; 0 = never), default placement error.
    pub fn with_threshold_mm(threshold_mm: f64) -> Self {
        RecalibrationPolicy {
            a: 0.5,
            c: 0.5,
            threshold_mm,
            placement_sigma_mm: DEFAULT_PLACEMENT_SIGMA_MM,
            placement_sigma_rad: DEFAULT_PLACEMENT_SIGMA_DEG.to_radians(),
        }
    }

    /// Never recalibrate.
    pub fn never() -> Self {
        RecalibrationPolicy::with_threshold_mm(0.0)
    }

    /// Whether the policy ever fires (threshold > 0).
    pub fn enabled(&self) -> bool {
        self.threshold_mm > 0.0
    }

    /// The criterion for `travel`, mm: `MM_PER_COUNT·(a·T + c·R)`.
    pub fn measure_mm(&self, travel: &Travel) -> f64 {
        self.measure_mm_with(travel, MM_PER_COUNT)
    }

    /// [`RecalibrationPolicy::measure_mm`] for a robot with `mm_per_count`.
    pub fn measure_mm_with(&self, travel: &Travel, mm_per_count: f64) -> f64 {
        mm_per_count
            * (self.a * travel.translation_counts as f64 + self.c * travel.rotation_counts as f64)
    }

    /// Whether a calibration is due: enabled and the criterion ≥ the threshold.
    pub fn is_due(&self, travel: &Travel) -> bool {
        self.enabled() && self.measure_mm(travel) >= self.threshold_mm
    }

    /// Calibrates now: sets `odo`'s estimate to `truth` plus a placement error
    /// (independent normals, σ `placement_sigma_mm` per axis and `placement_sigma_rad`;
    /// always three draws from `rng`), zeroes its travel and returns what was done.
    pub fn calibrate<R: Rng + ?Sized>(
        &self,
        odo: &mut Odometry,
        truth: Pose,
        rng: &mut R,
    ) -> PoseCorrection {
        let ex: f64 = rng.sample(StandardNormal);
        let ey: f64 = rng.sample(StandardNormal);
        let et: f64 = rng.sample(StandardNormal);
        let after = Pose::new(
            truth.x + self.placement_sigma_mm * ex,
            truth.y + self.placement_sigma_mm * ey,
            wrap_angle(truth.theta + self.placement_sigma_rad * et),
        );
        let correction = PoseCorrection {
            before: odo.pose,
            after,
            truth,
            travel: odo.travel,
            measure_mm: self.measure_mm_with(&odo.travel, odo.kinematics.mm_per_count),
        };
        odo.reset_pose(after);
        correction
    }

    /// Calibrates if due (see [`RecalibrationPolicy::is_due`]); draws from `rng` only
    /// then. Call it where the robot can stop (e.g. at each sensing stop).
    pub fn check<R: Rng + ?Sized>(
        &self,
        odo: &mut Odometry,
        truth: Pose,
        rng: &mut R,
    ) -> Option<PoseCorrection> {
        if self.enabled()
            && self.measure_mm_with(&odo.travel, odo.kinematics.mm_per_count) >= self.threshold_mm
        {
            Some(self.calibrate(odo, truth, rng))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::odometry::calibration::Calibration;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn default_measure_is_busier_wheel_mm() {
        let p = RecalibrationPolicy::default();
        let mut t = Travel::default();
        t.add(60, 60); // 5 mm straight
        t.add(-24, 24); // 2 mm of wheel arc
        t.add(12, 36); // 3 mm on the right wheel
        assert!((p.measure_mm(&t) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn fires_at_threshold_and_resets() {
        let p = RecalibrationPolicy::with_threshold_mm(10.0);
        let mut odo = Odometry::new(Calibration::nominal(), Pose::default());
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        odo.step(60, 60);
        assert!(p
            .check(&mut odo, Pose::new(5.0, 0.0, 0.0), &mut rng)
            .is_none());
        odo.step(60, 60);
        let truth = Pose::new(10.2, 0.3, 0.01);
        let c = p.check(&mut odo, truth, &mut rng).expect("due at 10 mm");
        assert!((c.measure_mm - 10.0).abs() < 1e-12);
        assert_eq!(c.before, Pose::new(10.0, 0.0, 0.0));
        assert_eq!(odo.pose, c.after);
        assert_eq!(odo.travel, Travel::default());
        // Placement error of the order of its σ (1 mm, 1°), not zero.
        assert!(c.after.distance(truth) > 0.0 && c.after.distance(truth) < 6.0);
        assert!(c.after.heading_error(truth) < 6f64.to_radians());
        let d = c.delta_file();
        assert!((d[0] - (c.after.x - 10.0)).abs() < 1e-12);
    }

    #[test]
    fn zero_threshold_never_fires() {
        let p = RecalibrationPolicy::never();
        let mut odo = Odometry::new(Calibration::nominal(), Pose::default());
        for _ in 0..10_000 {
            odo.step(60, 60);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        assert!(p.check(&mut odo, Pose::default(), &mut rng).is_none());
    }
}
