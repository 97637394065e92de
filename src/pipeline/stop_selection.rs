//! Which stops of a run are fused: the pose each is fused at, the saturation policy
//! (paper §III-C) and the repeat rule ("fuse as often as it improves the map").
//!
//! **The repeat rule** (our choice; `--repeats skip`, the default): a stop is not fused
//! when an already fused stop of the same run lies within [`RepeatRule::mm`] of it, its
//! heading is within [`RepeatRule::deg`], and every averaged reading is within
//! [`RepeatRule::counts`] + [`RepeatRule::relative`]·reading of that stop's. Such a stop
//! sees the same thing from the same place: its local map is the earlier one again, up
//! to sensor noise, and fusing it would count one observation as many independent ones
//! (a robot stuck for 300 stops would drive the cells around it to certainty). A stop
//! that moved, turned, or reads differently (something changed, or the robot is now
//! nearer a surface) is new evidence and is fused. Comparisons use the pose the map is
//! fused at (odometry or truth), i.e. what the mapper knows. `--repeats fuse` keeps the
//! paper's behaviour (every stop fused), for its figures.

use std::collections::HashMap;
use std::path::Path;

use crate::constants::{IR_MAX, N_SENSORS};
use crate::fusion::MapStop;
use crate::runlog::RunLog;
use crate::{Error, Result};

/// Which pose each local map is fused at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSource {
    /// What the robot believed (`odom_pose`): the realistic case.
    Odometry,
    /// The simulator's true pose (`true_pose`), to separate mapping from localisation.
    Truth,
    /// The pose refined from the run's own readings (`refined_pose`, written by
    /// `gridfuse refine` or computed on the fly by the mapping commands; docs/poses.md).
    Refined,
}

impl PoseSource {
    /// The option value: `odometry`, `truth` or `refined`.
    pub fn name(self) -> &'static str {
        match self {
            PoseSource::Odometry => "odometry",
            PoseSource::Truth => "truth",
            PoseSource::Refined => "refined",
        }
    }

    /// The pose a stop is fused at, when the stop has it.
    pub fn pose_of(self, s: &crate::runlog::LogStop) -> Option<crate::geometry::Pose> {
        match self {
            PoseSource::Odometry => Some(s.odom_pose),
            PoseSource::Truth => s.true_pose,
            PoseSource::Refined => s.refined_pose,
        }
    }
}

impl std::str::FromStr for PoseSource {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "odometry" => Ok(PoseSource::Odometry),
            "truth" => Ok(PoseSource::Truth),
            "refined" => Ok(PoseSource::Refined),
            o => Err(format!(
                "unknown pose source {o:?} (odometry, truth, refined)"
            )),
        }
    }
}

/// What to do with a stop where a sensor's averaged reading is saturated (1023).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SaturationPolicy {
    /// Skip the whole stop (paper §III-C: a saturated reading says nothing about the
    /// distance). The default.
    Skip,
    /// Fuse it anyway.
    Keep,
}

/// When a stop counts as a repeat of an already fused one (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RepeatRule {
    /// Largest distance between the two positions, mm (default 5).
    pub mm: f32,
    /// Largest heading difference, degrees (default 10).
    pub deg: f32,
    /// Largest difference of any averaged reading, counts, plus `relative`·reading
    /// (defaults 12 counts + 5 %: about 3σ of the difference of two 10-reading averages
    /// where the readings are low, and what 1 mm of travel changes near a surface).
    pub counts: f32,
    /// See `counts`.
    pub relative: f32,
}

impl Default for RepeatRule {
    fn default() -> Self {
        RepeatRule {
            mm: 5.0,
            deg: 10.0,
            counts: 12.0,
            relative: 0.05,
        }
    }
}

/// `--repeats`: skip stops that repeat an already fused one, or fuse every stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RepeatPolicy {
    /// Fuse every stop (the paper's behaviour).
    Fuse,
    /// Skip repeats by the rule (the default).
    Skip(RepeatRule),
}

impl Default for RepeatPolicy {
    fn default() -> Self {
        RepeatPolicy::Skip(RepeatRule::default())
    }
}

impl RepeatRule {
    /// Does `b` repeat `a`?
    pub fn repeats(&self, a: &MapStop, b: &MapStop) -> bool {
        let (dx, dy) = (a.x_mm - b.x_mm, a.y_mm - b.y_mm);
        if dx * dx + dy * dy > self.mm * self.mm {
            return false;
        }
        let dt = (a.theta_rad - b.theta_rad).rem_euclid(std::f32::consts::TAU);
        let dt = dt.min(std::f32::consts::TAU - dt);
        if dt > self.deg.to_radians() {
            return false;
        }
        (0..N_SENSORS).all(|i| {
            let (sa, sb) = (a.sensors[i], b.sensors[i]);
            (sa - sb).abs() <= self.counts + self.relative * sa.max(sb)
        })
    }
}

/// The fused stops seen so far, hashed by position for the repeat test.
struct FusedIndex {
    rule: RepeatRule,
    cell_mm: f32,
    cells: HashMap<(i64, i64), Vec<MapStop>>,
}

impl FusedIndex {
    fn new(rule: RepeatRule) -> Self {
        FusedIndex {
            rule,
            cell_mm: rule.mm.max(1e-3),
            cells: HashMap::new(),
        }
    }

    fn key(&self, s: &MapStop) -> (i64, i64) {
        (
            (s.x_mm / self.cell_mm).floor() as i64,
            (s.y_mm / self.cell_mm).floor() as i64,
        )
    }

    fn is_repeat(&self, s: &MapStop) -> bool {
        let (kx, ky) = self.key(s);
        (-1..=1).any(|i| {
            (-1..=1).any(|j| {
                self.cells
                    .get(&(kx + i, ky + j))
                    .is_some_and(|v| v.iter().any(|f| self.rule.repeats(f, s)))
            })
        })
    }

    fn insert(&mut self, s: MapStop) {
        let k = self.key(&s);
        self.cells.entry(k).or_default().push(s);
    }
}

/// The stops of a log, ready to fuse, and what was skipped.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SelectedStops {
    /// The stops to fuse, in log order.
    pub stops: Vec<MapStop>,
    /// Stops skipped because an averaged reading was saturated.
    pub skipped_saturated: usize,
    /// Stops skipped as repeats of an already fused stop (see [`RepeatRule`]).
    pub skipped_repeats: usize,
    /// Stops in the log.
    pub total: usize,
}

/// How stops are selected (part of the mapping options).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopPolicy {
    /// Which pose to fuse at.
    pub poses: PoseSource,
    /// Saturated stops.
    pub saturation: SaturationPolicy,
    /// Repeated stops.
    pub repeats: RepeatPolicy,
}

/// Picks the pose, applies the saturation policy, then the repeat rule. `--poses truth`
/// needs every stop to have a true pose, `--poses refined` a refined one (an error
/// naming the stop otherwise; [`crate::pipeline::refinement`] fills them in).
pub fn select_stops(log: &RunLog, policy: &StopPolicy, log_path: &Path) -> Result<SelectedStops> {
    select_stops_for(log, policy, IR_MAX as f32, log_path)
}

/// [`select_stops`] for a robot whose readings saturate at `reading_max`.
pub fn select_stops_for(
    log: &RunLog,
    policy: &StopPolicy,
    reading_max: f32,
    log_path: &Path,
) -> Result<SelectedStops> {
    let mut out = Vec::with_capacity(log.stops.len());
    let mut skipped_saturated = 0;
    let mut skipped_repeats = 0;
    let mut fused = match policy.repeats {
        RepeatPolicy::Skip(rule) => Some(FusedIndex::new(rule)),
        RepeatPolicy::Fuse => None,
    };
    for s in &log.stops {
        if policy.saturation == SaturationPolicy::Skip
            && s.sensors.iter().any(|&v| v >= reading_max)
        {
            skipped_saturated += 1;
            continue;
        }
        let pose = policy.poses.pose_of(s).ok_or_else(|| {
            let field = match policy.poses {
                PoseSource::Refined => "refined_pose",
                _ => "true_pose",
            };
            Error::invalid(
                log_path,
                format!(
                    "stop {} has no {field}, needed by --poses {}",
                    s.stop,
                    policy.poses.name()
                ),
            )
        })?;
        let stop = MapStop {
            x_mm: pose.x as f32,
            y_mm: pose.y as f32,
            theta_rad: pose.theta as f32,
            sensors: s.sensors,
        };
        if let Some(index) = &mut fused {
            if index.is_repeat(&stop) {
                skipped_repeats += 1;
                continue;
            }
            index.insert(stop);
        }
        out.push(stop);
    }
    Ok(SelectedStops {
        stops: out,
        skipped_saturated,
        skipped_repeats,
        total: log.stops.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(x: f32, y: f32, deg: f32, s: f32) -> MapStop {
        MapStop {
            x_mm: x,
            y_mm: y,
            theta_rad: deg.to_radians(),
            sensors: [s; N_SENSORS],
        }
    }

    #[test]
    fn repeat_needs_place_heading_and_readings() {
        let r = RepeatRule::default();
        let a = stop(100.0, 100.0, 0.0, 300.0);
        assert!(r.repeats(&a, &stop(103.0, 102.0, 6.0, 310.0)));
        assert!(!r.repeats(&a, &stop(106.0, 100.0, 0.0, 300.0)), "moved");
        assert!(!r.repeats(&a, &stop(100.0, 100.0, 15.0, 300.0)), "turned");
        assert!(
            !r.repeats(&a, &stop(100.0, 100.0, 0.0, 340.0)),
            "reads otherwise"
        );
        // Headings wrap.
        assert!(r.repeats(&stop(0.0, 0.0, 358.0, 0.0), &stop(0.0, 0.0, 2.0, 0.0)));
    }
}
