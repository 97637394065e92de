//! The stop-and-sense simulation loop (paper §VI's algorithm, steps 1–5 less the mapping).
//!
//! The robot explores in discrete steps (Braitenberg + wandering), fully stopping after
//! each; every `steps_per_stop` steps it stops, takes 10 readings of each sensor, and the
//! stop is recorded with its true pose and the pose its odometry believes. The true
//! motion comes from [`WheelParams`]; a step that would make the body overlap an obstacle
//! is cut at the last free point of its arc (a bump), and only the counts actually turned
//! reach the encoders.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::constants::{MM_PER_COUNT, N_SENSORS, ROBOT_RADIUS_MM, WHEELBASE_MM};
use crate::odometry::{umbmark, Calibration, Odometry, RecalibrationPolicy, UmbmarkConfig};
use crate::robot::braitenberg::{ExploreParams, Explorer};
use crate::robot::wheels::{arc_step, WheelParams};
use crate::robot::{IrModel, Pose};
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
    /// Exploration parameters.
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
            explore: ExploreParams::default(),
            collision_substeps: 8,
        }
    }
}

/// UMBmark in the simulator with the default experiment, seeded from the run's seed.
pub fn umbmark_calibration(wheels: &WheelParams, seed: u64) -> Result<Calibration> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x554d_424d_4152_4b00);
    let report = umbmark(
        wheels,
        &Calibration::nominal(),
        &UmbmarkConfig::default(),
        &mut rng,
    )?;
    Ok(report.calibration)
}

impl SimConfig {
    /// This configuration with its odometry corrected by UMBmark, run first in the
    /// simulator on the same wheels (what `gridfuse simulate` and `map` do by default).
    pub fn with_umbmark(self) -> Result<SimConfig> {
        let calibration = umbmark_calibration(&self.wheels, self.seed)?;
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
    /// Every true pose after every step (for coverage and overlap checks).
    pub path: Vec<Pose>,
}

/// Runs the simulation; returns the log and a summary.
pub fn simulate(world: &World, ir: &IrModel, cfg: &SimConfig) -> (RunLog, SimSummary) {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut explorer = Explorer::new(cfg.explore);
    let mut truth = world.start;
    let mut odo = Odometry::new(cfg.calibration, world.start);
    // Placement errors of the pose corrections draw from their own stream, so the true
    // path does not depend on the odometry configuration.
    let mut place_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut stops = Vec::with_capacity(cfg.stops);
    let mut summary = SimSummary {
        path: vec![truth],
        ..Default::default()
    };
    let (mut err_mm, mut err_deg) = (0.0, 0.0);
    // Recent positions dead-reckoned from the raw encoder counts (nominal wheel model,
    // never corrected), for the explorer's stuck detection: what the robot itself can
    // tell, and independent of the odometry configuration, so that the true path is too.
    let mut raw = world.start;
    let window = cfg.explore.stuck_window_steps.max(1);
    let mut recent: std::collections::VecDeque<Pose> =
        std::collections::VecDeque::with_capacity(window.min(4096) + 1);
    for stop in 0..cfg.stops {
        let mut bumps = 0u32;
        let mut calibrated = false;
        let mut correction = None;
        for _ in 0..cfg.steps_per_stop {
            let reading = ir.read_all(world, truth, &mut rng);
            let (cl, cr) = explorer.step(&reading, &mut rng);
            let (pose, dl, dr, bumped) = move_with_collisions(
                world,
                &cfg.wheels,
                truth,
                cl,
                cr,
                cfg.collision_substeps,
                &mut rng,
            );
            truth = pose;
            summary.path.push(truth);
            odo.step(dl, dr);
            raw = crate::odometry::odometry_step(raw, dl, dr, &Calibration::nominal());
            recent.push_back(raw);
            if bumped {
                bumps += 1;
                explorer.bumped(&mut rng);
                recent.clear();
            } else if recent.len() > window {
                let oldest = recent.pop_front().expect("non-empty");
                if oldest.distance(raw) < cfg.explore.stuck_mm {
                    summary.escapes += 1;
                    explorer.bumped(&mut rng);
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
        "radius_mm": ROBOT_RADIUS_MM,
        "wheelbase_mm": WHEELBASE_MM,
        "mm_per_count": MM_PER_COUNT,
        "sensors": N_SENSORS,
        "ed": cfg.wheels.ed,
        "eb": cfg.wheels.eb,
        "slip": cfg.wheels.slip,
    });
    header.extra.insert("stops".into(), cfg.stops.into());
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
    let (s_l, s_r) = wheels.wheel_travel_mm(cl, cr, rng);
    let b = wheels.wheelbase_mm();
    let n = substeps.max(1);
    let mut last_free = 0usize;
    for k in 1..=n {
        let f = k as f64 / n as f64;
        let p = arc_step(from, s_l * f, s_r * f, b);
        if !world.disc_fits(p.x, p.y, ROBOT_RADIUS_MM) {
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
    if world.disc_fits(p.x, p.y, ROBOT_RADIUS_MM) {
        (p, dl, dr, true)
    } else {
        (from, 0, 0, true)
    }
}

/// Share of the free area's `cell_mm` cells that the robot's body covered at some step:
/// a cell counts as free when its centre is free and reachable from the start (flood
/// fill), and as visited when its centre was under the body. Returns (visited, free).
pub fn coverage(world: &World, path: &[Pose], cell_mm: f64) -> (usize, usize) {
    let raster = crate::world::TruthRaster::of_world(world, cell_mm);
    let (cols, rows) = (raster.cols, raster.rows);
    // Reachable free cells: flood fill over centres from the start cell.
    let free = match raster.cell_of([world.start.x, world.start.y]) {
        Some(start) => crate::fusion::metrics::reachable_free(&raster.cells, cols, rows, start),
        None => vec![false; cols * rows],
    };
    let mut visited = vec![false; cols * rows];
    let rr = ROBOT_RADIUS_MM;
    for p in path {
        let c0 = ((p.x - rr) / cell_mm).floor().max(0.0) as usize;
        let r0 = ((p.y - rr) / cell_mm).floor().max(0.0) as usize;
        let c1 = (((p.x + rr) / cell_mm).ceil() as usize).min(cols.saturating_sub(1));
        let r1 = (((p.y + rr) / cell_mm).ceil() as usize).min(rows.saturating_sub(1));
        for r in r0..=r1 {
            for c in c0..=c1 {
                let x = (c as f64 + 0.5) * cell_mm;
                let y = (r as f64 + 0.5) * cell_mm;
                if (x - p.x).hypot(y - p.y) <= rr {
                    visited[r * cols + c] = true;
                }
            }
        }
    }
    let n_free = free.iter().filter(|&&f| f).count();
    let n_vis = free.iter().zip(&visited).filter(|(&f, &v)| f && v).count();
    (n_vis, n_free)
}
