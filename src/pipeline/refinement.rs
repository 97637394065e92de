//! A run's poses refined from its own readings, as the mapping commands and
//! `gridfuse refine` use it: the log in, the log with `refined_pose` on every stop out,
//! plus the refiner's report and — where the log has true poses — the path error
//! before and after. Refinement itself ([`crate::refine`]) never reads true poses.

use std::path::Path;

use serde::Serialize;

use crate::geometry::Pose;
use crate::refine::{CpuScorer, PoseRefiner, RefineInput, RefineParams, RefineReport, Scorer};
use crate::robot_description::RobotDescription;
use crate::runlog::RunLog;
use crate::{Error, Result};

use super::stop_selection::PoseSource;

/// How far a path is from the true one: over the stops with a true pose, the root
/// mean square of the position error, mm, its mean, mm, and the mean absolute heading
/// error, degrees. Poses and true poses share the start frame (a log's first pose is
/// where the robot started), so nothing is re-aligned: a turned or shifted map counts
/// as error, as it does in the map's metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathError {
    /// Root mean square position error, mm.
    pub rmse_mm: f64,
    /// Mean position error, mm.
    pub mean_mm: f64,
    /// Mean absolute heading error, degrees.
    pub mean_heading_deg: f64,
    /// Stops compared (those with a true pose).
    pub stops: usize,
}

impl PathError {
    /// The error of `source`'s poses against the true poses; `None` when no stop has
    /// both.
    pub fn of(log: &RunLog, source: PoseSource) -> Option<PathError> {
        let pairs: Vec<(Pose, Pose)> = log
            .stops
            .iter()
            .filter_map(|s| Some((source.pose_of(s)?, s.true_pose?)))
            .collect();
        if pairs.is_empty() {
            return None;
        }
        let n = pairs.len() as f64;
        let d2: f64 = pairs.iter().map(|(p, t)| p.distance(*t).powi(2)).sum();
        let d: f64 = pairs.iter().map(|(p, t)| p.distance(*t)).sum();
        let h: f64 = pairs
            .iter()
            .map(|(p, t)| p.heading_error(*t).to_degrees())
            .sum();
        Some(PathError {
            rmse_mm: (d2 / n).sqrt(),
            mean_mm: d / n,
            mean_heading_deg: h / n,
            stops: pairs.len(),
        })
    }
}

/// What refining a log did: the refiner's report and the path error of the odometry
/// and of the refined poses (simulated logs only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Refinement {
    /// The refiner's report.
    #[serde(flatten)]
    pub report: RefineReport,
    /// The odometric path's error, when the log has true poses.
    pub odometry_error: Option<PathError>,
    /// The refined path's error, when the log has true poses.
    pub refined_error: Option<PathError>,
}

impl Refinement {
    /// One line for the terminal: what was matched, the time and, with true poses,
    /// the path error before and after.
    pub fn summary_line(&self) -> String {
        let r = &self.report;
        let mut line = format!(
            "refined {} stops ({} windows; {} of {} matches accepted, {} loop closures; mean correction {:.1} mm) on {} in {:.2} s",
            r.stops,
            r.windows,
            r.matches_accepted,
            r.matches_tried,
            r.loop_closures,
            r.mean_correction_mm,
            r.scorer,
            r.seconds
        );
        if let (Some(a), Some(b)) = (self.odometry_error, self.refined_error) {
            line += &format!(
                "; path error against the true poses {:.1} mm / {:.2}° (odometry) -> {:.1} mm / {:.2}° (refined)",
                a.rmse_mm, a.mean_heading_deg, b.rmse_mm, b.mean_heading_deg
            );
        }
        line
    }
}

/// Whether some stop of `log` has no `refined_pose`.
pub fn needs_refinement(log: &RunLog) -> bool {
    log.stops.iter().any(|s| s.refined_pose.is_none())
}

/// Refines `log`'s poses with `scorer` and returns the log with `refined_pose` set on
/// every stop (all else as read). An empty log is an error naming `log_path`.
pub fn refine_log(
    log: &RunLog,
    log_path: &Path,
    params: RefineParams,
    scorer: &mut dyn Scorer,
) -> Result<(RunLog, Refinement)> {
    let name = log.robot_name(log_path)?;
    let robot = RobotDescription::builtin(&name).map_err(|_| {
        Error::invalid(
            log_path,
            format!("robot {name:?} is not built in: refining its poses needs its description (map it with its model)"),
        )
    })?;
    refine_log_for(log, log_path, params, &robot, scorer)
}

/// [`refine_log`] for a log of the described robot (its sensor mounts and curves).
pub fn refine_log_for(
    log: &RunLog,
    log_path: &Path,
    params: RefineParams,
    robot: &RobotDescription,
    scorer: &mut dyn Scorer,
) -> Result<(RunLog, Refinement)> {
    if log.stops.is_empty() {
        return Err(Error::invalid(
            log_path,
            "the log has no stops (a header line and nothing after it): nothing to refine",
        ));
    }
    let mut input = RefineInput::from_log(log);
    input.robot = robot.clone();
    let refined = PoseRefiner::new(params, scorer).refine(&input)?;
    let mut out = log.clone();
    for (s, p) in out.stops.iter_mut().zip(&refined.poses) {
        s.refined_pose = Some(*p);
    }
    let refinement = Refinement {
        report: refined.report,
        odometry_error: PathError::of(&out, PoseSource::Odometry),
        refined_error: PathError::of(&out, PoseSource::Refined),
    };
    Ok((out, refinement))
}

/// [`refine_log`] with the default parameters on the CPU, when `source` is
/// [`PoseSource::Refined`] and some stop lacks a refined pose; `None` otherwise (the
/// log is used as it is).
pub fn refine_if_needed(
    log: &RunLog,
    log_path: &Path,
    source: PoseSource,
    robot: &RobotDescription,
    scorer: Option<&mut dyn Scorer>,
) -> Result<Option<(RunLog, Refinement)>> {
    if source != PoseSource::Refined || !needs_refinement(log) {
        return Ok(None);
    }
    let mut cpu = CpuScorer;
    let scorer: &mut dyn Scorer = match scorer {
        Some(s) => s,
        None => &mut cpu,
    };
    refine_log_for(log, log_path, RefineParams::default(), robot, scorer).map(Some)
}
