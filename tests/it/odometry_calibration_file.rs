//! The `gridfuse-calib/1` file: round trip, atomic write, and clear errors for bad
//! files (missing keys, E_d ≤ 0, E_b ≤ 0, non-numbers, non-finite, wrong format).

use gridfuse::odometry::{Calibration, CalibrationFile};
use gridfuse::Error;

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn round_trip_keeps_values_and_record() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("calib.json");
    let f = CalibrationFile {
        calibration: Calibration::new(1.0123456789012345, 0.9712345).unwrap(),
        umbmark: Some(serde_json::json!({"side_mm": 500.0, "runs_per_direction": 5})),
    };
    f.save(&path).unwrap();
    let back = CalibrationFile::load(&path).unwrap();
    assert_eq!(back, f);
    assert_eq!(Calibration::load(&path).unwrap(), f.calibration);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(
        text.trim_start()
            .starts_with("{\n  \"format\": \"gridfuse-calib/1\""),
        "{text}"
    );
    // Atomic: only the file itself is left in the folder (no temporary files).
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("calib.json")]);
}

#[test]
fn minimal_file_loads_and_unknown_keys_are_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        &dir,
        "c.json",
        r#"{"format":"gridfuse-calib/1","ed":1.01,"eb":1.02,"note":"by hand"}"#,
    );
    let f = CalibrationFile::load(&p).unwrap();
    assert_eq!(f.calibration, Calibration { ed: 1.01, eb: 1.02 });
    assert!(f.umbmark.is_none());
}

/// Loads `text` and returns the error's message, which must name the file.
fn error_of(text: &str) -> (Error, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = write(&dir, "bad.json", text);
    let e = CalibrationFile::load(&p).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("bad.json"),
        "error does not name the file: {msg}"
    );
    (e, msg)
}

#[test]
fn missing_keys_are_named() {
    for (text, field) in [
        (r#"{"format":"gridfuse-calib/1","eb":1.0}"#, "`ed`"),
        (r#"{"format":"gridfuse-calib/1","ed":1.0}"#, "`eb`"),
        (r#"{"ed":1.0,"eb":1.0}"#, "`format`"),
    ] {
        let (_, msg) = error_of(text);
        assert!(msg.contains(field) && msg.contains("missing"), "{msg}");
    }
}

#[test]
fn nonpositive_values_name_field_and_line() {
    let text = "{\n  \"format\": \"gridfuse-calib/1\",\n  \"ed\": 0.0,\n  \"eb\": 1.0\n}\n";
    let (e, msg) = error_of(text);
    assert!(
        matches!(&e, Error::Parse { line: 3, field, .. } if field == "ed"),
        "{e:?}"
    );
    assert!(msg.contains("> 0"), "{msg}");
    let text = "{\n  \"format\": \"gridfuse-calib/1\",\n  \"ed\": 1.0,\n  \"eb\": -1.02\n}\n";
    let (e, _) = error_of(text);
    assert!(
        matches!(&e, Error::Parse { line: 4, field, .. } if field == "eb"),
        "{e:?}"
    );
    let (e, _) = error_of(r#"{"format":"gridfuse-calib/1","ed":-0.5,"eb":1}"#);
    assert!(
        matches!(&e, Error::Parse { field, .. } if field == "ed"),
        "{e:?}"
    );
}

#[test]
fn non_numbers_and_non_finite_are_errors() {
    let (e, _) = error_of(r#"{"format":"gridfuse-calib/1","ed":"1.01","eb":1}"#);
    assert!(
        matches!(&e, Error::Parse { field, .. } if field == "ed"),
        "{e:?}"
    );
    let (e, _) = error_of(r#"{"format":"gridfuse-calib/1","ed":1,"eb":null}"#);
    assert!(
        matches!(&e, Error::Parse { field, .. } if field == "eb"),
        "{e:?}"
    );
    // JSON has no NaN or infinity; an out-of-range number is a JSON error with a line.
    let (e, _) = error_of("{\"format\":\"gridfuse-calib/1\",\n\"ed\":1e999,\"eb\":1}");
    assert!(matches!(&e, Error::Parse { line: 2, .. }), "{e:?}");
    let (e, _) = error_of(r#"{"format":"gridfuse-calib/1","ed":NaN,"eb":1}"#);
    assert!(matches!(&e, Error::Parse { .. }), "{e:?}");
}

#[test]
fn wrong_format_bad_json_and_missing_file() {
    let (e, msg) = error_of(r#"{"format":"gridfuse-calib/2","ed":1,"eb":1}"#);
    assert!(
        matches!(&e, Error::Parse { field, .. } if field == "format"),
        "{e:?}"
    );
    assert!(msg.contains("gridfuse-calib/1"), "{msg}");
    let (e, _) = error_of("{\"format\": \"gridfuse-calib/1\",\n \"ed\": 1.0,,\n}");
    assert!(matches!(&e, Error::Parse { line: 2, .. }), "{e:?}");
    let (e, _) = error_of("[1.0, 1.0]");
    assert!(matches!(&e, Error::Parse { .. }), "{e:?}");
    let e = CalibrationFile::load("/nonexistent/calib.json").unwrap_err();
    assert!(
        matches!(&e, Error::Io { .. }) && e.to_string().contains("/nonexistent/calib.json"),
        "{e}"
    );
}

#[test]
fn save_refuses_invalid_values() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.json");
    let f = CalibrationFile {
        calibration: Calibration {
            ed: f64::INFINITY,
            eb: 1.0,
        },
        umbmark: None,
    };
    let e = f.save(&path).unwrap_err();
    assert!(e.to_string().contains("ed"), "{e}");
    assert!(!path.exists());
}
