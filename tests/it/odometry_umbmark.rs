//! UMBmark recovers injected wheel errors of both signs (README, the simulator and odometry), and the
//! signs of α and β derived for our frame are right.

use gridfuse::odometry::umbmark::{umbmark, Experiment, UmbmarkConfig};
use gridfuse::odometry::Calibration;
use gridfuse::robot::wheels::{WheelParams, DEFAULT_SLIP};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const GRID_ED: [f64; 3] = [0.99, 1.005, 1.02];
const GRID_EB: [f64; 2] = [0.97, 1.03];

fn check_recovery(slip: f64, cfg: &UmbmarkConfig, seeds: std::ops::Range<u64>) {
    assert!(slip > 0.0, "slip on");
    for ed in GRID_ED {
        for eb in GRID_EB {
            for seed in seeds.clone() {
                let wheels = WheelParams { ed, eb, slip };
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let r = umbmark(&wheels, &Calibration::nominal(), cfg, &mut rng).unwrap();
                let what = format!("E_d {ed}, E_b {eb}, slip {slip}, seed {seed}: {r:#?}");
                assert!((r.calibration.ed - ed).abs() <= 0.002, "E_d off: {what}");
                assert!((r.calibration.eb - eb).abs() <= 0.01, "E_b off: {what}");
                assert!(
                    r.emax_after_mm * 5.0 <= r.emax_before_mm,
                    "E_max,syst not 5x smaller: {what}"
                );
            }
        }
    }
}

#[test]
fn recovers_the_issue_grid_with_default_slip() {
    check_recovery(DEFAULT_SLIP, &UmbmarkConfig::default(), 1..6);
}

#[test]
fn recovers_the_issue_grid_with_double_slip_and_more_runs() {
    let cfg = UmbmarkConfig {
        side_mm: 600.0,
        runs: 20,
        ..UmbmarkConfig::default()
    };
    check_recovery(2.0 * DEFAULT_SLIP, &cfg, 1..3);
}

/// One noise-free experiment with nominal odometry.
fn first_pass(ed: f64, eb: f64) -> gridfuse::odometry::umbmark::Estimate {
    let wheels = WheelParams { ed, eb, slip: 0.0 };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    Experiment::run(
        &wheels,
        &Calibration::nominal(),
        &UmbmarkConfig::default(),
        &mut rng,
    )
    .estimate()
}

#[test]
fn signs_of_alpha_and_beta_follow_the_injected_errors() {
    let l = UmbmarkConfig::default().side_mm;
    for ed in [0.995, 1.005] {
        let e = first_pass(ed, 1.0);
        // β = heading gained per leg: a larger right wheel (E_d > 1) curves left, β > 0,
        // ≈ L(E_d − 1)/b to first order.
        let beta_expected = l * (ed - 1.0) / 53.0;
        assert!(e.beta_rad * beta_expected > 0.0, "E_d {ed}: {e:?}");
        assert!(
            (e.beta_rad - beta_expected).abs() < 0.05 * beta_expected.abs(),
            "E_d {ed}: {e:?}"
        );
        // No first-order cross-talk into α (a second-order β²/2 remains).
        assert!(
            e.alpha_rad.abs() < 0.03 * beta_expected.abs(),
            "E_d {ed}: {e:?}"
        );
        assert!(
            (e.calibration.ed - ed).abs() < 0.05 * (ed - 1.0).abs(),
            "E_d {ed}: {e:?}"
        );
        assert!((e.calibration.eb - 1.0).abs() < 1e-3, "E_d {ed}: {e:?}");
    }
    for eb in [0.98, 1.02] {
        let e = first_pass(1.0, eb);
        // α = how far each 90° turn comes out short: a wider true wheelbase under-turns.
        let alpha_expected = std::f64::consts::FRAC_PI_2 * (1.0 - 1.0 / eb);
        assert!(e.alpha_rad * alpha_expected > 0.0, "E_b {eb}: {e:?}");
        assert!(
            (e.alpha_rad - alpha_expected).abs() < 0.05 * alpha_expected.abs(),
            "E_b {eb}: {e:?}"
        );
        assert!(
            e.beta_rad.abs() < 0.03 * alpha_expected.abs(),
            "E_b {eb}: {e:?}"
        );
        assert!(
            (e.calibration.eb - eb).abs() < 0.05 * (eb - 1.0).abs(),
            "E_b {eb}: {e:?}"
        );
        assert!((e.calibration.ed - 1.0).abs() < 1e-4, "E_b {eb}: {e:?}");
    }
}

#[test]
fn second_pass_removes_the_first_order_error() {
    // Noise-free, E_d = 1.02: one pass is ~10 % off E_d − 1, the composed second pass
    // is within 1e-4 (this is why two passes are the default).
    let wheels = WheelParams {
        ed: 1.02,
        eb: 0.97,
        slip: 0.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let one = umbmark(
        &wheels,
        &Calibration::nominal(),
        &UmbmarkConfig {
            passes: 1,
            ..Default::default()
        },
        &mut rng,
    )
    .unwrap();
    let two = umbmark(
        &wheels,
        &Calibration::nominal(),
        &UmbmarkConfig::default(),
        &mut rng,
    )
    .unwrap();
    assert!(
        (one.calibration.ed - 1.02).abs() > 1e-3,
        "{:?}",
        one.calibration
    );
    assert!(
        (two.calibration.ed - 1.02).abs() < 1e-4,
        "{:?}",
        two.calibration
    );
    assert!(
        (two.calibration.eb - 0.97).abs() < 1e-3,
        "{:?}",
        two.calibration
    );
    assert!(two.emax_after_mm < one.emax_after_mm);
}

#[test]
fn ideal_wheels_measure_no_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let r = umbmark(
        &WheelParams::ideal(),
        &Calibration::nominal(),
        &UmbmarkConfig::default(),
        &mut rng,
    )
    .unwrap();
    // Only the Euler form's µm-level lag on the controller's tiny curved steps remains.
    assert!(r.emax_before_mm < 1e-3 && r.emax_after_mm < 1e-3, "{r:?}");
    assert!((r.calibration.ed - 1.0).abs() < 1e-6 && (r.calibration.eb - 1.0).abs() < 1e-6);
}

#[test]
fn deterministic_for_a_seed() {
    let w = WheelParams::default();
    let run = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        umbmark(
            &w,
            &Calibration::nominal(),
            &UmbmarkConfig::default(),
            &mut rng,
        )
        .unwrap()
    };
    assert_eq!(run(9), run(9));
    assert_ne!(run(9).calibration, run(10).calibration);
}

#[test]
fn starting_from_a_given_calibration() {
    // Starting from the truth, "before" is already small and the estimate stays put.
    let w = WheelParams::default();
    let start = Calibration::new(w.ed, w.eb).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let r = umbmark(&w, &start, &UmbmarkConfig::default(), &mut rng).unwrap();
    assert_eq!(r.passes[0].calibration_used, start);
    assert!(r.emax_before_mm < 30.0, "{r:?}");
    assert!((r.calibration.ed - w.ed).abs() < 0.002 && (r.calibration.eb - w.eb).abs() < 0.01);
}

#[test]
fn bad_config_is_a_usage_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let w = WheelParams::default();
    let bad = [
        UmbmarkConfig {
            runs: 0,
            ..Default::default()
        },
        UmbmarkConfig {
            passes: 0,
            ..Default::default()
        },
        UmbmarkConfig {
            side_mm: f64::NAN,
            ..Default::default()
        },
        UmbmarkConfig {
            side_mm: 50.0,
            ..Default::default()
        },
    ];
    for cfg in bad {
        let e = umbmark(&w, &Calibration::nominal(), &cfg, &mut rng).unwrap_err();
        assert!(matches!(e, gridfuse::Error::Usage(_)), "{e}");
    }
}
