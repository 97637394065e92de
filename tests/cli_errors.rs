//! The binary: bad input exits non-zero with one clear message and leaves no output.

mod common;

use common::gridfuse;

use std::path::Path;

fn world_case(dir: &Path, name: &str, text: &str) -> (i32, String, bool) {
    let w = dir.join(format!("{name}.toml"));
    std::fs::write(&w, text).unwrap();
    let out = dir.join(format!("{name}.jsonl"));
    let (code, _, err) = gridfuse(&[
        "simulate",
        "--world",
        w.to_str().unwrap(),
        "--stops",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    (code, err, out.exists())
}

const BASE: &str = "size_mm = [300.0, 300.0]\nstart = { pose = [150.0, 150.0, 0.0] }\n[[rect]]\ncenter = [60.0, 60.0]\nsize = [40.0, 40.0]\n";

#[test]
fn malformed_worlds_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "unknown_key",
            BASE.replace("size = [40.0, 40.0]", "size = [40.0, 40.0]\ncolour = 1"),
            "colour",
        ),
        (
            "missing_field",
            BASE.replace("size_mm = [300.0, 300.0]\n", ""),
            "size_mm",
        ),
        (
            "negative_size",
            BASE.replace("size = [40.0, 40.0]", "size = [40.0, -4.0]"),
            "rect[0].size",
        ),
        (
            "outside",
            BASE.replace("center = [60.0, 60.0]", "center = [290.0, 60.0]"),
            "rect[0]",
        ),
        (
            "start_inside",
            BASE.replace("pose = [150.0, 150.0, 0.0]", "pose = [60.0, 70.0, 0.0]"),
            "start.pose",
        ),
    ];
    for (name, text, field) in cases {
        let (code, err, exists) = world_case(dir.path(), name, &text);
        assert_eq!(code, 1, "{name}: {err}");
        assert!(!exists, "{name}: an output file was left");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{name}: one line expected: {err}"
        );
        assert!(
            err.contains(&format!("{name}.toml:")) && err.contains(field),
            "{name}: {err}"
        );
    }
}

#[test]
fn malformed_log_fails_cleanly_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("bad.jsonl");
    std::fs::write(&log, "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[1,2,3],\"sensors\":[0,0,0,0,0,0,0,0]}\n{\"stop\":1,\"sensors\":[0,0,0,0,0,0,0,0]}\n").unwrap();
    let out = dir.path().join("map_out");
    let (code, _, err) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("bad.jsonl:3: odom_pose"), "{err}");
    assert!(!out.exists());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
}

#[test]
fn ir_table_prints_csv() {
    let (code, out, err) = gridfuse(&["ir-table", "--sensor", "1", "--samples", "20"]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "distance_mm,mean,min,max,std");
    assert_eq!(lines.len(), 14);
    assert!(lines[1].starts_with("10,1023.0,1023,1023,"));
    let (code, _, err) = gridfuse(&["ir-table", "--sensor", "9"]);
    assert_eq!(code, 1);
    assert!(err.contains("--sensor"));
}

#[test]
fn world_png_renders_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.png");
    let world = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/worlds/passage.toml");
    let (code, _, err) = gridfuse(&[
        "world-png",
        "--world",
        world,
        "--cell-mm",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let img = gridfuse::output::read_png(&out).unwrap();
    assert_eq!((img.width, img.height), (400, 400));
    // Top row of the image is the top of the map: the outer wall at y = 780 is dark
    // ~10 px down; the centre of the lower half is free (white).
    assert!(img.get(200, 10).unwrap() < 50);
    assert!(img.get(100, 300).unwrap() > 200);
}
