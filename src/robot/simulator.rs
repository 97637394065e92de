//! The stop-and-sense simulation loop (paper §VI's algorithm, steps 1–5 less the mapping).
//!
//! The robot explores in discrete steps, fully stopping after each; every
//! `steps_per_stop` steps it stops, takes 10 readings of each sensor, and the stop is
//! recorded with its true pose and the pose its odometry believes. The true motion comes
//! from [`WheelParams`]; a step that would make the body overlap an obstacle is cut at
//! the last free point of its arc (a bump), and only the counts actually turned reach the
//! encoders.
//!
//! The explorer ([`ExplorerKind`]) is by default the frontier explorer
//! ([`crate::robot::frontier`]): Braitenberg avoidance steered toward places its memory
//! has not seen, in the frame of the robot's own odometric estimate. A real robot
//! navigates by what it believes, so the true path depends on the odometry configuration
//! (calibration, periodic correction); [`replay_odometry`] compares odometry variants on
//! one true path. The paper-style Braitenberg wanderer ([`ExplorerKind::Braitenberg`])
//! does not read the estimate.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::constants::{N_SENSORS, ROBOT_RADIUS_MM};
use crate::geometry::Pose;
use crate::odometry::wheels::{arc_step, WheelParams};
use crate::odometry::{
    umbmark, Calibration, Kinematics, Odometry, RecalibrationPolicy, UmbmarkConfig,
};
use crate::robot::braitenberg::{ExploreParams, Explorer};
use crate::robot::frontier::{FrontierExplorer, FrontierParams};
use crate::robot::khepera_view::KheperaView;
use crate::robot::IrModel;
use crate::robot_description::{RobotDescription, DEFAULT_ROBOT};
use crate::runlog::{LogHeader, LogStop, RunLog};
use crate::world::World;
use crate::Result;

/// Everything that shapes a simulated run.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Stops to record (paper §VI: 1000).
    pub stops: usize,
    /// Motion steps between stops.
    pub steps_per_stop: usize,
    /// Seed of every random choice in the run.
    pub seed: u64,
    /// The true wheels.
    pub wheels: WheelParams,
    /// The odometry's calibration (identity = nominal wheel model).
    pub calibration: Calibration,
    /// Periodic pose correction (paper §VI); `None` = never.
    pub recalibration: Option<RecalibrationPolicy>,
    /// Which explorer drives (default: the frontier explorer).
    pub explorer: ExplorerKind,
    /// The frontier explorer's parameters.
    pub frontier: FrontierParams,
    /// The Braitenberg wanderer's parameters, and the stuck detection both explorers
    /// share ([`ExploreParams::stuck_window_steps`], [`ExploreParams::stuck_mm`]).
    pub explore: ExploreParams,
    /// Collision checks per step along the arc.
    pub collision_substeps: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            stops: crate::constants::DEFAULT_STOPS,
            steps_per_stop: 10,
            seed: 1,
            wheels: WheelParams::default(),
            calibration: Calibration::nominal(),
            recalibration: Some(RecalibrationPolicy::default()),
            explorer: ExplorerKind::default(),
            frontier: FrontierParams::default(),
            explore: ExploreParams::default(),
            collision_substeps: 8,
        }
    }
}

/// The explorer that drives a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExplorerKind {
    /// Braitenberg avoidance steered by a visit memory toward new places (the default;
    /// [`crate::robot::frontier`]; `SimConfig::frontier` holds its parameters).
    #[default]
    Frontier,
    /// The Braitenberg wanderer with jitter, wander turns and random escapes
    /// ([`crate::robot::braitenberg`]; `SimConfig::explore` holds its parameters). It
    /// gets trapped in some worlds (a gap between a small obstacle and a wall, a narrow
    /// pinch); kept for comparison (`--explorer braitenberg`).
    Braitenberg,
}

/// The explorer of one run.
enum Driver {
    Braitenberg(Explorer),
    Frontier(Box<FrontierExplorer>),
}

impl Driver {
    fn new(cfg: &SimConfig) -> Driver {
        match cfg.explorer {
            ExplorerKind::Braitenberg => Driver::Braitenberg(Explorer::new(cfg.explore)),
            ExplorerKind::Frontier => {
                Driver::Frontier(Box::new(FrontierExplorer::new(cfg.frontier)))
            }
        }
    }

    /// Wheel counts for a reading; another robot's readings and counts go through its
    /// Khepera view ([`KheperaView`]).
    fn step(
        &mut self,
        reading: &[u16; N_SENSORS],
        est: Pose,
        view: Option<&KheperaView>,
        rng: &mut ChaCha8Rng,
    ) -> (i32, i32) {
        let seen = view.map(|v| v.readings(reading));
        let reading = seen.as_ref().unwrap_or(reading);
        let counts = match self {
            Driver::Braitenberg(e) => e.step(reading, rng),
            Driver::Frontier(e) => e.step(reading, est, rng),
        };
        view.map_or(counts, |v| v.counts(counts))
    }

    fn bumped(&mut self, rng: &mut ChaCha8Rng) {
        match self {
            Driver::Braitenberg(e) => e.bumped(rng),
            Driver::Frontier(e) => e.bumped(rng),
        }
    }

    fn stuck(&mut self, rng: &mut ChaCha8Rng) {
        match self {
            Driver::Braitenberg(e) => e.bumped(rng),
            Driver::Frontier(e) => e.stuck(rng),
        }
    }
}

/// UMBmark in the simulator with the default experiment, seeded from the run's seed.
pub fn umbmark_calibration(wheels: &WheelParams, seed: u64) -> Result<Calibration> {
    umbmark_calibration_with(&Kinematics::KHEPERA, wheels, seed)
}

/// [`umbmark_calibration`] for a robot with drive geometry `kin`.
pub fn umbmark_calibration_with(
    kin: &Kinematics,
    wheels: &WheelParams,
    seed: u64,
) -> Result<Calibration> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x554d_424d_4152_4b00);
    let cfg = UmbmarkConfig {
        kinematics: *kin,
        ..UmbmarkConfig::default()
    };
    let report = umbmark(wheels, &Calibration::nominal(), &cfg, &mut rng)?;
    Ok(report.calibration)
}

impl SimConfig {
    /// This configuration with its odometry corrected by UMBmark, run first in the
    /// simulator on the same wheels (what `gridfuse simulate` and `map` do by default).
    pub fn with_umbmark(self) -> Result<SimConfig> {
        self.with_umbmark_for(&RobotDescription::khepera())
    }

    /// [`SimConfig::with_umbmark`] for a described robot (its drive geometry).
    pub fn with_umbmark_for(self, robot: &RobotDescription) -> Result<SimConfig> {
        let calibration = umbmark_calibration_with(&robot.kinematics(), &self.wheels, self.seed)?;
        Ok(SimConfig {
            calibration,
            ..self
        })
    }
}

/// What a run did, besides its log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimSummary {
    /// Stops made.
    pub stops: usize,
    /// Steps cut short because the body would have entered an obstacle.
    pub bumps: usize,
    /// Pose corrections (paper §VI).
    pub calibrations: usize,
    /// Escape manoeuvres started because the robot was stuck (not after bumps).
    pub escapes: usize,
    /// Mean position error of the odometric pose at the stops, mm.
    pub mean_pose_error_mm: f64,
    /// Mean heading error of the odometric pose at the stops, degrees.
    pub mean_heading_error_deg: f64,
    /// Every true pose after every step, the start first (for overlap checks).
    pub path: Vec<Pose>,
    /// The encoder counts `(left, right)` actually turned at every step (`path[k + 1]`
    /// is the pose after `counts[k]`), for [`replay_odometry`].
    pub counts: Vec<(i32, i32)>,
    /// The steps per stop of the run.
    pub steps_per_stop: usize,
}

/// Runs the simulation; returns the log and a summary.
pub fn simulate(world: &World, ir: &IrModel, cfg: &SimConfig) -> (RunLog, SimSummary) {
    simulate_with_progress(world, ir, cfg, &crate::progress::NoProgress)
}

/// [`simulate`], reporting the stops recorded so far to `progress` (the same run).
pub fn simulate_with_progress(
    world: &World,
    ir: &IrModel,
    cfg: &SimConfig,
    progress: &dyn crate::progress::Progress,
) -> (RunLog, SimSummary) {
    let robot = ir.robot();
    let kin = robot.kinematics();
    let view = KheperaView::for_robot(robot);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut explorer = Driver::new(cfg);
    let mut truth = world.start;
    let mut odo = Odometry::with_kinematics(cfg.calibration, world.start, kin);
    // Placement errors of the pose corrections draw from their own stream (the one
    // `replay_odometry` draws from).
    let mut place_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ PLACEMENT_STREAM);
    let mut stops = Vec::with_capacity(cfg.stops);
    let mut summary = SimSummary {
        path: vec![truth],
        steps_per_stop: cfg.steps_per_stop,
        ..Default::default()
    };
    let (mut err_mm, mut err_deg) = (0.0, 0.0);
    // Recent positions dead-reckoned from the raw encoder counts (nominal wheel model,
    // never corrected), for the explorer's stuck detection: what the robot itself can
    // tell over a short window, unaffected by pose corrections.
    let mut raw = world.start;
    let window = cfg.explore.stuck_window_steps.max(1);
    let mut recent: std::collections::VecDeque<Pose> =
        std::collections::VecDeque::with_capacity(window.min(4096) + 1);
    for stop in 0..cfg.stops {
        if stop % 64 == 0 {
            progress.set_position(stop as u64);
        }
        let mut bumps = 0u32;
        let mut calibrated = false;
        let mut correction = None;
        for _ in 0..cfg.steps_per_stop {
            let reading = ir.read_all(world, truth, &mut rng);
            let (cl, cr) = explorer.step(&reading, odo.pose, view.as_ref(), &mut rng);
            let (pose, dl, dr, bumped) = move_with_collisions_for(
                world,
                robot.radius_mm,
                &kin,
                &cfg.wheels,
                truth,
                cl,
                cr,
                cfg.collision_substeps,
                &mut rng,
            );
            truth = pose;
            summary.path.push(truth);
            summary.counts.push((dl, dr));
            odo.step(dl, dr);
            raw = crate::odometry::odometry_step_with(raw, dl, dr, &Calibration::nominal(), &kin);
            recent.push_back(raw);
            if bumped {
                bumps += 1;
                explorer.bumped(&mut rng);
                recent.clear();
            } else if recent.len() > window {
                let oldest = recent.pop_front().expect("non-empty");
                if oldest.distance(raw) < cfg.explore.stuck_mm {
                    summary.escapes += 1;
                    explorer.stuck(&mut rng);
                    recent.clear();
                }
            }
            if let Some(policy) = &cfg.recalibration {
                if let Some(c) = policy.check(&mut odo, truth, &mut place_rng) {
                    calibrated = true;
                    correction = Some(c.delta_file());
                    summary.calibrations += 1;
                }
            }
        }
        let (readings, sensors) = ir.read_stop(world, truth, &mut rng);
        let est = odo.pose;
        err_mm += est.distance(truth);
        err_deg += est.heading_error(truth).to_degrees();
        summary.bumps += bumps as usize;
        stops.push(LogStop {
            stop,
            odom_pose: est,
            true_pose: Some(truth),
            refined_pose: None,
            readings,
            sensors,
            calibrated,
            correction,
            bumps,
        });
    }
    summary.stops = stops.len();
    if !stops.is_empty() {
        summary.mean_pose_error_mm = err_mm / stops.len() as f64;
        summary.mean_heading_error_deg = err_deg / stops.len() as f64;
    }
    let mut header = LogHeader::new();
    header.world = Some(world.name.clone());
    header.world_path = world.path.as_ref().map(|p| p.display().to_string());
    header.seed = Some(cfg.seed);
    header.robot = json!({
        "radius_mm": robot.radius_mm,
        "wheelbase_mm": robot.wheelbase_mm,
        "mm_per_count": robot.mm_per_count,
        "sensors": N_SENSORS,
        "ed": cfg.wheels.ed,
        "eb": cfg.wheels.eb,
        "slip": cfg.wheels.slip,
    });
    // A Khepera log stays as it always was; any other robot is named.
    if robot.name != DEFAULT_ROBOT {
        header.robot["name"] = robot.name.clone().into();
        if !RobotDescription::is_builtin(&robot.name) {
            header.robot["description"] = robot.name.clone().into();
        }
    }
    header.extra.insert("stops".into(), cfg.stops.into());
    header.extra.insert(
        "explorer".into(),
        match cfg.explorer {
            ExplorerKind::Frontier => "frontier",
            ExplorerKind::Braitenberg => "braitenberg",
        }
        .into(),
    );
    header
        .extra
        .insert("steps_per_stop".into(), cfg.steps_per_stop.into());
    header.extra.insert(
        "calibration".into(),
        json!({"ed": cfg.calibration.ed, "eb": cfg.calibration.eb}),
    );
    header.extra.insert(
        "recalibration".into(),
        serde_json::to_value(cfg.recalibration).unwrap_or_default(),
    );
    (RunLog { header, stops }, summary)
}

/// One step of counts (cl, cr) from the true pose, cut at the last free point of its
/// arc if the body would overlap an obstacle. Returns the new pose, the counts the
/// wheels actually turned, and whether the step bumped.
pub fn move_with_collisions<R: rand::Rng + ?Sized>(
    world: &World,
    wheels: &WheelParams,
    from: Pose,
    cl: i32,
    cr: i32,
    substeps: usize,
    rng: &mut R,
) -> (Pose, i32, i32, bool) {
    move_with_collisions_for(
        world,
        ROBOT_RADIUS_MM,
        &Kinematics::KHEPERA,
        wheels,
        from,
        cl,
        cr,
        substeps,
        rng,
    )
}

/// [`move_with_collisions`] for a robot of body radius `radius_mm` and drive geometry
/// `kin`.
#[allow(clippy::too_many_arguments)]
pub fn move_with_collisions_for<R: rand::Rng + ?Sized>(
    world: &World,
    radius_mm: f64,
    kin: &Kinematics,
    wheels: &WheelParams,
    from: Pose,
    cl: i32,
    cr: i32,
    substeps: usize,
    rng: &mut R,
) -> (Pose, i32, i32, bool) {
    let (s_l, s_r) = wheels.wheel_travel_mm_with(kin, cl, cr, rng);
    let b = wheels.wheelbase_mm_with(kin);
    let n = substeps.max(1);
    let mut last_free = 0usize;
    for k in 1..=n {
        let f = k as f64 / n as f64;
        let p = arc_step(from, s_l * f, s_r * f, b);
        if !world.disc_fits(p.x, p.y, radius_mm) {
            break;
        }
        last_free = k;
    }
    if last_free == n {
        return (arc_step(from, s_l, s_r, b), cl, cr, false);
    }
    let f = last_free as f64 / n as f64;
    let dl = (cl as f64 * f).round() as i32;
    let dr = (cr as f64 * f).round() as i32;
    // The wheels turned exactly (dl, dr) counts: the pose follows those, with the
    // same slip as the whole step had.
    let scale_l = if cl != 0 { dl as f64 / cl as f64 } else { 0.0 };
    let scale_r = if cr != 0 { dr as f64 / cr as f64 } else { 0.0 };
    let p = arc_step(from, s_l * scale_l, s_r * scale_r, b);
    if world.disc_fits(p.x, p.y, radius_mm) {
        (p, dl, dr, true)
    } else {
        (from, 0, 0, true)
    }
}

/// Seed offset of the pose corrections' placement errors.
const PLACEMENT_STREAM: u64 = 0x9e37_79b9_7f4a_7c15;

/// The mean pose error (mm, degrees) at the stops of a finished run's true path had its
/// odometry been `calibration` with `recalibration`: the run's encoder counts replayed
/// through that odometry, the corrections drawing their placement errors from the run
/// seed's stream as [`simulate`] does. With the run's own configuration this gives the
/// run's own figures; with others, a comparison on the same path (the path itself was
/// steered by the run's odometry).
pub fn replay_odometry(
    start: Pose,
    summary: &SimSummary,
    calibration: Calibration,
    recalibration: Option<RecalibrationPolicy>,
    seed: u64,
) -> (f64, f64) {
    replay_odometry_with(
        &Kinematics::KHEPERA,
        start,
        summary,
        calibration,
        recalibration,
        seed,
    )
}

/// [`replay_odometry`] for a robot with drive geometry `kin`.
pub fn replay_odometry_with(
    kin: &Kinematics,
    start: Pose,
    summary: &SimSummary,
    calibration: Calibration,
    recalibration: Option<RecalibrationPolicy>,
    seed: u64,
) -> (f64, f64) {
    let mut odo = Odometry::with_kinematics(calibration, start, *kin);
    let mut place_rng = ChaCha8Rng::seed_from_u64(seed ^ PLACEMENT_STREAM);
    let per_stop = summary.steps_per_stop.max(1);
    let (mut err_mm, mut err_deg, mut n) = (0.0, 0.0, 0usize);
    for (k, &(dl, dr)) in summary.counts.iter().enumerate() {
        let truth = summary.path[k + 1];
        odo.step(dl, dr);
        if let Some(policy) = &recalibration {
            policy.check(&mut odo, truth, &mut place_rng);
        }
        if (k + 1) % per_stop == 0 {
            err_mm += odo.pose.distance(truth);
            err_deg += odo.pose.heading_error(truth).to_degrees();
            n += 1;
        }
    }
    if n == 0 {
        (0.0, 0.0)
    } else {
        (err_mm / n as f64, err_deg / n as f64)
    }
}
