//! The kinematic wheel model of paper §IV-B, equations (1)–(3), with the UMBmark
//! corrections (4)–(6) applied from a [`Calibration`].
//!
//! Our convention (ARCHITECTURE.md): θ counter-clockwise from +x, so with θ_paper = π/2 − θ the
//! paper's equations become
//!
//! ```text
//! Δx = d·cos θ,   Δy = d·sin θ,   Δθ = (Δc_r − Δc_l)/b,   d = (Δc_l + Δc_r)/2
//! ```
//!
//! with θ taken at the start of the step (the paper's small-step, Euler form). Counts are
//! converted to mm with [`MM_PER_COUNT`] before use, and `b` is in mm.
//! [`paper_wheel_model`] is the paper's own form, kept literally so a test can show the
//! two agree.

use crate::constants::MM_PER_COUNT;
use crate::geometry::pose::{wrap_angle, Pose};
use crate::odometry::calibration::Calibration;
use crate::odometry::kinematics::Kinematics;

/// Encoder counts to mm (paper §II: 1/12 mm per count).
pub fn counts_to_mm(counts: f64) -> f64 {
    counts * MM_PER_COUNT
}

/// Paper (1)–(3) in our convention for wheel travels `s_l`, `s_r` (mm, already corrected)
/// and wheelbase `b_mm`: `Δx = d cos θ, Δy = d sin θ, Δθ = (s_r − s_l)/b`, θ at the start
/// of the step. θ of the result is wrapped to (−π, π].
pub fn wheel_model_step(pose: Pose, s_l: f64, s_r: f64, b_mm: f64) -> Pose {
    let d = 0.5 * (s_l + s_r);
    let (sin, cos) = pose.theta.sin_cos();
    Pose::new(
        pose.x + d * cos,
        pose.y + d * sin,
        wrap_angle(pose.theta + (s_r - s_l) / b_mm),
    )
}

/// One odometry step: encoder counts (Δc_l, Δc_r) corrected by `cal` (paper (5)–(6)),
/// converted to mm, and integrated by [`wheel_model_step`] with the corrected wheelbase
/// `E_b·b` (paper (4)). With [`Calibration::nominal`] this is the plain wheel model.
pub fn odometry_step(pose: Pose, dc_l: i32, dc_r: i32, cal: &Calibration) -> Pose {
    odometry_step_with(pose, dc_l, dc_r, cal, &Kinematics::KHEPERA)
}

/// [`odometry_step`] for a robot with drive geometry `kin` (its nominal wheelbase and
/// mm per count).
pub fn odometry_step_with(
    pose: Pose,
    dc_l: i32,
    dc_r: i32,
    cal: &Calibration,
    kin: &Kinematics,
) -> Pose {
    let (c_l, c_r) = cal.correct_counts(f64::from(dc_l), f64::from(dc_r));
    wheel_model_step(
        pose,
        c_l * kin.mm_per_count,
        c_r * kin.mm_per_count,
        cal.eb * kin.wheelbase_mm,
    )
}

/// A pose in the paper's convention: x, y as ours (mm or counts, as the caller chooses),
/// heading measured from +y, clockwise (radians). `θ_paper = π/2 − θ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPose {
    /// x (same axis and unit as [`Pose::x`]).
    pub x: f64,
    /// y (same axis and unit as [`Pose::y`]).
    pub y: f64,
    /// Heading, radians clockwise from +y.
    pub theta: f64,
}

impl PaperPose {
    /// From our pose: θ_paper = π/2 − θ.
    pub fn from_pose(p: Pose) -> Self {
        PaperPose {
            x: p.x,
            y: p.y,
            theta: std::f64::consts::FRAC_PI_2 - p.theta,
        }
    }

    /// To our pose: θ = π/2 − θ_paper, wrapped to (−π, π].
    pub fn to_pose(self) -> Pose {
        Pose::new(
            self.x,
            self.y,
            wrap_angle(std::f64::consts::FRAC_PI_2 - self.theta),
        )
    }
}

/// Paper equations (1)–(3) literally, θ clockwise from +y:
///
/// ```text
/// Δx = (Δc_l + Δc_r)/2 · sin θ      (1)
/// Δy = (Δc_l + Δc_r)/2 · cos θ      (2)
/// Δθ = (Δc_l − Δc_r)/b              (3)
/// ```
///
/// `dc_l`, `dc_r` and `b` in one unit (counts or mm; apply (4)–(6) before calling if
/// wanted). The heading is not wrapped.
pub fn paper_wheel_model(p: PaperPose, dc_l: f64, dc_r: f64, b: f64) -> PaperPose {
    let half_sum = (dc_l + dc_r) / 2.0;
    PaperPose {
        x: p.x + half_sum * p.theta.sin(),
        y: p.y + half_sum * p.theta.cos(),
        theta: p.theta + (dc_l - dc_r) / b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_step_in_heading_direction() {
        let p = odometry_step(
            Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            60,
            60,
            &Calibration::nominal(),
        );
        assert!(p.x.abs() < 1e-12 && (p.y - 5.0).abs() < 1e-12);
    }

    #[test]
    fn right_wheel_forward_turns_ccw() {
        let p = odometry_step(Pose::default(), 0, 12, &Calibration::nominal());
        assert!((p.theta - 1.0 / 53.0).abs() < 1e-12);
        assert!((p.x - 0.5).abs() < 1e-12 && p.y.abs() < 1e-12);
    }
}
