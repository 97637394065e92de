//! `gridfuse umbmark`: Borenstein's bidirectional square-path experiment in simulation
//! (README, the simulator and odometry): estimate E_d and E_b of simulated wheels, print E_max,syst before and
//! after the correction, optionally write the calibration file.

use std::path::PathBuf;

use clap::Args as ClapArgs;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::odometry::umbmark::{
    umbmark, UmbmarkConfig, DEFAULT_PASSES, DEFAULT_RUNS, DEFAULT_SIDE_MM, DEFAULT_STEP_COUNTS,
};
use crate::odometry::wheels::{WheelParams, DEFAULT_EB, DEFAULT_ED, DEFAULT_SLIP};
use crate::odometry::Calibration;
use crate::Result;

/// Runs UMBmark on simulated wheels with known errors and reports how well it recovers
/// them. With `--json` it prints one JSON object instead of the text.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// True E_d = D_R/D_L of the simulated wheels.
    #[arg(long, default_value_t = DEFAULT_ED)]
    pub ed: f64,
    /// True E_b = b_actual/b_nominal of the simulated wheels.
    #[arg(long, default_value_t = DEFAULT_EB)]
    pub eb: f64,
    /// Slip: σ of each wheel's relative travel error per step (0.01 = 1 %).
    #[arg(long, default_value_t = DEFAULT_SLIP)]
    pub slip: f64,
    /// Side L of the square, mm.
    #[arg(long = "side-mm", default_value_t = DEFAULT_SIDE_MM)]
    pub side_mm: f64,
    /// Runs per direction n.
    #[arg(long, default_value_t = DEFAULT_RUNS)]
    pub runs: usize,
    /// Estimation passes (each with the previous estimate applied).
    #[arg(long, default_value_t = DEFAULT_PASSES)]
    pub passes: usize,
    /// Seed of the slip noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of the text.
    #[arg(long)]
    pub json: bool,
    /// Write the estimated calibration here (gridfuse-calib/1 JSON, atomically).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    // The text report, unless --json prints JSON instead.
    macro_rules! say {
        ($($t:tt)*) => {
            if !a.json {
                println!($($t)*);
            }
        };
    }
    let wheels = WheelParams {
        ed: a.ed,
        eb: a.eb,
        slip: a.slip,
    };
    wheels.validate()?;
    let cfg = UmbmarkConfig {
        side_mm: a.side_mm,
        runs: a.runs,
        passes: a.passes,
        max_step_counts: DEFAULT_STEP_COUNTS,
        ..UmbmarkConfig::default()
    };
    cfg.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let report = umbmark(&wheels, &Calibration::nominal(), &cfg, &mut rng)?;

    say!(
        "UMBmark: {} mm square, {} runs each way, {} pass(es), seed {}",
        cfg.side_mm,
        cfg.runs,
        cfg.passes,
        a.seed
    );
    say!(
        "true wheels:  E_d {:.6}  E_b {:.6}  slip {}",
        wheels.ed,
        wheels.eb,
        wheels.slip
    );
    for (i, p) in report.passes.iter().enumerate() {
        let e = &p.estimate;
        say!(
            "pass {}: odometry E_d {:.6} E_b {:.6}; x_cg,y_cg cw ({:.2}, {:.2}) ccw ({:.2}, {:.2}) mm; \
             E_max,syst {:.2} mm; alpha {:+.5} rad, beta {:+.5} rad -> E_d {:.6} E_b {:.6}",
            i + 1,
            p.calibration_used.ed,
            p.calibration_used.eb,
            p.centroid_cw_mm[0],
            p.centroid_cw_mm[1],
            p.centroid_ccw_mm[0],
            p.centroid_ccw_mm[1],
            p.emax_syst_mm,
            e.alpha_rad,
            e.beta_rad,
            e.calibration.ed,
            e.calibration.eb,
        );
    }
    let est = report.calibration;
    say!(
        "estimated:    E_d {:.6}  E_b {:.6}  (error {:+.6}, {:+.6})",
        est.ed,
        est.eb,
        est.ed - wheels.ed,
        est.eb - wheels.eb
    );
    say!(
        "E_max,syst:   before {:.2} mm, after {:.2} mm ({:.1}x smaller)",
        report.emax_before_mm,
        report.emax_after_mm,
        report.emax_before_mm / report.emax_after_mm
    );
    if let Some(out) = &a.out {
        report
            .calibration_file(Some(&wheels), Some(a.seed))
            .save(out)?;
        say!("wrote {}", out.display());
    }
    if a.json {
        let j = serde_json::json!({
            "ed_true": wheels.ed,
            "eb_true": wheels.eb,
            "slip": wheels.slip,
            "ed_est": est.ed,
            "eb_est": est.eb,
            "emax_before_mm": report.emax_before_mm,
            "emax_after_mm": report.emax_after_mm,
            "side_mm": cfg.side_mm,
            "runs": cfg.runs,
            "passes": cfg.passes,
            "seed": a.seed,
            "out": a.out.as_ref().map(|p| p.display().to_string()),
        });
        println!("{j}");
    }
    Ok(())
}
