//! `gridfuse compare`: figure + Markdown table from map folders; errors name the file.

use std::fs;
use std::path::{Path, PathBuf};

use gridfuse::cli::compare::compare;
use gridfuse::output::png::{read_png, write_map_png};

fn map_dir(root: &Path, name: &str, p: f32, metrics: &str) -> PathBuf {
    let dir = root.join(name);
    fs::create_dir_all(&dir).unwrap();
    write_map_png(dir.join("map.png"), &vec![p; 30 * 20], 30, 20).unwrap();
    fs::write(dir.join("metrics.json"), metrics).unwrap();
    dir
}

#[test]
fn compare_draws_maps_and_prints_the_table() {
    let tmp = tempfile::tempdir().unwrap();
    let a = map_dir(
        tmp.path(),
        "bayes",
        0.1,
        r#"{"rule": "bayes", "accuracy": 0.91234, "roc_auc": 0.95, "stops_fused": 990, "stops_skipped": 10, "extra": {"k": 2}}"#,
    );
    let b = map_dir(
        tmp.path(),
        "pim-tan",
        0.9,
        r#"{"rule": "pim-tan", "roc_auc": null, "accuracy": 0.8, "mean_pose_error_mm": 3.5}"#,
    );
    let out = tmp.path().join("cmp.png");
    let md = compare(&[a, b], &out, None).unwrap();
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines[0], "| metric | bayes | pim-tan |");
    assert_eq!(lines[1], "|---|---:|---:|");
    assert_eq!(lines[2], "| rule | bayes | pim-tan |");
    assert_eq!(lines[3], "| accuracy | 0.9123 | 0.8000 |");
    assert_eq!(lines[4], "| roc_auc | 0.9500 | - |");
    assert!(md.contains("| stops_fused | 990 | - |"));
    assert!(md.contains("| mean_pose_error_mm | - | 3.5000 |"));
    assert!(md.contains("| extra.k | 2 | - |"));

    let fig = read_png(&out).unwrap();
    assert!(
        fig.width >= 60 && fig.height >= 20 + 7 * 9,
        "{}×{}",
        fig.width,
        fig.height
    );
    // Both maps' grey levels are in the figure.
    assert!(fig.pixels.contains(&229) && fig.pixels.contains(&25));
}

#[test]
fn missing_files_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let a = map_dir(tmp.path(), "ok", 0.2, r#"{"accuracy": 1.0}"#);
    let b = tmp.path().join("nometrics");
    fs::create_dir_all(&b).unwrap();
    write_map_png(b.join("map.png"), &[0.5; 4], 2, 2).unwrap();
    let out = tmp.path().join("cmp.png");
    let err = compare(&[a.clone(), b], &out, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("nometrics/metrics.json") && err.contains("missing"),
        "{err}"
    );
    assert!(!out.exists(), "no figure on error");

    let c = tmp.path().join("nopng");
    fs::create_dir_all(&c).unwrap();
    fs::write(c.join("metrics.json"), "{}").unwrap();
    let err = compare(&[a.clone(), c], &out, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("nopng/map.png"), "{err}");

    let d = map_dir(tmp.path(), "badjson", 0.2, "{\n\"accuracy\": ,\n}");
    let err = compare(&[a, d], &out, None).unwrap_err().to_string();
    assert!(err.contains("badjson/metrics.json:2"), "{err}");
}
