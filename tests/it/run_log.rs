//! Run logs: round trip, and malformed logs give one clear error naming the line.

use std::io::Cursor;
use std::path::Path;

use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::IrModel;
use gridfuse::runlog::RunLog;
use gridfuse::world::World;
use gridfuse::Error;

fn small_log() -> RunLog {
    let w = World::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/worlds/four_boxes.toml"
    )))
    .unwrap();
    simulate(
        &w,
        &IrModel::default(),
        &SimConfig {
            stops: 5,
            ..SimConfig::default()
        },
    )
    .0
}

fn text_of(log: &RunLog) -> String {
    let mut v = Vec::new();
    log.write_to(&mut v).unwrap();
    String::from_utf8(v).unwrap()
}

fn read(text: &str) -> gridfuse::Result<RunLog> {
    RunLog::read(Cursor::new(text.as_bytes()), Path::new("run.jsonl"))
}

fn expect_error(text: &str, line: usize, field: &str) {
    match read(text) {
        Err(Error::Parse {
            line: l,
            field: f,
            message,
            ..
        }) => {
            assert_eq!(l, line, "{message}");
            assert_eq!(f, field, "{message}");
        }
        other => panic!("expected an error at line {line} ({field}), got {other:?}"),
    }
}

#[test]
fn round_trip() {
    let log = small_log();
    let back = read(&text_of(&log)).unwrap();
    assert_eq!(back.stops.len(), 5);
    for (a, b) in log.stops.iter().zip(&back.stops) {
        assert_eq!(a.readings, b.readings);
        assert_eq!(a.sensors, b.sensors);
        assert!((a.odom_pose.x - b.odom_pose.x).abs() < 1e-3);
        assert!(b.true_pose.is_some());
    }
}

#[test]
fn real_robot_log_without_true_pose_or_readings() {
    let text = "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[100,100,0],\"sensors\":[0,0,0,1,2,1,1023,1023],\"extra\":42}\n";
    let log = read(text).unwrap();
    assert!(log.stops[0].true_pose.is_none());
    assert_eq!(log.stops[0].sensors[6], 1023.0);
}

#[test]
fn missing_field_names_the_line() {
    let text = text_of(&small_log());
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[3] = lines[3].replace("\"odom_pose\"", "\"odom_posе_typo\"");
    expect_error(&(lines.join("\n") + "\n"), 4, "odom_pose");
}

#[test]
fn reading_out_of_range_names_the_line() {
    let text = "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[1,2,3],\"sensors\":[0,0,0,0,0,0,0,0]}\n{\"stop\":1,\"odom_pose\":[1,2,3],\"sensors\":[0,0,0,0,0,0,0,1024]}\n";
    expect_error(text, 3, "sensors");
    let text = "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[1,2,3],\"readings\":[[0,0,0,0,0,0,0,-1]]}\n";
    expect_error(text, 2, "readings");
}

#[test]
fn nan_pose_and_bad_json_name_the_line() {
    let text = "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[1,\"NaN\",3],\"sensors\":[0,0,0,0,0,0,0,0]}\n";
    expect_error(text, 2, "odom_pose");
    let text = "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[1,NaN,3]}\n";
    expect_error(text, 2, "(line)");
}

#[test]
fn bad_header_and_order() {
    expect_error("{\"format\":\"something/2\"}\n", 1, "format");
    expect_error("", 1, "format");
    let text = "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":1,\"odom_pose\":[1,2,3],\"sensors\":[0,0,0,0,0,0,0,0]}\n{\"stop\":1,\"odom_pose\":[1,2,3],\"sensors\":[0,0,0,0,0,0,0,0]}\n";
    expect_error(text, 3, "stop");
}
