//! `gridfuse umbmark`: prints the recovery (one JSON object instead under `--json`),
//! writes a loadable calibration file, rejects bad values.

use std::process::Command;

use gridfuse::odometry::CalibrationFile;

fn gridfuse(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gridfuse"))
        .args(args)
        .output()
        .expect("run gridfuse")
}

#[test]
fn json_last_line_and_calibration_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("calib.json");
    let out_s = out.to_str().unwrap();
    let args = [
        "umbmark", "--ed", "0.99", "--eb", "1.03", "--slip", "0.01", "--seed", "4", "--json",
        "--out", out_s,
    ];
    let o = gridfuse(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    // --json prints JSON instead of the text: the whole output is one object.
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let last = stdout.trim();
    let text = gridfuse(&args[..args.len() - 3]);
    assert!(
        String::from_utf8_lossy(&text.stdout).contains("E_max,syst"),
        "the text without --json"
    );
    for key in [
        "ed_true",
        "eb_true",
        "ed_est",
        "eb_est",
        "emax_before_mm",
        "emax_after_mm",
    ] {
        assert!(j[key].is_f64(), "{key} missing in {last}");
    }
    assert_eq!(j["ed_true"], 0.99);
    assert_eq!(j["eb_true"], 1.03);
    let ed = j["ed_est"].as_f64().unwrap();
    let eb = j["eb_est"].as_f64().unwrap();
    assert!(
        (ed - 0.99).abs() < 0.002 && (eb - 1.03).abs() < 0.01,
        "{last}"
    );
    assert!(j["emax_after_mm"].as_f64().unwrap() * 5.0 < j["emax_before_mm"].as_f64().unwrap());
    // The file holds the same estimate, and the experiment's record.
    let f = CalibrationFile::load(&out).unwrap();
    assert_eq!((f.calibration.ed, f.calibration.eb), (ed, eb));
    let rec = f.umbmark.expect("umbmark record");
    assert_eq!(rec["simulated"]["ed_true"], 0.99);
    assert_eq!(rec["pass_records"].as_array().map(Vec::len), Some(2));
    // Same seed, same output.
    let again = gridfuse(&args);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), stdout);
}

#[test]
fn bad_values_are_usage_errors() {
    for args in [
        &["umbmark", "--ed", "0"][..],
        &["umbmark", "--eb=-1"][..],
        &["umbmark", "--slip=-0.1"][..],
        &["umbmark", "--runs", "0"][..],
        &["umbmark", "--side-mm", "10"][..],
    ] {
        let o = gridfuse(args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.starts_with("gridfuse: error:"), "{args:?}: {err}");
    }
    let o = gridfuse(&["umbmark", "--ed", "0"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("ed"));
}
