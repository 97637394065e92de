//! `gridfuse bench`: the paper's mapping workload on the GPU and on the CPU reference
//! path, in one process; cell updates per second for each, their ratio, the adapter.
//!
//! A cell update is one (cell, stop) pair with the cell centre inside the stop's disc.
//! Each path is warmed up (the GPU driver compiles its kernel on first use), then
//! timed `--runs` times on a fresh map; the best run counts. The GPU time is the
//! whole `GpuMapper::fuse` call: binning on the CPU, upload, kernel, read-back.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args as ClapArgs;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::constants::{
    FUSION_EPS, IR_MAX, ISM_HIDDEN, ISM_INPUTS, ISM_RADIUS_MM, MAP_CELLS, N_SENSORS,
};
use crate::fusion::cpu_mapper::fuse_stops;
use crate::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use crate::gpu::{GpuContext, GpuMapper};
use crate::ism::Network;
use crate::{Error, Result};

/// The shipped model, used when present.
pub const DEFAULT_MODEL: &str = "fixtures/ism_12_10_1.json";

/// Benchmark the GPU mapper against the CPU reference on the paper's workload.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Stops (local maps) to fuse.
    #[arg(long, default_value_t = crate::constants::DEFAULT_STOPS)]
    pub stops: usize,
    /// Cell size, mm.
    #[arg(long, default_value_t = crate::constants::MAP_CELL_MM)]
    pub cell_mm: f32,
    /// Map size in cells, COLSxROWS.
    #[arg(long, default_value = "800x800", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Timed runs per path (after one warm-up); the best counts.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Seed of the random stops (and of the random network when no model is found).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fusion rule.
    #[arg(long, default_value = "bayes")]
    pub fusion: FusionRule,
    /// Model file (default: fixtures/ism_12_10_1.json when it exists, else a seeded
    /// random network with N(0, 2²) weights).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
    /// Name the adapter on stderr as it opens.
    #[arg(long)]
    pub verbose: bool,
}

/// Parses `COLSxROWS` (e.g. `800x800`) into positive cell counts.
pub fn parse_size(s: &str) -> std::result::Result<(usize, usize), String> {
    let (c, r) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected COLSxROWS, e.g. {MAP_CELLS}x{MAP_CELLS}"))?;
    let parse = |v: &str, what: &str| -> std::result::Result<usize, String> {
        match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("{s:?}: {what} {v:?} is not a positive integer")),
        }
    };
    Ok((parse(c, "COLS")?, parse(r, "ROWS")?))
}

/// A network from a model file (`gridfuse-ism/1`, DESIGN §6): weights and prior p0.
fn load_model(path: &Path) -> Result<(Network, f32)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::parse(path, e.line(), "json", e.to_string()))?;
    let bad = |field: &str, msg: &str| Error::invalid(path, format!("{field}: {msg}"));
    let num = |x: &serde_json::Value, field: &str| -> Result<f32> {
        x.as_f64()
            .map(|f| f as f32)
            .filter(|f| f.is_finite())
            .ok_or_else(|| bad(field, "expected a finite number"))
    };
    let arr = |x: &serde_json::Value, n: usize, field: &str| -> Result<Vec<f32>> {
        let a = x
            .as_array()
            .ok_or_else(|| bad(field, "expected an array"))?;
        if a.len() != n {
            return Err(bad(
                field,
                &format!("expected {n} values, found {}", a.len()),
            ));
        }
        a.iter().map(|x| num(x, field)).collect()
    };
    let mut net = Network {
        w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
        b1: [0.0; ISM_HIDDEN],
        w2: [0.0; ISM_HIDDEN],
        b2: num(&v["b2"], "b2")?,
    };
    let w1 = v["w1"]
        .as_array()
        .filter(|a| a.len() == ISM_HIDDEN)
        .ok_or_else(|| bad("w1", &format!("expected {ISM_HIDDEN} rows")))?;
    for (j, row) in w1.iter().enumerate() {
        net.w1[j].copy_from_slice(&arr(row, ISM_INPUTS, &format!("w1[{j}]"))?);
    }
    net.b1.copy_from_slice(&arr(&v["b1"], ISM_HIDDEN, "b1")?);
    net.w2.copy_from_slice(&arr(&v["w2"], ISM_HIDDEN, "w2")?);
    let prior = num(&v["prior"], "prior")?;
    Ok((net, prior))
}

/// A seeded random network with N(0, 2²) weights (the scale trained networks have).
pub fn random_network(seed: u64) -> Network {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0f32, 2.0).expect("valid normal");
    let mut net = Network {
        w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
        b1: [0.0; ISM_HIDDEN],
        w2: [0.0; ISM_HIDDEN],
        b2: n.sample(&mut rng),
    };
    for j in 0..ISM_HIDDEN {
        for k in 0..ISM_INPUTS {
            net.w1[j][k] = n.sample(&mut rng);
        }
        net.b1[j] = n.sample(&mut rng);
        net.w2[j] = n.sample(&mut rng);
    }
    net
}

/// `n` seeded random stops inside a `w_mm × h_mm` map: uniform poses, readings with
/// mostly zeros and a few sensors seeing something (as in free exploration).
pub fn random_stops(seed: u64, n: usize, w_mm: f32, h_mm: f32) -> Vec<MapStop> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut sensors = [0.0f32; N_SENSORS];
            for s in sensors.iter_mut() {
                if rng.gen_bool(0.3) {
                    *s = rng.gen_range(0.0..IR_MAX as f32 - 1.0);
                }
            }
            MapStop {
                x_mm: rng.gen_range(0.0..w_mm),
                y_mm: rng.gen_range(0.0..h_mm),
                theta_rad: rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI),
                sensors,
            }
        })
        .collect()
}

/// Best wall time of `runs` calls of `f` on fresh copies of `start`, seconds, and the
/// last map made.
fn best_of(
    runs: usize,
    start: &GlobalMap,
    mut f: impl FnMut(&mut GlobalMap) -> Result<()>,
) -> Result<(f64, GlobalMap)> {
    let mut best = f64::INFINITY;
    let mut map = start.clone();
    for _ in 0..runs.max(1) {
        map = start.clone();
        let t = Instant::now();
        f(&mut map)?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok((best, map))
}

/// Runs the benchmark.
pub fn run(a: Args) -> Result<()> {
    if !(a.cell_mm.is_finite() && a.cell_mm > 0.0) {
        return Err(Error::Usage(format!(
            "--cell-mm {}: must be > 0",
            a.cell_mm
        )));
    }
    if a.stops == 0 {
        return Err(Error::Usage("--stops 0: nothing to measure".into()));
    }
    let (cols, rows) = a.size;
    let model_path = a.model.clone().or_else(|| {
        Path::new(DEFAULT_MODEL)
            .exists()
            .then(|| DEFAULT_MODEL.into())
    });
    let (net, p0, network) = match &model_path {
        Some(p) => {
            let (net, p0) = load_model(p)?;
            (net, p0, format!("model {}", p.display()))
        }
        None => (
            random_network(a.seed),
            0.05,
            format!(
                "random N(0, 2²) weights, seed {} (no {DEFAULT_MODEL})",
                a.seed
            ),
        ),
    };
    let rule = a.fusion;
    let params = FusionParams::new(rule, PriorMode::Model, p0, FUSION_EPS, None, ISM_RADIUS_MM);
    let (w_mm, h_mm) = (cols as f32 * a.cell_mm, rows as f32 * a.cell_mm);
    let stops = random_stops(a.seed, a.stops, w_mm, h_mm);
    let start = GlobalMap::new(cols, rows, a.cell_mm, [0.0, 0.0]);

    let ctx = GpuContext::new(a.verbose)?;
    let adapter = ctx.adapter_description();
    let mut gpu = GpuMapper::new(&ctx)?;
    // Warm-up: the driver compiles the kernel, the buffers grow to size.
    let stats = gpu.fuse(&mut start.clone(), &net, &params, &stops)?;
    let updates = stats.cell_updates as f64;
    let (gpu_s, gpu_map) = best_of(a.runs, &start, |m| {
        gpu.fuse(m, &net, &params, &stops).map(|_| ())
    })?;

    let warm = &stops[..stops.len().min(50)];
    fuse_stops(&mut start.clone(), &net, &params, warm);
    let (cpu_s, cpu_map) = best_of(a.runs, &start, |m| {
        fuse_stops(m, &net, &params, &stops);
        Ok(())
    })?;

    let (pg, pc) = (gpu_map.probabilities(rule), cpu_map.probabilities(rule));
    let max_dp = pg
        .iter()
        .zip(&pc)
        .map(|(g, c)| (g - c).abs())
        .fold(0.0f32, f32::max);
    let gpu_rate = updates / gpu_s;
    let cpu_rate = updates / cpu_s;
    let ratio = gpu_rate / cpu_rate;
    println!("gridfuse bench: {} stops, R = {ISM_RADIUS_MM} mm, {cols}×{rows} cells of {} mm, rule {rule}", a.stops, a.cell_mm);
    println!("network:   {network}");
    println!("adapter:   {adapter}");
    println!(
        "workload:  {:.0} cell updates ({:.1} per stop), best of {} runs",
        updates,
        updates / a.stops as f64,
        a.runs.max(1)
    );
    println!("GPU:       {gpu_s:.3} s  {gpu_rate:.3e} cell updates/s");
    println!("CPU:       {cpu_s:.3} s  {cpu_rate:.3e} cell updates/s (fusion::cpu_mapper::fuse_stops, 1 thread)");
    println!("ratio:     {ratio:.2}× (GPU / CPU); max |Δp| GPU vs CPU {max_dp:.2e}");
    if a.json {
        let j = serde_json::json!({
            "gpu_cell_updates_per_s": gpu_rate,
            "cpu_cell_updates_per_s": cpu_rate,
            "ratio": ratio,
            "adapter": adapter,
            "gpu_s": gpu_s,
            "cpu_s": cpu_s,
            "cell_updates": stats.cell_updates,
            "stops": a.stops,
            "size": [cols, rows],
            "cell_mm": a.cell_mm,
            "radius_mm": ISM_RADIUS_MM,
            "rule": rule.name(),
            "runs": a.runs.max(1),
            "seed": a.seed,
            "network": network,
            "max_abs_dp": max_dp,
        });
        println!("{j}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_parses_and_rejects() {
        assert_eq!(parse_size("800x800"), Ok((800, 800)));
        assert_eq!(parse_size("203X157"), Ok((203, 157)));
        assert!(parse_size("800").is_err());
        assert!(parse_size("0x5").is_err());
        assert!(parse_size("ax5").is_err());
    }

    #[test]
    fn random_stops_are_inside_and_seeded() {
        let a = random_stops(3, 200, 800.0, 600.0);
        assert_eq!(a, random_stops(3, 200, 800.0, 600.0));
        assert!(a
            .iter()
            .all(|s| (0.0..800.0).contains(&s.x_mm) && (0.0..600.0).contains(&s.y_mm)));
        assert!(a
            .iter()
            .all(|s| s.sensors.iter().all(|&v| (0.0..1023.0).contains(&v))));
    }
}
