//! A rosbag2 recording of a robot driving and sensing continuously, turned into a
//! stop-and-sense run log (docs/ros.md).
//!
//! - **Readings:** one `sensor_msgs/msg/Range` topic per proximity sensor, in the robot
//!   description's sensor order (the e-puck driver's `/ps0` … `/ps7` by default). A range
//!   becomes a reading through the sensor's response curve (the description's table at
//!   that distance); +∞ (REP 117: nothing detected) or a range at or beyond `max_range`
//!   reads the baseline, −∞ (too close) the largest reading, and a range below
//!   `min_range` is taken at `min_range`. NaN ranges are skipped.
//! - **Poses:** `nav_msgs/msg/Odometry` (`/odom`, the pose of `base_link` in `odom`,
//!   REP 105), or the `odom → base_link` transforms of `tf2_msgs/msg/TFMessage` (`/tf`).
//!   x, y in metres and the quaternion's yaw become mm and a heading (REP 103: x
//!   forward, y left, yaw counter-clockwise), as gridfuse's frames are.
//! - **Time:** each message's header stamp (the bag's receive time when a stamp is
//!   zero). A topic whose stamps go back by more than `max_clock_jump_s` (a restarted
//!   simulation, `use_sim_time` switched mid-recording) is an error.
//! - **Stops:** [`StopRule::Stationary`] (the default): every stretch of at least
//!   `min_ms` over which the pose stays within `still_mm` and `still_deg` of where the
//!   stretch began is a stop, its readings the mean over the stretch; or
//!   [`StopRule::Travel`]: a stop every `every_mm` of travel or `every_deg` of turning,
//!   its readings the mean over the `window_ms` before it. A stop lacking a reading of
//!   some sensor is left out (and counted).

use serde_json::json;

use crate::constants::N_SENSORS;
use crate::geometry::{wrap_angle, Pose};
use crate::robot_description::RobotDescription;
use crate::rosbag::bag::BagMessage;
use crate::rosbag::messages::{
    decode_tf, Odometry, PlanarPose, Range, ODOMETRY_TYPE, RANGE_TYPE, TF_TYPE,
};
use crate::runlog::{LogHeader, LogStop, RunLog};
use crate::{Error, Result};

/// Where the poses come from.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseTopic {
    /// `nav_msgs/msg/Odometry` on this topic.
    Odometry(String),
    /// `tf2_msgs/msg/TFMessage` on `topic`, the transform `parent` → `child`.
    Tf {
        /// The topic (`/tf`).
        topic: String,
        /// The parent frame (`odom`).
        parent: String,
        /// The child frame (`base_link`).
        child: String,
    },
}

/// How stops are chosen from continuous data (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopRule {
    /// The robot held still for at least `min_ms`.
    Stationary {
        /// Shortest stop, ms.
        min_ms: f64,
        /// Largest movement that still counts as standing, mm.
        still_mm: f64,
        /// Largest turn that still counts as standing, degrees.
        still_deg: f64,
    },
    /// A stop every `every_mm` of travel or `every_deg` of turning.
    Travel {
        /// Travel between stops, mm.
        every_mm: f64,
        /// Turning between stops, degrees.
        every_deg: f64,
        /// Readings averaged over this long before the stop, ms.
        window_ms: f64,
    },
}

impl Default for StopRule {
    fn default() -> Self {
        StopRule::Stationary {
            min_ms: 500.0,
            still_mm: 1.0,
            still_deg: 1.0,
        }
    }
}

/// What to import.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportConfig {
    /// The 8 Range topics, in the description's sensor order.
    pub range_topics: Vec<String>,
    /// The pose source.
    pub poses: PoseTopic,
    /// How stops are chosen.
    pub stops: StopRule,
    /// Largest backward step of a topic's stamps, s.
    pub max_clock_jump_s: f64,
}

impl Default for ImportConfig {
    /// The e-puck ROS 2 driver's topics: `/ps0` … `/ps7`, `/odom`.
    fn default() -> Self {
        ImportConfig {
            range_topics: (0..N_SENSORS).map(|i| format!("/ps{i}")).collect(),
            poses: PoseTopic::Odometry("/odom".into()),
            stops: StopRule::default(),
            max_clock_jump_s: 1.0,
        }
    }
}

/// What an import found.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ImportReport {
    /// Messages in the bag.
    pub messages: usize,
    /// Poses read.
    pub poses: usize,
    /// Range messages read per sensor.
    pub ranges: Vec<usize>,
    /// Stops written.
    pub stops: usize,
    /// Stops left out for lack of a reading of some sensor.
    pub stops_without_readings: usize,
    /// Recording span, s.
    pub duration_s: f64,
}

fn stamp(h_ns: i64, log_ns: i64) -> i64 {
    if h_ns != 0 {
        h_ns
    } else {
        log_ns
    }
}

/// The reading sensor `i` of `robot` gives at a Range message, or `None` (NaN).
pub fn range_to_reading(robot: &RobotDescription, i: usize, r: &Range) -> Option<f64> {
    let x = r.range;
    if x.is_nan() {
        return None;
    }
    let max = f64::from(robot.readings.max);
    if x == f32::NEG_INFINITY {
        return Some(max);
    }
    if x == f32::INFINITY || (r.max_range > 0.0 && r.max_range.is_finite() && x >= r.max_range) {
        return Some(robot.readings.baseline);
    }
    let m = f64::from(x.max(r.min_range.max(0.0)));
    Some(robot.response_curve(i, m * 1000.0).clamp(0.0, max))
}

/// The Range message that stands for `reading` of sensor `i` (the inverse of
/// [`range_to_reading`]; +∞ at or below the baseline), for writing bags.
pub fn reading_to_range(robot: &RobotDescription, i: usize, reading: f64) -> f32 {
    if reading <= robot.readings.baseline {
        return f32::INFINITY;
    }
    (robot.invert_response(i, reading) / 1000.0) as f32
}

/// Imports `messages` (see the module docs); `path` names the bag in messages.
pub fn import(
    messages: &[BagMessage],
    robot: &RobotDescription,
    cfg: &ImportConfig,
    path: &std::path::Path,
) -> Result<(RunLog, ImportReport)> {
    if messages.is_empty() {
        return Err(Error::invalid(path, "the bag holds no messages"));
    }
    if cfg.range_topics.len() != N_SENSORS {
        return Err(Error::Usage(format!(
            "--range-topics: {N_SENSORS} topics needed (one per sensor), got {}",
            cfg.range_topics.len()
        )));
    }
    let mut types: Vec<(&str, &str)> = Vec::new();
    for m in messages {
        if !types.iter().any(|(t, _)| *t == m.topic) {
            types.push((&m.topic, &m.type_name));
        }
    }
    let listed = || {
        types
            .iter()
            .map(|(t, ty)| format!("{t} ({ty})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let need = |topic: &str, ty: &str| -> Result<()> {
        match types.iter().find(|(t, _)| *t == topic) {
            None => Err(Error::invalid(
                path,
                format!("topic {topic} is not in the bag (it has: {})", listed()),
            )),
            Some((_, t)) if !t.is_empty() && *t != ty => Err(Error::invalid(
                path,
                format!("topic {topic} carries {t}, not {ty}"),
            )),
            Some(_) => Ok(()),
        }
    };
    for t in &cfg.range_topics {
        need(t, RANGE_TYPE)?;
    }
    match &cfg.poses {
        PoseTopic::Odometry(t) => need(t, ODOMETRY_TYPE)?,
        PoseTopic::Tf { topic, .. } => need(topic, TF_TYPE)?,
    }

    let bad = |topic: &str, k: usize, e: String| {
        Error::invalid(path, format!("topic {topic}, message {k}: {e}"))
    };
    let mut poses: Vec<(i64, Pose)> = Vec::new();
    let mut ranges: Vec<Vec<(i64, f64)>> = vec![Vec::new(); N_SENSORS];
    let mut last: std::collections::HashMap<String, i64> = Default::default();
    let jump_ns = (cfg.max_clock_jump_s * 1e9) as i64;
    let mut check_time = |topic: &str, t: i64, k: usize| -> Result<()> {
        if let Some(&prev) = last.get(topic) {
            if prev - t > jump_ns {
                return Err(Error::invalid(
                    path,
                    format!(
                        "clock jump: topic {topic} goes back {:.3} s at message {k} (a restarted simulation or a switched clock): record or import the parts separately",
                        (prev - t) as f64 / 1e9
                    ),
                ));
            }
        }
        if last.get(topic).is_none_or(|&p| t > p) {
            last.insert(topic.to_string(), t);
        }
        Ok(())
    };
    let to_pose = |p: &PlanarPose| Pose::new(p.x_m * 1000.0, p.y_m * 1000.0, wrap_angle(p.yaw_rad));
    let mut counts: std::collections::HashMap<&str, usize> = Default::default();
    for m in messages {
        let k = {
            let c = counts.entry(m.topic.as_str()).or_default();
            *c += 1;
            *c
        };
        if let Some(i) = cfg.range_topics.iter().position(|t| *t == m.topic) {
            let r = Range::decode(&m.data).map_err(|e| bad(&m.topic, k, e.0))?;
            let t = stamp(r.header.stamp_ns, m.log_time_ns);
            check_time(&m.topic, t, k)?;
            if let Some(v) = range_to_reading(robot, i, &r) {
                ranges[i].push((t, v));
            }
            continue;
        }
        match &cfg.poses {
            PoseTopic::Odometry(topic) if *topic == m.topic => {
                let o = Odometry::decode(&m.data).map_err(|e| bad(&m.topic, k, e.0))?;
                let t = stamp(o.header.stamp_ns, m.log_time_ns);
                check_time(&m.topic, t, k)?;
                if !(o.pose.x_m.is_finite() && o.pose.y_m.is_finite() && o.pose.yaw_rad.is_finite())
                {
                    return Err(bad(&m.topic, k, "the pose is not finite".into()));
                }
                poses.push((t, to_pose(&o.pose)));
            }
            PoseTopic::Tf {
                topic,
                parent,
                child,
            } if *topic == m.topic => {
                let tf = decode_tf(&m.data).map_err(|e| bad(&m.topic, k, e.0))?;
                for tr in tf {
                    let strip = |s: &str| s.trim_start_matches('/').to_string();
                    if strip(&tr.header.frame_id) == strip(parent)
                        && strip(&tr.child_frame_id) == strip(child)
                    {
                        let t = stamp(tr.header.stamp_ns, m.log_time_ns);
                        check_time(&m.topic, t, k)?;
                        poses.push((t, to_pose(&tr.pose)));
                    }
                }
            }
            _ => {}
        }
    }
    if poses.is_empty() {
        let what = match &cfg.poses {
            PoseTopic::Odometry(t) => format!("no pose on {t}"),
            PoseTopic::Tf {
                topic,
                parent,
                child,
            } => format!("no {parent} → {child} transform on {topic}"),
        };
        return Err(Error::invalid(path, what));
    }
    for (i, r) in ranges.iter().enumerate() {
        if r.is_empty() {
            return Err(Error::invalid(
                path,
                format!("topic {} has no usable range", cfg.range_topics[i]),
            ));
        }
    }
    poses.sort_by_key(|p| p.0);
    for r in &mut ranges {
        r.sort_by_key(|p| p.0);
    }
    let windows = stop_windows(&poses, &cfg.stops);
    let mut report = ImportReport {
        messages: messages.len(),
        poses: poses.len(),
        ranges: ranges.iter().map(Vec::len).collect(),
        duration_s: (poses[poses.len() - 1].0 - poses[0].0) as f64 / 1e9,
        ..Default::default()
    };
    let mut stops = Vec::with_capacity(windows.len());
    for (t0, t1, pose) in windows {
        let mut sensors = [0.0f32; N_SENSORS];
        let mut complete = true;
        for i in 0..N_SENSORS {
            let r = &ranges[i];
            let a = r.partition_point(|p| p.0 < t0);
            let b = r.partition_point(|p| p.0 <= t1);
            if b <= a {
                complete = false;
                break;
            }
            sensors[i] = (r[a..b].iter().map(|p| p.1).sum::<f64>() / (b - a) as f64) as f32;
        }
        if !complete {
            report.stops_without_readings += 1;
            continue;
        }
        stops.push(LogStop {
            stop: stops.len(),
            odom_pose: pose,
            true_pose: None,
            refined_pose: None,
            readings: Vec::new(),
            sensors,
            calibrated: false,
            correction: None,
            bumps: 0,
        });
    }
    if stops.is_empty() {
        return Err(Error::invalid(
            path,
            format!(
                "no stop found in {:.1} s of poses ({} stretches lacked a reading of some sensor): the robot never held still long enough; try a shorter --still-ms or --stop travel",
                report.duration_s, report.stops_without_readings
            ),
        ));
    }
    report.stops = stops.len();
    let mut header = LogHeader::new();
    header.robot = json!(robot.name);
    header.extra.insert(
        "source".into(),
        json!({
            "bag": path.display().to_string(),
            "range_topics": cfg.range_topics,
            "poses": match &cfg.poses {
                PoseTopic::Odometry(t) => json!({"odometry": t}),
                PoseTopic::Tf { topic, parent, child } => json!({"tf": topic, "parent": parent, "child": child}),
            },
            "stops": match cfg.stops {
                StopRule::Stationary { min_ms, still_mm, still_deg } => json!({"stationary_ms": min_ms, "still_mm": still_mm, "still_deg": still_deg}),
                StopRule::Travel { every_mm, every_deg, window_ms } => json!({"every_mm": every_mm, "every_deg": every_deg, "window_ms": window_ms}),
            },
        }),
    );
    Ok((RunLog { header, stops }, report))
}

/// The stops' time windows (ns) and poses.
fn stop_windows(poses: &[(i64, Pose)], rule: &StopRule) -> Vec<(i64, i64, Pose)> {
    let mut out = Vec::new();
    match *rule {
        StopRule::Stationary {
            min_ms,
            still_mm,
            still_deg,
        } => {
            let min_ns = (min_ms * 1e6) as i64;
            let still_rad = still_deg.to_radians();
            let mut s = 0usize;
            let close = |s: usize, e: usize, out: &mut Vec<(i64, i64, Pose)>| {
                if poses[e].0 - poses[s].0 >= min_ns {
                    out.push((poses[s].0, poses[e].0, poses[e].1));
                }
            };
            for j in 1..poses.len() {
                let (a, b) = (poses[s].1, poses[j].1);
                if a.distance(b) > still_mm || wrap_angle(b.theta - a.theta).abs() > still_rad {
                    close(s, j - 1, &mut out);
                    s = j;
                }
            }
            close(s, poses.len() - 1, &mut out);
        }
        StopRule::Travel {
            every_mm,
            every_deg,
            window_ms,
        } => {
            let w = (window_ms * 1e6) as i64;
            let every_rad = every_deg.to_radians();
            let (mut dist, mut turn) = (0.0, 0.0);
            out.push((poses[0].0 - w, poses[0].0, poses[0].1));
            for j in 1..poses.len() {
                let (a, b) = (poses[j - 1].1, poses[j].1);
                dist += a.distance(b);
                turn += wrap_angle(b.theta - a.theta).abs();
                if dist >= every_mm || turn >= every_rad {
                    out.push((poses[j].0 - w, poses[j].0, poses[j].1));
                    dist = 0.0;
                    turn = 0.0;
                }
            }
        }
    }
    out
}
