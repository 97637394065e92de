//! Held-out evaluation of an inverse sensor model: MSE and accuracy at random valid
//! poses of a world it was not trained on.
//!
//! At each of N poses (uniform over the world, kept when the robot's 29 mm body fits;
//! heading uniform) the simulator takes one stop (average of 10 readings) and the
//! network is evaluated, as the mapper evaluates it ([`Network::stop_pre`] +
//! [`Network::eval_cell`]), at points drawn uniformly in the local disc, against the
//! ground truth (1 inside a wall or obstacle, else 0). Reported over all points, over
//! the points the robot's centre can see (the `visible` training targets of `gridfuse train --targets visible`), and
//! over the poses with an obstacle inside the disc. Seeded: `ChaCha8Rng` streams 1
//! (poses), 2 (readings), 3 (points).
//!
//! [`Network::stop_pre`]: crate::ism::Network::stop_pre
//! [`Network::eval_cell`]: crate::ism::Network::eval_cell

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::constants::ROBOT_RADIUS_MM;
use crate::geometry::Pose;
use crate::ism::model_file::Model;
use crate::ism::training_set::{nearest_surface_mm, uniform_in_disc, VISIBLE_DEPTH_MM};
use crate::robot::IrModel;
use crate::world::World;
use crate::{Error, Result};

/// Evaluation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalConfig {
    /// Number of random poses.
    pub poses: usize,
    /// Points per pose, uniform in the disc.
    pub points_per_pose: usize,
    /// Seed of poses, readings and points.
    pub seed: u64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            poses: 1000,
            points_per_pose: 200,
            seed: 1,
        }
    }
}

/// Squared error and accuracy over a set of points.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Scores {
    /// Points counted.
    pub points: usize,
    /// (1/n)·Σ(T − O)².
    pub mse: f64,
    /// Share of points with (O > 0.5) == (T = 1).
    pub accuracy: f64,
    /// Share of occupied targets.
    pub occupied_share: f64,
    /// MSE of always answering the model's prior p0 (a baseline: what a network that
    /// learnt nothing but its prior scores).
    pub prior_mse: f64,
    /// Mean output at occupied points.
    pub mean_output_occupied: f64,
    /// Mean output at free points.
    pub mean_output_free: f64,
    /// Share of occupied points with O > 0.5.
    pub recall_occupied: f64,
}

#[derive(Default)]
struct Acc {
    n: usize,
    se: f64,
    correct: usize,
    occ: usize,
    prior_se: f64,
    out_occ: f64,
    out_free: f64,
    hit_occ: usize,
}

impl Acc {
    fn add(&mut self, t: f32, o: f32, prior: f32) {
        let e = f64::from(t - o);
        self.n += 1;
        self.se += e * e;
        let pe = f64::from(t - prior);
        self.prior_se += pe * pe;
        if (o > 0.5) == (t > 0.5) {
            self.correct += 1;
        }
        if t > 0.5 {
            self.occ += 1;
            self.out_occ += f64::from(o);
            if o > 0.5 {
                self.hit_occ += 1;
            }
        } else {
            self.out_free += f64::from(o);
        }
    }

    fn scores(&self) -> Scores {
        let n = self.n.max(1) as f64;
        let free = self.n - self.occ;
        Scores {
            points: self.n,
            mse: self.se / n,
            accuracy: self.correct as f64 / n,
            occupied_share: self.occ as f64 / n,
            prior_mse: self.prior_se / n,
            mean_output_occupied: self.out_occ / self.occ.max(1) as f64,
            mean_output_free: self.out_free / free.max(1) as f64,
            recall_occupied: self.hit_occ as f64 / self.occ.max(1) as f64,
        }
    }
}

/// The result of [`evaluate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// The world's name.
    pub world: String,
    /// Poses evaluated.
    pub poses: usize,
    /// All sampled points.
    pub all: Scores,
    /// Only the points visible from the robot's centre.
    pub visible: Scores,
    /// All points of the poses with an obstacle surface inside the disc.
    pub near_obstacles: Scores,
    /// Poses with an obstacle surface inside the disc.
    pub near_poses: usize,
}

/// A random pose where the robot's body fits (uniform over the world's extent, then
/// rejected), heading uniform; `None` after `max_tries` misses.
pub fn random_valid_pose<R: Rng + ?Sized>(
    world: &World,
    rng: &mut R,
    max_tries: usize,
) -> Option<Pose> {
    random_valid_pose_for(world, rng, max_tries, ROBOT_RADIUS_MM)
}

/// [`random_valid_pose`] for a body of radius `radius_mm`.
pub fn random_valid_pose_for<R: Rng + ?Sized>(
    world: &World,
    rng: &mut R,
    max_tries: usize,
    radius_mm: f64,
) -> Option<Pose> {
    for _ in 0..max_tries {
        let x = rng.gen_range(0.0..world.size_mm[0]);
        let y = rng.gen_range(0.0..world.size_mm[1]);
        let theta = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        if world.disc_fits(x, y, radius_mm) {
            return Some(Pose::new(x, y, theta));
        }
    }
    None
}

/// Evaluates `model` in `world` (see the module documentation).
pub fn evaluate(model: &Model, world: &World, cfg: &EvalConfig) -> Result<EvalReport> {
    if cfg.poses == 0 || cfg.points_per_pose == 0 {
        return Err(Error::Usage(
            "ism-eval: need at least one pose and one point per pose".into(),
        ));
    }
    let rng_for = |stream: u64| {
        let mut r = ChaCha8Rng::seed_from_u64(cfg.seed);
        r.set_stream(stream);
        r
    };
    let (mut pose_rng, mut read_rng, mut point_rng) = (rng_for(1), rng_for(2), rng_for(3));
    let ir = IrModel::default();
    let net = &model.network;
    let r = f64::from(model.radius_mm);
    let (mut all, mut vis, mut near) = (Acc::default(), Acc::default(), Acc::default());
    let mut near_poses = 0;
    for _ in 0..cfg.poses {
        let pose = random_valid_pose(world, &mut pose_rng, 100_000).ok_or_else(|| {
            Error::Usage(format!(
                "world {:?} has no room for the robot's body",
                world.name
            ))
        })?;
        let (_, sensors) = ir.read_stop(world, pose, &mut read_rng);
        let pre = net.stop_pre(&sensors);
        let is_near = nearest_surface_mm(world, pose.x, pose.y) < r;
        near_poses += usize::from(is_near);
        for _ in 0..cfg.points_per_pose {
            let local = uniform_in_disc(&mut point_rng, r);
            let w = pose.to_world(local);
            let t = if world.in_obstacle(w) { 1.0 } else { 0.0 };
            let o = net.eval_cell(&pre, local[0] as f32, local[1] as f32, model.radius_mm);
            all.add(t, o, model.prior);
            if world.line_of_sight([pose.x, pose.y], w, VISIBLE_DEPTH_MM) {
                vis.add(t, o, model.prior);
            }
            if is_near {
                near.add(t, o, model.prior);
            }
        }
    }
    Ok(EvalReport {
        world: world.name.clone(),
        poses: cfg.poses,
        all: all.scores(),
        visible: vis.scores(),
        near_obstacles: near.scores(),
        near_poses,
    })
}
