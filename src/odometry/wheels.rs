//! The true wheels of the simulated Khepera: systematic errors (unequal wheel
//! diameters E_d, wrong wheelbase E_b) and stochastic slip, and the true motion they
//! produce for one step of encoder counts (paper §III-B; README, the simulator and odometry).
//!
//! The odometry ([`crate::odometry`]) sees only the encoder counts; this module is what
//! the floor does with them. The two differ by exactly the errors named here.
//!
//! Motion is in discrete steps (paper §III: the robot fully stops after each step).
//! Within a step both wheels are taken to turn at constant speed, so the robot centre
//! follows one circular arc (or a straight line); [`WheelParams::step`] integrates that
//! arc exactly, for any step size.

use rand::Rng;
use rand_distr::StandardNormal;

use crate::constants::WHEELBASE_MM;
use crate::error::{Error, Result};
use crate::geometry::pose::{wrap_angle, Pose};
use crate::odometry::kinematics::Kinematics;

/// Default E_d = D_R/D_L: the right wheel 1 % larger than the left (our choice).
/// Uncorrected, with the default E_b, a straight path bends left by 1.05° per 100 mm
/// (1.84·10⁻⁴ rad/mm): the dominant systematic error.
pub const DEFAULT_ED: f64 = 1.01;
/// Default E_b = b_actual/b_nominal: the wheels touch the floor about 1 mm further apart
/// than the nominal 53 mm (our choice; the Khepera's wheels are a few mm wide).
/// Uncorrected, every commanded 90° turn comes out 1.76° short.
pub const DEFAULT_EB: f64 = 1.02;
/// Default slip: standard deviation of each wheel's relative travel error per step
/// (our choice: 1 %, i.e. 0.05 mm on a 5 mm step). The heading then random-walks by
/// about 1.3 mrad per 5 mm step, ≈ 1.1° per √metre, so over a 1000-stop run the random
/// error still needs the periodic recalibration of paper §VI. Sized so that UMBmark with
/// its defaults (5 runs each way on a 500 mm square, 2 passes) recovers E_d to ±0.002
/// and E_b to ±0.01 with E_max,syst reduced ≥ 5×: in 1200 seeded trials over the E_d ∈
/// {0.99, 1.005, 1.02} × E_b ∈ {0.97, 1.03} grid, worst errors 0.0008 and 0.005 and worst
/// reduction 5.7× (median 26×). At 2 % slip the same holds with 20 runs on a 600 mm
/// square; with 5 runs on 500 mm about 6 % of trials reduce E_max,syst less than 5×.
pub const DEFAULT_SLIP: f64 = 0.01;

/// The true wheels: systematic errors and slip. Defaults: [`DEFAULT_ED`],
/// [`DEFAULT_EB`], [`DEFAULT_SLIP`].
///
/// For one step of encoder counts (Δc_l, Δc_r) (exact integers: what the wheels turned)
/// the distance each wheel actually rolls is
/// `Δc × MM_PER_COUNT × diameter factor × (1 + slip·N(0,1))`, with diameter factors
/// `2/(E_d+1)` (left) and `2E_d/(E_d+1)` (right), so their ratio is E_d and their mean
/// is 1 (the nominal counts-to-mm scale is exact on average, as paper (5)–(6) assume).
/// The actual wheelbase is `E_b × WHEELBASE_MM`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WheelParams {
    /// E_d = D_R/D_L, right over left wheel diameter (dimensionless, > 0; 1 = equal).
    pub ed: f64,
    /// E_b = b_actual/b_nominal (dimensionless, > 0; 1 = nominal 53 mm wheelbase).
    pub eb: f64,
    /// Standard deviation of each wheel's relative travel error per step
    /// (dimensionless, ≥ 0; 0.01 = 1 % of the step's travel; 0 = no slip).
    pub slip: f64,
}

impl Default for WheelParams {
    fn default() -> Self {
        WheelParams {
            ed: DEFAULT_ED,
            eb: DEFAULT_EB,
            slip: DEFAULT_SLIP,
        }
    }
}

impl WheelParams {
    /// Perfect wheels: E_d = E_b = 1, no slip (odometry is then exact up to the
    /// Euler integration of the wheel model).
    pub fn ideal() -> Self {
        WheelParams {
            ed: 1.0,
            eb: 1.0,
            slip: 0.0,
        }
    }

    /// Checks E_d > 0, E_b > 0, slip ≥ 0, all finite; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let check = |name: &str, v: f64, allow_zero: bool| -> Result<()> {
            if !v.is_finite() || v < 0.0 || (!allow_zero && v == 0.0) {
                let bound = if allow_zero { "≥ 0" } else { "> 0" };
                return Err(Error::Usage(format!(
                    "wheel parameter {name} = {v}: must be finite and {bound}"
                )));
            }
            Ok(())
        };
        check("ed", self.ed, false)?;
        check("eb", self.eb, false)?;
        check("slip", self.slip, true)?;
        let (lo, hi) = crate::limits::WHEEL_RATIO_RANGE;
        for (name, v) in [("ed", self.ed), ("eb", self.eb)] {
            crate::limits::check_range(&format!("wheel parameter {name}"), v, lo, hi)?;
        }
        crate::limits::check_range("wheel parameter slip", self.slip, 0.0, 0.5)
    }

    /// Left wheel's diameter relative to nominal, `2/(E_d+1)`.
    pub fn left_factor(&self) -> f64 {
        2.0 / (self.ed + 1.0)
    }

    /// Right wheel's diameter relative to nominal, `2E_d/(E_d+1)`.
    pub fn right_factor(&self) -> f64 {
        2.0 * self.ed / (self.ed + 1.0)
    }

    /// Actual wheelbase, mm: `E_b × WHEELBASE_MM`.
    pub fn wheelbase_mm(&self) -> f64 {
        self.eb * WHEELBASE_MM
    }

    /// Actual wheelbase of a robot with drive geometry `kin`, mm: `E_b × b`.
    pub fn wheelbase_mm_with(&self, kin: &Kinematics) -> f64 {
        self.eb * kin.wheelbase_mm
    }

    /// The distances (left, right) in mm that the wheels actually roll for encoder
    /// counts (Δc_l, Δc_r), slip included. Always draws two standard normals from
    /// `rng` (also when slip is 0 or a count is 0), so the random stream does not
    /// depend on the path.
    pub fn wheel_travel_mm<R: Rng + ?Sized>(
        &self,
        dc_l: i32,
        dc_r: i32,
        rng: &mut R,
    ) -> (f64, f64) {
        self.wheel_travel_mm_with(&Kinematics::KHEPERA, dc_l, dc_r, rng)
    }

    /// [`WheelParams::wheel_travel_mm`] for a robot with drive geometry `kin`.
    pub fn wheel_travel_mm_with<R: Rng + ?Sized>(
        &self,
        kin: &Kinematics,
        dc_l: i32,
        dc_r: i32,
        rng: &mut R,
    ) -> (f64, f64) {
        let n_l: f64 = rng.sample(StandardNormal);
        let n_r: f64 = rng.sample(StandardNormal);
        // A wheel never rolls backwards against its own turning: clamp the factor at 0
        // (only reachable for slip ≳ 0.3).
        let f_l = (1.0 + self.slip * n_l).max(0.0);
        let f_r = (1.0 + self.slip * n_r).max(0.0);
        (
            f64::from(dc_l) * kin.mm_per_count * self.left_factor() * f_l,
            f64::from(dc_r) * kin.mm_per_count * self.right_factor() * f_r,
        )
    }

    /// The true pose after one step of encoder counts (Δc_l, Δc_r) from the true pose
    /// `pose`. Wheel travel as in [`WheelParams::wheel_travel_mm`]; the motion is
    /// integrated exactly as an arc (see [`arc_step`]). θ of the result is wrapped to
    /// (−π, π].
    pub fn step<R: Rng + ?Sized>(&self, pose: Pose, dc_l: i32, dc_r: i32, rng: &mut R) -> Pose {
        self.step_with(&Kinematics::KHEPERA, pose, dc_l, dc_r, rng)
    }

    /// [`WheelParams::step`] for a robot with drive geometry `kin`.
    pub fn step_with<R: Rng + ?Sized>(
        &self,
        kin: &Kinematics,
        pose: Pose,
        dc_l: i32,
        dc_r: i32,
        rng: &mut R,
    ) -> Pose {
        let (s_l, s_r) = self.wheel_travel_mm_with(kin, dc_l, dc_r, rng);
        arc_step(pose, s_l, s_r, self.wheelbase_mm_with(kin))
    }
}

/// Exact differential-drive motion for wheel travels `s_l`, `s_r` (mm) with wheelbase
/// `b_mm`, both wheels at constant speed: the centre moves `d = (s_l+s_r)/2` along a
/// circular arc turning `Δθ = (s_r−s_l)/b` (counter-clockwise positive), i.e. by the
/// chord `d·sinc(Δθ/2)` in the direction `θ + Δθ/2`. Straight and turn-in-place steps
/// are special cases. θ of the result is wrapped to (−π, π].
pub fn arc_step(pose: Pose, s_l: f64, s_r: f64, b_mm: f64) -> Pose {
    let d = 0.5 * (s_l + s_r);
    let dth = (s_r - s_l) / b_mm;
    let half = 0.5 * dth;
    // sin(h)/h, with its series near 0 (error < 1e-20 below 1e-4).
    let sinc = if half.abs() < 1e-4 {
        1.0 - half * half / 6.0
    } else {
        half.sin() / half
    };
    let chord = d * sinc;
    let dir = pose.theta + half;
    Pose::new(
        pose.x + chord * dir.cos(),
        pose.y + chord * dir.sin(),
        wrap_angle(pose.theta + dth),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn factors_keep_ratio_and_mean() {
        let w = WheelParams {
            ed: 1.02,
            eb: 1.0,
            slip: 0.0,
        };
        assert!((w.right_factor() / w.left_factor() - 1.02).abs() < 1e-12);
        assert!((0.5 * (w.right_factor() + w.left_factor()) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ideal_straight_and_turn() {
        let w = WheelParams::ideal();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let p = w.step(Pose::new(10.0, 20.0, 0.0), 60, 60, &mut rng);
        assert!((p.x - 15.0).abs() < 1e-12 && (p.y - 20.0).abs() < 1e-12 && p.theta.abs() < 1e-15);
        // Turn in place by 60 counts each way: Δθ = 2·5 mm / 53 mm, no translation.
        let q = w.step(Pose::new(0.0, 0.0, 0.0), -60, 60, &mut rng);
        assert!((q.theta - 10.0 / 53.0).abs() < 1e-12);
        assert!(q.x.abs() < 1e-12 && q.y.abs() < 1e-12);
    }

    #[test]
    fn arc_is_exact_for_a_quarter_circle() {
        // Centre on a circle of radius 100 mm: wheels on radii 73.5 and 126.5.
        let b = 53.0;
        let r = 100.0;
        let phi = std::f64::consts::FRAC_PI_2;
        let p = arc_step(Pose::default(), (r - b / 2.0) * phi, (r + b / 2.0) * phi, b);
        assert!((p.x - r).abs() < 1e-9 && (p.y - r).abs() < 1e-9);
        assert!((p.theta - phi).abs() < 1e-12);
        // The same arc in 1000 small steps lands at the same place.
        let mut q = Pose::default();
        for _ in 0..1000 {
            q = arc_step(
                q,
                (r - b / 2.0) * phi / 1000.0,
                (r + b / 2.0) * phi / 1000.0,
                b,
            );
        }
        assert!(q.distance(p) < 1e-9 && (q.theta - p.theta).abs() < 1e-12);
    }

    #[test]
    fn larger_right_wheel_curves_left() {
        let w = WheelParams {
            ed: 1.01,
            eb: 1.0,
            slip: 0.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut p = Pose::default();
        for _ in 0..100 {
            p = w.step(p, 60, 60, &mut rng);
        }
        assert!(p.theta > 0.0 && p.y > 0.0);
    }

    #[test]
    fn wider_wheelbase_under_turns() {
        let w = WheelParams {
            ed: 1.0,
            eb: 1.05,
            slip: 0.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let p = w.step(Pose::default(), -60, 60, &mut rng);
        assert!((p.theta - 10.0 / (53.0 * 1.05)).abs() < 1e-12);
    }

    #[test]
    fn slip_is_seeded_and_zero_mean() {
        let w = WheelParams {
            ed: 1.0,
            eb: 1.0,
            slip: 0.02,
        };
        let run = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..4000)
                .map(|_| w.wheel_travel_mm(60, 60, &mut rng).0)
                .sum::<f64>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        // Mean 5 mm per step; σ of the mean over 4000 steps = 0.1/√4000 ≈ 0.0016 mm.
        assert!((run(7) / 4000.0 - 5.0).abs() < 0.01);
    }

    #[test]
    fn validate_names_bad_field() {
        let e = WheelParams {
            ed: 0.0,
            ..WheelParams::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("ed"));
        let e = WheelParams {
            slip: f64::NAN,
            ..WheelParams::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("slip"));
        assert!(WheelParams::default().validate().is_ok());
    }
}
