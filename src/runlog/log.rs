//! The run log: what a robot knew at each stop, enough to re-render the map.
//!
//! Line 1: `{"format": "gridfuse-log/1", "length_unit": "mm", "angle_unit": "deg", "world": …, …}`
//! (only `format` is required; units default to mm and degrees).
//! Then one line per stop: `{"stop": i, "odom_pose": [x_mm, y_mm, θ_deg], "true_pose":
//! [...] (optional), "refined_pose": [...] (optional, `gridfuse refine`), "readings": [[8 ints] × n], "sensors": [8 averaged], "calibrated": bool, …}`.
//! Unknown fields are ignored; a missing or bad required field is an error naming the line.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::constants::{IR_MAX, N_SENSORS};
use crate::geometry::Pose;
use crate::limits::{MemoryBudget, MAX_ANGLE_DEG, MAX_COORD_MM, MAX_LOG_LINE_BYTES, MAX_STOPS};
use crate::robot_description::{RobotDescription, DEFAULT_ROBOT};
use crate::{Error, Result};

/// The format string of the header.
pub const LOG_FORMAT: &str = "gridfuse-log/1";

/// The header line. Only `format` is required: a real robot's log may carry nothing
/// else. `length_unit` and `angle_unit` say how the stops' poses are written (mm and
/// degrees when absent); the other fields are informative (docs/FORMATS.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LogHeader {
    /// Always [`LOG_FORMAT`].
    pub format: String,
    /// Unit of the poses' and corrections' x and y: `mm` (the default) or `m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_unit: Option<String>,
    /// Unit of the poses' and corrections' heading: `deg` (the default) or `rad`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_unit: Option<String>,
    /// World name (simulated runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<String>,
    /// World file the run was simulated in, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_path: Option<String>,
    /// Seed of the simulation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Robot and simulation parameters, free-form.
    #[serde(default, skip_serializing_if = "Value::is_null")]
    pub robot: Value,
    /// Anything else the producer recorded.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

/// One stop: the pose the robot believed, optionally the true pose, and its readings.
#[derive(Debug, Clone, PartialEq)]
pub struct LogStop {
    /// Stop index (0-based, increasing).
    pub stop: usize,
    /// The odometric (believed) pose.
    pub odom_pose: Pose,
    /// The true pose, when known (simulation).
    pub true_pose: Option<Pose>,
    /// The pose estimated again from the run's own readings (`gridfuse refine`), when
    /// the log carries one. Never needs `true_pose`.
    pub refined_pose: Option<Pose>,
    /// The raw readings, `n × 8`, each 0..1023.
    pub readings: Vec<[u16; N_SENSORS]>,
    /// The per-sensor averages of `readings` (what the mapper uses).
    pub sensors: [f32; N_SENSORS],
    /// Whether the pose was corrected (recalibrated) at this stop.
    pub calibrated: bool,
    /// The correction applied at calibration, `[dx_mm, dy_mm, dθ_deg]`, if any.
    pub correction: Option<[f64; 3]>,
    /// Bumps (stopped steps) since the previous stop.
    pub bumps: u32,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLog {
    /// The header line.
    pub header: LogHeader,
    /// The stops, in log order, poses converted to mm and radians.
    pub stops: Vec<LogStop>,
}

/// How a log writes its poses: the header's `length_unit` and `angle_unit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseUnits {
    /// Millimetres per file unit of x and y (1 for `mm`, 1000 for `m`).
    pub mm_per_unit: f64,
    /// Whether headings are in radians (`rad`) rather than degrees (`deg`).
    pub radians: bool,
    /// The largest reading the log's robot gives (1023 for the Khepera; 65535 for a
    /// robot that is not built in, whose range is checked when it is mapped).
    pub reading_max: f64,
}

impl Default for PoseUnits {
    fn default() -> Self {
        PoseUnits {
            mm_per_unit: 1.0,
            radians: false,
            reading_max: f64::from(IR_MAX),
        }
    }
}

impl PoseUnits {
    /// The units a header names; an unknown unit is an error naming the field.
    pub fn of(header: &LogHeader, path: &Path, line: usize) -> Result<PoseUnits> {
        let mm_per_unit = match header.length_unit.as_deref() {
            None | Some("mm") => 1.0,
            Some("m") => 1000.0,
            Some(o) => {
                return Err(Error::parse(
                    path,
                    line,
                    "length_unit",
                    format!("must be \"mm\" or \"m\", got {o:?}"),
                ))
            }
        };
        let radians = match header.angle_unit.as_deref() {
            None | Some("deg") => false,
            Some("rad") => true,
            Some(o) => {
                return Err(Error::parse(
                    path,
                    line,
                    "angle_unit",
                    format!("must be \"deg\" or \"rad\", got {o:?}"),
                ))
            }
        };
        // One unit named and not the other is most often a converted log whose writer
        // forgot half (metres with headings still in degrees, or the reverse).
        match (&header.length_unit, &header.angle_unit) {
            (Some(l), None) => {
                return Err(Error::parse(
                    path,
                    line,
                    "angle_unit",
                    format!(
                        "missing: the header gives \"length_unit\": {l:?}, so it must also say the headings' unit (\"angle_unit\": \"deg\" or \"rad\")"
                    ),
                ))
            }
            (None, Some(a)) => {
                return Err(Error::parse(
                    path,
                    line,
                    "length_unit",
                    format!(
                        "missing: the header gives \"angle_unit\": {a:?}, so it must also say the positions' unit (\"length_unit\": \"mm\" or \"m\")"
                    ),
                ))
            }
            _ => {}
        }
        let name = header
            .robot_name()
            .map_err(|m| Error::parse(path, line, "robot", m))?;
        let reading_max = if name == DEFAULT_ROBOT {
            f64::from(IR_MAX)
        } else if RobotDescription::is_builtin(&name) {
            f64::from(RobotDescription::builtin(&name)?.readings.max)
        } else {
            f64::from(u16::MAX)
        };
        Ok(PoseUnits {
            mm_per_unit,
            radians,
            reading_max,
        })
    }

    /// A pose written `[x, y, θ]` in these units, in mm and radians.
    pub fn pose(&self, v: [f64; 3]) -> Pose {
        let theta = if self.radians {
            v[2]
        } else {
            v[2].to_radians()
        };
        Pose::new(v[0] * self.mm_per_unit, v[1] * self.mm_per_unit, theta)
    }

    /// A `[dx, dy, dθ]` correction in these units, as `[mm, mm, degrees]`.
    pub fn correction(&self, v: [f64; 3]) -> [f64; 3] {
        let dt = if self.radians {
            v[2].to_degrees()
        } else {
            v[2]
        };
        [v[0] * self.mm_per_unit, v[1] * self.mm_per_unit, dt]
    }
}

impl RunLog {
    /// [`LogHeader::robot_name`], its error a parse error of `path`'s header line.
    pub fn robot_name(&self, path: &Path) -> Result<String> {
        self.header
            .robot_name()
            .map_err(|m| Error::parse(path, 1, "robot", m))
    }
}

impl LogHeader {
    /// The robot the log was recorded with: the header's `robot` when it is a string;
    /// when it is an object (free-form, as it always was), its `name` if that is a
    /// built-in robot's (`khepera`, `epuck`), else its `description` (the name of a
    /// described robot), else the Khepera; absent: the Khepera.
    pub fn robot_name(&self) -> std::result::Result<String, String> {
        let builtin =
            |s: &str| RobotDescription::is_builtin(s.strip_prefix("builtin:").unwrap_or(s));
        let name = match &self.robot {
            Value::Null => return Ok(DEFAULT_ROBOT.into()),
            Value::String(s) => s.as_str(),
            Value::Object(o) => match (o.get("name"), o.get("description")) {
                (Some(Value::String(s)), _) if builtin(s) => s.as_str(),
                (_, Some(Value::String(s))) => s.as_str(),
                (_, Some(v)) => {
                    return Err(format!(
                        "the robot's description must be a robot's name, got {v}"
                    ))
                }
                _ => return Ok(DEFAULT_ROBOT.into()),
            },
            v => {
                return Err(format!(
                    "expected the robot's name or an object with its \"name\", got {v}"
                ))
            }
        };
        let name = name.strip_prefix("builtin:").unwrap_or(name);
        crate::robot_description::description::check_name(name)?;
        Ok(name.to_string())
    }
}

/// Largest |x| and |y| (mm) below which every pose of a log in mm looks like metres.
pub const METRE_LIKE_MM: f64 = 20.0;

impl RunLog {
    /// A warning when the poses look like metres in a millimetre log: the log has no
    /// `length_unit` (or says `mm`) and every odometric position lies within
    /// ±[`METRE_LIKE_MM`] (a Khepera is 58 mm across, so no real run fits in that).
    pub fn unit_warning(&self) -> Option<String> {
        if self.header.length_unit.as_deref().unwrap_or("mm") != "mm" || self.stops.is_empty() {
            return None;
        }
        let all_small = self
            .stops
            .iter()
            .all(|s| s.odom_pose.x.abs() <= METRE_LIKE_MM && s.odom_pose.y.abs() <= METRE_LIKE_MM);
        all_small.then(|| {
            format!(
                "all {} poses lie within ±{METRE_LIKE_MM} mm of the origin: if they are in metres (and radians), \
                 say so in the header with \"length_unit\": \"m\" (and \"angle_unit\": \"rad\")",
                self.stops.len()
            )
        })
    }
}

impl LogHeader {
    /// A header with the format string set.
    pub fn new() -> Self {
        LogHeader {
            format: LOG_FORMAT.to_string(),
            ..Default::default()
        }
    }
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn pose_json(p: Pose, units: &PoseUnits) -> Value {
    let f = p.to_file();
    if units.mm_per_unit == 1.0 && !units.radians {
        return Value::from(vec![round3(f[0]), round3(f[1]), round3(f[2])]);
    }
    // Metres keep micrometres, radians about 1e-6 degrees: as fine as round3 in mm/deg.
    let round6 = |v: f64| (v * 1e6).round() / 1e6;
    let theta = if units.radians {
        round6(f[2].to_radians())
    } else {
        round3(f[2])
    };
    Value::from(vec![
        round6(f[0] / units.mm_per_unit),
        round6(f[1] / units.mm_per_unit),
        theta,
    ])
}

impl LogStop {
    /// The stop as one JSON object, poses in mm and degrees.
    pub fn to_json(&self) -> Value {
        self.to_json_in(&PoseUnits::default())
    }

    /// The stop as one JSON object, poses and correction in `units`.
    pub fn to_json_in(&self, units: &PoseUnits) -> Value {
        let mut m = Map::new();
        m.insert("stop".into(), self.stop.into());
        m.insert("odom_pose".into(), pose_json(self.odom_pose, units));
        if let Some(t) = self.true_pose {
            m.insert("true_pose".into(), pose_json(t, units));
        }
        if let Some(r) = self.refined_pose {
            m.insert("refined_pose".into(), pose_json(r, units));
        }
        m.insert(
            "readings".into(),
            Value::from(self.readings.iter().map(|r| r.to_vec()).collect::<Vec<_>>()),
        );
        m.insert(
            "sensors".into(),
            Value::from(self.sensors.iter().map(|&s| s as f64).collect::<Vec<_>>()),
        );
        m.insert("calibrated".into(), self.calibrated.into());
        if let Some(c) = self.correction {
            let c = [
                c[0] / units.mm_per_unit,
                c[1] / units.mm_per_unit,
                if units.radians {
                    c[2].to_radians()
                } else {
                    c[2]
                },
            ];
            let r = if units.mm_per_unit == 1.0 && !units.radians {
                round3
            } else {
                |v: f64| (v * 1e6).round() / 1e6
            };
            m.insert("correction".into(), Value::from(c.map(r).to_vec()));
        }
        m.insert("bumps".into(), self.bumps.into());
        Value::Object(m)
    }
}

impl RunLog {
    /// Writes the log as JSON Lines to any writer, poses in the header's units.
    pub fn write_to(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let units = PoseUnits::of(&self.header, Path::new(""), 1)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()))?;
        serde_json::to_writer(&mut *w, &self.header)?;
        w.write_all(b"\n")?;
        for s in &self.stops {
            serde_json::to_writer(&mut *w, &s.to_json_in(&units))?;
            w.write_all(b"\n")?;
        }
        Ok(())
    }

    /// Writes the log atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::output::atomic::write_file(path, |w| self.write_to(w))
    }

    /// Reads and validates a log file (`-`: standard input) within the default
    /// memory budget.
    pub fn load(path: &Path) -> Result<RunLog> {
        Ok(RunLog::load_with_bytes(path, MemoryBudget::default())?.0)
    }

    /// Reads and validates a log file, or standard input for `-`, once (a pipe or
    /// `/dev/stdin` works like a file), and returns the log with the exact bytes read.
    /// The bytes and the parsed stops together must fit `budget`; a line may be at
    /// most [`MAX_LOG_LINE_BYTES`] long. Errors name the file and line.
    pub fn load_with_bytes(path: &Path, budget: MemoryBudget) -> Result<(RunLog, Vec<u8>)> {
        if path.as_os_str() == "-" {
            let stdin = std::io::stdin();
            return RunLog::read_limited(stdin.lock(), Path::new("(standard input)"), budget, true);
        }
        let f = crate::limits::open_input(path, true)?;
        RunLog::read_limited(BufReader::new(f), path, budget, true)
    }

    /// [`RunLog::load_with_bytes`] for a log that must be a regular file (a batch
    /// job's): a FIFO, device or folder is refused at once, naming what it is, instead
    /// of waiting for a writer.
    pub fn load_file_with_bytes(path: &Path, budget: MemoryBudget) -> Result<(RunLog, Vec<u8>)> {
        let f = crate::limits::open_input(path, false)?;
        RunLog::read_limited(BufReader::new(f), path, budget, true)
    }

    /// Reads and validates a log from a reader; `path` is used in messages.
    pub fn read(reader: impl BufRead, path: &Path) -> Result<RunLog> {
        Ok(RunLog::read_limited(reader, path, MemoryBudget::default(), false)?.0)
    }

    /// [`RunLog::read`] within a memory budget, keeping the bytes read when `keep`.
    pub fn read_limited(
        mut reader: impl BufRead,
        path: &Path,
        budget: MemoryBudget,
        keep: bool,
    ) -> Result<(RunLog, Vec<u8>)> {
        let mut header: Option<LogHeader> = None;
        let mut units = PoseUnits::default();
        let mut stops: Vec<LogStop> = Vec::new();
        let mut kept = Vec::new();
        let mut buf = Vec::new();
        let mut used: u64 = 0;
        for n in 1usize.. {
            buf.clear();
            let got = (&mut reader)
                .take(MAX_LOG_LINE_BYTES as u64 + 1)
                .read_until(b'\n', &mut buf)
                .map_err(|e| Error::io(path, e))?;
            if got == 0 {
                break;
            }
            if buf.len() > MAX_LOG_LINE_BYTES && buf.last() != Some(&b'\n') {
                return Err(Error::parse(
                    path,
                    n,
                    "(line)",
                    format!(
                        "longer than the limit of {} per line (a fixed limit of gridfuse)",
                        crate::limits::human(MAX_LOG_LINE_BYTES as u64)
                    ),
                ));
            }
            if keep {
                kept.extend_from_slice(&buf);
            }
            let line = std::str::from_utf8(&buf)
                .map_err(|e| Error::parse(path, n, "(line)", format!("not UTF-8 text: {e}")))?;
            used = used.saturating_add(if keep { buf.len() as u64 } else { 0 });
            if line.trim().is_empty() {
                continue;
            }
            let v: Value = crate::strict_json::from_str(line)
                .map_err(|e| Error::parse(path, n, "(line)", format!("not valid JSON: {e}")))?;
            match &header {
                None => {
                    let h: LogHeader = serde_json::from_value(v)
                        .map_err(|e| Error::parse(path, n, "format", format!("bad header: {e}")))?;
                    if h.format != LOG_FORMAT {
                        return Err(Error::parse(
                            path,
                            n,
                            "format",
                            format!("expected {LOG_FORMAT:?}, got {:?}", h.format),
                        ));
                    }
                    units = PoseUnits::of(&h, path, n)?;
                    header = Some(h);
                }
                Some(_) => {
                    let s = parse_stop(&v, path, n, &units)?;
                    if stops.len() as u64 >= MAX_STOPS {
                        return Err(Error::parse(
                            path,
                            n,
                            "stop",
                            format!("more than the limit of {MAX_STOPS} stops per run (a fixed limit of gridfuse)"),
                        ));
                    }
                    used = used.saturating_add(stop_bytes(&s));
                    budget.check(
                        &format!("the run log {} (up to line {n})", path.display()),
                        used,
                        "",
                    )?;
                    if let Some(prev) = stops.last() {
                        let p: &LogStop = prev;
                        if s.stop <= p.stop {
                            return Err(Error::parse(
                                path,
                                n,
                                "stop",
                                format!("stop {} does not follow stop {}", s.stop, p.stop),
                            ));
                        }
                    }
                    stops.push(s);
                }
            }
        }
        let header =
            header.ok_or_else(|| Error::parse(path, 1, "format", "empty log: no header line"))?;
        Ok((RunLog { header, stops }, kept))
    }
}

/// Memory a parsed stop takes, bytes (the record, its readings, allocator slack).
pub fn stop_bytes(s: &LogStop) -> u64 {
    (std::mem::size_of::<LogStop>()
        + 64
        + s.readings.len() * std::mem::size_of::<[u16; N_SENSORS]>()) as u64
}

fn parse_stop(v: &Value, path: &Path, n: usize, units: &PoseUnits) -> Result<LogStop> {
    let bad = |field: &str, msg: String| Error::parse(path, n, field, msg);
    let obj = v
        .as_object()
        .ok_or_else(|| bad("(line)", "a stop must be a JSON object".into()))?;
    let get = |field: &str| {
        obj.get(field)
            .ok_or_else(|| bad(field, "missing required field".into()))
    };
    let stop = get("stop")?
        .as_u64()
        .ok_or_else(|| bad("stop", "must be a non-negative integer".into()))?
        as usize;
    // The largest magnitudes in the file's units.
    let max_len = MAX_COORD_MM / units.mm_per_unit;
    // Headings in radians lie within ±4π (two turns either way, for writers that do
    // not wrap them; anything wider is degrees under a header that says radians); in
    // degrees within the fixed ±1e9.
    let max_angle = if units.radians {
        2.0 * std::f64::consts::TAU
    } else {
        MAX_ANGLE_DEG
    };
    let triple = |field: &str, v: &Value, shape: &str| -> Result<[f64; 3]> {
        let a = v
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| bad(field, format!("must be {shape}")))?;
        let mut p = [0.0; 3];
        for (k, x) in a.iter().enumerate() {
            let max = if k == 2 { max_angle } else { max_len };
            p[k] = x
                .as_f64()
                .filter(|x| x.is_finite() && x.abs() <= max)
                .ok_or_else(|| {
                    let hint = match (k, units.mm_per_unit != 1.0, units.radians) {
                        (2, _, true) => " (the header says \"angle_unit\": \"rad\"; if the headings are in degrees, say \"deg\")",
                        (0 | 1, true, _) => " (the header says \"length_unit\": \"m\"; if the positions are in millimetres, say \"mm\")",
                        _ => "",
                    };
                    let got = x.as_f64().map_or_else(|| x.to_string(), crate::limits::num);
                    let max = if k == 2 && units.radians {
                        "4π".to_string()
                    } else {
                        format!("{max:e}")
                    };
                    bad(
                        field,
                        format!("element {k} must be a finite number within ±{max}, got {got}{hint}"),
                    )
                })?;
        }
        Ok(p)
    };
    let (lu, au) = (
        if units.mm_per_unit == 1.0 { "mm" } else { "m" },
        if units.radians { "rad" } else { "deg" },
    );
    let pose_shape = format!("[x_{lu}, y_{lu}, theta_{au}]");
    let pose =
        |field: &str, v: &Value| -> Result<Pose> { Ok(units.pose(triple(field, v, &pose_shape)?)) };
    let odom_pose = pose("odom_pose", get("odom_pose")?)?;
    let true_pose = match obj.get("true_pose") {
        None | Some(Value::Null) => None,
        Some(v) => Some(pose("true_pose", v)?),
    };
    let refined_pose = match obj.get("refined_pose") {
        None | Some(Value::Null) => None,
        Some(v) => Some(pose("refined_pose", v)?),
    };
    let reading = |field: &str, x: &Value| -> Result<f64> {
        let r = x
            .as_f64()
            .filter(|r| r.is_finite())
            .ok_or_else(|| bad(field, format!("a reading must be a number, got {x}")))?;
        if !(0.0..=units.reading_max).contains(&r) {
            return Err(bad(
                field,
                format!(
                    "reading {r} is outside 0..{} (the robot's range)",
                    units.reading_max
                ),
            ));
        }
        Ok(r)
    };
    let mut readings = Vec::new();
    if let Some(rv) = obj.get("readings") {
        let rows = rv
            .as_array()
            .ok_or_else(|| bad("readings", "must be a list of 8-value lists".into()))?;
        for row in rows {
            let a = row
                .as_array()
                .filter(|a| a.len() == N_SENSORS)
                .ok_or_else(|| {
                    bad(
                        "readings",
                        format!("each reading must list {N_SENSORS} values"),
                    )
                })?;
            let mut r = [0u16; N_SENSORS];
            for (k, x) in a.iter().enumerate() {
                let val = reading("readings", x)?;
                if val.fract() != 0.0 {
                    return Err(bad(
                        "readings",
                        format!("raw readings are integers, got {val}"),
                    ));
                }
                r[k] = val as u16;
            }
            readings.push(r);
        }
    }
    let sensors = match obj.get("sensors") {
        Some(sv) => {
            let a = sv
                .as_array()
                .filter(|a| a.len() == N_SENSORS)
                .ok_or_else(|| bad("sensors", format!("must list {N_SENSORS} averaged values")))?;
            let mut s = [0f32; N_SENSORS];
            for (k, x) in a.iter().enumerate() {
                s[k] = reading("sensors", x)? as f32;
            }
            s
        }
        None if !readings.is_empty() => average(&readings),
        None => {
            return Err(bad(
                "sensors",
                "missing required field (and no readings to average)".into(),
            ))
        }
    };
    let calibrated = match obj.get("calibrated") {
        None | Some(Value::Null) => false,
        Some(Value::Bool(b)) => *b,
        Some(x) => return Err(bad("calibrated", format!("must be true or false, got {x}"))),
    };
    let correction = match obj.get("correction") {
        None | Some(Value::Null) => None,
        Some(c) => Some(units.correction(triple(
            "correction",
            c,
            &format!("[dx_{lu}, dy_{lu}, dtheta_{au}]"),
        )?)),
    };
    let bumps = match obj.get("bumps") {
        None | Some(Value::Null) => 0,
        Some(x) => x
            .as_u64()
            .and_then(|b| u32::try_from(b).ok())
            .ok_or_else(|| {
                bad(
                    "bumps",
                    format!("must be a whole number from 0 to {}, got {x}", u32::MAX),
                )
            })?,
    };
    Ok(LogStop {
        stop,
        odom_pose,
        true_pose,
        refined_pose,
        readings,
        sensors,
        calibrated,
        correction,
        bumps,
    })
}

/// Per-sensor average of readings: what a stop's `sensors` hold when only its
/// `readings` are given.
pub fn average(readings: &[[u16; N_SENSORS]]) -> [f32; N_SENSORS] {
    let n = readings.len().max(1) as f64;
    std::array::from_fn(|i| (readings.iter().map(|r| r[i] as f64).sum::<f64>() / n) as f32)
}
