//! The inverse sensor model's JSON file (docs/FORMATS.md, inverse sensor model): load, validate, save.
//!
//! ```json
//! {"format": "gridfuse-ism/1", "radius_mm": 85.0, "hidden": 10, "prior": 0.06,
//!  "w1": [[12 floats] × 10], "b1": [10 floats], "w2": [10 floats], "b2": 0.1,
//!  "trained": {"seed": 1, "world": "...", "targets": "truth", "patterns": 2808, "mse": 0.03}}
//! ```
//! `hidden_j = σ(Σ_k w1[j][k]·f_k + b1[j])`, `output = σ(Σ_j w2[j]·hidden_j + b2)`, with the
//! features of [`crate::ism::features`].
//!
//! Numbers are written with the shortest decimal that reads back as the same f32, so
//! save → load is exact. Unknown top-level keys are ignored (other tools may add some);
//! every field the format names is checked: an error names the file, the line of the key and
//! the field (`w1[3][7]`), and says what was wrong.

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use crate::constants::{ISM_HIDDEN, ISM_INPUTS};
use crate::error::top_level_key_line;
use crate::ism::network::Network;
use crate::limits::{ISM_RADIUS_RANGE_MM, MAX_WEIGHT};
use crate::output::atomic;
use crate::robot_description::RobotDescription;
use crate::{Error, Result};

/// The `format` string this build reads and writes.
pub const FORMAT: &str = "gridfuse-ism/1";
/// Where the shipped default model lives in the repository (trained in generated
/// worlds; `builtin:default`).
pub const DEFAULT_MODEL_PATH: &str = "fixtures/ism_12_10_1.json";
/// The shipped default model, embedded so that every command has it without a file.
const DEFAULT_MODEL_JSON: &str = include_str!("../../fixtures/ism_12_10_1.json");
/// Where the paper-setup model lives (trained as paper §V: one world, 78 positions ×
/// 72 headings; `builtin:paper`), for the paper's figures.
pub const PAPER_MODEL_PATH: &str = "fixtures/ism_paper.json";
const PAPER_MODEL_JSON: &str = include_str!("../../fixtures/ism_paper.json");
/// Where the e-puck's model lives (trained as the default model is, in generated
/// worlds, for `builtin:epuck`; `builtin:epuck` names the model too).
pub const EPUCK_MODEL_PATH: &str = "fixtures/ism_epuck.json";
const EPUCK_MODEL_JSON: &str = include_str!("../../fixtures/ism_epuck.json");
/// The built-in models by name, for `--model builtin:NAME`.
pub const BUILTIN_MODELS: [(&str, &str, &str); 3] = [
    ("default", DEFAULT_MODEL_PATH, DEFAULT_MODEL_JSON),
    ("paper", PAPER_MODEL_PATH, PAPER_MODEL_JSON),
    ("epuck", EPUCK_MODEL_PATH, EPUCK_MODEL_JSON),
];

/// A trained inverse sensor model: the network, the radius its features are scaled by,
/// its prior and its training record.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The 12-10-1 network.
    pub network: Network,
    /// Local-map radius R, mm: the features scale positions by it (85 mm by default).
    pub radius_mm: f32,
    /// The network's prior p0: the occupied share of its training targets (docs/FORMATS.md).
    pub prior: f32,
    /// The fusion reference p_ref (optional key `fusion_reference`): the output that
    /// changes nothing when fused with `--prior model` (each update adds
    /// J(p) − J(p_ref)). Absent: the prior. A network's views of one place are not
    /// independent, so Bayes with p_ref = p0 over-counts evidence of "occupied" in the
    /// blur in front of every face; `gridfuse train --calibrate N` picks the p_ref that
    /// maps its calibration worlds best.
    pub fusion_reference: Option<f32>,
    /// How it was trained (seed, world, target mode, patterns, MSE, …): a JSON object,
    /// kept as read.
    pub trained: Value,
    /// The robot it was trained for (optional key `robot`, a robot description as JSON;
    /// absent: the Khepera). Its largest reading scales the sensor features, and a log
    /// of another robot is refused.
    pub robot: RobotDescription,
}

impl Model {
    /// The shipped default model (`fixtures/ism_12_10_1.json`, embedded at build time).
    pub fn default_model() -> Model {
        // The fixture is checked by tests (tests/it/ism_model_file.rs): failing here is a bug.
        Model::parse(DEFAULT_MODEL_JSON, Path::new(DEFAULT_MODEL_PATH))
            .expect("the embedded default model fixtures/ism_12_10_1.json is valid")
    }

    /// A built-in model by name: `default` (trained in generated worlds) or `paper` (the
    /// paper's training setup).
    pub fn builtin(name: &str) -> Result<Model> {
        let (_, path, text) = BUILTIN_MODELS
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| {
                Error::Usage(format!(
                    "no built-in model {name:?} (built in: {})",
                    BUILTIN_MODELS.map(|(n, _, _)| n).join(", ")
                ))
            })?;
        Model::parse(text, Path::new(path))
    }

    /// The model at `path` (`builtin:NAME` for a built-in one), or the default model when
    /// `path` is `None`.
    pub fn load_or_default(path: Option<&Path>) -> Result<Model> {
        match path {
            Some(p) => match p.to_str().and_then(|s| s.strip_prefix("builtin:")) {
                Some(name) => Model::builtin(name),
                None => Model::load(p),
            },
            None => Ok(Model::default_model()),
        }
    }

    /// Loads and validates a model file.
    pub fn load(path: &Path) -> Result<Model> {
        let text = crate::limits::read_text_file(path)?;
        Model::parse(&text, path)
    }

    /// Parses and validates model JSON; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Model> {
        let root: Value =
            crate::strict_json::from_str(text).map_err(|e| syntax_error(text, path, &e))?;
        let p = Parser { text, path };
        let obj = root
            .as_object()
            .ok_or_else(|| Error::parse(path, 1, "(top level)", "expected a JSON object"))?;

        let format = p.field(obj, "format")?;
        match format.as_str() {
            Some(FORMAT) => {}
            Some(other) => {
                return Err(p.err(
                    "format",
                    "format",
                    format!("unknown format {other:?} (this build reads {FORMAT:?})"),
                ))
            }
            None => {
                return Err(p.err(
                    "format",
                    "format",
                    format!("expected the string {FORMAT:?}, got {}", kind(format)),
                ))
            }
        }

        let radius_mm = p.number(p.field(obj, "radius_mm")?, "radius_mm", "radius_mm")?;
        let (r_lo, r_hi) = ISM_RADIUS_RANGE_MM;
        if !(r_lo..=r_hi).contains(&radius_mm) {
            return Err(p.err(
                "radius_mm",
                "radius_mm",
                format!(
                    "the local-map radius must be positive, in [{r_lo}, {r_hi}] mm (a fixed limit of gridfuse), got {}",
                    crate::limits::num32(radius_mm)
                ),
            ));
        }

        let hidden_v = p.field(obj, "hidden")?;
        let hidden = hidden_v.as_u64().ok_or_else(|| {
            p.err(
                "hidden",
                "hidden",
                format!("expected a whole number of hidden units, got {hidden_v}"),
            )
        })?;
        if hidden != ISM_HIDDEN as u64 {
            return Err(p.err(
                "hidden",
                "hidden",
                format!("this build evaluates 12-{ISM_HIDDEN}-1 networks; the file has {hidden} hidden units"),
            ));
        }

        let prior = p.number(p.field(obj, "prior")?, "prior", "prior")?;
        if !(prior > 0.0 && prior < 1.0) {
            return Err(p.err(
                "prior",
                "prior",
                format!("the prior is a probability strictly between 0 and 1, got {prior}"),
            ));
        }

        let fusion_reference = match obj.get("fusion_reference") {
            None => None,
            Some(v) => {
                let r = p.number(v, "fusion_reference", "fusion_reference")?;
                if !(r > 0.0 && r < 1.0) {
                    return Err(p.err(
                        "fusion_reference",
                        "fusion_reference",
                        format!("the fusion reference is a probability strictly between 0 and 1, got {r}"),
                    ));
                }
                Some(r)
            }
        };

        let w1_rows = p.array(
            p.field(obj, "w1")?,
            "w1",
            "w1",
            ISM_HIDDEN,
            "rows (one per hidden unit)",
        )?;
        let mut w1 = [[0.0f32; ISM_INPUTS]; ISM_HIDDEN];
        for (j, row) in w1_rows.iter().enumerate() {
            let name = format!("w1[{j}]");
            let vals = p.array(row, "w1", &name, ISM_INPUTS, "weights (one per input)")?;
            for (k, v) in vals.iter().enumerate() {
                w1[j][k] = p.weight(v, "w1", &format!("w1[{j}][{k}]"))?;
            }
        }
        let b1 = p.vector::<ISM_HIDDEN>(obj, "b1", "biases (one per hidden unit)")?;
        let w2 = p.vector::<ISM_HIDDEN>(obj, "w2", "weights (one per hidden unit)")?;
        let b2 = p.weight(p.field(obj, "b2")?, "b2", "b2")?;

        let trained = match obj.get("trained") {
            None => Value::Object(Map::new()),
            Some(v @ Value::Object(_)) => v.clone(),
            Some(v) => {
                return Err(p.err(
                    "trained",
                    "trained",
                    format!("expected an object (the training record), got {}", kind(v)),
                ))
            }
        };

        let robot = match obj.get("robot") {
            None => RobotDescription::khepera(),
            Some(v) => {
                let d: RobotDescription = serde_json::from_value(v.clone()).map_err(|e| {
                    p.err("robot", "robot", format!("not a robot description: {e}"))
                })?;
                d.check()
                    .map_err(|(field, m)| p.err("robot", &format!("robot.{field}"), m))?;
                d
            }
        };

        Ok(Model {
            network: Network {
                w1,
                b1,
                w2,
                b2,
                reading_max: robot.reading_max(),
            },
            radius_mm,
            prior,
            fusion_reference,
            trained,
            robot,
        })
    }

    /// Checks what a file would be checked for: finite weights, R > 0, 0 < prior < 1,
    /// `trained` an object. Returns what is wrong.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let n = &self.network;
        for (j, row) in n.w1.iter().enumerate() {
            for (k, v) in row.iter().enumerate() {
                if !(v.is_finite() && f64::from(v.abs()) <= MAX_WEIGHT) {
                    return Err(format!(
                        "w1[{j}][{k}] is {v}: weights must be finite, within ±{MAX_WEIGHT:e}"
                    ));
                }
            }
        }
        for (name, vals) in [("b1", &n.b1), ("w2", &n.w2)] {
            for (j, v) in vals.iter().enumerate() {
                if !(v.is_finite() && f64::from(v.abs()) <= MAX_WEIGHT) {
                    return Err(format!(
                        "{name}[{j}] is {v}: weights must be finite, within ±{MAX_WEIGHT:e}"
                    ));
                }
            }
        }
        if !(n.b2.is_finite() && f64::from(n.b2.abs()) <= MAX_WEIGHT) {
            return Err(format!(
                "b2 is {}: weights must be finite, within ±{MAX_WEIGHT:e}",
                n.b2
            ));
        }
        let (r_lo, r_hi) = ISM_RADIUS_RANGE_MM;
        if !(r_lo..=r_hi).contains(&self.radius_mm) {
            return Err(format!(
                "radius_mm is {}: must be in [{r_lo}, {r_hi}] mm",
                self.radius_mm
            ));
        }
        if !(self.prior > 0.0 && self.prior < 1.0) {
            return Err(format!(
                "prior is {}: must be strictly between 0 and 1",
                self.prior
            ));
        }
        if let Some(r) = self.fusion_reference {
            if !(r > 0.0 && r < 1.0) {
                return Err(format!(
                    "fusion_reference is {r}: must be strictly between 0 and 1"
                ));
            }
        }
        if !self.trained.is_object() {
            return Err("trained must be a JSON object".into());
        }
        self.robot
            .check()
            .map_err(|(field, m)| format!("robot.{field}: {m}"))?;
        if self.network.reading_max != self.robot.reading_max() {
            return Err(format!(
                "the network scales readings by {} but its robot's largest reading is {}",
                self.network.reading_max, self.robot.readings.max
            ));
        }
        Ok(())
    }

    /// The model as JSON text in the documented layout (docs/FORMATS.md): one line per row of `w1`, the
    /// training record pretty-printed. Refuses an invalid model (see [`Model::validate`]).
    pub fn to_json(&self) -> std::result::Result<String, String> {
        self.validate()?;
        let n = &self.network;
        let list = |v: &[f32]| v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ");
        let mut s = String::new();
        s.push_str("{\n");
        s.push_str(&format!("  \"format\": \"{FORMAT}\",\n"));
        s.push_str(&format!("  \"radius_mm\": {},\n", num(self.radius_mm)));
        s.push_str(&format!("  \"hidden\": {ISM_HIDDEN},\n"));
        s.push_str(&format!("  \"prior\": {},\n", num(self.prior)));
        if let Some(r) = self.fusion_reference {
            s.push_str(&format!("  \"fusion_reference\": {},\n", num(r)));
        }
        s.push_str("  \"w1\": [\n");
        for (j, row) in n.w1.iter().enumerate() {
            let comma = if j + 1 < ISM_HIDDEN { "," } else { "" };
            s.push_str(&format!("    [{}]{comma}\n", list(row)));
        }
        s.push_str("  ],\n");
        s.push_str(&format!("  \"b1\": [{}],\n", list(&n.b1)));
        s.push_str(&format!("  \"w2\": [{}],\n", list(&n.w2)));
        s.push_str(&format!("  \"b2\": {},\n", num(n.b2)));
        // A Khepera model's file stays as it always was.
        if self.robot != RobotDescription::khepera() {
            let robot = serde_json::to_string_pretty(&self.robot).map_err(|e| e.to_string())?;
            s.push_str("  \"robot\": ");
            s.push_str(&robot.replace('\n', "\n  "));
            s.push_str(",\n");
        }
        let trained = serde_json::to_string_pretty(&self.trained).map_err(|e| e.to_string())?;
        s.push_str("  \"trained\": ");
        s.push_str(&trained.replace('\n', "\n  "));
        s.push_str("\n}\n");
        Ok(s)
    }

    /// Writes the model to `path` atomically (temporary file + rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = self
            .to_json()
            .map_err(|m| Error::invalid(path, format!("refusing to save an invalid model: {m}")))?;
        atomic::write_bytes(path, text.as_bytes())
    }

    /// The p_ref an update is measured against with `--prior model`: the fusion
    /// reference when the file has one, else the prior.
    pub fn reference(&self) -> f32 {
        self.fusion_reference.unwrap_or(self.prior)
    }

    /// The target mode recorded in the training record (`trained.targets`), if any.
    pub fn target_mode(&self) -> Option<&str> {
        self.trained.get("targets").and_then(Value::as_str)
    }
}

/// The shortest decimal that reads back as the same f32 (serde_json uses ryu).
fn num(x: f32) -> String {
    serde_json::to_string(&x).unwrap_or_else(|_| "null".into())
}

/// A JSON value's kind, for messages.
fn kind(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => format!("the boolean {b}"),
        Value::Number(n) => format!("the number {n}"),
        Value::String(s) => format!("the string {s:?}"),
        Value::Array(a) => format!("an array of {}", a.len()),
        Value::Object(_) => "an object".into(),
    }
}

/// A JSON syntax error, with a clearer message for the non-JSON numbers other tools
/// write for non-finite floats (NaN, Infinity), naming the key they belong to.
fn syntax_error(text: &str, path: &Path, e: &serde_json::Error) -> Error {
    let line = e.line().max(1);
    let offset = text
        .split_inclusive('\n')
        .take(line - 1)
        .map(str::len)
        .sum::<usize>()
        + e.column().saturating_sub(1);
    let offset = offset.min(text.len());
    // The token at (or just before) the error position.
    let window_start = offset.saturating_sub(9);
    let window =
        &text[floor_char(text, window_start)..ceil_char(text, (offset + 9).min(text.len()))];
    let field = last_key_before(text, offset).unwrap_or_else(|| "(json)".into());
    if ["NaN", "Infinity", "nan", "inf"]
        .iter()
        .any(|t| window.contains(t))
    {
        return Error::parse(
            path,
            line,
            field,
            "a non-finite number (NaN or Infinity) is not valid JSON: weights must be finite",
        );
    }
    Error::parse(path, line, field, format!("invalid JSON: {e}"))
}

fn floor_char(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn ceil_char(s: &str, mut i: usize) -> usize {
    while i < s.len() && !s.is_char_boundary(i) {
        i += 1;
    }
    i
}

/// The last `"key":` that starts before `offset`.
fn last_key_before(text: &str, offset: usize) -> Option<String> {
    let head = &text[..floor_char(text, offset)];
    let mut best = None;
    let mut rest = head;
    let mut base = 0;
    while let Some(q) = rest.find('"') {
        let start = base + q + 1;
        let Some(len) = text[start..].find('"') else {
            break;
        };
        let end = start + len;
        if end >= head.len() {
            break;
        }
        if text[end + 1..].trim_start().starts_with(':') {
            best = Some(text[start..end].to_string());
        }
        base = end + 1;
        rest = &head[base..];
    }
    best
}

/// Field access with errors naming file, line and field.
struct Parser<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Parser<'_> {
    fn err(&self, key: &str, field: &str, message: String) -> Error {
        Error::parse(
            PathBuf::from(self.path),
            top_level_key_line(self.text, key).unwrap_or(1),
            field,
            message,
        )
    }

    fn field<'v>(&self, obj: &'v Map<String, Value>, key: &str) -> Result<&'v Value> {
        obj.get(key).ok_or_else(|| {
            Error::parse(
                PathBuf::from(self.path),
                1,
                key,
                format!("missing field {key:?} (a {FORMAT} model needs format, radius_mm, hidden, prior, w1, b1, w2, b2)"),
            )
        })
    }

    /// A finite number that fits an f32.
    fn number(&self, v: &Value, key: &str, field: &str) -> Result<f32> {
        let x = match v {
            Value::Number(n) => n.as_f64(),
            _ => None,
        };
        let Some(x) = x else {
            let hint = if v.is_null() {
                " (a NaN or infinite weight is written as null by many JSON writers)"
            } else {
                ""
            };
            return Err(self.err(
                key,
                field,
                format!("expected a finite number, got {}{hint}", kind(v)),
            ));
        };
        let f = x as f32;
        if !f.is_finite() {
            return Err(self.err(key, field, format!("{x} does not fit a finite f32")));
        }
        Ok(f)
    }

    /// A weight or bias: a finite number within ±[`MAX_WEIGHT`].
    fn weight(&self, v: &Value, key: &str, field: &str) -> Result<f32> {
        let f = self.number(v, key, field)?;
        if f64::from(f.abs()) > MAX_WEIGHT {
            return Err(self.err(
                key,
                field,
                format!(
                    "{} is beyond ±{MAX_WEIGHT:e} (a fixed limit: larger weights overflow the network's sums)",
                    crate::limits::num32(f)
                ),
            ));
        }
        Ok(f)
    }

    fn array<'v>(
        &self,
        v: &'v Value,
        key: &str,
        field: &str,
        len: usize,
        what: &str,
    ) -> Result<&'v Vec<Value>> {
        match v {
            Value::Array(a) if a.len() == len => Ok(a),
            Value::Array(a) => Err(self.err(
                key,
                field,
                format!("expected {len} {what}, got {}", a.len()),
            )),
            other => Err(self.err(
                key,
                field,
                format!("expected an array of {len} {what}, got {}", kind(other)),
            )),
        }
    }

    fn vector<const N: usize>(
        &self,
        obj: &Map<String, Value>,
        key: &str,
        what: &str,
    ) -> Result<[f32; N]> {
        let vals = self.array(self.field(obj, key)?, key, key, N, what)?;
        let mut out = [0.0f32; N];
        for (j, v) in vals.iter().enumerate() {
            out[j] = self.weight(v, key, &format!("{key}[{j}]"))?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_and_last_keys() {
        let t = "{\n  \"a\": 1,\n  \"b\": [1,\n 2]\n}";
        assert_eq!(top_level_key_line(t, "b"), Some(3));
        assert_eq!(top_level_key_line(t, "zz"), None);
        assert_eq!(
            last_key_before(t, t.find("2]").unwrap()).as_deref(),
            Some("b")
        );
    }

    #[test]
    fn numbers_round_trip_exactly() {
        for x in [
            0.1f32,
            -3.4028235e38,
            1.0e-45,
            0.33333334,
            85.0,
            1.1754942e-38,
        ] {
            let back: f64 = serde_json::from_str(&num(x)).unwrap();
            assert_eq!((back as f32).to_bits(), x.to_bits(), "{x} -> {}", num(x));
        }
    }
}
