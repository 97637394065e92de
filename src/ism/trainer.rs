//! Online (per-sample) training of the 12-10-1 network by backpropagation (paper §V).
//!
//! - Loss per sample: L = ½·(O − T)², so ∂L/∂O = O − T (the ½ is absorbed in the
//!   learning rate); the reported measure is the paper's block MSE (7),
//!   (1/D)·Σ(T_i − O_i)² over D samples drawn at random from the training set, taken
//!   every D training steps with the weights of that moment (not trained on at that step).
//! - Plain stochastic gradient descent, one sample at a time, in epochs over a seeded
//!   shuffle of the training set. Learning rate η(t) = η0 / (1 + t/τ) after t samples
//!   (we choose it: large early steps, then annealing so the block MSE settles).
//! - Stops at the first block MSE ≤ the target (paper: 0.03) once `min_samples` have been
//!   trained, or after `max_samples`. The minimum is our addition: a network that outputs
//!   its prior p0 everywhere scores MSE p0·(1 − p0), which is below 0.03 for the `visible`
//!   targets (p0 ≈ 0.026), so the paper's rule alone would stop at the first block with a
//!   network that has learnt nothing.
//! - Initial weights uniform in ±init_scale/√fan_in; b2 starts at logit(p0) so the
//!   network starts at its prior.
//! - Deterministic: single-threaded, fixed order, all randomness from one seed
//!   (`ChaCha8Rng`, stream 3 initial weights, 4 epoch order, 5 block draws).

use crate::progress::Progress;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::constants::{ISM_HIDDEN, ISM_INPUTS, TARGET_MSE};
use crate::ism::network::Network;
use crate::ism::training_set::TrainingSet;

/// Training settings (defaults: [`TrainConfig::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig {
    /// Seed of the initial weights, the epoch order and the block draws.
    pub seed: u64,
    /// Stop at the first block MSE at or below this (paper §V: 0.03).
    pub target_mse: f64,
    /// Do not stop at the target before this many training samples.
    pub min_samples: u64,
    /// Stop after this many training samples at the latest.
    pub max_samples: u64,
    /// D: samples per block (an MSE is measured every D training samples, over D
    /// samples drawn at random).
    pub block: usize,
    /// η0, the initial learning rate.
    pub lr0: f64,
    /// τ of η(t) = η0/(1 + t/τ), samples.
    pub lr_tau: f64,
    /// Initial weights are uniform in ±init_scale/√fan_in.
    pub init_scale: f64,
}

/// Default D (samples per block).
pub const DEFAULT_BLOCK: usize = 2000;
/// Default cap on training samples.
pub const DEFAULT_MAX_SAMPLES: u64 = 10_000_000;
/// Default minimum of training samples before the target may stop training.
pub const DEFAULT_MIN_SAMPLES: u64 = 3_000_000;

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 1,
            target_mse: TARGET_MSE,
            min_samples: DEFAULT_MIN_SAMPLES,
            max_samples: DEFAULT_MAX_SAMPLES,
            block: DEFAULT_BLOCK,
            lr0: 0.5,
            lr_tau: 2_000_000.0,
            init_scale: 1.0,
        }
    }
}

impl TrainConfig {
    /// η(t) after `t` samples.
    pub fn learning_rate(&self, t: u64) -> f32 {
        (self.lr0 / (1.0 + t as f64 / self.lr_tau)) as f32
    }
}

/// One point of the training curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Training samples seen so far.
    pub samples: u64,
    /// Block MSE (paper (7)) at that moment.
    pub block_mse: f64,
    /// The learning rate in use.
    pub learning_rate: f32,
}

/// What training produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    /// The trained network.
    pub network: Network,
    /// The block MSE every D samples.
    pub curve: Vec<CurvePoint>,
    /// Training samples used.
    pub samples_trained: u64,
    /// Did a block reach the target?
    pub reached_target: bool,
    /// The last block MSE.
    pub final_block_mse: f64,
    /// MSE over the whole training set with the final weights.
    pub set_mse: f64,
}

/// The gradient of L = ½(O − T)² with respect to every weight.
#[derive(Debug, Clone, PartialEq)]
pub struct Gradient {
    /// ∂L/∂`w1[j][k]`.
    pub w1: [[f32; ISM_INPUTS]; ISM_HIDDEN],
    /// ∂L/∂`b1[j]`.
    pub b1: [f32; ISM_HIDDEN],
    /// ∂L/∂`w2[j]`.
    pub w2: [f32; ISM_HIDDEN],
    /// ∂L/∂b2.
    pub b2: f32,
}

/// Backpropagation for one sample: returns the network's output O and the gradient of
/// ½(O − target)². Uses [`Network::forward`], so it trains exactly what is evaluated.
pub fn backprop(net: &Network, f: &[f32; ISM_INPUTS], target: f32) -> (f32, Gradient) {
    let (h, o) = net.forward(f);
    let delta_o = (o - target) * o * (1.0 - o);
    let mut g = Gradient {
        w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
        b1: [0.0; ISM_HIDDEN],
        w2: [0.0; ISM_HIDDEN],
        b2: delta_o,
    };
    for j in 0..ISM_HIDDEN {
        g.w2[j] = delta_o * h[j];
        let delta_h = delta_o * net.w2[j] * h[j] * (1.0 - h[j]);
        g.b1[j] = delta_h;
        for k in 0..ISM_INPUTS {
            g.w1[j][k] = delta_h * f[k];
        }
    }
    (o, g)
}

/// w ← w − lr·∂L/∂w.
pub fn apply_gradient(net: &mut Network, g: &Gradient, lr: f32) {
    for j in 0..ISM_HIDDEN {
        for k in 0..ISM_INPUTS {
            net.w1[j][k] -= lr * g.w1[j][k];
        }
        net.b1[j] -= lr * g.b1[j];
        net.w2[j] -= lr * g.w2[j];
    }
    net.b2 -= lr * g.b2;
}

/// Seeded initial weights: uniform in ±scale/√fan_in, b1 = 0, b2 = logit(prior).
pub fn initial_network<R: Rng + ?Sized>(rng: &mut R, scale: f64, prior: f64) -> Network {
    initial_network_for(rng, scale, prior, f32::from(crate::constants::IR_MAX))
}

/// [`initial_network`] for a robot whose largest reading is `reading_max`.
pub fn initial_network_for<R: Rng + ?Sized>(
    rng: &mut R,
    scale: f64,
    prior: f64,
    reading_max: f32,
) -> Network {
    let a1 = (scale / (ISM_INPUTS as f64).sqrt()) as f32;
    let a2 = (scale / (ISM_HIDDEN as f64).sqrt()) as f32;
    let mut w1 = [[0.0f32; ISM_INPUTS]; ISM_HIDDEN];
    for row in w1.iter_mut() {
        for w in row.iter_mut() {
            *w = rng.gen_range(-a1..a1);
        }
    }
    let mut w2 = [0.0f32; ISM_HIDDEN];
    for w in w2.iter_mut() {
        *w = rng.gen_range(-a2..a2);
    }
    let p = prior.clamp(1e-3, 1.0 - 1e-3);
    Network {
        w1,
        b1: [0.0; ISM_HIDDEN],
        w2,
        b2: (p / (1.0 - p)).ln() as f32,
        reading_max,
    }
}

/// MSE (1/n)·Σ(T − O)² of `net` over the samples at `indices`.
pub fn mse_of(net: &Network, set: &TrainingSet, indices: impl Iterator<Item = usize>) -> f64 {
    let mut sum = 0.0f64;
    let mut n = 0usize;
    for i in indices {
        let s = &set.samples[i];
        let o = net.forward(&s.features).1;
        let e = f64::from(s.target - o);
        sum += e * e;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Trains a network on `set` online. `progress` (length = `max_samples`) is advanced
/// every block and shows the last block MSE; pass [`crate::progress::NoProgress`] for none.
///
/// # Panics
/// If the set has no samples or `cfg.block` is 0 (callers check both).
pub fn train(set: &TrainingSet, cfg: &TrainConfig, progress: &dyn Progress) -> TrainOutcome {
    assert!(!set.samples.is_empty(), "train: empty training set");
    assert!(cfg.block > 0, "train: block size D must be positive");
    let rng_for = |stream: u64| {
        let mut r = ChaCha8Rng::seed_from_u64(cfg.seed);
        r.set_stream(stream);
        r
    };
    let mut init_rng = rng_for(3);
    let mut order_rng = rng_for(4);
    let mut block_rng = rng_for(5);

    let n = set.samples.len();
    let mut net = initial_network_for(
        &mut init_rng,
        cfg.init_scale,
        set.occupied_share(),
        set.robot.reading_max(),
    );
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut pos = n; // shuffle before the first sample
    let mut curve = Vec::new();
    let mut t: u64 = 0;
    let mut reached = false;
    let mut last = f64::NAN;

    while t < cfg.max_samples {
        if pos == n {
            order.shuffle(&mut order_rng);
            pos = 0;
        }
        let s = &set.samples[order[pos] as usize];
        pos += 1;
        let lr = cfg.learning_rate(t);
        let (_, g) = backprop(&net, &s.features, s.target);
        apply_gradient(&mut net, &g, lr);
        t += 1;

        if t % cfg.block as u64 == 0 {
            let picks: Vec<usize> = (0..cfg.block).map(|_| block_rng.gen_range(0..n)).collect();
            last = mse_of(&net, set, picks.into_iter());
            curve.push(CurvePoint {
                samples: t,
                block_mse: last,
                learning_rate: cfg.learning_rate(t),
            });
            progress.set_position(t);
            progress.set_message(format!("block MSE {last:.4}"));
            if last <= cfg.target_mse && t >= cfg.min_samples {
                reached = true;
                break;
            }
        }
    }
    progress.set_position(t);
    let set_mse = mse_of(&net, set, 0..n);
    TrainOutcome {
        network: net,
        curve,
        samples_trained: t,
        reached_target: reached,
        final_block_mse: last,
        set_mse,
    }
}

/// Where a training world and its positions came from, for the training record.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The world file as named on the command line (or the built-in default's path).
    pub world: String,
    /// The positions file as named (or the built-in default's path).
    pub positions: String,
}

/// Builds the training set in one world at the given positions (the paper's setup),
/// trains, and returns the model with its training record (seed, world, targets,
/// patterns, MSE, …) and the training outcome. Deterministic for given inputs: the
/// record holds no times or paths other than the given labels.
pub fn train_model(
    world: &crate::world::World,
    positions: &[crate::ism::training_set::TrainingPosition],
    provenance: &Provenance,
    set_cfg: crate::ism::training_set::SetConfig,
    cfg: &TrainConfig,
    progress: &dyn Progress,
) -> crate::Result<(crate::ism::Model, TrainOutcome)> {
    let set = crate::ism::training_set::TrainingSet::build(world, positions, set_cfg);
    let record = serde_json::json!({
        "world": provenance.world,
        "world_name": world.name,
        "positions": provenance.positions,
        "positions_count": positions.len(),
        "headings": set_cfg.headings,
    });
    train_set_model(&set, record, cfg, progress)
}

/// Trains on a built set and returns the model; its training record is `record` (a JSON
/// object saying where the set came from) plus the set's and the training's facts.
pub fn train_set_model(
    set: &crate::ism::training_set::TrainingSet,
    record: serde_json::Value,
    cfg: &TrainConfig,
    progress: &dyn Progress,
) -> crate::Result<(crate::ism::Model, TrainOutcome)> {
    use crate::ism::training_set::{TargetMode, VISIBLE_DEPTH_MM};
    let set_cfg = set.config;
    if set.samples.is_empty() {
        return Err(crate::Error::Usage(
            "the training set has no samples".into(),
        ));
    }
    if cfg.block == 0 {
        return Err(crate::Error::Usage(
            "the block size D must be at least 1".into(),
        ));
    }
    let prior = set.occupied_share();
    if !(prior > 0.0 && prior < 1.0) {
        return Err(crate::Error::Usage(format!(
            "the training targets' occupied share is {prior}: need both occupied and free targets"
        )));
    }
    let out = train(set, cfg, progress);
    if !out.network.is_finite() {
        return Err(crate::Error::Usage(format!(
            "training diverged (non-finite weights after {} samples): lower the learning rate",
            out.samples_trained
        )));
    }
    let mut trained = serde_json::json!({
        "seed": set_cfg.seed,
        "targets": set_cfg.mode.as_str(),
        "patterns": set.patterns.len(),
        "readings_per_pattern": crate::constants::READINGS_PER_STOP,
        "points_per_pattern": set_cfg.points_per_pattern,
        "samples_in_set": set.samples.len(),
        "occupied_share": prior,
        "loss": "per-sample SGD on 0.5*(O-T)^2",
        "learning_rate": format!("eta0/(1+t/tau), eta0 = {}, tau = {} samples", cfg.lr0, cfg.lr_tau),
        "init_scale": cfg.init_scale,
        "block_d": cfg.block,
        "target_mse": cfg.target_mse,
        "min_samples": cfg.min_samples,
        "max_samples": cfg.max_samples,
        "reached_target": out.reached_target,
        "samples_trained": out.samples_trained,
        "mse": out.final_block_mse,
        "set_mse": out.set_mse,
    });
    if let (serde_json::Value::Object(dst), serde_json::Value::Object(src)) = (&mut trained, record)
    {
        dst.extend(src);
    }
    if set_cfg.mode == TargetMode::Visible {
        trained["visible_depth_mm"] = serde_json::json!(VISIBLE_DEPTH_MM);
        trained["hidden_points_dropped"] = serde_json::json!(set.hidden_dropped);
    }
    let model = crate::ism::Model {
        network: out.network.clone(),
        radius_mm: set_cfg.radius_mm,
        prior: prior as f32,
        fusion_reference: None,
        trained,
        robot: set.robot.clone(),
    };
    Ok((model, out))
}
