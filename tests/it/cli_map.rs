//! `gridfuse map` / `fuse` end to end: the output folder and its files.

use crate::common;

use common::gridfuse;

#[test]
fn map_all_rules_writes_every_output_then_fuse_rerenders_at_another_resolution() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("all");
    let (code, stdout, err) = gridfuse(&[
        "map",
        "--stops",
        "120",
        "--seed",
        "2",
        "--fusion",
        "all",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    for sub in [
        "bayes",
        "pim-tan",
        "pim-odds",
        "pim-power",
        "bayes-plain-prior",
    ] {
        for f in ["map.png", "map.pgm", "map.yaml", "map.npy", "metrics.json"] {
            assert!(out.join(sub).join(f).is_file(), "{sub}/{f}");
        }
        assert!(stdout.contains(&format!("| {sub} |")), "{stdout}");
    }
    assert!(
        out.join("maps.png").is_file()
            && out.join("run.jsonl").is_file()
            && out.join("metrics.json").is_file()
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bayes/metrics.json")).unwrap())
            .unwrap();
    for key in [
        "accuracy",
        "roc_auc",
        "iou_occupied",
        "brier",
        "coverage",
        "stops_fused",
        "stops_skipped",
        "mean_pose_error_mm",
    ] {
        assert!(m.get(key).is_some(), "metrics.json lacks {key}: {m}");
    }
    assert_eq!(
        m["stops_fused"].as_u64().unwrap() + m["stops_skipped"].as_u64().unwrap(),
        120
    );
    // Re-render the recorded run at 4 mm cells, without the world its header names: no
    // metrics.
    let log = out.join("run.jsonl");
    let coarse = dir.path().join("coarse");
    let (code, _, err) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--no-world",
        "--cell-mm",
        "4",
        "--size",
        "200x200",
        "--backend",
        "cpu",
        "--out",
        coarse.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // The recorded log is kept byte for byte.
    assert_eq!(
        std::fs::read(coarse.join("run.jsonl")).unwrap(),
        std::fs::read(&log).unwrap()
    );
    let header = gridfuse::output::read_npy_header(coarse.join("map.npy")).unwrap();
    assert_eq!(header.shape, vec![200, 200]);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(coarse.join("metrics.json")).unwrap())
            .unwrap();
    assert!(m.get("accuracy").is_none());
    // An existing folder that is not a gridfuse output is never replaced.
    let precious = dir.path().join("precious");
    std::fs::create_dir(&precious).unwrap();
    std::fs::write(precious.join("thesis.tex"), "x").unwrap();
    let (code, _, err) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        precious.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("refusing"), "{err}");
    assert!(precious.join("thesis.tex").is_file());
}

#[test]
fn truth_poses_need_true_poses() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("robot.jsonl");
    std::fs::write(&log, "{\"format\":\"gridfuse-log/1\"}\n{\"stop\":0,\"odom_pose\":[100,100,0],\"sensors\":[0,0,0,0,0,0,0,0]}\n").unwrap();
    let out = dir.path().join("o");
    let (code, _, err) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--poses",
        "truth",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("true_pose"), "{err}");
    assert!(!out.exists());
    let (code, _, err) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
}
