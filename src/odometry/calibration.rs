//! Odometry calibration (E_d, E_b), the corrections (4)–(6) it applies, and its JSON
//! file.
//!
//! The file, written by `gridfuse umbmark --out` and read by `gridfuse simulate
//! --calibration`:
//!
//! ```json
//! {
//!   "format": "gridfuse-calib/1",
//!   "ed": 1.00803,
//!   "eb": 1.0197,
//!   "umbmark": { "side_mm": 500.0, "runs_per_direction": 5, ... }
//! }
//! ```
//!
//! `format`, `ed` and `eb` are required; `ed` and `eb` must be finite and > 0.
//! `umbmark` (the record of the experiment that produced the numbers) is optional, kept
//! as written and not checked; other keys are ignored.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::constants::WHEELBASE_MM;
use crate::error::{top_level_key_line, Error, Result};
use crate::limits::WHEEL_RATIO_RANGE;

/// The `format` value of a calibration file.
pub const CALIBRATION_FORMAT: &str = "gridfuse-calib/1";

/// What the odometry believes about the wheels: E_d = D_R/D_L and E_b = b_actual/b.
/// Applied as paper (4)–(6): `b ← E_b·b`, `Δc_r ← 2E_d/(E_d+1)·Δc_r`,
/// `Δc_l ← 2/(E_d+1)·Δc_l`. [`Calibration::nominal`] (E_d = E_b = 1) is the identity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Believed E_d = D_R/D_L (dimensionless, > 0).
    pub ed: f64,
    /// Believed E_b = b_actual/b_nominal (dimensionless, > 0).
    pub eb: f64,
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration::nominal()
    }
}

impl Calibration {
    /// The identity: E_d = E_b = 1 (the uncalibrated wheel model).
    pub fn nominal() -> Self {
        Calibration { ed: 1.0, eb: 1.0 }
    }

    /// A checked calibration: both values finite and > 0, else [`Error::Usage`] naming
    /// the field.
    pub fn new(ed: f64, eb: f64) -> Result<Self> {
        let (lo, hi) = WHEEL_RATIO_RANGE;
        for (name, v) in [("ed", ed), ("eb", eb)] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(Error::Usage(format!(
                    "calibration {name} = {v}: must be a finite number in [{lo}, {hi}]"
                )));
            }
        }
        Ok(Calibration { ed, eb })
    }

    /// Factor applied to the right counts, `2E_d/(E_d+1)` (paper (5)).
    pub fn right_factor(&self) -> f64 {
        2.0 * self.ed / (self.ed + 1.0)
    }

    /// Factor applied to the left counts, `2/(E_d+1)` (paper (6)).
    pub fn left_factor(&self) -> f64 {
        2.0 / (self.ed + 1.0)
    }

    /// Corrected counts (Δc_l, Δc_r) per paper (5)–(6); their sum is preserved when
    /// Δc_l = Δc_r.
    pub fn correct_counts(&self, dc_l: f64, dc_r: f64) -> (f64, f64) {
        (self.left_factor() * dc_l, self.right_factor() * dc_r)
    }

    /// Corrected wheelbase `E_b × WHEELBASE_MM`, mm (paper (4)).
    pub fn wheelbase_mm(&self) -> f64 {
        self.eb * WHEELBASE_MM
    }

    /// This calibration refined by a `residual` one measured while this one was in use
    /// (a second UMBmark pass): E_d and E_b multiply, since the residual E_d is the true
    /// ratio over the believed one and likewise for E_b.
    pub fn compose(&self, residual: &Calibration) -> Calibration {
        Calibration {
            ed: self.ed * residual.ed,
            eb: self.eb * residual.eb,
        }
    }

    /// Loads the `ed`, `eb` of a calibration file (see [`CalibrationFile::load`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Ok(CalibrationFile::load(path)?.calibration)
    }
}

/// A calibration file's content: the calibration and, optionally, the record of the
/// UMBmark experiment that produced it (free-form JSON, not checked on load).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationFile {
    /// E_d, E_b.
    pub calibration: Calibration,
    /// The `umbmark` object as written, if any.
    pub umbmark: Option<serde_json::Value>,
}

/// Field order of the written file (format first).
#[derive(Serialize)]
struct FileOut<'a> {
    format: &'a str,
    ed: f64,
    eb: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    umbmark: Option<&'a serde_json::Value>,
}

impl CalibrationFile {
    /// Reads and checks a calibration file. Errors name the file and, where it has one,
    /// the line and field: unreadable file, bad JSON, not an object, `format` missing or
    /// not `gridfuse-calib/1`, `ed`/`eb` missing, not numbers, not finite or ≤ 0.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = crate::limits::read_text_file(path)?;
        Self::parse(&text, path)
    }

    /// Parses calibration-file text; `path` is only used in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| Error::parse(path, e.line(), "(json)", format!("not valid JSON: {e}")))?;
        let obj = value.as_object().ok_or_else(|| {
            Error::parse(
                path,
                1,
                "(top level)",
                "must be a JSON object {\"format\": …, \"ed\": …, \"eb\": …}",
            )
        })?;
        let missing = |field: &str| {
            Error::invalid(
                path,
                format!("field `{field}` is missing (a {CALIBRATION_FORMAT} file needs `format`, `ed` and `eb`)"),
            )
        };
        let line = |field: &str| top_level_key_line(text, field).unwrap_or(1);
        match obj.get("format") {
            None => return Err(missing("format")),
            Some(serde_json::Value::String(s)) if s == CALIBRATION_FORMAT => {}
            Some(other) => {
                return Err(Error::parse(
                    path,
                    line("format"),
                    "format",
                    format!("expected \"{CALIBRATION_FORMAT}\", found {other}"),
                ))
            }
        }
        let number = |field: &str| -> Result<f64> {
            let v = obj.get(field).ok_or_else(|| missing(field))?;
            let x = v.as_f64().ok_or_else(|| {
                Error::parse(
                    path,
                    line(field),
                    field,
                    format!("must be a number, found {v}"),
                )
            })?;
            let (lo, hi) = WHEEL_RATIO_RANGE;
            if !(x.is_finite() && (lo..=hi).contains(&x)) {
                return Err(Error::parse(
                    path,
                    line(field),
                    field,
                    format!(
                        "must be finite and > 0, in [{lo}, {hi}] (a fixed range), found {}",
                        crate::limits::num(x)
                    ),
                ));
            }
            Ok(x)
        };
        let ed = number("ed")?;
        let eb = number("eb")?;
        Ok(CalibrationFile {
            calibration: Calibration { ed, eb },
            umbmark: obj.get("umbmark").cloned(),
        })
    }

    /// The file's text: pretty JSON, `format` first, newline-terminated.
    pub fn to_json_string(&self) -> String {
        let out = FileOut {
            format: CALIBRATION_FORMAT,
            ed: self.calibration.ed,
            eb: self.calibration.eb,
            umbmark: self.umbmark.as_ref(),
        };
        // Serialising plain numbers, strings and a `Value` cannot fail.
        let mut s = serde_json::to_string_pretty(&out).expect("calibration serialises");
        s.push('\n');
        s
    }

    /// Writes the file atomically ([`crate::output::atomic::write_bytes`]: a temporary
    /// file in the same folder, fsynced, then renamed).
    /// Refuses non-finite or non-positive values, naming the field.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        Calibration::new(self.calibration.ed, self.calibration.eb)
            .map_err(|e| Error::invalid(path, format!("refusing to write: {e}")))?;
        crate::output::atomic::write_bytes(path, self.to_json_string().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrections_keep_ratio_and_sum() {
        let c = Calibration::new(1.02, 1.03).unwrap();
        let (l, r) = c.correct_counts(100.0, 100.0);
        assert!((r / l - 1.02).abs() < 1e-12 && (l + r - 200.0).abs() < 1e-9);
        assert!((c.wheelbase_mm() - 53.0 * 1.03).abs() < 1e-12);
        let (l, r) = Calibration::nominal().correct_counts(7.0, -3.0);
        assert_eq!((l, r), (7.0, -3.0));
    }

    #[test]
    fn key_line_is_top_level_only() {
        let t = "{\n \"umbmark\": {\"ed\": 1},\n \"ed\" : 2\n}";
        assert_eq!(top_level_key_line(t, "ed"), Some(3));
        assert_eq!(top_level_key_line(t, "eb"), None);
    }
}
