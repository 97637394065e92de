//! Mapping options shared by `map` and `fuse`.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::fusion::{FusionRule, PriorMode};
use crate::ism::analytic::AnalyticIsm;
use crate::ism::model_file::Model;
use crate::ism::{IsmKind, SensorModel};
use crate::pipeline::{
    BackendChoice, MapOptions, PoseSource, RepeatPolicy, RepeatRule, SaturationPolicy,
};
use crate::world::World;
use crate::{Error, Result};

/// How to build the global map.
#[derive(Debug, Clone, ClapArgs)]
pub struct MapArgs {
    /// Fusion rule: bayes, pim-tan, pim-odds, pim-power, or all (the four, plus Bayes
    /// with the paper's plain prior).
    #[arg(long, default_value = "bayes")]
    pub fusion: String,
    /// pim-power's exponent k (> 0).
    #[arg(long, default_value_t = 2.0)]
    pub pim_k: f32,
    /// model: each update adds J(p) − J(p0) with the network's prior p0; none: the
    /// paper's plain rule (J(p) added as is).
    #[arg(long, default_value = "model", value_parser = ["model", "none"])]
    pub prior: String,
    /// Input clamp ε: network outputs are clamped to [ε, 1 − ε].
    #[arg(long, default_value_t = crate::constants::FUSION_EPS)]
    pub eps: f32,
    /// Clamp the stored belief to [MIN, MAX] (probabilities) after every update,
    /// e.g. 0.12,0.97 as OctoMap; makes fusion order matter.
    #[arg(long, value_name = "MIN,MAX")]
    pub clamp_belief: Option<String>,
    /// Stops with a saturated (1023) averaged reading: skip (paper §III-C) or keep.
    #[arg(long, default_value = "skip", value_parser = ["skip", "keep"])]
    pub saturation: String,
    /// Stops that repeat an already fused one (within --repeat-mm and --repeat-deg of
    /// it, reading the same within --repeat-counts + 5 %): skip (the default: one
    /// observation is not many independent ones) or fuse (the paper's figures).
    #[arg(long, default_value = "skip", value_parser = ["skip", "fuse"])]
    pub repeats: String,
    /// Repeat rule: largest distance to an earlier fused stop, mm.
    #[arg(long, default_value_t = RepeatRule::default().mm)]
    pub repeat_mm: f32,
    /// Repeat rule: largest heading difference, degrees.
    #[arg(long, default_value_t = RepeatRule::default().deg)]
    pub repeat_deg: f32,
    /// Repeat rule: largest difference of an averaged reading, counts (plus 5 %).
    #[arg(long, default_value_t = RepeatRule::default().counts)]
    pub repeat_counts: f32,
    /// Fuse at the odometric pose (what the robot knew) or the true pose.
    #[arg(long, default_value = "odometry", value_parser = ["odometry", "truth"])]
    pub poses: String,
    /// gpu, cpu (all cores), cpu-ref (the single-threaded reference), or auto (the GPU
    /// when an adapter exists, else the CPU with a notice).
    #[arg(long, default_value = "auto")]
    pub backend: BackendChoice,
    /// Inverse sensor model: network (the learned 12-10-1 network, --model) or
    /// analytic (the classical baseline from the calibration curve; CPU only).
    #[arg(long, default_value = "network")]
    pub ism: IsmKind,
    /// Network model file (default: the shipped fixtures/ism_12_10_1.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Cell edge, mm.
    #[arg(long, default_value_t = crate::constants::MAP_CELL_MM)]
    pub cell_mm: f32,
    /// Map size in cells, COLSxROWS (default: the world's extent at --cell-mm, else 800x800).
    #[arg(long, value_name = "COLSxROWS")]
    pub size: Option<String>,
    /// World position of the map's lower-left corner, mm.
    #[arg(long, value_name = "X,Y", default_value = "0,0")]
    pub origin_mm: String,
    /// Name the GPU adapter and print progress details.
    #[arg(long, short)]
    pub verbose: bool,
}

fn pair<T: std::str::FromStr>(s: &str, sep: char, what: &str) -> Result<(T, T)> {
    let bad = || {
        Error::Usage(format!(
            "{what}: expected two numbers separated by '{sep}', got {s:?}"
        ))
    };
    let (a, b) = s.split_once(sep).ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

impl MapArgs {
    /// The inverse sensor model: the network from `--model` or the shipped default, or
    /// the analytic baseline.
    pub fn load_model(&self) -> Result<SensorModel> {
        match self.ism {
            IsmKind::Network => Ok(SensorModel::Learned(Model::load_or_default(
                self.model.as_deref(),
            )?)),
            IsmKind::Analytic => match &self.model {
                Some(_) => Err(Error::Usage(
                    "--model is a network file: it does not go with --ism analytic".into(),
                )),
                None => Ok(SensorModel::Analytic(AnalyticIsm::default_model())),
            },
        }
    }

    /// Where the model came from, for the metrics file.
    pub fn model_source(&self) -> String {
        match (self.ism, &self.model) {
            (IsmKind::Analytic, _) => "analytic (calibration curve)".into(),
            (IsmKind::Network, Some(p)) => p.display().to_string(),
            (IsmKind::Network, None) => format!("built-in {}", crate::ism::model_file::DEFAULT_MODEL_PATH),
        }
    }

    /// Resolves the options; `world` sizes the map when `--size` is absent.
    pub fn options(&self, world: Option<&World>) -> Result<MapOptions> {
        let prior = if self.prior == "none" {
            PriorMode::None
        } else {
            PriorMode::Model
        };
        if !(self.pim_k.is_finite() && self.pim_k > 0.0) {
            return Err(Error::Usage(format!(
                "--pim-k must be > 0, got {}",
                self.pim_k
            )));
        }
        if !(self.eps > 0.0 && self.eps < 0.5) {
            return Err(Error::Usage(format!(
                "--eps must be in (0, 0.5), got {}",
                self.eps
            )));
        }
        let variants = if self.fusion == "all" {
            let mut v: Vec<_> = FusionRule::all(self.pim_k)
                .into_iter()
                .map(|r| (r, prior))
                .collect();
            if prior == PriorMode::Model {
                v.push((FusionRule::Bayes, PriorMode::None));
            }
            v
        } else {
            let rule: FusionRule = self.fusion.parse().map_err(Error::Usage)?;
            vec![(rule.with_k(self.pim_k), prior)]
        };
        let clamp_belief = match &self.clamp_belief {
            None => None,
            Some(s) => {
                let (lo, hi): (f32, f32) = pair(s, ',', "--clamp-belief")?;
                if !(0.0 < lo && lo < 0.5 && 0.5 < hi && hi < 1.0) {
                    return Err(Error::Usage(format!(
                        "--clamp-belief needs 0 < MIN < 0.5 < MAX < 1, got {s}"
                    )));
                }
                Some((lo, hi))
            }
        };
        if !(self.cell_mm.is_finite() && self.cell_mm > 0.0) {
            return Err(Error::Usage(format!(
                "--cell-mm must be positive, got {}",
                self.cell_mm
            )));
        }
        let (cols, rows) = match (&self.size, world) {
            (Some(s), _) => {
                crate::cli::bench::parse_size(s).map_err(|e| Error::Usage(format!("--size {e}")))?
            }
            (None, Some(w)) => (
                (w.size_mm[0] / self.cell_mm as f64).ceil() as usize,
                (w.size_mm[1] / self.cell_mm as f64).ceil() as usize,
            ),
            (None, None) => (crate::constants::MAP_CELLS, crate::constants::MAP_CELLS),
        };
        if cols == 0 || rows == 0 || cols.saturating_mul(rows) > 400_000_000 {
            return Err(Error::Usage(format!(
                "--size {cols}x{rows} is empty or too large"
            )));
        }
        let (ox, oy): (f32, f32) = pair(&self.origin_mm, ',', "--origin-mm")?;
        for (name, v) in [
            ("--repeat-mm", self.repeat_mm),
            ("--repeat-deg", self.repeat_deg),
            ("--repeat-counts", self.repeat_counts),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Usage(format!("{name} must be >= 0, got {v}")));
            }
        }
        let repeats = if self.repeats == "fuse" {
            RepeatPolicy::Fuse
        } else {
            RepeatPolicy::Skip(RepeatRule {
                mm: self.repeat_mm,
                deg: self.repeat_deg,
                counts: self.repeat_counts,
                ..RepeatRule::default()
            })
        };
        Ok(MapOptions {
            variants,
            eps: self.eps,
            clamp_belief,
            saturation: if self.saturation == "keep" {
                SaturationPolicy::Keep
            } else {
                SaturationPolicy::Skip
            },
            poses: if self.poses == "truth" {
                PoseSource::Truth
            } else {
                PoseSource::Odometry
            },
            repeats,
            cell_mm: self.cell_mm,
            cols,
            rows,
            origin_mm: [ox, oy],
        })
    }
}
