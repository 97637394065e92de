//! The binary: bad input exits non-zero with one clear message and leaves no output.

use crate::common;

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

/// Values clap or a value parser cannot read exit with 2, naming the option; numbers
/// are echoed short, never as "inf" for a finite input; nonsense that parses exits 1.
#[test]
fn unreadable_values_exit_2_and_nonsense_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("l.jsonl");
    std::fs::write(
        &log,
        "{\"format\": \"gridfuse-log/1\"}\n{\"stop\": 0, \"odom_pose\": [0, 0, 0], \"sensors\": [0,0,0,0,0,0,0,0]}\n",
    )
    .unwrap();
    let l = log.to_str().unwrap();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    let z = dir.path().join("z.png");
    let zp = z.to_str().unwrap();
    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (
            vec!["fuse", "--log", l, "--out", o, "--fusion", "bogus"],
            2,
            "--fusion",
        ),
        (
            vec!["fuse", "--log", l, "--out", o, "--size", "axb"],
            2,
            "--size",
        ),
        (
            vec!["fuse", "--log", l, "--out", o, "--cell-mm", "abc"],
            2,
            "--cell-mm",
        ),
        (
            vec!["fuse", "--log", l, "--out", o, "--cell-mm", "1e300"],
            2,
            "1e300",
        ),
        (
            vec!["fuse", "--log", l, "--out", o, "--cell-mm", "1e20"],
            2,
            "1e20",
        ),
        (
            vec!["fuse", "--log", l, "--out", o, "--cell-mm", "nan"],
            2,
            "finite",
        ),
        (
            vec!["fuse", "--log", l, "--out", o, "--eps", "inf"],
            2,
            "finite",
        ),
        (
            vec!["batch", "--manifest", l, "--out", o, "--shard", "a/b"],
            2,
            "--shard",
        ),
        (
            vec![
                "local-maps",
                "--sensors",
                "0,0,0,0,0,0,0,0",
                "--heading-deg",
                "nan",
                "--out",
                zp,
            ],
            2,
            "finite",
        ),
        (
            vec![
                "local-maps",
                "--sensors",
                "0,0,0,0,0,0,0,0",
                "--heading-deg",
                "inf",
                "--out",
                zp,
            ],
            2,
            "finite",
        ),
        (
            vec![
                "local-maps",
                "--sensors",
                "0,0,0,0,0,0,0,0",
                "--heading-deg",
                "1e300",
                "--out",
                zp,
            ],
            1,
            "1e300",
        ),
    ];
    for (args, code, says) in cases {
        let (c, _, err) = gridfuse(&args);
        assert_eq!(c, code, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("got inf"), "{args:?}: {err}");
        assert!(err.len() < 600, "{args:?}: a long message: {err}");
    }
    assert!(!out.exists() && !z.exists());
}

/// Logs whose units or keys say one thing and mean another are refused, naming the
/// line, the field and the unit.
#[test]
fn logs_with_doubtful_units_or_repeated_keys_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let stop = |pose: &str| {
        format!("{{\"stop\": 0, \"odom_pose\": {pose}, \"sensors\": [0,0,0,0,0,0,0,0]}}")
    };
    let cases = [
        (
            "m_only",
            format!("{{\"format\": \"gridfuse-log/1\", \"length_unit\": \"m\"}}\n{}\n", stop("[0.1, 0.2, 1.0]")),
            ":1: angle_unit:",
        ),
        (
            "rad_only",
            format!("{{\"format\": \"gridfuse-log/1\", \"angle_unit\": \"rad\"}}\n{}\n", stop("[100, 200, 1.0]")),
            ":1: length_unit:",
        ),
        (
            "degrees_under_rad",
            format!(
                "{{\"format\": \"gridfuse-log/1\", \"length_unit\": \"m\", \"angle_unit\": \"rad\"}}\n{}\n",
                stop("[0.1, 0.2, 90.0]")
            ),
            "\"deg\"",
        ),
        (
            "mm_under_m",
            format!(
                "{{\"format\": \"gridfuse-log/1\", \"length_unit\": \"m\", \"angle_unit\": \"rad\"}}\n{}\n",
                stop("[1696.95, 200, 0.5]")
            ),
            "\"mm\"",
        ),
        (
            "repeated_key",
            "{\"format\": \"gridfuse-log/1\"}\n{\"stop\": 0, \"odom_pose\": [0, 0, 0], \"odom_pose\": [5, 5, 5], \"sensors\": [0,0,0,0,0,0,0,0]}\n"
                .to_string(),
            "appears twice",
        ),
    ];
    for (name, text, says) in cases {
        let log = dir.path().join(format!("{name}.jsonl"));
        std::fs::write(&log, text).unwrap();
        let out = dir.path().join(name);
        let (c, _, err) = gridfuse(&[
            "fuse",
            "--log",
            log.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(c, 1, "{name}: {err}");
        assert!(
            err.contains(&format!("{name}.jsonl")) && err.contains(says),
            "{name}: {err}"
        );
        assert!(!out.exists(), "{name}");
    }
    // Batch ids that differ only in case would share a folder on some disks.
    let m = dir.path().join("m.jsonl");
    std::fs::write(
        &m,
        "{\"id\": \"A\", \"world\": \"builtin:four_boxes\", \"stops\": 5}\n{\"id\": \"a\", \"world\": \"builtin:four_boxes\", \"stops\": 5}\n",
    )
    .unwrap();
    let (c, _, err) = gridfuse(&[
        "batch",
        "--manifest",
        m.to_str().unwrap(),
        "--out",
        dir.path().join("b").to_str().unwrap(),
    ]);
    assert_eq!(c, 1, "{err}");
    assert!(
        err.contains("m.jsonl:2: id:") && err.contains("case"),
        "{err}"
    );
}

/// A 100 m × 100 m world (inside the limit) is simulated in bounded memory, and
/// `--max-memory` below what it needs is refused before anything is allocated.
#[test]
fn simulate_in_a_large_world_honours_the_memory_budget() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("big.toml");
    std::fs::write(
        &w,
        "size_mm = [100000.0, 100000.0]\nstart = { pose = [50000.0, 50000.0, 0.0] }\n[[rect]]\ncenter = [50100.0, 50000.0]\nsize = [40.0, 40.0]\n",
    )
    .unwrap();
    let out = dir.path().join("run.jsonl");
    let run = |mem: &str| {
        gridfuse(&[
            "simulate",
            "--world",
            w.to_str().unwrap(),
            "--stops",
            "5",
            "--max-memory",
            mem,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let (code, _, err) = run("32MiB");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--max-memory") && err.contains("big"), "{err}");
    assert!(!out.exists());
    let (code, stdout, err) = run("256MiB");
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("25 mm cells"), "{stdout}");
    let peak: u64 = err
        .lines()
        .find_map(|l| l.strip_prefix("gridfuse: peak memory: "))
        .and_then(|v| v.trim_end_matches(" kB").parse().ok())
        .unwrap_or(0);
    assert!(peak < 256 * 1024, "peak {peak} kB");
}
