//! A robot description (`robot.toml`, docs/robots.md): body, drive, the 8 proximity
//! sensors' mounts and response curves, the reading range and the noise.
//!
//! ```toml
//! format = "gridfuse-robot/1"
//! name = "epuck"
//! radius_mm = 35.0                 # body radius
//! wheelbase_mm = 53.0              # nominal distance between the wheels
//! mm_per_count = 0.128             # wheel travel per encoder count (stepper step)
//! local_map_radius_mm = 100.0      # R of the local maps (sensor reach + body)
//! response_distance_mm = [0.0, 5.0, …]  # distances of the response tables
//! [readings]
//! max = 4095                       # readings are integers 0..=max
//! baseline = 67.19                 # mean reading with nothing in range
//! [cone]                           # each sensor's emission cone (ray model)
//! rays_deg = [-45.0, …, 45.0]
//! sigma_deg = 15.0
//! d0_mm = 10.0
//! max_range_mm = 120.0
//! [noise]
//! model = "table"                  # or "table-i" (the Khepera's)
//! sigma = [[67.19, 3.29], …]       # [mean reading, σ]
//! [[sensor]]                       # exactly 8, in the order of the log's readings
//! position_mm = [30.0, -10.0]      # robot frame: x forward, y left
//! direction_deg = -17.2            # CCW from forward
//! response = [4095.0, 2133.33, …]  # mean reading at each response distance
//! ```
//!
//! The response is the mean reading at each distance from a perpendicular wood wall on
//! the sensor's axis (the paper's Table I procedure); it must not rise with distance.
//! Beyond the last distance it falls to the baseline over one more step.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::constants::{
    ISM_RADIUS_MM, MM_PER_COUNT, N_SENSORS, ROBOT_RADIUS_MM, SENSOR_DIRECTION_DEG,
    SENSOR_POSITION_DEG, TABLE1_DISTANCE_MM, TABLE1_S2_MEAN, TABLE1_S7_MEAN, WHEELBASE_MM,
};
use crate::odometry::Kinematics;
use crate::robot_description::noise::{IrNoise, NoiseSpec};
use crate::{Error, Result};

/// The `format` string of a robot description.
pub const ROBOT_FORMAT: &str = "gridfuse-robot/1";
/// The robot a log or model without a `robot` names: the Khepera I.
pub const DEFAULT_ROBOT: &str = "khepera";

/// Half-angles of the Khepera's cone rays, degrees (KiKS casts 7 rays over ±60°; we
/// choose ±45°).
pub const KHEPERA_CONE_RAYS_DEG: [f64; 9] =
    [-45.0, -33.75, -22.5, -11.25, 0.0, 11.25, 22.5, 33.75, 45.0];
/// σ of the Khepera cone's angular weighting, degrees.
pub const KHEPERA_CONE_SIGMA_DEG: f64 = 15.0;
/// d₀ of the ray intensity g(d) = 1/(d + d₀)², mm.
pub const KHEPERA_INTENSITY_D0_MM: f64 = 10.0;
/// Farthest distance a Khepera ray is cast, mm (beyond Table I's 70 mm the reading is 0).
pub const KHEPERA_MAX_RANGE_MM: f64 = 120.0;

/// Response curves beyond saturation: Table I says only "1023" at ≤ 20 mm; the
/// underlying (unclamped) values we choose rise on past 1023 so that noise does not
/// pull the mean below 1023 there. Sensor 7 at 20 mm reads 1012.4 ± 14.1 in Table I,
/// i.e. just at the edge: we put it at 1000.
const S2_UNCLAMPED_LOW: [f64; 3] = [2400.0, 1700.0, 1250.0];
const S7_UNCLAMPED_LOW: [f64; 3] = [2000.0, 1400.0, 1000.0];

/// Each Khepera sensor's place between Table I's sensor-2 row (0.0) and sensor-7 row
/// (1.0): "the sensors have different characteristics" (paper §III-A). Index 1 is paper
/// sensor 2 and index 6 is paper sensor 7, so they sit on their own rows.
pub const SENSOR_MIX: [f64; N_SENSORS] = [0.35, 0.0, 0.55, 0.2, 0.05, 0.45, 1.0, 0.85];

/// The reading range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReadingSpec {
    /// Readings are integers 0..=max (Khepera 1023, e-puck 4095).
    pub max: u16,
    /// Mean reading with nothing in range, counts (default 0).
    #[serde(default)]
    pub baseline: f64,
}

/// Each sensor's emission cone, as the simulator's ray model casts it: ray k at angle
/// α_k off the axis carries weight exp(−α_k²/2σ²) and returns ρ·w·cos γ/(d + d₀)².
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConeSpec {
    /// Ray angles off the axis, degrees.
    pub rays_deg: Vec<f64>,
    /// σ of the angular weighting, degrees.
    pub sigma_deg: f64,
    /// d₀ of the intensity fall-off, mm.
    pub d0_mm: f64,
    /// Farthest distance a ray is cast, mm.
    pub max_range_mm: f64,
}

/// One proximity sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Position in the robot frame (x forward, y left), mm.
    pub position_mm: [f64; 2],
    /// Pointing direction, degrees counter-clockwise from forward.
    pub direction_deg: f64,
    /// Mean reading at each of `response_distance_mm` (may exceed `readings.max`
    /// where the sensor saturates), counts.
    pub response: Vec<f64>,
}

/// A robot description (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// Always [`ROBOT_FORMAT`].
    pub format: String,
    /// The robot's name, as logs (`robot`) and models name it: `[a-z0-9_-]`, 1..64.
    pub name: String,
    /// Body radius, mm.
    pub radius_mm: f64,
    /// Nominal wheelbase, mm.
    pub wheelbase_mm: f64,
    /// Wheel travel per encoder count, mm.
    pub mm_per_count: f64,
    /// Local-map radius R, mm: how far round the robot one stop's local map reaches.
    pub local_map_radius_mm: f32,
    /// The distances of every sensor's `response` table, mm, increasing.
    pub response_distance_mm: Vec<f64>,
    /// Reading range and baseline.
    pub readings: ReadingSpec,
    /// The emission cone.
    pub cone: ConeSpec,
    /// The reading noise.
    pub noise: NoiseSpec,
    /// The 8 sensors, in the order of the readings.
    pub sensor: Vec<SensorSpec>,
}

/// The built-in descriptions: name, repository path, text.
pub const BUILTIN_ROBOTS: [(&str, &str, &str); 2] = [
    (
        "khepera",
        "fixtures/robots/khepera.toml",
        include_str!("../../fixtures/robots/khepera.toml"),
    ),
    (
        "epuck",
        "fixtures/robots/epuck.toml",
        include_str!("../../fixtures/robots/epuck.toml"),
    ),
];

impl RobotDescription {
    /// The Khepera I from the crate's constants (paper §II, Table I): what
    /// `builtin:khepera` holds, bit for bit (a test checks the shipped file against it).
    pub fn khepera() -> RobotDescription {
        let mut s2 = TABLE1_S2_MEAN;
        let mut s7 = TABLE1_S7_MEAN;
        s2[..3].copy_from_slice(&S2_UNCLAMPED_LOW);
        s7[..3].copy_from_slice(&S7_UNCLAMPED_LOW);
        let sensor = (0..N_SENSORS)
            .map(|i| {
                let w = SENSOR_MIX[i];
                let a = SENSOR_POSITION_DEG[i].to_radians();
                SensorSpec {
                    position_mm: [ROBOT_RADIUS_MM * a.cos(), ROBOT_RADIUS_MM * a.sin()],
                    direction_deg: SENSOR_DIRECTION_DEG[i],
                    response: (0..TABLE1_DISTANCE_MM.len())
                        .map(|k| (1.0 - w) * s2[k] + w * s7[k])
                        .collect(),
                }
            })
            .collect();
        RobotDescription {
            format: ROBOT_FORMAT.into(),
            name: DEFAULT_ROBOT.into(),
            radius_mm: ROBOT_RADIUS_MM,
            wheelbase_mm: WHEELBASE_MM,
            mm_per_count: MM_PER_COUNT,
            local_map_radius_mm: ISM_RADIUS_MM,
            response_distance_mm: TABLE1_DISTANCE_MM.to_vec(),
            readings: ReadingSpec {
                max: crate::constants::IR_MAX,
                baseline: 0.0,
            },
            cone: ConeSpec {
                rays_deg: KHEPERA_CONE_RAYS_DEG.to_vec(),
                sigma_deg: KHEPERA_CONE_SIGMA_DEG,
                d0_mm: KHEPERA_INTENSITY_D0_MM,
                max_range_mm: KHEPERA_MAX_RANGE_MM,
            },
            noise: NoiseSpec::TableI(IrNoise::default()),
            sensor,
        }
    }

    /// A built-in description by name (`khepera`, `epuck`).
    pub fn builtin(name: &str) -> Result<RobotDescription> {
        let (_, path, text) = BUILTIN_ROBOTS
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| {
                Error::Usage(format!(
                    "no built-in robot {name:?} (built in: {})",
                    BUILTIN_ROBOTS
                        .map(|(n, _, _)| format!("builtin:{n}"))
                        .join(", ")
                ))
            })?;
        RobotDescription::parse(text, Path::new(path))
    }

    /// Whether `name` is a built-in robot's.
    pub fn is_builtin(name: &str) -> bool {
        BUILTIN_ROBOTS.iter().any(|(n, _, _)| *n == name)
    }

    /// `builtin:NAME` or a description file.
    pub fn resolve(spec: &str) -> Result<RobotDescription> {
        match spec.strip_prefix("builtin:") {
            Some(name) => RobotDescription::builtin(name),
            None => RobotDescription::load(Path::new(spec)),
        }
    }

    /// Loads and checks a description file.
    pub fn load(path: &Path) -> Result<RobotDescription> {
        let text = crate::limits::read_text_file(path)?;
        RobotDescription::parse(&text, path)
    }

    /// Parses and checks a description; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<RobotDescription> {
        let d: RobotDescription = toml::from_str(text).map_err(|e| {
            let span = e.span();
            let line = span
                .clone()
                .map_or(1, |s| crate::error::line_of(text, s.start));
            let field = crate::world::file::field_of(e.message(), text, span);
            Error::parse(
                PathBuf::from(path),
                line,
                field,
                e.message().trim().to_string(),
            )
        })?;
        d.check().map_err(|(field, message)| {
            Error::parse(PathBuf::from(path), key_line(text, &field), field, message)
        })?;
        Ok(d)
    }

    /// The description as TOML (what `gridfuse robot show` prints); parses back equal.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a robot description serialises")
    }

    /// Checks every field; the error is `(field, message)`.
    pub fn check(&self) -> std::result::Result<(), (String, String)> {
        let bad = |f: &str, m: String| Err((f.to_string(), m));
        if self.format != ROBOT_FORMAT {
            return bad(
                "format",
                format!("expected {ROBOT_FORMAT:?}, got {:?}", self.format),
            );
        }
        check_name(&self.name).map_err(|m| ("name".to_string(), m))?;
        for (f, v, lo, hi) in [
            ("radius_mm", self.radius_mm, 5.0, 500.0),
            ("wheelbase_mm", self.wheelbase_mm, 5.0, 1000.0),
            ("mm_per_count", self.mm_per_count, 1e-4, 10.0),
            (
                "local_map_radius_mm",
                f64::from(self.local_map_radius_mm),
                5.0,
                1000.0,
            ),
            (
                "readings.baseline",
                self.readings.baseline,
                0.0,
                f64::from(self.readings.max),
            ),
            ("cone.sigma_deg", self.cone.sigma_deg, 0.1, 90.0),
            ("cone.d0_mm", self.cone.d0_mm, 0.01, 1000.0),
            ("cone.max_range_mm", self.cone.max_range_mm, 1.0, 2000.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return bad(f, format!("{v} is outside {lo}..={hi}"));
            }
        }
        if f64::from(self.local_map_radius_mm) <= self.radius_mm {
            return bad(
                "local_map_radius_mm",
                format!(
                    "{} mm must exceed the body radius {} mm",
                    self.local_map_radius_mm, self.radius_mm
                ),
            );
        }
        if self.readings.max == 0 {
            return bad("readings.max", "must be at least 1".into());
        }
        if f64::from(self.readings.max) <= self.readings.baseline {
            return bad("readings.baseline", "must be below readings.max".into());
        }
        if self.cone.rays_deg.is_empty() || self.cone.rays_deg.len() > 64 {
            return bad(
                "cone.rays_deg",
                format!("needs 1..=64 rays, got {}", self.cone.rays_deg.len()),
            );
        }
        if let Some(a) = self
            .cone
            .rays_deg
            .iter()
            .find(|a| !(a.is_finite() && a.abs() < 90.0))
        {
            return bad("cone.rays_deg", format!("ray {a}° must be within ±90°"));
        }
        let ds = &self.response_distance_mm;
        if ds.len() < 2 || ds.len() > 256 {
            return bad(
                "response_distance_mm",
                format!("needs 2..=256 distances, got {}", ds.len()),
            );
        }
        if ds.iter().any(|d| !d.is_finite() || *d < 0.0) || ds.windows(2).any(|w| w[1] <= w[0]) {
            return bad(
                "response_distance_mm",
                "distances must be ≥ 0 and increase".into(),
            );
        }
        if *ds.last().expect("non-empty") > self.cone.max_range_mm {
            return bad(
                "response_distance_mm",
                "the last distance is beyond cone.max_range_mm".into(),
            );
        }
        if self.sensor.len() != N_SENSORS {
            return bad(
                "sensor",
                format!(
                    "needs exactly {N_SENSORS} [[sensor]] tables, got {}",
                    self.sensor.len()
                ),
            );
        }
        for (i, s) in self.sensor.iter().enumerate() {
            let f = |k: &str| format!("sensor[{i}].{k}");
            if s.position_mm
                .iter()
                .any(|v| !v.is_finite() || v.abs() > 1000.0)
            {
                return bad(
                    &f("position_mm"),
                    "coordinates must be finite, within ±1000 mm".into(),
                );
            }
            if !(s.direction_deg.is_finite() && s.direction_deg.abs() <= 360.0) {
                return bad(
                    &f("direction_deg"),
                    format!("{} must be within ±360", s.direction_deg),
                );
            }
            if s.response.len() != ds.len() {
                return bad(
                    &f("response"),
                    format!(
                        "has {} values; response_distance_mm has {}",
                        s.response.len(),
                        ds.len()
                    ),
                );
            }
            if s.response
                .iter()
                .any(|v| !v.is_finite() || *v < 0.0 || *v > 1e6)
            {
                return bad(&f("response"), "values must be finite, in 0..=1e6".into());
            }
            if s.response.windows(2).any(|w| w[1] > w[0]) {
                return bad(
                    &f("response"),
                    "readings must not rise with distance".into(),
                );
            }
            if *s.response.last().expect("non-empty") < self.readings.baseline {
                return bad(
                    &f("response"),
                    "the last value is below readings.baseline".into(),
                );
            }
        }
        match &self.noise {
            NoiseSpec::TableI(n) => {
                for (k, v) in [
                    ("sigma", n.sigma),
                    ("sigma_mid", n.sigma_mid),
                    ("sigma_low", n.sigma_low),
                    ("sigma_sat", n.sigma_sat),
                    ("sigma_floor", n.sigma_floor),
                    ("spike_sigmas", n.spike_sigmas),
                ] {
                    if !(v.is_finite() && (0.0..=1e4).contains(&v)) {
                        return bad(&format!("noise.{k}"), format!("{v} is outside 0..=1e4"));
                    }
                }
                if !(n.sigma_m0.is_finite() && n.sigma_m0 > 0.0) {
                    return bad("noise.sigma_m0", "must be > 0".into());
                }
                if !(0.0..=1.0).contains(&n.spike_prob) {
                    return bad("noise.spike_prob", "must be in 0..=1".into());
                }
            }
            NoiseSpec::Table(t) => {
                if t.sigma.is_empty() || t.sigma.len() > 256 {
                    return bad("noise.sigma", "needs 1..=256 [reading, σ] pairs".into());
                }
                if t.sigma
                    .iter()
                    .any(|p| !(p[0].is_finite() && p[1].is_finite() && p[1] >= 0.0 && p[1] <= 1e4))
                {
                    return bad("noise.sigma", "pairs must be finite, σ in 0..=1e4".into());
                }
                if t.sigma.windows(2).any(|w| w[1][0] <= w[0][0]) {
                    return bad("noise.sigma", "readings must increase".into());
                }
                if !(0.0..=1.0).contains(&t.spike_prob) {
                    return bad("noise.spike_prob", "must be in 0..=1".into());
                }
                if !(t.spike_sigmas.is_finite() && (0.0..=100.0).contains(&t.spike_sigmas)) {
                    return bad("noise.spike_sigmas", "must be in 0..=100".into());
                }
            }
        }
        Ok(())
    }

    /// The drive geometry.
    pub fn kinematics(&self) -> Kinematics {
        Kinematics {
            wheelbase_mm: self.wheelbase_mm,
            mm_per_count: self.mm_per_count,
        }
    }

    /// Where sensor `i` sits and points in the robot frame: `(position mm, unit direction)`.
    pub fn mount(&self, i: usize) -> ([f64; 2], [f64; 2]) {
        let s = &self.sensor[i];
        let d = s.direction_deg.to_radians();
        (s.position_mm, [d.cos(), d.sin()])
    }

    /// Sensor `i`'s pointing direction, radians counter-clockwise from forward.
    pub fn direction_rad(&self, i: usize) -> f64 {
        self.sensor[i].direction_deg.to_radians()
    }

    /// The largest reading as f32.
    pub fn reading_max(&self) -> f32 {
        f32::from(self.readings.max)
    }

    /// Mean (noise-free, unclamped) response of sensor `i` at distance `d_mm` from a
    /// perpendicular wood wall on its axis: the table, interpolated linearly; the first
    /// segment extrapolated below it, and a fall to the baseline over one more step
    /// beyond it.
    pub fn response_curve(&self, i: usize, d_mm: f64) -> f64 {
        let c = &self.sensor[i].response;
        let ds = &self.response_distance_mm;
        let n = ds.len();
        if d_mm <= ds[0] {
            return c[0] + (ds[0] - d_mm) * (c[0] - c[1]) / (ds[1] - ds[0]);
        }
        if d_mm >= ds[n - 1] {
            let b = self.readings.baseline;
            let step = ds[n - 1] - ds[n - 2];
            return (b + (c[n - 1] - b) * (1.0 - (d_mm - ds[n - 1]) / step)).max(b);
        }
        let k = ds.partition_point(|&x| x <= d_mm) - 1;
        let t = (d_mm - ds[k]) / (ds[k + 1] - ds[k]);
        c[k] + t * (c[k + 1] - c[k])
    }

    /// The distance (mm) at which sensor `i`'s mean response equals `s`: bisection
    /// over 0..(last table distance + 2 steps).
    pub fn invert_response(&self, i: usize, s: f64) -> f64 {
        let ds = &self.response_distance_mm;
        let n = ds.len();
        let (mut lo, mut hi) = (0.0f64, ds[n - 1] + 2.0 * (ds[n - 1] - ds[n - 2]));
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.response_curve(i, mid) > s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

impl Default for RobotDescription {
    fn default() -> Self {
        RobotDescription::khepera()
    }
}

/// Checks a robot name: `[a-z0-9_-]`, 1..=64 characters.
pub fn check_name(name: &str) -> std::result::Result<(), String> {
    if name.is_empty()
        || name.len() > 64
        || !name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
    {
        return Err(format!(
            "robot name {name:?} must be 1..=64 of a-z, 0-9, '_' and '-'"
        ));
    }
    Ok(())
}

/// The line of `field`'s key (its last dotted part, or the `[[sensor]]` table for
/// `sensor[i].…`), else 1.
fn key_line(text: &str, field: &str) -> usize {
    if let Some(rest) = field.strip_prefix("sensor[") {
        let i: usize = rest
            .split(']')
            .next()
            .and_then(|n| n.parse().ok())
            .unwrap_or(0);
        let key = field.rsplit('.').next().unwrap_or("");
        let mut seen = 0usize;
        let mut in_sensor = false;
        for (n, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.starts_with("[[sensor]]") {
                in_sensor = seen == i;
                seen += 1;
                if in_sensor && key.is_empty() {
                    return n + 1;
                }
            } else if l.starts_with('[') {
                in_sensor = false;
            } else if in_sensor && l.split('=').next().map(str::trim) == Some(key) {
                return n + 1;
            }
        }
        return 1;
    }
    let key = field.rsplit('.').next().unwrap_or(field);
    text.lines()
        .position(|l| l.trim_start().split('=').next().map(str::trim) == Some(key))
        .map_or(1, |n| n + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_khepera_file_is_the_constants_bit_for_bit() {
        let shipped = RobotDescription::builtin("khepera").unwrap();
        let from_constants = RobotDescription::khepera();
        assert!(
            shipped == from_constants,
            "fixtures/robots/khepera.toml differs from the constants; they give:\n{}",
            from_constants.to_toml()
        );
    }

    #[test]
    fn descriptions_round_trip_through_toml() {
        for (name, _, _) in BUILTIN_ROBOTS {
            let d = RobotDescription::builtin(name).unwrap();
            let again = RobotDescription::parse(&d.to_toml(), Path::new("x.toml")).unwrap();
            assert_eq!(d, again);
        }
    }

    #[test]
    fn the_khepera_curves_are_the_simulators() {
        let k = RobotDescription::khepera();
        // Table I's perpendicular-wall readings on sensor 2 (index 1) at 30 and 50 mm.
        assert_eq!(k.response_curve(1, 30.0), 629.8);
        assert_eq!(k.response_curve(1, 50.0), 103.3);
        assert_eq!(k.response_curve(1, 80.0), 0.0);
        let d = k.invert_response(1, 629.8);
        assert!((d - 30.0).abs() < 1e-9, "{d}");
    }
}
