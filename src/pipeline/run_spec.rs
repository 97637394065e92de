//! A simulated run's description: the world, the stops, the seed, the wheels and the
//! odometry (`gridfuse simulate`'s and `map`'s run options, a batch manifest's
//! simulation job).

use std::path::PathBuf;

use serde_json::{Map, Value};

use crate::odometry::wheels::WheelParams;
use crate::odometry::{Calibration, RecalibrationPolicy};
use crate::robot::simulator::{umbmark_calibration_with, ExplorerKind, SimConfig};
use crate::robot::IrModel;
use crate::robot_description::RobotDescription;
use crate::{Error, Result};

/// `--explorer`: which explorer drives the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ExplorerChoice {
    /// Braitenberg avoidance steered toward places not yet visited (the default).
    #[default]
    Frontier,
    /// The plain Braitenberg wanderer (jitter, wander turns, random escapes); it gets
    /// trapped in some worlds.
    Braitenberg,
}

/// Options shared by `simulate` and `map`: the world, the run and the odometry.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct RunSpec {
    /// World file (TOML), or builtin:NAME (four_boxes, training, passage);
    /// default: the built-in four_boxes.
    #[cfg_attr(feature = "cli", arg(long))]
    pub world: Option<PathBuf>,
    /// Stops (local maps) to record.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = crate::constants::DEFAULT_STOPS))]
    pub stops: usize,
    /// Seed of every random choice in the run.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 1))]
    pub seed: u64,
    /// Motion steps between stops.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 10))]
    pub steps_per_stop: usize,
    /// True wheel-diameter ratio E_d = D_R/D_L.
    #[cfg_attr(feature = "cli", arg(long))]
    pub ed: Option<f64>,
    /// True wheelbase ratio E_b = b_actual/b_nominal.
    #[cfg_attr(feature = "cli", arg(long))]
    pub eb: Option<f64>,
    /// Per-step relative slip σ of each wheel (0.02 = 2 %).
    #[cfg_attr(feature = "cli", arg(long))]
    pub slip: Option<f64>,
    /// Odometry calibration from `gridfuse umbmark --out` (default: run UMBmark first).
    #[cfg_attr(feature = "cli", arg(long, conflicts_with_all = ["umbmark", "nominal_odometry"]))]
    pub calibration: Option<PathBuf>,
    /// Run UMBmark in the simulator first and correct the odometry with it (the default).
    #[cfg_attr(feature = "cli", arg(long))]
    pub umbmark: bool,
    /// Use the nominal wheel model, no UMBmark correction.
    #[cfg_attr(feature = "cli", arg(long, conflicts_with = "umbmark"))]
    pub nominal_odometry: bool,
    /// Periodic pose correction threshold, mm of weighted travel (0 = never).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = crate::odometry::DEFAULT_RECALIBRATE_MM))]
    pub recalibrate_mm: f64,
    /// The explorer: frontier (steers by its odometric pose toward unvisited places)
    /// or braitenberg (the plain wanderer).
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value_t = ExplorerChoice::Frontier))]
    pub explorer: ExplorerChoice,
    /// The simulated robot: builtin:khepera (the default), builtin:epuck, or a robot
    /// description file (docs/robots.md).
    #[cfg_attr(feature = "cli", arg(long, value_name = "ROBOT"))]
    pub robot: Option<String>,
}

/// The keys of a simulation job, as a manifest writes them (the flags with `_`).
pub const RUN_KEYS: [&str; 13] = [
    "world",
    "stops",
    "seed",
    "steps_per_stop",
    "ed",
    "eb",
    "slip",
    "calibration",
    "umbmark",
    "nominal_odometry",
    "recalibrate_mm",
    "explorer",
    "robot",
];

impl Default for RunSpec {
    fn default() -> Self {
        RunSpec {
            world: None,
            stops: crate::constants::DEFAULT_STOPS,
            seed: 1,
            steps_per_stop: 10,
            ed: None,
            eb: None,
            slip: None,
            calibration: None,
            umbmark: false,
            nominal_odometry: false,
            recalibrate_mm: crate::odometry::DEFAULT_RECALIBRATE_MM,
            explorer: ExplorerChoice::Frontier,
            robot: None,
        }
    }
}

impl std::str::FromStr for ExplorerChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "frontier" => Ok(ExplorerChoice::Frontier),
            "braitenberg" => Ok(ExplorerChoice::Braitenberg),
            o => Err(format!("unknown explorer {o:?} (frontier, braitenberg)")),
        }
    }
}

impl RunSpec {
    /// Reads a simulation job's keys ([`RUN_KEYS`]) from a JSON object, skipping the
    /// `skip` keys (the caller's). Paths (`world`, `calibration`) go through `path`.
    /// An error names the key: `(key, message)`.
    pub fn from_json(
        obj: &Map<String, Value>,
        skip: &[&str],
        path: &dyn Fn(&str) -> PathBuf,
    ) -> std::result::Result<RunSpec, (String, String)> {
        let mut r = RunSpec::default();
        for (k, v) in obj {
            if skip.contains(&k.as_str()) {
                continue;
            }
            let bad = |m: String| (k.clone(), m);
            let text = || -> std::result::Result<String, (String, String)> {
                match v {
                    Value::String(s) => Ok(s.clone()),
                    Value::Number(n) => Ok(n.to_string()),
                    o => Err(bad(format!("expected a string or a number, got {o}"))),
                }
            };
            let flag = || -> std::result::Result<bool, (String, String)> {
                v.as_bool()
                    .ok_or_else(|| bad(format!("expected true or false, got {v}")))
            };
            let num = |t: String| crate::limits::parse_finite_f64(&t).map_err(bad);
            let count = |t: String| -> std::result::Result<u64, (String, String)> {
                t.trim()
                    .parse::<u64>()
                    .map_err(|_| bad(format!("expected a whole number >= 0, got {t:?}")))
            };
            match k.as_str() {
                "world" => r.world = Some(path(&text()?)),
                "calibration" => r.calibration = Some(path(&text()?)),
                "stops" => r.stops = count(text()?)? as usize,
                "seed" => r.seed = count(text()?)?,
                "steps_per_stop" => r.steps_per_stop = count(text()?)? as usize,
                "ed" => r.ed = Some(num(text()?)?),
                "eb" => r.eb = Some(num(text()?)?),
                "slip" => r.slip = Some(num(text()?)?),
                "recalibrate_mm" => r.recalibrate_mm = num(text()?)?,
                "umbmark" => r.umbmark = flag()?,
                "nominal_odometry" => r.nominal_odometry = flag()?,
                "explorer" => r.explorer = text()?.parse().map_err(bad)?,
                "robot" => {
                    let t = text()?;
                    r.robot = Some(if t.starts_with("builtin:") {
                        t
                    } else {
                        path(&t).display().to_string()
                    })
                }
                _ => {
                    let mut known: Vec<&str> = skip.to_vec();
                    known.extend(RUN_KEYS);
                    return Err(bad(format!(
                        "unknown job key (known: {})",
                        known.join(", ")
                    )));
                }
            }
        }
        let conflict = |a: &str, b: &str| (a.to_string(), format!("{a} does not go with {b}"));
        if r.calibration.is_some() && r.umbmark {
            return Err(conflict("calibration", "umbmark"));
        }
        if r.calibration.is_some() && r.nominal_odometry {
            return Err(conflict("calibration", "nominal_odometry"));
        }
        if r.umbmark && r.nominal_odometry {
            return Err(conflict("nominal_odometry", "umbmark"));
        }
        Ok(r)
    }

    /// The true wheels from the options (defaults where not given).
    pub fn wheels(&self) -> Result<WheelParams> {
        let d = WheelParams::default();
        let w = WheelParams {
            ed: self.ed.unwrap_or(d.ed),
            eb: self.eb.unwrap_or(d.eb),
            slip: self.slip.unwrap_or(d.slip),
        };
        w.validate()?;
        Ok(w)
    }

    /// The odometry calibration: from a file, nominal, or by running UMBmark (default).
    pub fn calibration(&self, wheels: &WheelParams) -> Result<Calibration> {
        if let Some(p) = &self.calibration {
            return Calibration::load(p);
        }
        if self.nominal_odometry {
            return Ok(Calibration::nominal());
        }
        let robot = self.robot()?;
        umbmark_calibration_with(&robot.kinematics(), wheels, self.seed)
    }

    /// The robot description (`robot`; default: the Khepera).
    pub fn robot(&self) -> Result<RobotDescription> {
        match &self.robot {
            None => Ok(RobotDescription::khepera()),
            Some(r) => RobotDescription::resolve(r),
        }
    }

    /// The simulator's IR model of the robot.
    pub fn ir_model(&self) -> Result<IrModel> {
        Ok(IrModel::for_robot(&self.robot()?))
    }

    /// Checks the values without running anything (what [`RunSpec::config`] checks
    /// before UMBmark and the calibration file).
    pub fn check(&self) -> Result<()> {
        if !(self.recalibrate_mm.is_finite() && self.recalibrate_mm >= 0.0) {
            return Err(Error::Usage(format!(
                "--recalibrate-mm must be >= 0, got {}",
                self.recalibrate_mm
            )));
        }
        if self.steps_per_stop == 0 {
            return Err(Error::Usage("--steps-per-stop must be at least 1".into()));
        }
        crate::limits::check_run(self.stops, self.steps_per_stop)?;
        self.wheels().map(|_| ())
    }

    /// The simulation configuration.
    pub fn config(&self) -> Result<SimConfig> {
        self.check()?;
        let wheels = self.wheels()?;
        let calibration = self.calibration(&wheels)?;
        Ok(SimConfig {
            stops: self.stops,
            steps_per_stop: self.steps_per_stop,
            seed: self.seed,
            wheels,
            calibration,
            recalibration: (self.recalibrate_mm > 0.0)
                .then(|| RecalibrationPolicy::with_threshold_mm(self.recalibrate_mm)),
            explorer: match self.explorer {
                ExplorerChoice::Frontier => ExplorerKind::Frontier,
                ExplorerChoice::Braitenberg => ExplorerKind::Braitenberg,
            },
            ..SimConfig::default()
        })
    }
}
