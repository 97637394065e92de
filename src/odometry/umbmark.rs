//! UMBmark, Borenstein & Feng's bidirectional square-path experiment (1996), in
//! simulation: estimate E_d and E_b from the end-position errors of n square runs
//! clockwise and n counter-clockwise (paper §IV-B; README, the simulator and odometry).
//!
//! # The experiment in our frame
//!
//! Each run starts at the origin heading +x (θ = 0), true pose = odometry pose. The robot
//! steers by its own odometry (with the calibration under test), so it believes it drives
//! an exact L×L square and returns to the start: counter-clockwise through (L,0), (L,L),
//! (0,L), turning left 90° at each corner; clockwise through (L,0), (L,−L), (0,−L),
//! turning right; four legs and four turns, ending at θ = 0 again. Legs are driven in
//! steps of at most `max_step_counts` per wheel (60 counts = 5 mm), each ending in a full
//! stop (paper §III), turns on the spot. The true motion comes from
//! [`WheelParams::step`]. At the end, ε = true − odometry (x, y); x_cg, y_cg are the
//! means of ε per direction.
//!
//! # Signs, derived for this frame
//!
//! Let β be the heading the robot gains on one leg (counter-clockwise positive; E_d > 1,
//! a larger right wheel, curves left, β > 0) and α the angle by which each 90° turn comes
//! out short (E_b > 1 under-turns, α > 0), so a left turn has heading error −α and a right
//! turn +α. To first order a heading error δ at a corner P rotates the rest of the path,
//! moving the end by δ·ẑ×(P_end − P); the sideways offset βL/2 that each leg's own curve
//! adds at its end sums to zero over the four legs. Summing over the corners (L,0),
//! (L,±L), (0,±L):
//!
//! ```text
//! CCW: ε = (β − α)·( 2L, −2L)        CW: ε = (β + α)·(−2L, −2L)
//! ```
//!
//! hence Borenstein's formulas hold in our frame unchanged, and their y twins as well:
//!
//! ```text
//! α = (x_cg,cw + x_cg,ccw)/(−4L) = (y_cg,cw − y_cg,ccw)/(−4L)
//! β = (x_cg,cw − x_cg,ccw)/(−4L) = (y_cg,cw + y_cg,ccw)/(−4L)
//! ```
//!
//! We use the mean of the x and the y form of each (both see the same systematic error;
//! their random parts are partly independent). Then `R = (L/2)/sin(β/2)`,
//! `E_d = (R + b/2)/(R − b/2)` and `E_b = (π/2)/(π/2 − α)`, with b the best estimate of
//! the true wheelbase (the believed one times the E_b just estimated). The test
//! `tests/it/odometry_umbmark.rs` proves the signs by injecting known E_d, E_b of both signs
//! and recovering them.
//!
//! # Passes
//!
//! The formulas are first-order: with E_d = 1.02 one leg bends by ~12° and the estimate
//! of one pass is off by ~10 % of E_d − 1. So [`umbmark`] iterates: pass k runs the
//! experiment with the calibration of pass k−1 applied and measures the residual E_d, E_b,
//! which compose by multiplication ([`Calibration::compose`]). The residual of the last
//! pass is small, so its first-order error is negligible and only the random error of one
//! pass remains. Two passes by default. E_max,syst "before" is the first pass (the
//! starting calibration, nominal by default); "after" is one more experiment with the
//! final calibration.

use rand::Rng;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::geometry::pose::{wrap_angle, Pose};
use crate::odometry::calibration::Calibration;
use crate::odometry::kinematics::Kinematics;
use crate::odometry::pose_estimate::Odometry;
use crate::odometry::wheels::WheelParams;

/// Default square side L, mm (our choice: fits a Khepera arena of ~800 mm with room for
/// the uncorrected drift; Borenstein uses 4 m for full-size robots).
pub const DEFAULT_SIDE_MM: f64 = 500.0;
/// Default runs per direction n (Borenstein: 5).
pub const DEFAULT_RUNS: usize = 5;
/// Default number of estimation passes (see the module docs).
pub const DEFAULT_PASSES: usize = 2;
/// Default largest step, encoder counts per wheel (60 counts = 5 mm).
pub const DEFAULT_STEP_COUNTS: i32 = 60;

/// Odometry steering uses this look-ahead to pull back onto the leg's line, mm.
const LOOKAHEAD_MM: f64 = 50.0;
/// Safety cap on steps per leg or turn (a 500 mm leg takes ~100).
const MAX_STEPS_PER_SEGMENT: usize = 1_000_000;

/// Direction of a square run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Clockwise: right turns, through (L,0), (L,−L), (0,−L).
    Cw,
    /// Counter-clockwise: left turns, through (L,0), (L,L), (0,L).
    Ccw,
}

/// Parameters of the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UmbmarkConfig {
    /// Square side L, mm (default [`DEFAULT_SIDE_MM`]).
    pub side_mm: f64,
    /// Runs per direction n (default [`DEFAULT_RUNS`]).
    pub runs: usize,
    /// Estimation passes, ≥ 1 (default [`DEFAULT_PASSES`]).
    pub passes: usize,
    /// Largest step, counts per wheel (default [`DEFAULT_STEP_COUNTS`]).
    pub max_step_counts: i32,
    /// The robot's nominal drive geometry (default: the Khepera's).
    #[serde(skip)]
    pub kinematics: Kinematics,
}

impl Default for UmbmarkConfig {
    fn default() -> Self {
        UmbmarkConfig {
            side_mm: DEFAULT_SIDE_MM,
            runs: DEFAULT_RUNS,
            passes: DEFAULT_PASSES,
            max_step_counts: DEFAULT_STEP_COUNTS,
            kinematics: Kinematics::KHEPERA,
        }
    }
}

impl UmbmarkConfig {
    /// Checks the parameters; errors are [`Error::Usage`] naming the option.
    pub fn validate(&self) -> Result<()> {
        let b = self.kinematics.wheelbase_mm;
        if !(self.side_mm.is_finite() && self.side_mm >= 2.0 * b) {
            return Err(Error::Usage(format!(
                "side-mm = {}: must be finite and at least {} mm (two wheelbases)",
                self.side_mm,
                2.0 * b
            )));
        }
        if self.runs == 0 {
            return Err(Error::Usage("runs must be at least 1".into()));
        }
        if self.passes == 0 {
            return Err(Error::Usage("passes must be at least 1".into()));
        }
        crate::limits::check_count("runs", self.runs as u64, 1000)?;
        crate::limits::check_count("passes", self.passes as u64, 10)?;
        if self.side_mm > crate::limits::MAX_WORLD_MM {
            return Err(Error::Usage(format!(
                "side-mm = {}: at most {} mm (a fixed limit of gridfuse)",
                self.side_mm,
                crate::limits::MAX_WORLD_MM
            )));
        }
        if !(1..=10_000).contains(&self.max_step_counts) {
            return Err(Error::Usage(format!(
                "step counts = {}: must be in 1..=10000",
                self.max_step_counts
            )));
        }
        Ok(())
    }
}

/// The end of one square run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunEnd {
    /// Direction driven.
    pub direction: Direction,
    /// True end pose.
    pub truth: Pose,
    /// The odometry's end pose (≈ the origin: the robot steered by it).
    pub odometry: Pose,
    /// Steps driven.
    pub steps: usize,
}

impl RunEnd {
    /// ε = true − odometry: `[x_mm, y_mm, θ_rad]`, θ wrapped to (−π, π].
    pub fn error(&self) -> [f64; 3] {
        [
            self.truth.x - self.odometry.x,
            self.truth.y - self.odometry.y,
            wrap_angle(self.truth.theta - self.odometry.theta),
        ]
    }
}

/// The robot during a run: true pose, odometry, wheels and random stream.
struct Runner<'a, R: Rng + ?Sized> {
    wheels: &'a WheelParams,
    kin: Kinematics,
    truth: Pose,
    odo: Odometry,
    max_counts: i32,
    steps: usize,
    rng: &'a mut R,
}

impl<R: Rng + ?Sized> Runner<'_, R> {
    fn step(&mut self, dc_l: i32, dc_r: i32) {
        self.truth = self
            .wheels
            .step_with(&self.kin, self.truth, dc_l, dc_r, self.rng);
        self.odo.step(dc_l, dc_r);
        self.steps += 1;
    }

    /// Counts that make the odometry see corrected wheel travels (s_l, s_r) mm, scaled
    /// down to the step limit.
    fn counts_for(&self, s_l: f64, s_r: f64) -> (i32, i32) {
        let cal = &self.odo.calibration;
        let mm = self.kin.mm_per_count;
        let mut c_l = s_l / (mm * cal.left_factor());
        let mut c_r = s_r / (mm * cal.right_factor());
        let big = c_l.abs().max(c_r.abs());
        let limit = f64::from(self.max_counts);
        if big > limit {
            c_l *= limit / big;
            c_r *= limit / big;
        }
        // |c| ≤ max_counts ≤ 10_000 here, so the casts are exact.
        (c_l.round() as i32, c_r.round() as i32)
    }

    /// Drives, by odometry, along the line from `corner` with heading `heading` until
    /// `length` mm along it are covered.
    fn leg(&mut self, corner: [f64; 2], heading: f64, length: f64) {
        let (uy, ux) = heading.sin_cos();
        let b = self.odo.calibration.eb * self.kin.wheelbase_mm;
        let tol = 0.5 * self.kin.mm_per_count;
        for _ in 0..MAX_STEPS_PER_SEGMENT {
            let rx = self.odo.pose.x - corner[0];
            let ry = self.odo.pose.y - corner[1];
            let remaining = length - (rx * ux + ry * uy);
            if remaining <= tol {
                return;
            }
            let lateral = ux * ry - uy * rx; // left of the line positive
            let target = heading - (lateral / LOOKAHEAD_MM).atan();
            let dth = wrap_angle(target - self.odo.pose.theta).clamp(-0.2, 0.2);
            let d = remaining.min(f64::from(self.max_counts) * self.kin.mm_per_count);
            let (c_l, c_r) = self.counts_for(d - 0.5 * dth * b, d + 0.5 * dth * b);
            if c_l == 0 && c_r == 0 {
                return;
            }
            self.step(c_l, c_r);
        }
    }

    /// Turns on the spot, by odometry, to `heading`.
    fn turn_to(&mut self, heading: f64) {
        let b = self.odo.calibration.eb * self.kin.wheelbase_mm;
        for _ in 0..MAX_STEPS_PER_SEGMENT {
            let e = wrap_angle(heading - self.odo.pose.theta);
            let s = 0.5 * e * b;
            let (c_l, c_r) = self.counts_for(-s, s);
            if c_l == 0 && c_r == 0 {
                return;
            }
            self.step(c_l, c_r);
        }
    }
}

/// Drives one square run from the origin (θ = 0) by odometry with calibration `cal`,
/// the true motion from `wheels`; returns the true and odometry end poses.
pub fn drive_square<R: Rng + ?Sized>(
    wheels: &WheelParams,
    cal: &Calibration,
    direction: Direction,
    side_mm: f64,
    max_step_counts: i32,
    rng: &mut R,
) -> RunEnd {
    drive_square_with(
        &Kinematics::KHEPERA,
        wheels,
        cal,
        direction,
        side_mm,
        max_step_counts,
        rng,
    )
}

/// [`drive_square`] for a robot with drive geometry `kin`.
pub fn drive_square_with<R: Rng + ?Sized>(
    kin: &Kinematics,
    wheels: &WheelParams,
    cal: &Calibration,
    direction: Direction,
    side_mm: f64,
    max_step_counts: i32,
    rng: &mut R,
) -> RunEnd {
    let turn = match direction {
        Direction::Ccw => std::f64::consts::FRAC_PI_2,
        Direction::Cw => -std::f64::consts::FRAC_PI_2,
    };
    let mut runner = Runner {
        wheels,
        kin: *kin,
        truth: Pose::default(),
        odo: Odometry::with_kinematics(*cal, Pose::default(), *kin),
        max_counts: max_step_counts,
        steps: 0,
        rng,
    };
    let mut corner = [0.0, 0.0];
    for i in 0..4 {
        let heading = turn * i as f64;
        runner.leg(corner, heading, side_mm);
        corner = [
            corner[0] + side_mm * heading.cos(),
            corner[1] + side_mm * heading.sin(),
        ];
        runner.turn_to(wrap_angle(turn * (i + 1) as f64));
    }
    RunEnd {
        direction,
        truth: runner.truth,
        odometry: runner.odo.pose,
        steps: runner.steps,
    }
}

/// One bidirectional square-path experiment: n runs each way with one calibration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Experiment {
    /// The calibration the odometry used.
    pub calibration: Calibration,
    /// Square side L, mm.
    pub side_mm: f64,
    /// Clockwise runs.
    pub cw: Vec<RunEnd>,
    /// Counter-clockwise runs.
    pub ccw: Vec<RunEnd>,
    /// The robot's nominal drive geometry.
    #[serde(skip)]
    pub kinematics: Kinematics,
}

/// What one experiment says about the calibration it ran with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// α: how far short each 90° turn came out, radians (> 0: E_b too small believed).
    pub alpha_rad: f64,
    /// β: heading gained per leg, radians CCW (> 0: right wheel larger than believed).
    pub beta_rad: f64,
    /// R = (L/2)/sin(β/2), mm (signed like β; infinite for β = 0).
    pub radius_mm: f64,
    /// The residual (true over believed) E_d and E_b.
    pub residual: Calibration,
    /// The calibration used, refined by the residual.
    pub calibration: Calibration,
}

impl Experiment {
    /// Runs n squares clockwise then n counter-clockwise (alternating CW, CCW, …) with
    /// calibration `cal`.
    pub fn run<R: Rng + ?Sized>(
        wheels: &WheelParams,
        cal: &Calibration,
        cfg: &UmbmarkConfig,
        rng: &mut R,
    ) -> Self {
        let mut cw = Vec::with_capacity(cfg.runs);
        let mut ccw = Vec::with_capacity(cfg.runs);
        for _ in 0..cfg.runs {
            cw.push(drive_square_with(
                &cfg.kinematics,
                wheels,
                cal,
                Direction::Cw,
                cfg.side_mm,
                cfg.max_step_counts,
                rng,
            ));
            ccw.push(drive_square_with(
                &cfg.kinematics,
                wheels,
                cal,
                Direction::Ccw,
                cfg.side_mm,
                cfg.max_step_counts,
                rng,
            ));
        }
        Experiment {
            calibration: *cal,
            side_mm: cfg.side_mm,
            cw,
            ccw,
            kinematics: cfg.kinematics,
        }
    }

    /// Centre of gravity (x_cg, y_cg) of ε for one direction, mm.
    pub fn centroid(&self, direction: Direction) -> [f64; 2] {
        let runs = match direction {
            Direction::Cw => &self.cw,
            Direction::Ccw => &self.ccw,
        };
        let n = runs.len().max(1) as f64;
        let (sx, sy) = runs.iter().fold((0.0, 0.0), |(sx, sy), r| {
            let e = r.error();
            (sx + e[0], sy + e[1])
        });
        [sx / n, sy / n]
    }

    /// Borenstein's E_max,syst = max(r_cg,cw, r_cg,ccw), r_cg = √(x_cg² + y_cg²), mm.
    pub fn emax_syst_mm(&self) -> f64 {
        let r = |c: [f64; 2]| c[0].hypot(c[1]);
        r(self.centroid(Direction::Cw)).max(r(self.centroid(Direction::Ccw)))
    }

    /// α, β, R and the residual E_d, E_b (see the module docs for the formulas and
    /// signs).
    pub fn estimate(&self) -> Estimate {
        let l = self.side_mm;
        let [x_cw, y_cw] = self.centroid(Direction::Cw);
        let [x_ccw, y_ccw] = self.centroid(Direction::Ccw);
        let alpha = 0.5 * ((x_cw + x_ccw) + (y_cw - y_ccw)) / (-4.0 * l);
        let beta = 0.5 * ((x_cw - x_ccw) + (y_cw + y_ccw)) / (-4.0 * l);
        let half_pi = std::f64::consts::FRAC_PI_2;
        let eb_res = half_pi / (half_pi - alpha);
        let b_true = self.calibration.eb * self.kinematics.wheelbase_mm * eb_res;
        // b/(2R) with R = (L/2)/sin(β/2); finite for β = 0.
        let q = b_true * (0.5 * beta).sin() / l;
        let ed_res = (1.0 + q) / (1.0 - q);
        let residual = Calibration {
            ed: ed_res,
            eb: eb_res,
        };
        Estimate {
            alpha_rad: alpha,
            beta_rad: beta,
            radius_mm: 0.5 * l / (0.5 * beta).sin(),
            residual,
            calibration: self.calibration.compose(&residual),
        }
    }
}

/// One estimation pass, as recorded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PassRecord {
    /// The calibration the odometry used in this pass.
    pub calibration_used: Calibration,
    /// (x_cg, y_cg) clockwise, mm.
    pub centroid_cw_mm: [f64; 2],
    /// (x_cg, y_cg) counter-clockwise, mm.
    pub centroid_ccw_mm: [f64; 2],
    /// E_max,syst of this pass, mm.
    pub emax_syst_mm: f64,
    /// The estimate from this pass.
    pub estimate: Estimate,
}

/// The whole procedure's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UmbmarkReport {
    /// Parameters used.
    pub config: UmbmarkConfig,
    /// The calibration the robot started with (nominal unless given).
    pub start: Calibration,
    /// One record per pass.
    pub passes: Vec<PassRecord>,
    /// The final estimate of E_d, E_b.
    pub calibration: Calibration,
    /// E_max,syst with the starting calibration (first pass), mm.
    pub emax_before_mm: f64,
    /// E_max,syst of a further experiment with the final calibration, mm.
    pub emax_after_mm: f64,
    /// (x_cg, y_cg) of that experiment, clockwise, mm.
    pub after_centroid_cw_mm: [f64; 2],
    /// (x_cg, y_cg) of that experiment, counter-clockwise, mm.
    pub after_centroid_ccw_mm: [f64; 2],
}

/// UMBmark: `cfg.passes` experiments, each with the previous estimate applied, then one
/// more with the final estimate to measure E_max,syst after. Deterministic for a given
/// `rng` state. Errors only for an invalid `cfg` or `wheels`.
pub fn umbmark<R: Rng + ?Sized>(
    wheels: &WheelParams,
    start: &Calibration,
    cfg: &UmbmarkConfig,
    rng: &mut R,
) -> Result<UmbmarkReport> {
    cfg.validate()?;
    wheels.validate()?;
    let start = Calibration::new(start.ed, start.eb)?;
    let mut cal = start;
    let mut passes = Vec::with_capacity(cfg.passes);
    for _ in 0..cfg.passes {
        let exp = Experiment::run(wheels, &cal, cfg, rng);
        let estimate = exp.estimate();
        passes.push(PassRecord {
            calibration_used: cal,
            centroid_cw_mm: exp.centroid(Direction::Cw),
            centroid_ccw_mm: exp.centroid(Direction::Ccw),
            emax_syst_mm: exp.emax_syst_mm(),
            estimate,
        });
        cal = estimate.calibration;
        if !(cal.ed.is_finite() && cal.ed > 0.0 && cal.eb.is_finite() && cal.eb > 0.0) {
            return Err(Error::Usage(format!(
                "UMBmark diverged (E_d = {}, E_b = {}): errors too large for side {} mm",
                cal.ed, cal.eb, cfg.side_mm
            )));
        }
    }
    let after = Experiment::run(wheels, &cal, cfg, rng);
    Ok(UmbmarkReport {
        config: *cfg,
        start,
        emax_before_mm: passes[0].emax_syst_mm,
        passes,
        calibration: cal,
        emax_after_mm: after.emax_syst_mm(),
        after_centroid_cw_mm: after.centroid(Direction::Cw),
        after_centroid_ccw_mm: after.centroid(Direction::Ccw),
    })
}

impl UmbmarkReport {
    /// The calibration file for this outcome: the final E_d, E_b, and an `umbmark`
    /// record (parameters, E_max,syst before/after, every pass), plus — for a simulated
    /// experiment — the true wheels and the seed.
    pub fn calibration_file(
        &self,
        simulated: Option<&WheelParams>,
        seed: Option<u64>,
    ) -> crate::odometry::calibration::CalibrationFile {
        let mut record = serde_json::json!({
            "side_mm": self.config.side_mm,
            "runs_per_direction": self.config.runs,
            "passes": self.config.passes,
            "max_step_counts": self.config.max_step_counts,
            "start": self.start,
            "emax_before_mm": self.emax_before_mm,
            "emax_after_mm": self.emax_after_mm,
            "after_centroid_cw_mm": self.after_centroid_cw_mm,
            "after_centroid_ccw_mm": self.after_centroid_ccw_mm,
            "pass_records": self.passes,
        });
        if let Some(w) = simulated {
            record["simulated"] = serde_json::json!({
                "ed_true": w.ed,
                "eb_true": w.eb,
                "slip": w.slip,
            });
        }
        if let Some(s) = seed {
            record["seed"] = serde_json::json!(s);
        }
        crate::odometry::calibration::CalibrationFile {
            calibration: self.calibration,
            umbmark: Some(record),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn ideal_wheels_close_the_square() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for dir in [Direction::Cw, Direction::Ccw] {
            let r = drive_square(
                &WheelParams::ideal(),
                &Calibration::nominal(),
                dir,
                500.0,
                60,
                &mut rng,
            );
            // The odometry closes the square to within a count; truth = odometry.
            assert!(r.odometry.distance(Pose::default()) < 0.1, "{r:?}");
            assert!(r.odometry.theta.abs() < 0.003, "{r:?}");
            // Truth = odometry but for the Euler form's µm-level lag on the steering
            // steps (tiny arcs); the heading is exact.
            let e = r.error();
            assert!(
                e[0].abs() < 1e-3 && e[1].abs() < 1e-3 && e[2].abs() < 1e-9,
                "{e:?}"
            );
            // 4 × 500 mm in ≤ 5 mm steps plus four turns of ≥ 8 steps.
            assert!(
                r.steps >= 4 * 100 + 4 * 8 && r.steps < 4 * 100 + 4 * 20,
                "{}",
                r.steps
            );
        }
    }

    #[test]
    fn passes_the_square_corners_in_the_documented_order() {
        // E_b > 1 only: each turn short by α, so the CCW run ends at (β − α)(2L, −2L)
        // = α(−2L, 2L) to first order, the CW run at (β + α)(−2L, −2L) = α(−2L, −2L).
        let w = WheelParams {
            ed: 1.0,
            eb: 1.01,
            slip: 0.0,
        };
        let alpha = std::f64::consts::FRAC_PI_2 * (1.0 - 1.0 / 1.01);
        let l = 500.0;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let ccw =
            drive_square(&w, &Calibration::nominal(), Direction::Ccw, l, 60, &mut rng).error();
        let cw = drive_square(&w, &Calibration::nominal(), Direction::Cw, l, 60, &mut rng).error();
        let tol = 0.05 * 2.0 * l * alpha;
        assert!(
            (ccw[0] + 2.0 * l * alpha).abs() < tol && (ccw[1] - 2.0 * l * alpha).abs() < tol,
            "{ccw:?}"
        );
        assert!(
            (cw[0] + 2.0 * l * alpha).abs() < tol && (cw[1] + 2.0 * l * alpha).abs() < tol,
            "{cw:?}"
        );
    }
}
