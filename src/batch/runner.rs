//! The batch worker: runs a manifest's jobs on one backend (one GPU context, its
//! pipelines built once), a chunk of jobs at a time.
//!
//! Per chunk: the jobs are loaded or simulated and their stops selected in parallel;
//! every variant of a job that shares the model, the grid and the stop selection
//! with another joins its map group (one network evaluation per (cell, stop) for
//! all of them); the groups of every job of the chunk are fused with one
//! [`Backend::fuse_groups`] call per model (on the GPU: stop k of every map of a
//! batch in one dispatch); then metrics and output folders are written in parallel.
//!
//! A job's outputs: `OUT/<id>/<variant label>/`, each written as `map` writes its
//! `--out` (atomically: complete or absent), then `OUT/<id>/job.json` (the job as
//! written in the manifest and its summary rows without timings), last. A job whose
//! `job.json` holds the same job and whose variant folders exist is complete: it is
//! skipped (unless [`BatchConfig::force`]), so a batch killed at any point resumes
//! where it stopped and ends with the same outputs, byte for byte, as if it had run
//! once. A job that fails (its log cannot be read, its world is invalid, …) is
//! recorded with its error and the others go on.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use serde_json::{json, Value};

use crate::batch::manifest::{JobSource, JobSpec, VariantSpec};
use crate::batch::summary::{Status, SummaryRow, TIMING_FIELDS};
use crate::fusion::{GlobalMap, PriorMode};
use crate::ism::SensorModel;
use crate::pipeline::fuse_plans::{fuse_plans, FuseBounds, FusePlan};
use crate::pipeline::header_world::{header_world, HeaderWorlds};
use crate::pipeline::map_job::{
    write_outputs, MapJob, MapOptions, MapResult, RunInfo, SelectedStops,
};
use crate::pipeline::refinement::{needs_refinement, refine_log, Refinement};
use crate::pipeline::{Backend, MapPlan, PoseSource};
use crate::refine::{CpuScorer, RefineParams};
use crate::robot::simulator::simulate;
use crate::robot_description::DEFAULT_ROBOT;
use crate::runlog::RunLog;
use crate::world::World;
use crate::{Error, Result};

/// The name of a finished job's record inside its folder.
pub const JOB_RECORD: &str = "job.json";

/// Format tag of [`JOB_RECORD`].
const JOB_RECORD_FORMAT: &str = "gridfuse-batch-job/1";

/// Default of [`BatchConfig::jobs_at_once`].
pub const DEFAULT_JOBS_AT_ONCE: usize = 16;

/// How a batch runs.
#[derive(Debug, Clone)]
pub struct BatchConfig {
    /// The batch's output folder.
    pub out: PathBuf,
    /// Redo jobs whose complete outputs already exist.
    pub force: bool,
    /// Jobs loaded, fused and written together (their maps are in memory at once;
    /// on the GPU they share dispatches). Default [`DEFAULT_JOBS_AT_ONCE`].
    pub jobs_at_once: usize,
    /// A map the GPU cannot hold (beyond `--max-gpu-mb` or the adapter's limits) is
    /// made on the CPU (`--backend auto`); otherwise that variant fails alone.
    pub cpu_fallback: bool,
}

/// Where a batch stands, after each chunk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Jobs finished (ok, failed or skipped).
    pub jobs_done: usize,
    /// Jobs in the batch (this shard).
    pub jobs_total: usize,
    /// Jobs that failed (some variant failed).
    pub jobs_failed: usize,
    /// Maps made in this run.
    pub maps_done: usize,
    /// Seconds since the batch started.
    pub elapsed_s: f64,
}

/// What a batch did.
#[derive(Debug, Clone)]
pub struct BatchReport {
    /// Every summary row, in manifest order.
    pub rows: Vec<SummaryRow>,
    /// Jobs run.
    pub jobs: usize,
    /// Jobs mapped in this run without error.
    pub jobs_ok: usize,
    /// Jobs skipped (complete outputs existed).
    pub jobs_skipped: usize,
    /// Jobs with some failed variant.
    pub jobs_failed: usize,
    /// Maps made in this run.
    pub maps: usize,
    /// Seconds in the backend's fusion calls.
    pub fusion_s: f64,
    /// Seconds in all.
    pub wall_s: f64,
}

/// Which model a variant maps with.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct ModelKey(String);

impl ModelKey {
    /// The variant's model for a run of `robot` (a missing `model` is that robot's
    /// built-in one).
    fn of(v: &VariantSpec, robot: &str) -> ModelKey {
        ModelKey(v.spec.model_source_for(robot))
    }
}

/// One variant, ready to fuse.
struct ReadyVariant {
    options: MapOptions,
    model_key: ModelKey,
    model: Arc<SensorModel>,
    selected: SelectedStops,
}

/// One job, loaded or simulated.
struct ReadyJob<'a> {
    spec: &'a JobSpec,
    log: RunLog,
    log_file: Option<PathBuf>,
    /// The bytes the log was read from (copied into each variant's folder: what was
    /// mapped, even if the file changes during the batch).
    log_bytes: Option<Vec<u8>>,
    world: Option<World>,
    /// The run's robot (its name).
    robot: String,
    variants: Vec<std::result::Result<ReadyVariant, String>>,
    /// What refining the log's poses did, when a variant asked for refined poses.
    refinement: Option<Refinement>,
    prepare_s: f64,
}

/// Runs batches of jobs on one backend. Build once; [`BatchRunner::run`] may be
/// called many times (a service's worker keeps one).
pub struct BatchRunner {
    backend: Backend,
    config: BatchConfig,
    /// Models loaded so far, by [`ModelKey`]: most are loaded before a chunk, the
    /// built-in models of other robots when a run names one.
    models: std::sync::Mutex<HashMap<ModelKey, std::result::Result<Arc<SensorModel>, String>>>,
}

/// Removes what a killed run may leave in a job folder: the hidden temporaries of
/// atomic writes (`.NAME.partXXXXXX`, `.NAME.oldXXXXXX`, `.NAME.tmpXXXXXX`).
fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let ours =
            name.starts_with('.') && [".part", ".old", ".tmp"].iter().any(|t| name.contains(t));
        if ours {
            let p = e.path();
            let _ = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
        }
    }
}

/// A row's JSON without its timings (what a job record keeps).
fn untimed(r: &SummaryRow) -> Value {
    let mut v = r.to_json();
    if let Value::Object(m) = &mut v {
        for k in TIMING_FIELDS {
            m.remove(k);
        }
    }
    v
}

fn json_f32(x: f32) -> Value {
    // f32 → f64 exactly, then the shortest decimal that reads back as the f32.
    serde_json::from_str(&format!("{x}")).unwrap_or(Value::Null)
}

impl BatchRunner {
    /// A runner on `backend` (opened once by the caller: one GPU context).
    pub fn new(backend: Backend, config: BatchConfig) -> BatchRunner {
        BatchRunner {
            backend,
            config,
            models: Default::default(),
        }
    }

    /// The backend the jobs are fused on.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// The folder a job writes to.
    pub fn job_dir(&self, job: &JobSpec) -> PathBuf {
        self.config.out.join(&job.id)
    }

    /// The summary rows of a finished job (`skipped`), when its outputs are complete
    /// for this spec; `None` when it must run.
    pub fn finished_rows(&self, job: &JobSpec) -> Option<Vec<SummaryRow>> {
        let dir = self.job_dir(job);
        let text = std::fs::read_to_string(dir.join(JOB_RECORD)).ok()?;
        let rec: Value = serde_json::from_str(&text).ok()?;
        if rec.get("format")?.as_str()? != JOB_RECORD_FORMAT || rec.get("job")? != &job.spec {
            return None;
        }
        if !job.variants.iter().all(|v| dir.join(&v.label).is_dir()) {
            return None;
        }
        rec.get("rows")?
            .as_array()?
            .iter()
            .map(|r| {
                SummaryRow::from_json(r).ok().map(|mut r| {
                    r.status = Status::Skipped;
                    r
                })
            })
            .collect()
    }

    /// Runs `jobs` (any subset of a manifest, e.g. a shard) in order; calls
    /// `after_chunk` with every row so far (manifest order) and the progress after
    /// each chunk. Job failures are rows, not errors; an error here is the batch's
    /// own (its output folder cannot be written, `after_chunk` failed).
    pub fn run(
        &mut self,
        jobs: &[&JobSpec],
        after_chunk: &mut dyn FnMut(&[SummaryRow], &Progress) -> Result<()>,
    ) -> Result<BatchReport> {
        let t0 = Instant::now();
        std::fs::create_dir_all(&self.config.out).map_err(|e| Error::io(&self.config.out, e))?;
        let mut rows: Vec<SummaryRow> = Vec::new();
        let mut todo: Vec<&JobSpec> = Vec::new();
        let mut report = BatchReport {
            rows: Vec::new(),
            jobs: jobs.len(),
            jobs_ok: 0,
            jobs_skipped: 0,
            jobs_failed: 0,
            maps: 0,
            fusion_s: 0.0,
            wall_s: 0.0,
        };
        for &j in jobs {
            match (!self.config.force)
                .then(|| self.finished_rows(j))
                .flatten()
            {
                Some(done) => {
                    rows.extend(done);
                    report.jobs_skipped += 1;
                }
                None => todo.push(j),
            }
        }
        crate::batch::summary::sort_rows(&mut rows);
        let mut progress = Progress {
            jobs_done: report.jobs_skipped,
            jobs_total: jobs.len(),
            jobs_failed: 0,
            maps_done: 0,
            elapsed_s: t0.elapsed().as_secs_f64(),
        };
        after_chunk(&rows, &progress)?;
        for chunk in todo.chunks(self.config.jobs_at_once.max(1)) {
            let (chunk_rows, fusion_s) = self.run_chunk(chunk)?;
            report.fusion_s += fusion_s;
            for j in chunk {
                let failed = chunk_rows
                    .iter()
                    .any(|r| r.job == j.index && r.status == Status::Failed);
                if failed {
                    report.jobs_failed += 1;
                } else {
                    report.jobs_ok += 1;
                }
            }
            let maps = chunk_rows.iter().filter(|r| r.status == Status::Ok).count();
            report.maps += maps;
            rows.extend(chunk_rows);
            crate::batch::summary::sort_rows(&mut rows);
            progress.jobs_done += chunk.len();
            progress.jobs_failed = report.jobs_failed;
            progress.maps_done += maps;
            progress.elapsed_s = t0.elapsed().as_secs_f64();
            after_chunk(&rows, &progress)?;
        }
        report.rows = rows;
        report.wall_s = t0.elapsed().as_secs_f64();
        Ok(report)
    }

    /// Loads the models the chunk needs (once per batch; a failure is remembered
    /// and fails the variants that use it).
    fn load_models(&mut self, chunk: &[&JobSpec]) {
        for j in chunk {
            for v in &j.variants {
                // A failure is remembered and fails the variants that use it.
                let _ = self.model(v, DEFAULT_ROBOT);
            }
        }
    }

    /// The model a variant maps a run of `robot` with (loaded once).
    fn model(&self, v: &VariantSpec, robot: &str) -> std::result::Result<Arc<SensorModel>, String> {
        let key = ModelKey::of(v, robot);
        let mut models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        models
            .entry(key)
            .or_insert_with(|| {
                v.spec
                    .load_model_for(robot)
                    .map(Arc::new)
                    .map_err(|e| e.to_string())
            })
            .clone()
    }

    /// Loads or simulates one job and selects each variant's stops.
    fn prepare<'a>(&self, spec: &'a JobSpec) -> std::result::Result<ReadyJob<'a>, String> {
        let t0 = Instant::now();
        let (log, log_file, log_bytes, world) = match &spec.source {
            JobSource::Log {
                log,
                world,
                no_world,
            } => {
                let (l, bytes) =
                    RunLog::load_file_with_bytes(log, crate::limits::MemoryBudget::default())
                        .map_err(|e| e.to_string())?;
                // As `fuse` does: the given world, else the one the log's header names.
                let w = match world {
                    Some(p) => Some(World::load_or_builtin(Some(p)).map_err(|e| e.to_string())?),
                    None if *no_world => None,
                    None => header_world(&l.header, &HeaderWorlds::FilesAndBuiltins)
                        .map_err(|e| e.to_string())?
                        .map(|(w, _)| w),
                };
                (l, Some(log.clone()), Some(bytes), w)
            }
            JobSource::Simulate(run) => {
                let w = World::load_or_builtin(run.world.as_deref()).map_err(|e| e.to_string())?;
                let cfg = run.config().map_err(|e| e.to_string())?;
                let ir = run.ir_model().map_err(|e| e.to_string())?;
                let (l, _) = simulate(&w, &ir, &cfg);
                (l, None, None, Some(w))
            }
        };
        let log_path = log_file
            .clone()
            .unwrap_or_else(|| PathBuf::from("(simulated run)"));
        // Refined poses once per job, for every variant that asks for them.
        let wants_refined = spec
            .variants
            .iter()
            .any(|v| v.spec.poses == PoseSource::Refined);
        let mut refinement = None;
        let mut log = log;
        if wants_refined && needs_refinement(&log) {
            let (l, r) = refine_log(&log, &log_path, RefineParams::default(), &mut CpuScorer)
                .map_err(|e| e.to_string())?;
            log = l;
            refinement = Some(r);
        }
        let robot = log.robot_name(&log_path).map_err(|e| e.to_string())?;
        let variants = spec
            .variants
            .iter()
            .map(|v| {
                let key = ModelKey::of(v, &robot);
                let model = self.model(v, &robot)?;
                // What `map` and `fuse` do: the map follows the run when no world,
                // size or extent is given; a run with nothing to fuse, or none of
                // whose stops lies on the map, is refused.
                let MapPlan {
                    options, selected, ..
                } = v
                    .spec
                    .plan(world.as_ref(), &log, &log_path, &model, None)
                    .map_err(|e| e.to_string())?;
                v.spec
                    .check_memory(&options, world.is_some(), 0)
                    .map_err(|e| e.to_string())?;
                Ok(ReadyVariant {
                    options,
                    model_key: key,
                    model,
                    selected,
                })
            })
            .collect();
        Ok(ReadyJob {
            spec,
            log,
            log_file,
            log_bytes,
            world,
            robot,
            variants,
            refinement,
            prepare_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// Runs one chunk of jobs; returns its rows and the seconds spent fusing.
    fn run_chunk(&mut self, chunk: &[&JobSpec]) -> Result<(Vec<SummaryRow>, f64)> {
        self.load_models(chunk);
        for j in chunk {
            let dir = self.job_dir(j);
            remove_stale_temporaries(&dir);
            let rec = dir.join(JOB_RECORD);
            if rec.exists() {
                std::fs::remove_file(&rec).map_err(|e| Error::io(&rec, e))?;
            }
        }
        let this = &*self;
        let prepared: Vec<std::result::Result<ReadyJob, String>> =
            chunk.par_iter().map(|j| this.prepare(j)).collect();
        let mut rows = Vec::new();
        let mut ready: Vec<ReadyJob> = Vec::new();
        for (j, p) in chunk.iter().zip(prepared) {
            match p {
                Ok(r) => ready.push(r),
                Err(e) => rows.extend(failed_job_rows(j, &e)),
            }
        }
        let (written, fusion_s) = self.fuse_and_write(&ready)?;
        rows.extend(written);
        Ok((rows, fusion_s))
    }

    /// Fuses prepared jobs ([`fuse_plans`]: map groups per job, one fusion call per
    /// model and backend, in parts that fit the memory budget), writes each variant's
    /// folder as its part is fused, then the job records; their rows and the seconds
    /// spent fusing.
    fn fuse_and_write(&mut self, ready: &[ReadyJob]) -> Result<(Vec<SummaryRow>, f64)> {
        // One plan per variant that prepared.
        let mut which: Vec<(usize, usize)> = Vec::new();
        let mut plans: Vec<FusePlan> = Vec::new();
        for (ji, job) in ready.iter().enumerate() {
            for (vi, v) in job.variants.iter().enumerate() {
                let Ok(v) = v else { continue };
                which.push((ji, vi));
                plans.push(FusePlan {
                    model_key: &v.model_key.0,
                    model: &v.model,
                    options: &v.options,
                    stops: &v.selected.stops,
                    run: ji,
                    with_world: job.world.is_some(),
                });
            }
        }
        let mut described: HashMap<(ModelKey, bool), String> = HashMap::new();
        for job in ready {
            for v in job.variants.iter().flatten() {
                for on_cpu in [false, true] {
                    described
                        .entry((v.model_key.clone(), on_cpu))
                        .or_insert_with(|| {
                            if on_cpu {
                                Backend::Cpu.describe_for(&v.model)
                            } else {
                                self.backend.describe_for(&v.model)
                            }
                        });
                }
            }
        }
        let mut per_job: Vec<Vec<SummaryRow>> = vec![Vec::new(); ready.len()];
        let mut job_failed = vec![false; ready.len()];
        for (ji, job) in ready.iter().enumerate() {
            for (vi, v) in job.variants.iter().enumerate() {
                if let Err(e) = v {
                    per_job[ji].push(failed_variant_row(job.spec, vi, e));
                    job_failed[ji] = true;
                }
            }
        }
        let out = self.config.out.clone();
        let bounds = FuseBounds {
            part_bytes: crate::limits::DEFAULT_MAX_MEMORY,
            cpu_fallback: self.config.cpu_fallback,
        };
        let report = fuse_plans(&mut self.backend, &plans, &bounds, None, &mut |part| {
            let written: Vec<(usize, usize, Result<Vec<SummaryRow>>)> = part
                .into_par_iter()
                .map(|f| {
                    let (ji, vi) = which[f.plan];
                    let r = match f.maps {
                        Err(e) => Err(Error::Usage(e)),
                        Ok(maps) => {
                            let key = (
                                ModelKey::of(&ready[ji].spec.variants[vi], &ready[ji].robot),
                                f.on_cpu,
                            );
                            let name = described.get(&key).cloned().unwrap_or_default();
                            write_variant(&out, &ready[ji], vi, maps, f.fuse_s_per_map, &name)
                        }
                    };
                    (ji, vi, r)
                })
                .collect();
            for (ji, vi, r) in written {
                match r {
                    Ok(rs) => per_job[ji].extend(rs),
                    Err(e) => {
                        per_job[ji].push(failed_variant_row(ready[ji].spec, vi, &e.to_string()));
                        job_failed[ji] = true;
                    }
                }
            }
            Ok(())
        })?;
        let mut rows = Vec::new();
        for (ji, mut jr) in per_job.into_iter().enumerate() {
            jr.sort_by_key(|r| r.variant_index);
            let job = &ready[ji];
            let n_rows = jr.len().max(1) as f64;
            for r in &mut jr {
                r.prepare_s = Some(job.prepare_s);
                r.seconds += job.prepare_s / n_rows;
            }
            if !job_failed[ji] {
                let rec = json!({
                    "format": JOB_RECORD_FORMAT,
                    "job": job.spec.spec,
                    "rows": jr.iter().map(untimed).collect::<Vec<_>>(),
                });
                let text = serde_json::to_string_pretty(&rec).expect("JSON of plain values");
                crate::output::write_bytes(
                    self.job_dir(job.spec).join(JOB_RECORD),
                    format!("{text}\n").as_bytes(),
                )?;
            }
            rows.extend(jr);
        }
        Ok((rows, report.fusion_s))
    }
}

/// The rows of a job that failed before any variant: one per variant.
fn failed_job_rows(job: &JobSpec, error: &str) -> Vec<SummaryRow> {
    (0..job.variants.len())
        .map(|vi| failed_variant_row(job, vi, error))
        .collect()
}

fn failed_variant_row(job: &JobSpec, vi: usize, error: &str) -> SummaryRow {
    SummaryRow {
        job: job.index,
        id: job.id.clone(),
        variant: job.variants[vi].label.clone(),
        variant_index: vi,
        map: None,
        status: Status::Failed,
        error: Some(error.to_string()),
        out: None,
        facts: [(
            "source".to_string(),
            Value::from(match job.source {
                JobSource::Log { .. } => "log",
                JobSource::Simulate(_) => "simulation",
            }),
        )]
        .into(),
        metrics: Default::default(),
        seconds: 0.0,
        prepare_s: None,
        fuse_s: None,
        write_s: None,
    }
}

/// Finishes one variant (metrics) and writes its folder; its summary rows.
fn write_variant(
    out: &Path,
    job: &ReadyJob,
    vi: usize,
    maps: Vec<GlobalMap>,
    fuse_s_per_map: f64,
    backend: &str,
) -> Result<Vec<SummaryRow>> {
    let t0 = Instant::now();
    let spec = &job.spec.variants[vi];
    let v = match &job.variants[vi] {
        Ok(v) => v,
        Err(e) => return Err(Error::Usage(e.clone())),
    };
    let map_job = MapJob {
        model: &v.model,
        options: v.options.clone(),
        world: job.world.as_ref(),
    };
    let results = map_job.finish(&v.selected.stops, maps)?;
    let info = RunInfo {
        log: &job.log,
        selected: &v.selected,
        backend: backend.to_string(),
        options: &v.options,
        model_source: spec.spec.model_source_for(&job.robot),
        log_file: job.log_file.as_deref(),
        log_bytes: job.log_bytes.as_deref(),
        refinement: job
            .refinement
            .as_ref()
            .filter(|_| v.options.poses == PoseSource::Refined),
    };
    let dir = out.join(&job.spec.id).join(&spec.label);
    write_outputs(&dir, &results, &info, job.world.as_ref())?;
    let write_s = t0.elapsed().as_secs_f64();
    let n = results.len().max(1) as f64;
    Ok(results
        .iter()
        .map(|r| {
            let rel = if results.len() == 1 {
                format!("{}/{}", job.spec.id, spec.label)
            } else {
                format!("{}/{}/{}", job.spec.id, spec.label, r.label)
            };
            SummaryRow {
                job: job.spec.index,
                id: job.spec.id.clone(),
                variant: spec.label.clone(),
                variant_index: vi,
                map: Some(r.label.clone()),
                status: Status::Ok,
                error: None,
                out: Some(rel),
                facts: facts(job, v, r, &spec.spec.model_source_for(&job.robot), backend),
                metrics: metrics(r),
                seconds: fuse_s_per_map + write_s / n,
                prepare_s: None,
                fuse_s: Some(fuse_s_per_map),
                write_s: Some(write_s / n),
            }
        })
        .collect())
}

fn facts(
    job: &ReadyJob,
    v: &ReadyVariant,
    r: &MapResult,
    model: &str,
    backend: &str,
) -> std::collections::BTreeMap<String, Value> {
    let o = &v.options;
    let mut f = std::collections::BTreeMap::new();
    let mut put = |k: &str, x: Value| {
        f.insert(k.to_string(), x);
    };
    put(
        "source",
        match job.spec.source {
            JobSource::Log { .. } => "log".into(),
            JobSource::Simulate(_) => "simulation".into(),
        },
    );
    put("rule", r.rule.name().into());
    // pim-power's exponent; the other rules have none (empty in the CSV).
    put(
        "pim_k",
        match r.rule {
            crate::fusion::FusionRule::PimPower { k } => json_f32(k),
            _ => Value::Null,
        },
    );
    put(
        "prior",
        match r.prior {
            PriorMode::Model => "model".into(),
            PriorMode::None => "none".into(),
        },
    );
    put("poses", o.poses.name().into());
    put("cell_mm", json_f32(o.cell_mm));
    put("size", json!([o.cols, o.rows]));
    put(
        "origin_mm",
        Value::Array(o.origin_mm.iter().map(|&x| json_f32(x)).collect()),
    );
    put(
        "clamp_belief",
        o.clamp_belief
            .map_or(Value::Null, |(a, b)| json!([json_f32(a), json_f32(b)])),
    );
    put("model", model.into());
    put("backend", backend.into());
    put("stops_total", v.selected.total.into());
    put("stops_fused", v.selected.stops.len().into());
    f
}

fn metrics(r: &MapResult) -> std::collections::BTreeMap<String, Value> {
    let Some(m) = &r.metrics else {
        return Default::default();
    };
    let mut out: std::collections::BTreeMap<String, Value> = match serde_json::to_value(m) {
        Ok(Value::Object(o)) => o.into_iter().collect(),
        _ => Default::default(),
    };
    let all_free =
        (m.observed_cells > 0).then(|| m.observed_free_cells as f64 / m.observed_cells as f64);
    out.insert("all_free_accuracy".into(), all_free.into());
    out
}
