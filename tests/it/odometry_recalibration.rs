//! Periodic recalibration (paper §VI) on a long random drive: a smaller threshold
//! calibrates more often and keeps the pose estimate closer to the truth.

use gridfuse::odometry::{Calibration, Odometry, RecalibrationPolicy};
use gridfuse::robot::pose::Pose;
use gridfuse::robot::wheels::WheelParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The most one stop can add to the criterion: 10 steps of max(|Δc_l|, |Δc_r|) ≤ 68.
const STOP_MAX_MM: f64 = 10.0 * 68.0 / 12.0;

struct Outcome {
    calibrations: usize,
    mean_err_mm: f64,
    mean_err_deg: f64,
    measure_at_calibration_mm: Vec<f64>,
}

/// 1000 stops of 10 steps each on an open floor (mostly forward with a little
/// steering, sometimes a turn on the spot); the policy is checked at every stop.
/// Motion, slip and placement use separate seeded streams, so every threshold sees the
/// same counts and the same slip.
fn drive(policy: &RecalibrationPolicy) -> Outcome {
    let wheels = WheelParams::default();
    // A good but imperfect calibration, as UMBmark leaves it.
    let cal = Calibration::new(wheels.ed + 0.0003, wheels.eb - 0.003).unwrap();
    let mut motion = ChaCha8Rng::seed_from_u64(11);
    let mut slip = ChaCha8Rng::seed_from_u64(12);
    let mut placement = ChaCha8Rng::seed_from_u64(13);
    let mut truth = Pose::new(400.0, 400.0, 0.3);
    let mut odo = Odometry::new(cal, truth);
    let (mut sum_mm, mut sum_deg) = (0.0, 0.0);
    let mut measures = Vec::new();
    let stops = 1000;
    for _ in 0..stops {
        for _ in 0..10 {
            let (dl, dr) = if motion.gen_bool(0.8) {
                let steer = motion.gen_range(-8..=8);
                (60 - steer, 60 + steer)
            } else {
                let c = motion.gen_range(10..=60);
                if motion.gen_bool(0.5) {
                    (-c, c)
                } else {
                    (c, -c)
                }
            };
            truth = wheels.step(truth, dl, dr, &mut slip);
            odo.step(dl, dr);
        }
        if let Some(c) = policy.check(&mut odo, truth, &mut placement) {
            assert_eq!(c.truth, truth);
            measures.push(c.measure_mm);
        }
        sum_mm += odo.pose.distance(truth);
        sum_deg += odo.pose.heading_error(truth).to_degrees();
    }
    Outcome {
        calibrations: measures.len(),
        mean_err_mm: sum_mm / stops as f64,
        mean_err_deg: sum_deg / stops as f64,
        measure_at_calibration_mm: measures,
    }
}

#[test]
fn smaller_threshold_means_more_calibrations_and_smaller_error() {
    let never = drive(&RecalibrationPolicy::never());
    let coarse = drive(&RecalibrationPolicy::with_threshold_mm(2000.0));
    let fine = drive(&RecalibrationPolicy::with_threshold_mm(250.0));
    for (name, o) in [("never", &never), ("2000 mm", &coarse), ("250 mm", &fine)] {
        println!(
            "threshold {name}: {} calibrations, mean pose error {:.2} mm, {:.3} deg",
            o.calibrations, o.mean_err_mm, o.mean_err_deg
        );
    }
    assert_eq!(never.calibrations, 0);
    assert!(coarse.calibrations > 0);
    assert!(
        fine.calibrations > 4 * coarse.calibrations,
        "{} vs {}",
        fine.calibrations,
        coarse.calibrations
    );
    assert!(fine.mean_err_mm < coarse.mean_err_mm && coarse.mean_err_mm < never.mean_err_mm);
    assert!(fine.mean_err_deg < coarse.mean_err_deg && coarse.mean_err_deg < never.mean_err_deg);
    // Checked at stops of 10 steps that add at most 68 counts (5.67 mm) each, it fires
    // within one stop's travel past the threshold.
    for m in &fine.measure_at_calibration_mm {
        assert!((250.0..250.0 + STOP_MAX_MM).contains(m), "{m}");
    }
}

#[test]
fn calibration_count_matches_travel_over_threshold() {
    let policy = RecalibrationPolicy::with_threshold_mm(500.0);
    let o = drive(&policy);
    let total: f64 = o.measure_at_calibration_mm.iter().sum();
    // Each calibration consumed ≥ 500 mm, and less than one stop's travel more.
    assert!(total >= 500.0 * o.calibrations as f64);
    assert!(total < (500.0 + STOP_MAX_MM) * o.calibrations as f64);
    assert!(o.calibrations > 10, "{}", o.calibrations);
}
