//! Logs from a real robot: the map follows the run, units in the header, empty and
//! off-map logs refused, the header's world used, and docs/real-robot.md's Python log
//! writer kept valid.

use crate::common;

use std::path::Path;

use common::gridfuse;
use gridfuse::output::{read_npy_f32, read_npy_header};
use serde_json::{json, Value};

/// Stops on a circle of radius 100 mm round (cx, cy), mm and degrees.
fn circle_stops(cx: f64, cy: f64, n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / n as f64;
            let x = cx + 100.0 * a.cos();
            let y = cy + 100.0 * a.sin();
            // Whole tenths of a mm and degrees: the metre/radian twin reads back exactly.
            [
                (x * 10.0).round() / 10.0,
                (y * 10.0).round() / 10.0,
                ((a.to_degrees() + 90.0) * 10.0).round() / 10.0,
            ]
        })
        .collect()
}

fn sensors(i: usize) -> Value {
    json!([0, 0, 40 + 10 * (i % 7), 60, 200 + 20 * (i % 5), 350, 0, 0])
}

/// Writes a log: `header` then one stop per pose, converting mm/deg poses to the
/// header's units.
fn write_log(path: &Path, header: Value, poses: &[[f64; 3]]) {
    let metres = header["length_unit"] == "m";
    let radians = header["angle_unit"] == "rad";
    let mut text = format!("{header}\n");
    for (i, p) in poses.iter().enumerate() {
        let l = if metres { 1000.0 } else { 1.0 };
        let t = if radians { p[2].to_radians() } else { p[2] };
        let stop = json!({"stop": i, "odom_pose": [p[0] / l, p[1] / l, t], "sensors": sensors(i)});
        text.push_str(&format!("{stop}\n"));
    }
    std::fs::write(path, text).unwrap();
}

fn fuse(args: &[&str]) -> (i32, String, String) {
    let mut all = vec!["fuse", "--backend", "cpu"];
    all.extend_from_slice(args);
    gridfuse(&all)
}

fn yaml_origin(dir: &Path) -> [f64; 2] {
    let y = gridfuse::output::ros_map::read_ros_yaml(dir.join("map.yaml")).unwrap();
    [y.origin_m[0] * 1000.0, y.origin_m[1] * 1000.0]
}

#[test]
fn poses_far_from_the_origin_are_mapped_on_an_extent_that_follows_them() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("far.jsonl");
    write_log(
        &log,
        json!({"format": "gridfuse-log/1"}),
        &circle_stops(5000.0, 5000.0, 30),
    );
    let out = dir.path().join("o");
    let (code, stdout, err) = fuse(&[
        "--log",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("fused 30 of 30"), "{stdout}");
    assert!(err.contains("follows the run"), "{err}");
    // Poses span 4900..5100 mm; grown by R = 85 mm and the 15 mm margin.
    let o = yaml_origin(&out);
    assert!(
        (o[0] - 4800.0).abs() < 1e-6 && (o[1] - 4800.0).abs() < 1e-6,
        "{o:?}"
    );
    let h = read_npy_header(out.join("map.npy")).unwrap();
    assert_eq!(h.shape, vec![400, 400]);
    // The stops were mapped: many cells are no longer ½.
    let (_, p) = read_npy_f32(out.join("map.npy")).unwrap();
    let informed = p.iter().filter(|&&v| (v - 0.5).abs() > 0.05).count();
    assert!(informed > 10_000, "only {informed} cells informed");
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["extent_mm"], json!([4800.0, 4800.0, 5200.0, 5200.0]));
    assert!(m.get("pim_k").is_none(), "bayes has no k: {m}");
}

#[test]
fn a_log_in_metres_and_radians_maps_like_its_millimetre_twin() {
    let dir = tempfile::tempdir().unwrap();
    let poses = circle_stops(300.0, -200.0, 24);
    let mm = dir.path().join("mm.jsonl");
    let m = dir.path().join("m.jsonl");
    write_log(&mm, json!({"format": "gridfuse-log/1"}), &poses);
    write_log(
        &m,
        json!({"format": "gridfuse-log/1", "length_unit": "m", "angle_unit": "rad"}),
        &poses,
    );
    let (om, o) = (dir.path().join("om"), dir.path().join("o"));
    let (code, s1, err) = fuse(&["--log", mm.to_str().unwrap(), "--out", om.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let (code, s2, err) = fuse(&["--log", m.to_str().unwrap(), "--out", o.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        !err.contains("look like metres") && !err.contains("in metres"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(om.join("map.npy")).unwrap(),
        std::fs::read(o.join("map.npy")).unwrap()
    );
    assert_eq!(yaml_origin(&om), yaml_origin(&o));
    let strip = |s: &str| s.split(" in ").next().unwrap().to_string();
    assert_eq!(strip(&s1), strip(&s2));
    // The same metre log without its header fields: refused units are not guessed,
    // but the warning names the fields to set.
    let bare = dir.path().join("bare.jsonl");
    let text = std::fs::read_to_string(&m).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[0] = r#"{"format": "gridfuse-log/1"}"#;
    std::fs::write(&bare, lines.join("\n")).unwrap();
    let (_, _, err) = fuse(&[
        "--log",
        bare.to_str().unwrap(),
        "--out",
        dir.path().join("b").to_str().unwrap(),
    ]);
    assert!(
        err.contains("warning")
            && err.contains("\"length_unit\": \"m\"")
            && err.contains("angle_unit"),
        "{err}"
    );
    // An unknown unit is an error naming the field.
    std::fs::write(
        &bare,
        "{\"format\":\"gridfuse-log/1\",\"length_unit\":\"cm\"}\n",
    )
    .unwrap();
    let (code, _, err) = fuse(&[
        "--log",
        bare.to_str().unwrap(),
        "--out",
        dir.path().join("c").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains(":1: length_unit:"), "{err}");
}

#[test]
fn an_empty_log_and_a_log_with_no_stop_on_the_map_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.jsonl");
    std::fs::write(&empty, "{\"format\":\"gridfuse-log/1\"}\n").unwrap();
    let out = dir.path().join("o");
    let (code, _, err) = fuse(&[
        "--log",
        empty.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("no stops"), "{err}");
    assert!(!out.exists());

    let far = dir.path().join("far.jsonl");
    write_log(
        &far,
        json!({"format": "gridfuse-log/1"}),
        &circle_stops(5000.0, 5000.0, 12),
    );
    let (code, _, err) = fuse(&[
        "--log",
        far.to_str().unwrap(),
        "--extent-mm",
        "-100,-100,800,800",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("no fused stop lies on the map") && err.contains("12 of 12"),
        "{err}"
    );
    assert!(!out.exists());
    // Half the run off the map: mapped, with a warning saying how many and where.
    let (code, _, err) = fuse(&[
        "--log",
        far.to_str().unwrap(),
        "--extent-mm",
        "4700,4700,5000,5300",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: 5 of 12 fused stops lie outside the map (x 5050..5100"),
        "{err}"
    );
    // Every stop saturated: nothing to fuse.
    std::fs::write(
        &far,
        "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[0,0,0],\"sensors\":[1023,0,0,0,0,0,0,0]}\n",
    )
    .unwrap();
    let (code, _, err) = fuse(&[
        "--log",
        far.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("none of the 1 stops can be fused"), "{err}");
}

#[test]
fn fuse_uses_the_world_the_header_names_and_covers_its_extent_at_any_cell_size() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let (code, _, err) = gridfuse(&[
        "map",
        "--stops",
        "40",
        "--backend",
        "cpu",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let log = run.join("run.jsonl");
    let out = dir.path().join("coarse");
    let (code, stdout, err) = fuse(&[
        "--log",
        log.to_str().unwrap(),
        "--cell-mm",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("using the world builtin:four_boxes"), "{err}");
    // four_boxes is 800 x 800 mm: 400 x 400 cells of 2 mm from (0, 0), with metrics.
    assert_eq!(
        read_npy_header(out.join("map.npy")).unwrap().shape,
        vec![400, 400]
    );
    assert_eq!(yaml_origin(&out), [0.0, 0.0]);
    assert!(stdout.contains("| bayes |"), "{stdout}");
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert!(m["accuracy"].is_number(), "{m}");
    assert_eq!(m["cell_mm"], json!(2.0));
    // --no-world: no metrics, the extent follows the run.
    let (code, _, err) = fuse(&[
        "--log",
        log.to_str().unwrap(),
        "--no-world",
        "--cell-mm",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("using the world"), "{err}");
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert!(m.get("accuracy").is_none(), "{m}");
}

#[test]
fn negative_origins_and_extents_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("l.jsonl");
    write_log(
        &log,
        json!({"format": "gridfuse-log/1"}),
        &circle_stops(0.0, 0.0, 12),
    );
    for (flags, origin) in [
        (
            vec!["--origin-mm", "-200,-150", "--size", "400x300"],
            [-200.0, -150.0],
        ),
        (vec!["--extent-mm", "-250,-250,250,250"], [-250.0, -250.0]),
    ] {
        let out = dir.path().join("o");
        let mut args = vec![
            "--log",
            log.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(flags.iter().copied());
        let (code, _, err) = fuse(&args);
        assert_eq!(code, 0, "{flags:?}: {err}");
        assert_eq!(yaml_origin(&out), origin);
    }
}

#[test]
fn the_python_log_writer_in_the_docs_writes_a_log_that_maps() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/real-robot.md"))
        .unwrap();
    let start = doc.find("```python\n").expect("a python block") + "```python\n".len();
    let end = start + doc[start..].find("\n```").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("writer.py");
    std::fs::write(&script, &doc[start..end]).unwrap();
    let log = dir.path().join("robot.jsonl");
    let py = std::process::Command::new("python3")
        .arg(&script)
        .arg(&log)
        .output()
        .expect("python3 runs (docs/real-robot.md's snippet is checked with it)");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let out = dir.path().join("o");
    let (code, stdout, err) = fuse(&[
        "--log",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("fused 80 of 80"), "{stdout}");
    assert!(!err.contains("warning"), "{err}");
    let (_, p) = read_npy_f32(out.join("map.npy")).unwrap();
    assert!(p.iter().any(|&v| v > 0.65) && p.iter().any(|&v| v < 0.196));
}
