//! The worker: one thread that owns the backend (one GPU context, its pipelines and
//! buffers, built once) and maps queued jobs in batches.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use serde_json::Value;

use crate::fusion::cpu_mapper::for_each_disc_cell;
use crate::fusion::GlobalMap;
use crate::ism::SensorModel;
use crate::limits::MemoryBudget;
use crate::pipeline::fuse_plans::{fuse_plans, FuseBounds, FusePlan};
use crate::pipeline::header_world::HeaderWorlds;
use crate::pipeline::map_job::{write_outputs, RunInfo, SelectedStops};
use crate::pipeline::refinement::Refinement;
use crate::pipeline::{Backend, MapJob, MapOptions, MapPlan, MapSpec, PoseSource};
use crate::runlog::RunLog;
use crate::service::jobs::{JobState, MapRecord};
use crate::service::run_cache::CachedRun;
use crate::service::Service;
use crate::world::World;
use crate::{Error, Result};

/// The name a run log goes by in messages: errors read `run.jsonl:LINE: FIELD: …`.
pub const RUN_NAME: &str = "run.jsonl";

/// Parses a run log's bytes (an upload, or a stored run).
pub fn parse_run(bytes: &[u8], budget: MemoryBudget) -> Result<RunLog> {
    Ok(RunLog::read_limited(Cursor::new(bytes), Path::new(RUN_NAME), budget, false)?.0)
}

/// The world a log's header names, for the extent and the metrics: a built-in one,
/// or a file inside the server's `--world-dir` (a client cannot make the server read
/// other files).
pub fn header_world(log: &RunLog, world_dir: Option<&Path>) -> Result<Option<World>> {
    let which = match world_dir {
        Some(d) => HeaderWorlds::FilesUnder(d.to_path_buf()),
        None => HeaderWorlds::BuiltinsOnly,
    };
    Ok(crate::pipeline::header_world::header_world(&log.header, &which)?.map(|(w, _)| w))
}

/// A job resolved against its run: what will be fused, on which grid.
pub struct Plan {
    /// The world for the metrics, when the header names a built-in one.
    pub world: Option<World>,
    /// The resolved options (the grid fitted to the run when it follows it).
    pub options: MapOptions,
    /// The stops to fuse.
    pub selected: SelectedStops,
    /// With `poses: refined`: the run with its refined poses, and what the refinement
    /// did.
    pub refined: Option<(RunLog, Refinement)>,
}

/// Resolves `args` against a run as `gridfuse fuse` does, refusing maps of more than
/// `max_cells` cells and maps that no fused stop lies on. With `refine` false (the
/// check made while a client waits), `poses: refined` is planned on the odometric
/// poses, which the refined ones stay near; the worker plans again with `refine`.
pub fn plan(
    log: &RunLog,
    spec: &MapSpec,
    model: &SensorModel,
    config: &crate::service::ServeConfig,
    refine: bool,
) -> Result<Plan> {
    let max_cells = config.max_cells;
    let path = Path::new(RUN_NAME);
    let world = header_world(log, config.world_dir.as_deref())?;
    let quick;
    let spec = if !refine && spec.poses == PoseSource::Refined {
        let mut a = spec.clone();
        a.poses = PoseSource::Odometry;
        quick = a;
        &quick
    } else {
        spec
    };
    let MapPlan {
        options,
        selected,
        refined,
        ..
    } = spec.plan(world.as_ref(), log, path, model, None)?;
    let cells = options.cols as u64 * options.rows as u64;
    if cells > max_cells {
        return Err(Error::Usage(format!(
            "a {}x{} map has {cells} cells, more than this server's limit of {max_cells} (--max-cells); use larger cells (`cell_mm`) or a smaller `size`",
            options.cols, options.rows
        )));
    }
    spec.check_memory(&options, world.is_some(), 0)?;
    Ok(Plan {
        world,
        options,
        selected,
        refined,
    })
}

/// What a finished job reports.
#[derive(Debug, Clone)]
pub struct JobOutcome {
    /// Its `metrics.json`.
    pub metrics: Value,
    /// Cells updated (stops × the cells of their discs on the map, per variant).
    pub cell_updates: u64,
}

/// A job ready to fuse: its options resolved against its run.
struct Ready {
    /// Index in the batch.
    index: usize,
    model: Arc<SensorModel>,
    model_key: String,
    run: Arc<CachedRun>,
    plan: Plan,
}

/// The worker's state: the backend, a CPU backend for maps the GPU cannot hold, and
/// the models loaded so far.
pub struct Worker {
    backend: Backend,
    cpu: Backend,
    models: HashMap<String, Arc<SensorModel>>,
    /// Map groups of the last batch.
    pub last_groups: usize,
}

impl Worker {
    /// A worker on `backend`.
    pub fn new(backend: Backend) -> Worker {
        Worker {
            backend,
            cpu: Backend::Cpu,
            models: HashMap::new(),
            last_groups: 0,
        }
    }

    /// The model `spec` names, loaded once.
    /// The model `spec` names for a run of `robot` (a missing `model` is that robot's
    /// built-in one), loaded once.
    fn model(&mut self, spec: &MapSpec, robot: &str) -> Result<(Arc<SensorModel>, String)> {
        let key = spec.model_source_for(robot);
        if let Some(m) = self.models.get(&key) {
            return Ok((m.clone(), key));
        }
        let m = Arc::new(spec.load_model_for(robot)?);
        self.models.insert(key.clone(), m.clone());
        Ok((m, key))
    }

    fn prepare(&mut self, service: &Service, index: usize, job: &MapRecord) -> Result<Ready> {
        let spec = crate::service::options::MapRequest::from_normalised(&job.options)?;
        let run = service.run(&job.run)?;
        let robot = run.log.robot_name(Path::new(RUN_NAME))?;
        let (model, model_key) = self.model(&spec, &robot)?;
        let plan = plan(&run.log, &spec, &model, &service.config, true)?;
        Ok(Ready {
            index,
            model,
            model_key,
            run,
            plan,
        })
    }

    /// Maps a batch of jobs taken from the queue, one result per job in order, with
    /// [`fuse_plans`]: jobs that share a run, a model, a grid and a stop selection form
    /// one map group (one network evaluation for all their maps); the groups of one
    /// model are fused with one call (on the GPU: stop k of every map in one
    /// dispatch), in parts that fit the memory budget together (each job alone was
    /// checked against its own when requested); metrics and output folders are then
    /// made in parallel.
    pub fn run_batch(&mut self, service: &Service, jobs: &[MapRecord]) -> Vec<Result<JobOutcome>> {
        let mut out: Vec<Option<Result<JobOutcome>>> = jobs.iter().map(|_| None).collect();
        let mut ready: Vec<Ready> = Vec::new();
        for (i, j) in jobs.iter().enumerate() {
            match self.prepare(service, i, j) {
                Ok(r) => ready.push(r),
                Err(e) => out[i] = Some(Err(e)),
            }
        }
        // Jobs of one run (one cached log) may share a map group.
        let run_of: Vec<usize> = ready
            .iter()
            .map(|r| {
                ready
                    .iter()
                    .position(|o| Arc::ptr_eq(&o.run, &r.run))
                    .expect("itself")
            })
            .collect();
        let plans: Vec<FusePlan> = ready
            .iter()
            .zip(&run_of)
            .map(|(r, &run)| FusePlan {
                model_key: &r.model_key,
                model: &r.model,
                options: &r.plan.options,
                stops: &r.plan.selected.stops,
                run,
                with_world: r.plan.world.is_some(),
            })
            .collect();
        let described: Vec<[String; 2]> = ready
            .iter()
            .map(|r| {
                [
                    self.backend.describe_for(&r.model),
                    self.cpu.describe_for(&r.model),
                ]
            })
            .collect();
        let report = fuse_plans(
            &mut self.backend,
            &plans,
            &FuseBounds::default(),
            None,
            &mut |part| {
                let written: Vec<(usize, Result<JobOutcome>)> = part
                    .into_par_iter()
                    .map(|f| {
                        let r = &ready[f.plan];
                        let result = f.maps.map_err(Error::Usage).and_then(|maps| {
                            let name = &described[f.plan][usize::from(f.on_cpu)];
                            finish_job(service, &jobs[r.index], r, maps, name)
                        });
                        (r.index, result)
                    })
                    .collect();
                for (i, r) in written {
                    out[i] = Some(r);
                }
                Ok(())
            },
        );
        self.last_groups += report.map_or(0, |r| r.groups);
        out.into_iter()
            .map(|r| {
                r.unwrap_or_else(|| Err(Error::Usage("internal error: a job was not run".into())))
            })
            .collect()
    }

    /// Where maps are made, for `/metrics` and the page.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }
}

/// Metrics and the output folder of one fused job.
fn finish_job(
    service: &Service,
    job: &MapRecord,
    r: &Ready,
    maps: Vec<GlobalMap>,
    backend: &str,
) -> Result<JobOutcome> {
    let p = &r.plan;
    let o = &p.options;
    let map_job = MapJob {
        model: &r.model,
        options: o.clone(),
        world: p.world.as_ref(),
    };
    let results = map_job.finish(&p.selected.stops, maps)?;
    let info = RunInfo {
        log: p.refined.as_ref().map_or(&r.run.log, |(l, _)| l),
        refinement: p.refined.as_ref().map(|(_, x)| x),
        selected: &p.selected,
        backend: backend.to_string(),
        options: o,
        model_source: r.model_key.clone(),
        log_file: None,
        log_bytes: Some(&r.run.bytes),
    };
    write_outputs(
        &service.store.out_dir(&job.id),
        &results,
        &info,
        p.world.as_ref(),
    )?;
    let probe = GlobalMap::new(o.cols, o.rows, o.cell_mm, o.origin_mm);
    let mut per_variant = 0u64;
    for s in &p.selected.stops {
        for_each_disc_cell(&probe, s, r.model.radius_mm(), |_, _, _| per_variant += 1);
    }
    Ok(JobOutcome {
        metrics: service.store.metrics(&job.id)?,
        cell_updates: per_variant * o.variants.len() as u64,
    })
}

/// The worker thread's loop: take a batch, map it, record each job's end, until the
/// service stops (a batch under way is finished first; queued jobs stay queued in the
/// data folder and run after a restart).
pub fn work(mut worker: Worker, service: Arc<Service>) {
    while let Some(batch) = service
        .jobs
        .take_batch(service.config.batch, service.config.batch_linger)
    {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        for job in &batch {
            service.metrics.observe_queue_wait(now - job.created);
        }
        let t0 = Instant::now();
        // A panic (a bug) fails the batch's jobs, not the service.
        worker.last_groups = 0;
        let results = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            worker.run_batch(&service, &batch)
        }))
        .unwrap_or_else(|_| {
            batch
                .iter()
                .map(|_| {
                    Err(Error::Gpu(
                        "internal error: the worker panicked on this batch".into(),
                    ))
                })
                .collect()
        });
        let secs = t0.elapsed().as_secs_f64();
        service.metrics.add_busy(secs);
        service.metrics.add_batch(worker.last_groups);
        service
            .metrics
            .set_pipelines(worker.backend.pipelines_compiled());
        for (job, r) in batch.iter().zip(results) {
            // One line per finished job: what an operator greps for.
            match &r {
                Ok(_) => eprintln!(
                    "gridfuse serve: map {} of run {} done ({} jobs in {secs:.2} s)",
                    job.id,
                    job.run,
                    batch.len()
                ),
                Err(e) => eprintln!(
                    "gridfuse serve: map {} of run {} failed: {e}",
                    job.id, job.run
                ),
            }
            match r {
                Ok(outcome) => {
                    service.metrics.add_map(outcome.cell_updates);
                    service
                        .jobs
                        .finish(&job.id, JobState::Done(outcome.metrics));
                }
                Err(e) => {
                    // In the API's words: keys, not the command line's flags.
                    let msg = crate::service::options::as_keys(&e.to_string());
                    service.metrics.add_failure();
                    let _ = service.store.put_error(&job.id, &msg);
                    service.jobs.finish(&job.id, JobState::Failed(msg));
                }
            }
        }
    }
}
