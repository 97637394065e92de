//! `gridfuse import-bag`: e-puck bags written here (MCAP and SQLite, continuous 10 Hz
//! Range and Odometry, or tf) from a simulated 1000-stop run import to logs that map
//! like the original; every malformed bag is a one-line error.

use std::path::Path;

use crate::common::gridfuse;

use gridfuse::geometry::{wrap_angle, Pose};
use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::IrModel;
use gridfuse::robot_description::RobotDescription;
use gridfuse::rosbag::import::reading_to_range;
use gridfuse::rosbag::messages::{encode_tf, Header, Odometry, PlanarPose, Range, Transform};
use gridfuse::rosbag::{write_bag, BagFormat, BagMessage};
use gridfuse::runlog::RunLog;
use gridfuse::world::World;

const HZ_NS: i64 = 100_000_000;

fn epuck_log(stops: usize) -> RunLog {
    let robot = RobotDescription::builtin("epuck").unwrap();
    let world = World::builtin("four_boxes").unwrap();
    let cfg = SimConfig {
        stops,
        seed: 7,
        ..SimConfig::default()
    }
    .with_umbmark_for(&robot)
    .unwrap();
    simulate(&world, &IrModel::for_robot(&robot), &cfg).0
}

fn planar(p: Pose) -> PlanarPose {
    PlanarPose {
        x_m: p.x / 1000.0,
        y_m: p.y / 1000.0,
        yaw_rad: p.theta,
    }
}

/// A continuous recording of `log`: per stop 1 s standing (10 poses, 10 ranges per
/// sensor: the stop's 10 readings), then 0.5 s driving to the next stop (5 poses
/// between the two, ranges of the next stop's first reading), all at 10 Hz. A reading
/// within 2σ of the noise above the baseline is published as nothing detected (+∞).
fn bag_messages(log: &RunLog, tf: bool) -> Vec<BagMessage> {
    let robot = RobotDescription::builtin("epuck").unwrap();
    let mut out = Vec::new();
    let t_start = 1_700_000_000_000_000_000i64;
    let mut t = t_start;
    let push_pose = |out: &mut Vec<BagMessage>, t: i64, p: Pose| {
        let header = Header {
            stamp_ns: t,
            frame_id: "odom".into(),
        };
        if tf {
            let tr = Transform {
                header,
                child_frame_id: "base_link".into(),
                pose: planar(p),
            };
            out.push(BagMessage {
                topic: "/tf".into(),
                type_name: "tf2_msgs/msg/TFMessage".into(),
                log_time_ns: t,
                data: encode_tf(&[tr]),
            });
        } else {
            let o = Odometry {
                header,
                child_frame_id: "base_link".into(),
                pose: planar(p),
            };
            out.push(BagMessage {
                topic: "/odom".into(),
                type_name: "nav_msgs/msg/Odometry".into(),
                log_time_ns: t,
                data: o.encode(),
            });
        }
    };
    let push_ranges = |out: &mut Vec<BagMessage>, t: i64, reading: &[u16; 8]| {
        for (i, &value) in reading.iter().enumerate() {
            let value = f64::from(value);
            let r = Range {
                header: Header {
                    stamp_ns: t,
                    frame_id: format!("ps{i}"),
                },
                radiation_type: 1,
                field_of_view: 0.26,
                min_range: 0.0,
                max_range: 0.07,
                // As a driver does, nothing detected (+∞) below its detection threshold:
                // here 2σ of the noise above the baseline.
                range: if value <= robot.readings.baseline + 7.0 {
                    f32::INFINITY
                } else {
                    reading_to_range(&robot, i, value)
                },
            };
            out.push(BagMessage {
                topic: format!("/ps{i}"),
                type_name: "sensor_msgs/msg/Range".into(),
                log_time_ns: t + 1000,
                data: r.encode(),
            });
        }
    };
    for (k, s) in log.stops.iter().enumerate() {
        for j in 0..10 {
            push_pose(&mut out, t, s.odom_pose);
            push_ranges(&mut out, t, &s.readings[j]);
            t += HZ_NS;
        }
        if let Some(next) = log.stops.get(k + 1) {
            for j in 1..=5 {
                let f = j as f64 / 6.0;
                let (a, b) = (s.odom_pose, next.odom_pose);
                let p = Pose::new(
                    a.x + f * (b.x - a.x),
                    a.y + f * (b.y - a.y),
                    wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta)),
                );
                push_pose(&mut out, t, p);
                push_ranges(&mut out, t, &next.readings[0]);
                t += HZ_NS;
            }
        }
    }
    out
}

fn iou(dir: &Path) -> f64 {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    m["maps"][0]["iou_occupied"]
        .as_f64()
        .or_else(|| m["iou_occupied"].as_f64())
        .unwrap_or_else(|| panic!("{m}"))
}

fn fuse(log: &Path, out: &Path) -> f64 {
    let (c, _, e) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--world",
        "builtin:four_boxes",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    iou(out)
}

#[test]
fn epuck_bags_import_to_logs_that_map_like_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = epuck_log(1000);
    let original = d.join("run.jsonl");
    log.save(&original).unwrap();
    let iou_run = fuse(&original, &d.join("map_run"));
    for (name, format, tf) in [
        ("mcap", BagFormat::Mcap, false),
        ("sqlite", BagFormat::Sqlite, false),
        ("mcap_tf", BagFormat::Mcap, true),
    ] {
        let bag = d.join(format!("bag_{name}"));
        write_bag(&bag, format, &bag_messages(&log, tf)).unwrap();
        let out = d.join(format!("{name}.jsonl"));
        let mut args = vec![
            "import-bag",
            bag.to_str().unwrap(),
            "--robot",
            "builtin:epuck",
            "--out",
            out.to_str().unwrap(),
        ];
        if tf {
            args.push("--poses-from-tf");
        }
        let (c, so, e) = gridfuse(&args);
        assert_eq!(c, 0, "{name}: {e}");
        assert!(so.contains("stops"), "{so}");
        let imported = RunLog::load(&out).unwrap();
        assert_eq!(imported.header.robot_name().unwrap(), "epuck");
        // Stops that barely moved merge with their neighbour; nearly all are found.
        let n = imported.stops.len();
        assert!((950..=1000).contains(&n), "{name}: {n} stops");
        let iou_bag = fuse(&out, &d.join(format!("map_{name}")));
        eprintln!("{name}: {n} stops, IoU {iou_bag:.4} against the run's {iou_run:.4}");
        assert!(
            (iou_bag - iou_run).abs() <= 0.01,
            "{name}: IoU {iou_bag} vs {iou_run}"
        );
    }
}

#[test]
fn malformed_bags_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = epuck_log(30);
    let good = bag_messages(&log, false);
    let run = |bag: &Path, extra: &[&str]| -> String {
        let out = d.join("x.jsonl");
        let mut args = vec![
            "import-bag",
            bag.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let (c, _, e) = gridfuse(&args);
        assert_ne!(c, 0, "{e}");
        assert!(!out.exists(), "no half-written log");
        let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "one line: {e}");
        lines[0].to_string()
    };
    let bag = |name: &str, msgs: Vec<BagMessage>, format: BagFormat| {
        let p = d.join(name);
        write_bag(&p, format, &msgs).unwrap();
        p
    };
    let e = run(&bag("empty", Vec::new(), BagFormat::Mcap), &[]);
    assert!(e.contains("no messages"), "{e}");
    let e = run(&bag("empty_db", Vec::new(), BagFormat::Sqlite), &[]);
    assert!(e.contains("no messages"), "{e}");
    let no_ps3: Vec<BagMessage> = good.iter().filter(|m| m.topic != "/ps3").cloned().collect();
    let e = run(&bag("no_ps3", no_ps3, BagFormat::Sqlite), &[]);
    assert!(e.contains("/ps3 is not in the bag"), "{e}");
    let wrong: Vec<BagMessage> = good
        .iter()
        .map(|m| {
            if m.topic == "/odom" {
                BagMessage {
                    type_name: "geometry_msgs/msg/PoseStamped".into(),
                    ..m.clone()
                }
            } else {
                m.clone()
            }
        })
        .collect();
    let e = run(&bag("wrong_type", wrong, BagFormat::Mcap), &[]);
    assert!(
        e.contains("/odom carries geometry_msgs/msg/PoseStamped"),
        "{e}"
    );
    // The clock goes back 100 s half-way (a restarted simulation).
    let half = good.len() / 2;
    let jumped: Vec<BagMessage> = good
        .iter()
        .enumerate()
        .map(|(k, m)| {
            if k < half || m.topic != "/odom" {
                return m.clone();
            }
            let mut o = Odometry::decode(&m.data).unwrap();
            o.header.stamp_ns -= 100_000_000_000;
            BagMessage {
                data: o.encode(),
                ..m.clone()
            }
        })
        .collect();
    let e = run(&bag("jump", jumped, BagFormat::Mcap), &[]);
    assert!(e.contains("clock jump") && e.contains("/odom"), "{e}");
    let mut cut = good.clone();
    let i = cut.iter().position(|m| m.topic == "/ps5").unwrap();
    cut[i].data.truncate(10);
    let e = run(&bag("truncated", cut, BagFormat::Mcap), &[]);
    assert!(e.contains("/ps5") && e.contains("message 1"), "{e}");
    let text = d.join("notes.mcap");
    std::fs::write(&text, "hello").unwrap();
    let e = run(&text, &[]);
    assert!(e.contains("not a rosbag2 file"), "{e}");
    let empty_file = d.join("zero.db3");
    std::fs::write(&empty_file, "").unwrap();
    let e = run(&empty_file, &[]);
    assert!(e.contains("empty file"), "{e}");
    // Poses asked from tf in a bag that has none.
    let e = run(
        &bag("no_tf", good.clone(), BagFormat::Mcap),
        &["--poses-from-tf"],
    );
    assert!(e.contains("/tf is not in the bag"), "{e}");
    // A robot that never stands still long enough.
    let e = run(
        &bag("short", good, BagFormat::Mcap),
        &["--still-ms", "5000"],
    );
    assert!(e.contains("no stop found"), "{e}");
}

#[test]
fn travel_stops_come_every_so_many_mm() {
    let dir = tempfile::tempdir().unwrap();
    let log = epuck_log(200);
    let bag = dir.path().join("bag");
    write_bag(&bag, BagFormat::Mcap, &bag_messages(&log, false)).unwrap();
    let out = dir.path().join("t.jsonl");
    let (c, _, e) = gridfuse(&[
        "import-bag",
        bag.to_str().unwrap(),
        "--stop",
        "travel",
        "--every-mm",
        "30",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let t = RunLog::load(&out).unwrap();
    assert!(t.stops.len() > 5);
    for w in t.stops.windows(2) {
        let turn = wrap_angle(w[1].odom_pose.theta - w[0].odom_pose.theta)
            .abs()
            .to_degrees();
        // Each stop follows 30 mm of travel or 15° of turning (a little more within a 10 Hz step).
        assert!(
            w[0].odom_pose.distance(w[1].odom_pose) >= 5.0 || turn >= 5.0,
            "{:?} {:?}",
            w[0].odom_pose,
            w[1].odom_pose
        );
    }
}
