//! Mapping options shared by `map` and `fuse`.

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;

use crate::fusion::{FusionRule, PriorMode};
use crate::ism::analytic::AnalyticIsm;
use crate::ism::model_file::Model;
use crate::ism::{IsmKind, SensorModel};
use crate::limits::{self, MemoryArg};
use crate::pipeline::extent::{MapExtent, MapGrid, StopsOutside, AUTO_MARGIN_MM};
use crate::pipeline::map_job::{select_stops, SelectedStops};
use crate::pipeline::refinement::{needs_refinement, refine_if_needed, Refinement};
use crate::pipeline::{
    BackendChoice, MapOptions, PoseSource, RepeatPolicy, RepeatRule, SaturationPolicy,
};
use crate::refine::Scorer;
use crate::runlog::RunLog;
use crate::world::World;
use crate::{Error, Result};

/// How to build the global map.
#[derive(Debug, Clone, ClapArgs)]
pub struct MapArgs {
    /// Fusion rule: bayes, pim-tan, pim-odds, pim-power, or all (the four, plus Bayes
    /// with the paper's plain prior).
    #[arg(long, default_value = "bayes", value_parser = check_fusion)]
    pub fusion: String,
    /// pim-power's exponent k (> 0).
    #[arg(long, default_value_t = 2.0, value_parser = crate::limits::parse_finite_f32)]
    pub pim_k: f32,
    /// model: each update adds J(p) − J(p0) with the network's prior p0; none: the
    /// paper's plain rule (J(p) added as is).
    #[arg(long, default_value = "model", value_parser = ["model", "none"])]
    pub prior: String,
    /// Input clamp ε: network outputs are clamped to [ε, 1 − ε].
    #[arg(long, default_value_t = crate::constants::FUSION_EPS, value_parser = crate::limits::parse_finite_f32)]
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
    #[arg(long, default_value_t = RepeatRule::default().mm, value_parser = crate::limits::parse_finite_f32)]
    pub repeat_mm: f32,
    /// Repeat rule: largest heading difference, degrees.
    #[arg(long, default_value_t = RepeatRule::default().deg, value_parser = crate::limits::parse_finite_f32)]
    pub repeat_deg: f32,
    /// Repeat rule: largest difference of an averaged reading, counts (plus 5 %).
    #[arg(long, default_value_t = RepeatRule::default().counts, value_parser = crate::limits::parse_finite_f32)]
    pub repeat_counts: f32,
    /// Fuse at the odometric pose (what the robot knew), the pose refined from the
    /// run's own readings (the log's `refined_pose`, computed when absent;
    /// docs/poses.md), or the true pose (simulated runs).
    #[arg(long, default_value = "odometry", value_parser = ["odometry", "refined", "truth"])]
    pub poses: String,
    /// gpu, cpu (all cores), cpu-ref (the single-threaded reference), or auto (the GPU
    /// when an adapter exists, else the CPU with a notice).
    #[arg(long, default_value = "auto")]
    pub backend: BackendChoice,
    /// Inverse sensor model: network (the learned 12-10-1 network, --model) or
    /// analytic (the classical baseline from the calibration curve; CPU only).
    #[arg(long, default_value = "network")]
    pub ism: IsmKind,
    /// Network model file, or builtin:default / builtin:paper (default: the shipped fixtures/ism_12_10_1.json, trained in generated worlds; builtin:paper is the paper-setup model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Cell edge, mm.
    #[arg(long, default_value_t = crate::constants::MAP_CELL_MM, value_parser = crate::limits::parse_cell_mm)]
    pub cell_mm: f32,
    /// Map size in cells, COLSxROWS, from --origin-mm (default: the world's extent at
    /// --cell-mm; without a world, the run's poses grown by R and a margin).
    #[arg(long, value_name = "COLSxROWS", value_parser = check_size)]
    pub size: Option<String>,
    /// World position of the map's lower-left corner, mm (default 0,0; with --size or a
    /// world).
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    pub origin_mm: Option<String>,
    /// The map's extent in the world, mm: lower-left X0,Y0 to upper-right X1,Y1, covered
    /// at --cell-mm (instead of --size and --origin-mm).
    #[arg(long, value_name = "X0,Y0,X1,Y1", allow_hyphen_values = true, conflicts_with_all = ["size", "origin_mm"])]
    pub extent_mm: Option<String>,
    /// Name the GPU adapter and print progress details.
    #[arg(long, short)]
    pub verbose: bool,
    #[command(flatten)]
    pub quiet: crate::cli::common::QuietArg,
    #[command(flatten)]
    pub memory: MemoryArg,
}

/// `--fusion`: a rule's name or `all` (checked by clap: a bad one exits with 2).
fn check_fusion(s: &str) -> std::result::Result<String, String> {
    if s != "all" {
        s.parse::<FusionRule>()?;
    }
    Ok(s.to_string())
}

/// `--size`: COLSxROWS (checked by clap: a bad one exits with 2).
fn check_size(s: &str) -> std::result::Result<String, String> {
    crate::cli::bench::parse_size(s).map(|_| s.to_string())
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
            // The default model by the name a request gives it, so `fuse`, batch and
            // the service write the same metrics.json.
            (IsmKind::Network, None) => {
                format!("builtin:{}", crate::ism::model_file::BUILTIN_MODELS[0].0)
            }
        }
    }

    /// Refuses a job whose estimated memory (maps, truth raster, metrics and the
    /// `extra` bytes of its run) exceeds `--max-memory`, naming the size.
    pub fn check_memory(&self, o: &MapOptions, with_world: bool, extra: u64) -> Result<()> {
        let est = limits::map_job_bytes(o.cols, o.rows, o.variants.len(), with_world)
            .saturating_add(extra);
        let what = format!(
            "a {}x{} map{}",
            o.cols,
            o.rows,
            if o.variants.len() > 1 {
                format!(
                    " with {} variants (--fusion {})",
                    o.variants.len(),
                    self.fusion
                )
            } else {
                String::new()
            }
        );
        self.memory.budget().check(
            &what,
            est,
            "use larger cells (--cell-mm) or a smaller --size",
        )
    }

    /// Resolves the options; `world` sizes the map when `--size` is absent.
    pub fn options(&self, world: Option<&World>) -> Result<MapOptions> {
        let prior = if self.prior == "none" {
            PriorMode::None
        } else {
            PriorMode::Model
        };
        let (k_lo, k_hi) = limits::PIM_K_RANGE;
        if !(self.pim_k.is_finite() && (k_lo..=k_hi).contains(&self.pim_k)) {
            return Err(Error::Usage(format!(
                "--pim-k must be in [{k_lo}, {k_hi}] (a fixed range: beyond it J-sums leave f32's range), got {}",
                limits::num32(self.pim_k)
            )));
        }
        let (e_lo, e_hi) = limits::EPS_RANGE;
        if !(self.eps >= e_lo && self.eps < e_hi) {
            return Err(Error::Usage(format!(
                "--eps must be in [{}, {e_hi}), got {}",
                limits::num32(e_lo),
                limits::num32(self.eps)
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
                let e = limits::EPS_RANGE.0;
                if !(e <= lo && lo < 0.5 && 0.5 < hi && hi <= 1.0 - e) {
                    return Err(Error::Usage(format!(
                        "--clamp-belief needs {e} <= MIN < 0.5 < MAX <= 1 - {e}, got {s}"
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
        let grid = self.grid(world)?;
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
            poses: self.pose_source()?,
            repeats,
            cell_mm: self.cell_mm,
            cols: grid.cols,
            rows: grid.rows,
            origin_mm: grid.origin_mm,
        })
    }

    /// `--poses` as a [`PoseSource`].
    pub fn pose_source(&self) -> Result<PoseSource> {
        self.poses
            .parse()
            .map_err(|e: String| Error::Usage(format!("--poses: {e}")))
    }

    /// Whether the map's extent follows the run: no world, no --size, no --extent-mm.
    pub fn follows_run(&self, world: Option<&World>) -> bool {
        world.is_none() && self.size.is_none() && self.extent_mm.is_none()
    }

    /// The grid the options ask for. When the map follows the run
    /// ([`MapArgs::follows_run`]) it is a stand-in of 800x800 cells at the origin, which
    /// [`MapArgs::options_for_log`] replaces by the run's extent.
    fn grid(&self, world: Option<&World>) -> Result<MapGrid> {
        if let Some(e) = &self.extent_mm {
            let extent = MapExtent::parse(e)?;
            return extent.grid(
                self.cell_mm,
                &format!("--extent-mm {e} at --cell-mm {}", self.cell_mm),
            );
        }
        let origin = match &self.origin_mm {
            None => [0.0, 0.0],
            Some(o) => {
                let (ox, oy): (f32, f32) = pair(o, ',', "--origin-mm")?;
                let m = limits::MAX_COORD_MM as f32;
                if !(ox.is_finite() && oy.is_finite() && ox.abs() <= m && oy.abs() <= m) {
                    return Err(Error::Usage(format!(
                        "--origin-mm must be two finite numbers within ±{m:e} mm, got {o:?}"
                    )));
                }
                [ox, oy]
            }
        };
        match (&self.size, world) {
            (Some(s), _) => {
                let (cols, rows) = crate::cli::bench::parse_size(s)
                    .map_err(|e| Error::Usage(format!("--size {e}")))?;
                limits::check_map_cells(&format!("--size {s}"), cols, rows)?;
                Ok(MapGrid {
                    cols,
                    rows,
                    origin_mm: origin,
                })
            }
            (None, Some(w)) => {
                let what = format!(
                    "--cell-mm {} over the world's extent {} x {} mm",
                    self.cell_mm, w.size_mm[0], w.size_mm[1]
                );
                let o = [origin[0] as f64, origin[1] as f64];
                let e = MapExtent {
                    min_mm: o,
                    max_mm: [o[0] + w.size_mm[0], o[1] + w.size_mm[1]],
                };
                e.grid(self.cell_mm, &what)
            }
            (None, None) => {
                if self.origin_mm.is_some() {
                    return Err(Error::Usage(
                        "--origin-mm goes with --size (or give the whole extent with --extent-mm X0,Y0,X1,Y1); \
                         without them and without a world the map follows the run"
                            .into(),
                    ));
                }
                Ok(MapGrid {
                    cols: crate::constants::MAP_CELLS,
                    rows: crate::constants::MAP_CELLS,
                    origin_mm: [0.0, 0.0],
                })
            }
        }
    }

    /// The options for mapping `log`: [`MapArgs::options`], with the extent fitted to
    /// the fused stops' poses (grown by the model's `radius_mm` and a margin) when the
    /// map follows the run. A log with no stop to fuse is an error naming `log_path`.
    pub fn options_for_log(
        &self,
        world: Option<&World>,
        log: &RunLog,
        log_path: &Path,
        radius_mm: f32,
    ) -> Result<MapOptions> {
        let mut o = self.options(world)?;
        if self.follows_run(world) {
            // Before refinement (sizing a job up front) the odometric poses stand in
            // for the refined ones; [`MapArgs::plan_log`] fits the refined run.
            let mut policy = o.stop_policy();
            if policy.poses == PoseSource::Refined && needs_refinement(log) {
                policy.poses = PoseSource::Odometry;
            }
            let selected = select_stops(log, &policy, log_path)?;
            check_fusable(log, &selected, log_path)?;
            let extent =
                MapExtent::around_stops(&selected.stops, radius_mm).expect("stops checked above");
            let g = extent.snapped_grid(
                self.cell_mm,
                &format!(
                    "the run's extent ({} x {} mm, its poses grown by R + {AUTO_MARGIN_MM} mm) at --cell-mm {}",
                    extent.size_mm()[0].round(),
                    extent.size_mm()[1].round(),
                    self.cell_mm
                ),
            )?;
            o.cols = g.cols;
            o.rows = g.rows;
            o.origin_mm = g.origin_mm;
        }
        Ok(o)
    }

    /// `log` resolved for mapping as `map`, `fuse`, `batch` and `serve` all do it: the
    /// options ([`MapArgs::options_for_log`]), the stops to fuse, the part of the world
    /// the map covers and the stops outside it. A log with nothing to fuse, or none of
    /// whose fused stops lies on the map, is an error naming `log_path`. With
    /// `--poses refined` and a log without refined poses, the poses are refined first
    /// (with `scorer`, the CPU when `None`); the refined log is in [`LogPlan::refined`].
    pub fn plan_log(
        &self,
        world: Option<&World>,
        log: &RunLog,
        log_path: &Path,
        radius_mm: f32,
        scorer: Option<&mut dyn Scorer>,
    ) -> Result<LogPlan> {
        // The options first: a bad one is refused before the refinement's seconds.
        self.options(world)?;
        if log.stops.is_empty() {
            check_fusable(log, &SelectedStops::default(), log_path)?;
        }
        let refined = refine_if_needed(log, log_path, self.pose_source()?, scorer)?;
        let log = refined.as_ref().map_or(log, |(l, _)| l);
        let options = self.options_for_log(world, log, log_path, radius_mm)?;
        let selected = select_stops(log, &options.stop_policy(), log_path)?;
        check_fusable(log, &selected, log_path)?;
        let grid = MapGrid {
            cols: options.cols,
            rows: options.rows,
            origin_mm: options.origin_mm,
        };
        let extent = grid.extent(options.cell_mm);
        let outside = StopsOutside::count(&selected.stops, &extent, radius_mm);
        if outside.missed == outside.total {
            return Err(Error::invalid(
                log_path,
                format!(
                    "no fused stop lies on the map: {}; give an extent that covers the run (--extent-mm), or leave out the size (--size) and extent so that the map follows it",
                    outside.describe(&extent)
                ),
            ));
        }
        Ok(LogPlan {
            options,
            selected,
            extent,
            outside,
            refined,
        })
    }
}

/// A log resolved for mapping ([`MapArgs::plan_log`]).
#[derive(Debug, Clone)]
pub struct LogPlan {
    /// The options, the grid fitted to the run when the map follows it.
    pub options: MapOptions,
    /// The stops to fuse.
    pub selected: SelectedStops,
    /// The part of the world the map covers, mm.
    pub extent: MapExtent,
    /// The fused stops outside the map (some, never all).
    pub outside: StopsOutside,
    /// With `--poses refined` on a log without refined poses: the log with them, and
    /// what the refinement did.
    pub refined: Option<(RunLog, Refinement)>,
}

impl LogPlan {
    /// The log the stops were selected from: the refined one when there is one.
    pub fn log<'a>(&'a self, read: &'a RunLog) -> &'a RunLog {
        self.refined.as_ref().map_or(read, |(l, _)| l)
    }

    /// What the refinement did, when it ran.
    pub fn refinement(&self) -> Option<&Refinement> {
        self.refined.as_ref().map(|(_, r)| r)
    }
}

/// Refuses a log with no stops, or none left to fuse after the selection.
pub fn check_fusable(log: &RunLog, selected: &SelectedStops, log_path: &Path) -> Result<()> {
    if log.stops.is_empty() {
        return Err(Error::invalid(
            log_path,
            "the log has no stops (a header line and nothing after it): nothing to map",
        ));
    }
    if selected.stops.is_empty() {
        return Err(Error::invalid(
            log_path,
            format!(
                "none of the {} stops can be fused ({} with a saturated reading, {} repeats): nothing to map \
                 (--saturation keep and --repeats fuse fuse them anyway)",
                selected.total, selected.skipped_saturated, selected.skipped_repeats
            ),
        ));
    }
    Ok(())
}
