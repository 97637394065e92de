//! The wheel model: paper (1)–(3) literally (θ clockwise from +y) against our
//! convention (θ counter-clockwise from +x), hand-worked steps and a long random
//! sequence; and the corrections (4)–(6) as the exact inverse of the wheel errors.

use gridfuse::constants::MM_PER_COUNT;
use gridfuse::odometry::wheel_model::{odometry_step, paper_wheel_model, PaperPose};
use gridfuse::odometry::{Calibration, Odometry};
use gridfuse::robot::pose::{wrap_angle, Pose};
use gridfuse::robot::wheels::WheelParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's model fed our inputs: counts corrected by (5)–(6), converted to mm, b by (4).
fn paper_step(p: PaperPose, dc_l: i32, dc_r: i32, cal: &Calibration) -> PaperPose {
    let (l, r) = cal.correct_counts(f64::from(dc_l), f64::from(dc_r));
    paper_wheel_model(p, l * MM_PER_COUNT, r * MM_PER_COUNT, cal.wheelbase_mm())
}

fn assert_pose(p: Pose, x: f64, y: f64, theta: f64, tol: f64) {
    assert!(
        (p.x - x).abs() < tol && (p.y - y).abs() < tol && wrap_angle(p.theta - theta).abs() < tol,
        "got ({}, {}, {}), want ({x}, {y}, {theta})",
        p.x,
        p.y,
        p.theta
    );
}

/// (Δc_l, Δc_r).
type Counts = (i32, i32);
/// (x mm, y mm, θ rad).
type Expected = (f64, f64, f64);

#[test]
fn hand_worked_steps_agree_in_both_conventions() {
    let cal = Calibration::nominal();
    // (Δc_l, Δc_r), and our pose after the step worked by hand (12 counts = 1 mm, b = 53 mm):
    let (c1, s1) = (1f64.cos(), 1f64.sin());
    let steps: [(Counts, Expected); 4] = [
        // 10 mm straight along +x.
        ((120, 120), (10.0, 0.0, 0.0)),
        // On the spot, 26.5 mm per wheel: Δθ = 53/53 = 1 rad counter-clockwise.
        ((-318, 318), (10.0, 0.0, 1.0)),
        // 10 mm straight at θ = 1 rad.
        ((120, 120), (10.0 + 10.0 * c1, 10.0 * s1, 1.0)),
        // Right wheel only, 53 mm: d = 26.5 mm at θ = 1 (Euler), then Δθ = 1 rad.
        ((0, 636), (10.0 + 36.5 * c1, 36.5 * s1, 2.0)),
    ];
    let mut ours = Pose::default();
    let mut paper = PaperPose::from_pose(ours);
    assert!(
        (paper.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-15,
        "θ = 0 is θ_paper = 90°"
    );
    for ((dl, dr), (x, y, th)) in steps {
        ours = odometry_step(ours, dl, dr, &cal);
        paper = paper_step(paper, dl, dr, &cal);
        assert_pose(ours, x, y, th, 1e-12);
        assert_pose(paper.to_pose(), x, y, th, 1e-12);
    }
    // The numbers themselves, to 6 decimals: (29.721034, 30.713691, 2 rad).
    assert_pose(ours, 29.721034, 30.713691, 2.0, 1e-6);
    // In the paper's own terms the heading went clockwise from +y: 90° − 2 rad.
    assert!((paper.theta - (std::f64::consts::FRAC_PI_2 - 2.0)).abs() < 1e-12);
}

#[test]
fn hand_worked_corrected_step() {
    // E_d = 1.02, E_b = 1.03; 120 counts each: corrected 118.8119 and 121.1881 counts,
    // i.e. 9.900990 and 10.099010 mm; d = 10 mm, Δθ = 0.198020 / 54.59 = 0.0036274 rad.
    let cal = Calibration::new(1.02, 1.03).unwrap();
    let p = odometry_step(Pose::default(), 120, 120, &cal);
    assert_pose(p, 10.0, 0.0, 0.19801980198 / 54.59, 1e-9);
    let q = paper_step(PaperPose::from_pose(Pose::default()), 120, 120, &cal).to_pose();
    assert_pose(q, p.x, p.y, p.theta, 1e-12);
}

#[test]
fn long_random_sequence_agrees_in_both_conventions() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for cal in [
        Calibration::nominal(),
        Calibration::new(0.99, 1.03).unwrap(),
    ] {
        let start = Pose::new(400.0, 300.0, -2.5);
        let mut ours = start;
        let mut paper = PaperPose::from_pose(start);
        for _ in 0..20_000 {
            let dl = rng.gen_range(-60..=60);
            let dr = rng.gen_range(-60..=60);
            ours = odometry_step(ours, dl, dr, &cal);
            paper = paper_step(paper, dl, dr, &cal);
        }
        let p = paper.to_pose();
        assert!(ours.distance(p) < 1e-7, "{ours:?} vs {p:?}");
        assert!(ours.heading_error(p) < 1e-9, "{ours:?} vs {p:?}");
        // The walk went somewhere: the check is not between two resting poses.
        assert!(ours.distance(start) > 10.0);
    }
}

#[test]
fn exact_calibration_inverts_the_wheel_errors() {
    // Straight steps and turns on the spot: corrections (4)–(6) with the true E_d, E_b
    // give exactly the true motion (no slip), the nominal model does not.
    let wheels = WheelParams {
        ed: 1.02,
        eb: 0.97,
        slip: 0.0,
    };
    let exact = Calibration::new(wheels.ed, wheels.eb).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut pick = ChaCha8Rng::seed_from_u64(6);
    let mut truth = Pose::default();
    let mut good = Odometry::new(exact, truth);
    let mut nominal = Odometry::new(Calibration::nominal(), truth);
    for _ in 0..5000 {
        let c = pick.gen_range(1..=60);
        let (dl, dr) = if pick.gen_bool(0.7) { (c, c) } else { (-c, c) };
        truth = wheels.step(truth, dl, dr, &mut rng);
        good.step(dl, dr);
        nominal.step(dl, dr);
    }
    // The heading is exact. Turning on the spot with unequal wheels also creeps forward
    // (≈ 0.05 mm per 60-count step at E_d = 1.02) along an arc the Euler form (1)–(2)
    // points up to Δθ/2 off, a few µm per step: ~0.4 mm after these ~1500 turn steps.
    assert!(
        good.pose.distance(truth) < 1.0,
        "{:?} vs {truth:?}",
        good.pose
    );
    assert!(good.pose.heading_error(truth) < 1e-9);
    assert!(nominal.pose.distance(truth) > 100.0);
}
