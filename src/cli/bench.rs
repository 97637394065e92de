//! `gridfuse bench`: the paper's mapping workload on the GPU and on the CPU reference
//! path, in one process; cell updates per second for each, their ratio, the adapter.
//!
//! A cell update is one (cell, stop) pair with the cell centre inside the stop's disc.
//! Each path is warmed up (the GPU driver compiles its kernel on first use), then
//! timed `--runs` times on a fresh map; the best run counts. The GPU time is the
//! whole `GpuMapper::fuse` call: binning on the CPU, upload, kernel, read-back.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args as ClapArgs;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::constants::{
    FUSION_EPS, IR_MAX, ISM_HIDDEN, ISM_INPUTS, ISM_RADIUS_MM, MAP_CELLS, N_SENSORS,
};
use crate::fusion::cpu_mapper::{for_each_disc_cell, fuse_stops};
use crate::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use crate::gpu::{GpuContext, GpuMapper};
use crate::ism::model_file::DEFAULT_MODEL_PATH;
use crate::ism::{Model, Network};
use crate::{Error, Result};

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
    /// Model file (default: the shipped model, fixtures/ism_12_10_1.json).
    #[arg(long, conflicts_with = "random_network")]
    pub model: Option<PathBuf>,
    /// Use a seeded random network with N(0, 2²) weights instead of a model.
    #[arg(long)]
    pub random_network: bool,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
    /// Name the adapter on stderr as it opens.
    #[arg(long)]
    pub verbose: bool,
    /// Fail when no GPU adapter exists (default: benchmark the CPU path alone, GPU fields null).
    #[arg(long)]
    pub require_gpu: bool,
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
    let cell_ok = a.cell_mm.is_finite() && a.cell_mm > 0.0;
    if !cell_ok {
        return Err(Error::Usage(format!(
            "--cell-mm {}: must be > 0",
            a.cell_mm
        )));
    }
    if a.stops == 0 {
        return Err(Error::Usage("--stops 0: nothing to measure".into()));
    }
    let (cols, rows) = a.size;
    let (net, p0, radius_mm, network) = if a.random_network {
        (
            random_network(a.seed),
            0.05,
            ISM_RADIUS_MM,
            format!("random N(0, 2²) weights, seed {}", a.seed),
        )
    } else {
        let m = Model::load_or_default(a.model.as_deref())?;
        let name = match &a.model {
            Some(p) => format!("model {}", p.display()),
            None => format!("shipped model {DEFAULT_MODEL_PATH}"),
        };
        (m.network, m.prior, m.radius_mm, name)
    };
    let rule = a.fusion;
    let params = FusionParams::new(rule, PriorMode::Model, p0, FUSION_EPS, None, radius_mm);
    let (w_mm, h_mm) = (cols as f32 * a.cell_mm, rows as f32 * a.cell_mm);
    let stops = random_stops(a.seed, a.stops, w_mm, h_mm);
    let start = GlobalMap::new(cols, rows, a.cell_mm, [0.0, 0.0]);

    // The CPU reference first: it is the baseline and needs no adapter.
    let updates = stops
        .iter()
        .map(|st| {
            let mut n = 0u64;
            for_each_disc_cell(&start, st, radius_mm, |_, _, _| n += 1);
            n
        })
        .sum::<u64>() as f64;
    let warm = &stops[..stops.len().min(50)];
    fuse_stops(&mut start.clone(), &net, &params, warm);
    let (cpu_s, cpu_map) = best_of(a.runs, &start, |m| {
        fuse_stops(m, &net, &params, &stops);
        Ok(())
    })?;
    let cpu_rate = updates / cpu_s;

    // Then the GPU, when an adapter exists (`--require-gpu` makes its absence an error).
    let gpu = match GpuContext::new(a.verbose) {
        Ok(ctx) => {
            let adapter = ctx.adapter_description();
            let mut gpu = GpuMapper::new(&ctx)?;
            // Warm-up: the driver compiles the kernel, the buffers grow to size.
            let stats = gpu.fuse(&mut start.clone(), &net, &params, &stops)?;
            let (gpu_s, gpu_map) = best_of(a.runs, &start, |m| {
                gpu.fuse(m, &net, &params, &stops).map(|_| ())
            })?;
            let (pg, pc) = (gpu_map.probabilities(rule), cpu_map.probabilities(rule));
            let max_dp = pg
                .iter()
                .zip(&pc)
                .map(|(g, c)| (g - c).abs())
                .fold(0.0f32, f32::max);
            Some((adapter, stats, gpu_s, max_dp))
        }
        Err(e) if a.require_gpu => return Err(e),
        Err(e) => {
            eprintln!("gridfuse: notice: {e}; benchmarking the CPU path only");
            None
        }
    };

    println!(
        "gridfuse bench: {} stops, R = {radius_mm} mm, {cols}×{rows} cells of {} mm, rule {rule}",
        a.stops, a.cell_mm
    );
    println!("network:   {network}");
    println!(
        "adapter:   {}",
        gpu.as_ref().map_or("none (CPU only)", |g| g.0.as_str())
    );
    println!(
        "workload:  {:.0} cell updates ({:.1} per stop), best of {} runs",
        updates,
        updates / a.stops.max(1) as f64,
        a.runs.max(1)
    );
    let mut j = serde_json::json!({
        "gpu_cell_updates_per_s": null,
        "cpu_cell_updates_per_s": cpu_rate,
        "ratio": null,
        "adapter": null,
        "gpu_s": null,
        "cpu_s": cpu_s,
        "cell_updates": updates as u64,
        "stops": a.stops,
        "size": [cols, rows],
        "cell_mm": a.cell_mm,
        "radius_mm": radius_mm,
        "rule": rule.name(),
        "runs": a.runs.max(1),
        "seed": a.seed,
        "network": network,
    });
    if let Some((adapter, stats, gpu_s, max_dp)) = &gpu {
        let lane_use = updates / (stats.lane_steps as f64).max(1.0);
        let gpu_rate = updates / gpu_s;
        let ratio = gpu_rate / cpu_rate;
        println!(
            "GPU:       {gpu_s:.3} s  {gpu_rate:.3e} cell updates/s ({} dispatches, {} workgroups, {:.0}% of lanes busy)",
            stats.dispatches,
            stats.workgroups,
            100.0 * lane_use
        );
        println!("CPU:       {cpu_s:.3} s  {cpu_rate:.3e} cell updates/s (fusion::cpu_mapper::fuse_stops, 1 thread)");
        println!("ratio:     {ratio:.2}× (GPU / CPU); max |Δp| GPU vs CPU {max_dp:.2e}");
        j["gpu_cell_updates_per_s"] = gpu_rate.into();
        j["ratio"] = ratio.into();
        j["adapter"] = adapter.clone().into();
        j["gpu_s"] = (*gpu_s).into();
        j["lane_use"] = lane_use.into();
        j["max_abs_dp"] = (*max_dp as f64).into();
    } else {
        println!("CPU:       {cpu_s:.3} s  {cpu_rate:.3e} cell updates/s (fusion::cpu_mapper::fuse_stops, 1 thread)");
    }
    if a.json {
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
