//! `gridfuse import-bag`: a rosbag2 recording (MCAP or SQLite) to a run log (docs/ros.md).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::output::atomic;
use crate::robot_description::RobotDescription;
use crate::rosbag::{import, read_bag, ImportConfig, PoseTopic, StopRule};
use crate::{Error, Result};

/// Imports a bag.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The bag: a rosbag2 folder (metadata.yaml beside .mcap or .db3 files) or one file.
    pub bag: PathBuf,
    /// The robot whose sensors the Range topics are (their order: the description's).
    #[arg(long, value_name = "ROBOT", default_value = "builtin:epuck")]
    pub robot: String,
    /// The 8 sensor_msgs/Range topics, comma-separated, in the description's sensor order.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "/ps0,/ps1,/ps2,/ps3,/ps4,/ps5,/ps6,/ps7"
    )]
    pub range_topics: Vec<String>,
    /// The nav_msgs/Odometry topic of the poses.
    #[arg(long, default_value = "/odom")]
    pub odom_topic: String,
    /// Take the poses from tf (`--tf-topic`, the `--tf-frames` transform) instead.
    #[arg(long)]
    pub poses_from_tf: bool,
    /// The tf2_msgs/TFMessage topic.
    #[arg(long, default_value = "/tf")]
    pub tf_topic: String,
    /// Parent and child frame of the pose transform.
    #[arg(long, value_delimiter = ',', default_value = "odom,base_link")]
    pub tf_frames: Vec<String>,
    /// How stops are chosen: stationary (the robot held still) or travel (every
    /// --every-mm / --every-deg).
    #[arg(long, default_value = "stationary", value_parser = ["stationary", "travel"])]
    pub stop: String,
    /// Stationary: the shortest stop, ms.
    #[arg(long, default_value_t = 500.0)]
    pub still_ms: f64,
    /// Stationary: the largest movement (mm) and turn (degrees) that count as standing.
    #[arg(long, value_delimiter = ',', default_value = "1,1")]
    pub still_tolerance: Vec<f64>,
    /// Travel: a stop every this many mm.
    #[arg(long, default_value_t = 20.0)]
    pub every_mm: f64,
    /// Travel: or every this many degrees of turning.
    #[arg(long, default_value_t = 15.0)]
    pub every_deg: f64,
    /// Travel: readings averaged over this long before each stop, ms.
    #[arg(long, default_value_t = 300.0)]
    pub window_ms: f64,
    /// The largest backward step of a topic's stamps, s (more is a clock jump: an error).
    #[arg(long, default_value_t = 1.0)]
    pub max_clock_jump_s: f64,
    /// The run log to write (JSON Lines, atomically).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(a: Args) -> Result<()> {
    let robot = RobotDescription::resolve(&a.robot)?;
    let positive = |name: &str, v: f64| -> Result<()> {
        if v.is_finite() && v > 0.0 && v <= 1e9 {
            Ok(())
        } else {
            Err(Error::Usage(format!(
                "{name} must be a positive number, got {v}"
            )))
        }
    };
    let stops = if a.stop == "travel" {
        positive("--every-mm", a.every_mm)?;
        positive("--every-deg", a.every_deg)?;
        positive("--window-ms", a.window_ms)?;
        StopRule::Travel {
            every_mm: a.every_mm,
            every_deg: a.every_deg,
            window_ms: a.window_ms,
        }
    } else {
        positive("--still-ms", a.still_ms)?;
        let [mm, deg] = <[f64; 2]>::try_from(a.still_tolerance.as_slice())
            .map_err(|_| Error::Usage("--still-tolerance takes MM,DEG".into()))?;
        positive("--still-tolerance", mm)?;
        positive("--still-tolerance", deg)?;
        StopRule::Stationary {
            min_ms: a.still_ms,
            still_mm: mm,
            still_deg: deg,
        }
    };
    positive("--max-clock-jump-s", a.max_clock_jump_s)?;
    let poses = if a.poses_from_tf {
        let [parent, child] = <[String; 2]>::try_from(a.tf_frames.clone())
            .map_err(|_| Error::Usage("--tf-frames takes PARENT,CHILD".into()))?;
        PoseTopic::Tf {
            topic: a.tf_topic.clone(),
            parent,
            child,
        }
    } else {
        PoseTopic::Odometry(a.odom_topic.clone())
    };
    let cfg = ImportConfig {
        range_topics: a.range_topics.clone(),
        poses,
        stops,
        max_clock_jump_s: a.max_clock_jump_s,
    };
    atomic::check_not_input("--out", &a.out, &[a.bag.as_path()])?;
    atomic::check_file_target(&a.out)?;
    let messages = read_bag(&a.bag)?;
    let (log, report) = import(&messages, &robot, &cfg, &a.bag)?;
    log.save(&a.out)?;
    println!(
        "{}: {} messages, {:.1} s, {} poses; {} stops ({} left out without a reading of every sensor); wrote {}",
        a.bag.display(),
        report.messages,
        report.duration_s,
        report.poses,
        report.stops,
        report.stops_without_readings,
        a.out.display()
    );
    Ok(())
}
