//! `gridfuse bench`: the paper's mapping workload on the GPU, on all CPU cores and on
//! the single-threaded CPU reference, in one process; maps and cell updates per
//! second for each, the adapter.
//!
//! A cell update is one (cell, stop) pair with the cell centre inside the stop's disc,
//! counted once per map updated. `--batch B` maps B runs (seeded random stops, seed
//! S + i for run i) at once: the GPU fuses them as batches, stop k of every map in
//! one dispatch; the GPU is also timed one map at a time (as `map` and `fuse` do for
//! a single run), the parallel CPU on the first `--cpu-maps` runs and the reference
//! on the first. `--fusion all` makes every run a group of the five maps of
//! `map --fusion all` from one network evaluation per (cell, stop). Each path is
//! warmed up (the GPU driver compiles its kernel on first use), then timed `--runs`
//! times on fresh maps; the best run counts. The GPU time is the whole fusion call:
//! layout on the CPU, upload, kernels, read-back.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args as ClapArgs;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::constants::{FUSION_EPS, IR_MAX, ISM_HIDDEN, ISM_INPUTS, ISM_RADIUS_MM, N_SENSORS};
use crate::fusion::cpu_mapper::{for_each_disc_cell, fuse_groups, fuse_groups_ref};
use crate::fusion::{FuseGroup, FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use crate::gpu::{FuseStats, GpuContext, GpuMapper};
use crate::ism::model_file::DEFAULT_MODEL_PATH;
use crate::ism::{Model, Network};
use crate::limits;
use crate::{Error, Result};

/// Benchmark the GPU mapper against the CPU on the paper's workload.
#[derive(Debug, ClapArgs)]
#[command(after_help = crate::cli::common::ENV_HELP)]
pub struct Args {
    /// Stops (local maps) to fuse per run.
    #[arg(long, default_value_t = crate::constants::DEFAULT_STOPS)]
    pub stops: usize,
    /// Cell size, mm.
    #[arg(long, default_value_t = crate::constants::MAP_CELL_MM, value_parser = crate::limits::parse_cell_mm)]
    pub cell_mm: f32,
    /// Map size in cells, COLSxROWS.
    #[arg(long, default_value = "800x800", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Runs (maps, or groups of maps with --fusion all) fused together.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Runs the parallel CPU path maps (the first ones; default min(batch, 4)).
    #[arg(long)]
    pub cpu_maps: Option<usize>,
    /// Runs the GPU maps one at a time (the first ones; default min(batch, 10)).
    #[arg(long)]
    pub single_maps: Option<usize>,
    /// Timed runs per path (after one warm-up); the best counts (default 3, 1 with --batch > 1).
    #[arg(long)]
    pub runs: Option<usize>,
    /// Seed of the random stops (and of the random network when no model is found).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fusion rule, or all (the five maps of `map --fusion all`, one network evaluation).
    #[arg(long, default_value = "bayes")]
    pub fusion: String,
    /// Model file (default: the shipped model, fixtures/ism_12_10_1.json).
    #[arg(long, conflicts_with = "random_network")]
    pub model: Option<PathBuf>,
    /// Use a seeded random network with N(0, 2²) weights instead of a model.
    #[arg(long)]
    pub random_network: bool,
    /// GPU memory a batch may take, MB (larger batches are split).
    #[arg(long)]
    pub max_gpu_mb: Option<u64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Name the adapter on stderr as it opens.
    #[arg(long, short)]
    pub verbose: bool,
    #[command(flatten)]
    pub quiet: crate::cli::common::QuietArg,
    /// Skip the pose-refinement benchmark (a simulated four_boxes run of --stops stops
    /// without pose correction, refined on the CPU and on the GPU).
    #[arg(long)]
    pub no_refine: bool,
    /// Fail when no GPU adapter exists (default: benchmark the CPU paths alone, GPU fields null).
    #[arg(long)]
    pub require_gpu: bool,
    #[command(flatten)]
    pub memory: crate::limits::MemoryArg,
}

/// Bytes per map cell the benchmark holds per map: the start maps, the maps being
/// fused and the last results kept per path (f32 each), the GPU's buffers and
/// read-back, the probabilities compared.
const BENCH_BYTES_PER_CELL_PER_MAP: u64 = 32;
/// Bytes per map cell the benchmark holds once: the template and the comparison.
const BENCH_BYTES_PER_CELL: u64 = 16;

/// The refinement benchmark's result: one simulated run refined on each path.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RefineBench {
    /// Stops in the run.
    pub stops: usize,
    /// The run's seed (built-in four_boxes, UMBmark-corrected odometry, no periodic
    /// correction).
    pub seed: u64,
    /// Seconds on the CPU (all cores).
    pub cpu_s: f64,
    /// Of which building match fields, scoring candidates, aligning stops.
    pub cpu_field_s: f64,
    /// See `cpu_field_s`.
    pub cpu_score_s: f64,
    /// See `cpu_field_s`.
    pub cpu_align_s: f64,
    /// Seconds with the GPU scorer (after a warm-up), when an adapter exists.
    pub gpu_s: Option<f64>,
    /// Of which scoring candidates on the GPU.
    pub gpu_score_s: Option<f64>,
    /// Largest distance between a stop's CPU and GPU refined positions, mm.
    pub max_cpu_gpu_mm: Option<f64>,
    /// Path error (RMSE, mm) of the odometry and of the CPU-refined poses.
    pub odometry_rmse_mm: f64,
    /// See `odometry_rmse_mm`.
    pub refined_rmse_mm: f64,
}

impl RefineBench {
    fn line(&self) -> String {
        let mut s = format!(
            "refine {} stops (four_boxes seed {}, no pose correction): CPU {:.2} s (fields {:.2}, scores {:.2}, alignment {:.2})",
            self.stops, self.seed, self.cpu_s, self.cpu_field_s, self.cpu_score_s, self.cpu_align_s
        );
        if let (Some(g), Some(gs), Some(d)) = (self.gpu_s, self.gpu_score_s, self.max_cpu_gpu_mm) {
            s += &format!("; GPU {g:.2} s (scores {gs:.2}); CPU vs GPU poses within {d:.2} mm");
        }
        s += &format!(
            "; path error {:.1} -> {:.1} mm RMSE",
            self.odometry_rmse_mm, self.refined_rmse_mm
        );
        s
    }
}

/// Simulates four_boxes (`stops`, `seed`, no periodic pose correction) and refines the
/// run on the CPU and, given a context, with the GPU scorer (warmed up first).
pub fn bench_refinement(stops: usize, seed: u64, gpu: Option<&GpuContext>) -> Result<RefineBench> {
    use crate::pipeline::refinement::refine_log;
    use crate::refine::{CpuScorer, RefineParams};
    let world = crate::world::World::builtin("four_boxes")?;
    let cfg = crate::robot::simulator::SimConfig {
        stops,
        seed,
        recalibration: None,
        ..Default::default()
    }
    .with_umbmark()?;
    let (log, _) =
        crate::robot::simulator::simulate(&world, &crate::robot::IrModel::default(), &cfg);
    let path = std::path::Path::new("(bench run)");
    let (cpu_log, cpu) = refine_log(&log, path, RefineParams::default(), &mut CpuScorer)?;
    let mut out = RefineBench {
        stops,
        seed,
        cpu_s: cpu.report.seconds,
        cpu_field_s: cpu.report.field_seconds,
        cpu_score_s: cpu.report.score_seconds,
        cpu_align_s: cpu.report.align_seconds,
        gpu_s: None,
        gpu_score_s: None,
        max_cpu_gpu_mm: None,
        odometry_rmse_mm: cpu.odometry_error.map_or(f64::NAN, |e| e.rmse_mm),
        refined_rmse_mm: cpu.refined_error.map_or(f64::NAN, |e| e.rmse_mm),
    };
    if let Some(ctx) = gpu {
        let mut scorer = crate::gpu::GpuScorer::new(ctx)?;
        // Warm-up: the driver compiles the kernel, the buffers grow.
        let warm_n = log.stops.len().min(120);
        let warm = crate::runlog::RunLog {
            header: log.header.clone(),
            stops: log.stops[..warm_n].to_vec(),
        };
        refine_log(&warm, path, RefineParams::default(), &mut scorer)?;
        let (gpu_log, g) = refine_log(&log, path, RefineParams::default(), &mut scorer)?;
        out.gpu_s = Some(g.report.seconds);
        out.gpu_score_s = Some(g.report.score_seconds);
        out.max_cpu_gpu_mm = Some(
            cpu_log
                .stops
                .iter()
                .zip(&gpu_log.stops)
                .filter_map(|(a, b)| Some(a.refined_pose?.distance(b.refined_pose?)))
                .fold(0.0, f64::max),
        );
    }
    Ok(out)
}

pub use crate::pipeline::map_spec::parse_size;

/// A seeded random network with N(0, 2²) weights (the scale trained networks have).
pub fn random_network(seed: u64) -> Network {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0f32, 2.0).expect("valid normal");
    let mut net = Network {
        w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
        b1: [0.0; ISM_HIDDEN],
        w2: [0.0; ISM_HIDDEN],
        b2: n.sample(&mut rng),
        reading_max: f32::from(IR_MAX),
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

/// CPU seconds this process has used (all threads: the GPU driver's too when the
/// adapter is a CPU one such as lavapipe); `None` where unknown.
pub fn process_cpu_s() -> Option<f64> {
    #[cfg(unix)]
    {
        // SAFETY: getrusage writes the struct it is given; zeroed is a valid start.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
            return None;
        }
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        Some(tv(u.ru_utime) + tv(u.ru_stime))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// What [`best_of`] returns: wall seconds, CPU seconds, the maps, `f`'s result.
type Best<T> = (f64, Option<f64>, Vec<Vec<GlobalMap>>, T);

/// Best wall time of `runs` calls of `f` on fresh copies of `start` (one vector of
/// maps per run), seconds, the process CPU seconds of that run, the last maps made
/// and the last `f` result.
fn best_of<T>(
    runs: usize,
    start: &[Vec<GlobalMap>],
    bar: &indicatif::ProgressBar,
    mut f: impl FnMut(&mut [Vec<GlobalMap>]) -> Result<T>,
) -> Result<Best<T>> {
    let mut best = f64::INFINITY;
    let mut best_cpu = None;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let mut maps = start.to_vec();
        let c = process_cpu_s();
        let t = Instant::now();
        let r = f(&mut maps)?;
        let secs = t.elapsed().as_secs_f64();
        if secs < best {
            best = secs;
            best_cpu = c.zip(process_cpu_s()).map(|(a, b)| b - a);
        }
        last = Some((maps, r));
        bar.inc(1);
    }
    let (maps, r) = last.expect("at least one run");
    Ok((best, best_cpu, maps, r))
}

/// Map groups over `maps[i]` (one per run) with `params` and run i's stops.
fn groups<'a>(
    maps: &'a mut [Vec<GlobalMap>],
    params: &'a [FusionParams],
    stops: &'a [Vec<MapStop>],
) -> Vec<FuseGroup<'a>> {
    maps.iter_mut()
        .zip(stops)
        .map(|(m, s)| FuseGroup {
            maps: m,
            params,
            stops: s,
        })
        .collect()
}

/// The largest |Δp| between two sets of maps (same shapes), rule by variant.
fn max_dp(a: &[Vec<GlobalMap>], b: &[Vec<GlobalMap>], params: &[FusionParams]) -> f32 {
    let mut max = 0.0f32;
    for (ma, mb) in a.iter().zip(b) {
        for ((x, y), p) in ma.iter().zip(mb).zip(params) {
            let (px, py) = (x.probabilities(p.rule), y.probabilities(p.rule));
            for (u, v) in px.iter().zip(&py) {
                max = max.max((u - v).abs());
            }
        }
    }
    max
}

/// One timed path: seconds (wall and process CPU), runs and maps fused, cell updates.
struct Timed {
    secs: f64,
    cpu_s: Option<f64>,
    runs: usize,
    maps: usize,
    updates: f64,
}

impl Timed {
    fn maps_per_s(&self) -> f64 {
        self.maps as f64 / self.secs
    }
    fn updates_per_s(&self) -> f64 {
        self.updates / self.secs
    }
    fn line(&self, what: &str, extra: &str) -> String {
        let cpu = self
            .cpu_s
            .map_or(String::new(), |c| format!(", {c:.2} CPU-s"));
        format!(
            "{what:<25} {:>8.3} s  {:>7.2} maps/s  {:.3e} cell updates/s  ({} runs, {} maps{cpu}{extra})",
            self.secs,
            self.maps_per_s(),
            self.updates_per_s(),
            self.runs,
            self.maps
        )
    }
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
    if a.batch == 0 {
        return Err(Error::Usage("--batch 0: nothing to measure".into()));
    }
    if a.runs == Some(0) {
        return Err(Error::Usage(
            "--runs 0: at least one timed run is needed".into(),
        ));
    }
    let runs = a.runs.unwrap_or(if a.batch > 1 { 1 } else { 3 });
    limits::check_count("--runs", runs as u64, limits::MAX_BENCH_RUNS as u64)?;
    limits::check_count("--stops", a.stops as u64, limits::MAX_STOPS)?;
    let (cols, rows) = a.size;
    limits::check_map_cells(&format!("--size {cols}x{rows}"), cols, rows)?;
    let w_mm = cols as f64 * a.cell_mm as f64;
    let h_mm = rows as f64 * a.cell_mm as f64;
    if w_mm.max(h_mm) > limits::MAX_COORD_MM {
        return Err(Error::Usage(format!(
            "--size {cols}x{rows} at --cell-mm {} spans {w_mm} x {h_mm} mm, beyond the limit of {} mm",
            a.cell_mm,
            limits::MAX_COORD_MM
        )));
    }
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
        let reference = m.reference();
        (m.network, reference, m.radius_mm, name)
    };
    let variants: Vec<(FusionRule, PriorMode)> = if a.fusion == "all" {
        let mut v: Vec<_> = FusionRule::all(2.0)
            .into_iter()
            .map(|r| (r, PriorMode::Model))
            .collect();
        v.push((FusionRule::Bayes, PriorMode::None));
        v
    } else {
        vec![(
            a.fusion.parse::<FusionRule>().map_err(Error::Usage)?,
            PriorMode::Model,
        )]
    };
    let params: Vec<FusionParams> = variants
        .iter()
        .map(|&(r, p)| FusionParams::new(r, p, p0, FUSION_EPS, None, radius_mm))
        .collect();
    let nv = params.len();
    let cells = limits::cells(cols, rows);
    let est = limits::BASE_BYTES
        .saturating_add(limits::bytes(&[cells, BENCH_BYTES_PER_CELL]))
        .saturating_add(limits::bytes(&[
            cells,
            (a.batch as u64).saturating_mul(nv as u64),
            BENCH_BYTES_PER_CELL_PER_MAP,
        ]))
        .saturating_add(limits::bytes(&[
            a.stops as u64,
            a.batch as u64,
            std::mem::size_of::<MapStop>() as u64,
        ]));
    a.memory.budget().check(
        &format!(
            "--size {cols}x{rows} --stops {} --batch {} ({nv} map(s) per run)",
            a.stops, a.batch
        ),
        est,
        "use a smaller --size, --batch or fewer --stops",
    )?;
    let (w_mm, h_mm) = (w_mm as f32, h_mm as f32);
    let stops: Vec<Vec<MapStop>> = (0..a.batch)
        .map(|i| random_stops(a.seed.wrapping_add(i as u64), a.stops, w_mm, h_mm))
        .collect();
    let template = GlobalMap::new(cols, rows, a.cell_mm, [0.0, 0.0]);
    // Cell updates of one map of each run.
    let run_updates: Vec<f64> = stops
        .iter()
        .map(|ss| {
            let mut n = 0u64;
            for st in ss {
                for_each_disc_cell(&template, st, radius_mm, |_, _, _| n += 1);
            }
            n as f64
        })
        .collect();
    let updates_of = |n_runs: usize| run_updates[..n_runs].iter().sum::<f64>() * nv as f64;
    let start = |n_runs: usize| vec![vec![template.clone(); nv]; n_runs];
    let warm: Vec<Vec<MapStop>> = vec![stops[0][..stops[0].len().min(50)].to_vec()];
    // Warm-ups and timed runs: reference, parallel CPU, GPU batched, GPU one at a time.
    let bar = crate::cli::common::progress_bar(4 * (runs as u64 + 1), a.quiet.quiet, "bench");

    // The CPU reference on the first run: the baseline, needs no adapter.
    fuse_groups_ref(&net, &mut groups(&mut start(1), &params, &warm));
    let (ref_s, ref_cpu, ref_maps, ()) = best_of(runs, &start(1), &bar, |m| {
        fuse_groups_ref(&net, &mut groups(m, &params, &stops[..1]));
        Ok(())
    })?;
    let cpu_ref = Timed {
        secs: ref_s,
        cpu_s: ref_cpu,
        runs: 1,
        maps: nv,
        updates: updates_of(1),
    };
    // The parallel CPU on the first runs.
    let n_cpu = a.cpu_maps.unwrap_or(a.batch.min(4)).clamp(1, a.batch);
    fuse_groups(&net, &mut groups(&mut start(1), &params, &warm));
    let (cpu_s, cpu_cpu, cpu_maps, ()) = best_of(runs, &start(n_cpu), &bar, |m| {
        fuse_groups(&net, &mut groups(m, &params, &stops[..n_cpu]));
        Ok(())
    })?;
    let cpu = Timed {
        secs: cpu_s,
        cpu_s: cpu_cpu,
        runs: n_cpu,
        maps: n_cpu * nv,
        updates: updates_of(n_cpu),
    };
    let cpu_equal = cpu_maps[0]
        .iter()
        .zip(&ref_maps[0])
        .all(|(x, y)| x.sum == y.sum);

    // Then the GPU, when an adapter exists (`--require-gpu` makes its absence an error).
    let mut gpu_ctx = None;
    let gpu = match GpuContext::new(a.verbose) {
        Ok(ctx) => {
            gpu_ctx = Some(ctx.clone());
            let adapter = ctx.adapter_description();
            let mut gpu = GpuMapper::new(&ctx)?;
            if let Some(mb) = a.max_gpu_mb {
                gpu.max_gpu_bytes = mb.saturating_mul(1 << 20);
            }
            match gpu.fits(cols, rows) {
                Err(why) if a.require_gpu => return Err(Error::Usage(why)),
                Err(why) => {
                    eprintln!("gridfuse: notice: {why}; benchmarking the CPU paths only");
                    None
                }
                Ok(()) => Some((adapter, gpu)),
            }
        }
        Err(e) if a.require_gpu => return Err(e),
        Err(e) => {
            eprintln!("gridfuse: notice: {e}; benchmarking the CPU paths only");
            None
        }
    };
    let gpu = match gpu {
        Some((adapter, mut gpu)) => {
            // Warm-up: the driver compiles the kernel, the buffers grow.
            gpu.fuse_groups(&net, &mut groups(&mut start(1), &params, &warm))?;
            let (b_s, b_cpu, b_maps, stats) = best_of(runs, &start(a.batch), &bar, |m| {
                gpu.fuse_groups(&net, &mut groups(m, &params, &stops))
            })?;
            let batched = Timed {
                secs: b_s,
                cpu_s: b_cpu,
                runs: a.batch,
                maps: a.batch * nv,
                updates: updates_of(a.batch),
            };
            let n_single = a.single_maps.unwrap_or(a.batch.min(10)).clamp(1, a.batch);
            let single = if a.batch == 1 {
                None
            } else {
                let (s_s, s_cpu, _, ()) = best_of(runs, &start(n_single), &bar, |m| {
                    for (i, mi) in m.iter_mut().enumerate() {
                        gpu.fuse_groups(
                            &net,
                            &mut groups(std::slice::from_mut(mi), &params, &stops[i..=i]),
                        )?;
                    }
                    Ok(())
                })?;
                Some(Timed {
                    secs: s_s,
                    cpu_s: s_cpu,
                    runs: n_single,
                    maps: n_single * nv,
                    updates: updates_of(n_single),
                })
            };
            let dp = max_dp(&b_maps[..n_cpu], &cpu_maps, &params);
            let compiled = gpu.pipelines_compiled;
            Some((adapter, stats, batched, single, dp, compiled))
        }
        None => None,
    };
    bar.finish_and_clear();
    // The table, unless --json prints JSON instead.
    macro_rules! say {
        ($($t:tt)*) => {
            if !a.json {
                println!($($t)*);
            }
        };
    }

    let rule_name = if a.fusion == "all" {
        "all (bayes, pim-tan, pim-odds, pim-power, bayes-plain-prior; one network evaluation)"
            .to_string()
    } else {
        params[0].rule.name().to_string()
    };
    say!(
        "gridfuse bench: {} run(s) × {nv} map(s), {} stops, R = {radius_mm} mm, {cols}×{rows} cells of {} mm, rule {rule_name}",
        a.batch, a.stops, a.cell_mm
    );
    say!("network:   {network}");
    say!(
        "adapter:   {}",
        gpu.as_ref().map_or("none (CPU only)", |g| g.0.as_str())
    );
    say!(
        "workload:  {:.0} cell updates per map ({:.1} per stop), best of {runs} timed run(s) per path",
        run_updates[0],
        run_updates[0] / a.stops as f64
    );
    let threads = rayon::current_num_threads();
    let mut j = serde_json::json!({
        "gpu_maps_per_s": null,
        "gpu_cell_updates_per_s": null,
        "single_map_gpu_maps_per_s": null,
        "single_map_gpu_cell_updates_per_s": null,
        "cpu_maps_per_s": cpu.maps_per_s(),
        "cpu_cell_updates_per_s": cpu.updates_per_s(),
        "cpu_threads": threads,
        "cpu_maps": cpu.maps,
        "cpu_s": cpu.secs,
        "cpu_cpu_s": cpu.cpu_s,
        "cpu_ref_cell_updates_per_s": cpu_ref.updates_per_s(),
        "cpu_ref_s": cpu_ref.secs,
        "cpu_ref_cpu_s": cpu_ref.cpu_s,
        "cpu_speedup_vs_ref": cpu.updates_per_s() / cpu_ref.updates_per_s(),
        "cpu_equals_ref": cpu_equal,
        "adapter": null,
        "gpu_s": null,
        "batch": a.batch,
        "maps": a.batch * nv,
        "variants": nv,
        "cell_updates_per_map": run_updates[0],
        "stops": a.stops,
        "size": [cols, rows],
        "cell_mm": crate::pipeline::map_job::json_f32(a.cell_mm),
        "radius_mm": crate::pipeline::map_job::json_f32(radius_mm),
        "rule": if a.fusion == "all" { "all".to_string() } else { params[0].rule.name().to_string() },
        "runs": runs,
        "seed": a.seed,
        "network": network,
    });
    if let Some((adapter, stats, batched, single, dp, compiled)) = &gpu {
        let stats: &FuseStats = stats;
        let lane_use = stats.network_evals as f64 / (stats.lane_steps as f64).max(1.0);
        say!(
            "{}",
            batched.line(
                &format!("GPU, batch of {}:", a.batch),
                &format!(
                    "; {} dispatches, {} workgroups, {} batch(es), {:.0}% of lanes busy",
                    stats.dispatches,
                    stats.workgroups,
                    stats.batches,
                    100.0 * lane_use
                )
            )
        );
        if let Some(s) = single {
            say!("{}", s.line("GPU, one at a time:", ""));
        }
        j["gpu_maps_per_s"] = batched.maps_per_s().into();
        j["gpu_cell_updates_per_s"] = batched.updates_per_s().into();
        j["gpu_s"] = batched.secs.into();
        j["gpu_cpu_s"] = batched.cpu_s.into();
        let s = single.as_ref().unwrap_or(batched);
        j["single_map_gpu_maps_per_s"] = s.maps_per_s().into();
        j["single_map_gpu_cell_updates_per_s"] = s.updates_per_s().into();
        j["single_map_gpu_s"] = s.secs.into();
        j["single_map_gpu_cpu_s"] = s.cpu_s.into();
        j["single_maps"] = s.maps.into();
        j["adapter"] = adapter.clone().into();
        j["dispatches"] = stats.dispatches.into();
        j["gpu_batches"] = stats.batches.into();
        j["lane_use"] = lane_use.into();
        j["max_abs_dp"] = (*dp as f64).into();
        j["pipelines_compiled"] = (*compiled).into();
    }
    say!(
        "{}",
        cpu.line(
            &format!("CPU, {threads} threads:"),
            "; fusion::cpu_mapper::fuse_groups"
        )
    );
    say!(
        "{}",
        cpu_ref.line(
            "CPU reference, 1 thread:",
            "; fusion::cpu_mapper::fuse_stops_multi"
        )
    );
    let mut tail = format!(
        "CPU {threads} threads / reference: {:.2}× ({}bit for bit equal)",
        cpu.updates_per_s() / cpu_ref.updates_per_s(),
        if cpu_equal { "" } else { "NOT " }
    );
    if let Some((_, _, batched, single, dp, _)) = &gpu {
        let s = single.as_ref().unwrap_or(batched);
        tail.push_str(&format!(
            "; GPU batch / one at a time: {:.2}×; GPU batch / CPU: {:.2}×; max |Δp| GPU vs CPU {dp:.2e}",
            batched.updates_per_s() / s.updates_per_s(),
            batched.updates_per_s() / cpu.updates_per_s()
        ));
    }
    say!("{tail}");
    if !a.no_refine {
        let r = bench_refinement(a.stops, a.seed, gpu.as_ref().and(gpu_ctx.as_ref()))?;
        say!("{}", r.line());
        j["refine"] = serde_json::to_value(&r).expect("JSON of plain values");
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
