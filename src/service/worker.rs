//! The worker: one thread that owns the backend (one GPU context, its pipelines and
//! buffers, built once) and maps queued jobs in batches.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use serde_json::Value;

use crate::cli::map_args::{check_fusable, MapArgs};
use crate::fusion::cpu_mapper::for_each_disc_cell;
use crate::fusion::GlobalMap;
use crate::ism::SensorModel;
use crate::limits::MemoryBudget;
use crate::pipeline::map_job::{select_stops, write_outputs, RunInfo, SelectedStops};
use crate::pipeline::{Backend, MapGrid, MapJob, MapOptions, StopsOutside};
use crate::runlog::RunLog;
use crate::service::jobs::{JobState, MapRecord};
use crate::service::Service;
use crate::world::World;
use crate::{Error, Result};

/// The name a run log goes by in messages: errors read `run.jsonl:LINE: FIELD: …`.
pub const RUN_NAME: &str = "run.jsonl";

/// Parses a run log's bytes (an upload, or a stored run).
pub fn parse_run(bytes: &[u8], budget: MemoryBudget) -> Result<RunLog> {
    Ok(RunLog::read_limited(Cursor::new(bytes), Path::new(RUN_NAME), budget, false)?.0)
}

/// The world a log's header names, when it is a built-in one (a client cannot make the
/// server read its files); for the metrics.
pub fn header_world(log: &RunLog) -> Result<Option<World>> {
    let Some(name) = &log.header.world else {
        return Ok(None);
    };
    let name = name.strip_prefix("builtin:").unwrap_or(name);
    if crate::world::world::BUILTIN_WORLDS
        .iter()
        .any(|(n, _)| *n == name)
    {
        return Ok(Some(World::builtin(name)?));
    }
    Ok(None)
}

/// A job resolved against its run: what will be fused, on which grid.
pub struct Plan {
    /// The world for the metrics, when the header names a built-in one.
    pub world: Option<World>,
    /// The resolved options (the grid fitted to the run when it follows it).
    pub options: MapOptions,
    /// The stops to fuse.
    pub selected: SelectedStops,
}

/// Resolves `args` against a run as `gridfuse fuse` does, refusing maps of more than
/// `max_cells` cells and maps that no fused stop lies on.
pub fn plan(log: &RunLog, args: &MapArgs, model: &SensorModel, max_cells: u64) -> Result<Plan> {
    let path = Path::new(RUN_NAME);
    let world = header_world(log)?;
    let options = args.options_for_log(world.as_ref(), log, path, model.radius_mm())?;
    let cells = options.cols as u64 * options.rows as u64;
    if cells > max_cells {
        return Err(Error::Usage(format!(
            "a {}x{} map has {cells} cells, more than this server's limit of {max_cells} (--max-cells); use larger cells (`cell_mm`) or a smaller `size`",
            options.cols, options.rows
        )));
    }
    let selected = select_stops(log, &options.stop_policy(), path)?;
    check_fusable(log, &selected, path)?;
    let grid = MapGrid {
        cols: options.cols,
        rows: options.rows,
        origin_mm: options.origin_mm,
    };
    let extent = grid.extent(options.cell_mm);
    let outside = StopsOutside::count(&selected.stops, &extent, model.radius_mm());
    if outside.missed == outside.total {
        return Err(Error::invalid(
            path,
            format!(
                "no fused stop lies on the map: {}; give an `extent_mm` that covers the run, or leave out `size` and `extent_mm` so that the map follows it",
                outside.describe(&extent)
            ),
        ));
    }
    Ok(Plan {
        world,
        options,
        selected,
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

/// The worker's state: the backend and the models loaded so far.
pub struct Worker {
    backend: Backend,
    models: HashMap<String, Arc<SensorModel>>,
}

impl Worker {
    /// A worker on `backend`.
    pub fn new(backend: Backend) -> Worker {
        Worker {
            backend,
            models: HashMap::new(),
        }
    }

    /// The model `args` name, loaded once.
    pub fn model(&mut self, args: &MapArgs) -> Result<Arc<SensorModel>> {
        let key = format!("{}|{}", args.ism, args.model_source());
        if let Some(m) = self.models.get(&key) {
            return Ok(m.clone());
        }
        let m = Arc::new(args.load_model()?);
        self.models.insert(key, m.clone());
        Ok(m)
    }

    /// Maps a batch of jobs taken from the queue, one result per job in order. The
    /// one place that decides how a batch runs on the backend.
    pub fn run_batch(&mut self, service: &Service, jobs: &[MapRecord]) -> Vec<Result<JobOutcome>> {
        jobs.iter().map(|j| self.run_one(service, j)).collect()
    }

    fn run_one(&mut self, service: &Service, job: &MapRecord) -> Result<JobOutcome> {
        let args = crate::service::options::MapRequest::from_normalised(&job.options)?;
        let model = self.model(&args)?;
        let run = service.run(&job.run)?;
        let p = plan(&run.log, &args, &model, service.config.max_cells)?;
        let o = &p.options;
        #[cfg(feature = "gpu")]
        let mut cpu = None;
        #[cfg(feature = "gpu")]
        let backend = match &self.backend {
            Backend::Gpu(g) if g.fits(o.cols, o.rows).is_err() => cpu.insert(Backend::Cpu),
            _ => &mut self.backend,
        };
        #[cfg(not(feature = "gpu"))]
        let backend = &mut self.backend;
        let job_run = MapJob {
            model: &model,
            options: o.clone(),
            world: p.world.as_ref(),
        };
        let results = job_run.run(&p.selected.stops, backend)?;
        let info = RunInfo {
            log: &run.log,
            selected: &p.selected,
            backend: backend.describe_for(&model),
            options: o,
            model_source: args.model_source(),
            log_file: None,
            log_bytes: Some(&run.bytes),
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
            for_each_disc_cell(&probe, s, model.radius_mm(), |_, _, _| per_variant += 1);
        }
        Ok(JobOutcome {
            metrics: service.store.metrics(&job.id)?,
            cell_updates: per_variant * o.variants.len() as u64,
        })
    }

    /// Where maps are made, for `/metrics` and the page.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }
}

/// The worker thread's loop: take a batch, map it, record each job's end, until the
/// service stops (a batch under way is finished first; queued jobs stay queued in the
/// data folder and run after a restart).
pub fn work(mut worker: Worker, service: Arc<Service>) {
    while let Some(batch) = service.jobs.take_batch(service.config.batch) {
        let t0 = Instant::now();
        // A panic (a bug) fails the batch's jobs, not the service.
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
        for (job, r) in batch.iter().zip(results) {
            match r {
                Ok(outcome) => {
                    service.metrics.add_map(outcome.cell_updates);
                    service
                        .jobs
                        .finish(&job.id, JobState::Done(outcome.metrics));
                }
                Err(e) => {
                    let msg = e.to_string();
                    service.metrics.add_failure();
                    let _ = service.store.put_error(&job.id, &msg);
                    service.jobs.finish(&job.id, JobState::Failed(msg));
                }
            }
        }
    }
}
