//! Where the fusion runs: the GPU kernels, the CPU on all cores, or the
//! single-threaded CPU reference.

use std::str::FromStr;

use crate::fusion::{cpu_mapper, FuseGroup, FusionParams, GlobalMap, MapStop};
#[cfg(feature = "gpu")]
use crate::gpu::{GpuContext, GpuMapper};
use crate::ism::SensorModel;
use crate::Result;

/// `--backend`: `gpu`, `cpu` (all cores), `cpu-ref` (the single-threaded reference)
/// or `auto` (the GPU when an adapter exists, else the CPU).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// The GPU kernels; an error when no adapter can be had.
    Gpu,
    /// The CPU on all cores, equal bit for bit to the reference.
    Cpu,
    /// The single-threaded CPU reference.
    CpuRef,
    /// The GPU when an adapter exists, else the CPU (all cores) with a notice.
    #[default]
    Auto,
}

impl FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "gpu" => Ok(BackendChoice::Gpu),
            "cpu" => Ok(BackendChoice::Cpu),
            "cpu-ref" => Ok(BackendChoice::CpuRef),
            "auto" => Ok(BackendChoice::Auto),
            o => Err(format!("unknown backend {o:?} (gpu, cpu, cpu-ref, auto)")),
        }
    }
}

/// A ready backend. The GPU one holds its context, pipelines and buffers, built once.
pub enum Backend {
    /// The CPU on all cores ([`cpu_mapper::fuse_groups`]): bit for bit the reference.
    Cpu,
    /// The single-threaded CPU reference ([`cpu_mapper::fuse_groups_ref`]).
    CpuRef,
    /// The GPU kernels, with their context and buffers.
    #[cfg(feature = "gpu")]
    Gpu(Box<GpuMapper>),
}

impl Backend {
    /// Opens the chosen backend. `auto` falls back to the CPU with a one-line notice
    /// on standard error when no adapter can be had; `gpu` fails instead.
    pub fn open(choice: BackendChoice, verbose: bool) -> Result<Backend> {
        #[cfg(not(feature = "gpu"))]
        {
            let _ = verbose;
            match choice {
                BackendChoice::Cpu => Ok(Backend::Cpu),
                BackendChoice::CpuRef => Ok(Backend::CpuRef),
                BackendChoice::Gpu => Err(crate::Error::NoAdapter(
                    "this build of gridfuse has no GPU backend (cargo feature `gpu`)".into(),
                )),
                BackendChoice::Auto => Ok(Backend::Cpu),
            }
        }
        #[cfg(feature = "gpu")]
        match choice {
            BackendChoice::Cpu => Ok(Backend::Cpu),
            BackendChoice::CpuRef => Ok(Backend::CpuRef),
            BackendChoice::Gpu => Ok(Backend::Gpu(Box::new(GpuMapper::new(&GpuContext::new(
                verbose,
            )?)?))),
            BackendChoice::Auto => {
                match GpuContext::new(verbose).and_then(|c| GpuMapper::new(&c)) {
                    Ok(m) => Ok(Backend::Gpu(Box::new(m))),
                    Err(e) => {
                        eprintln!("gridfuse: notice: {e}; mapping on the CPU");
                        Ok(Backend::Cpu)
                    }
                }
            }
        }
    }

    /// Opens the GPU backend on an existing context (shared with other users of it).
    #[cfg(feature = "gpu")]
    pub fn on_context(ctx: &GpuContext) -> Result<Backend> {
        Ok(Backend::Gpu(Box::new(GpuMapper::new(ctx)?)))
    }

    /// Caps the GPU memory a batch of maps may take (no effect on the CPU backends).
    pub fn set_max_gpu_bytes(&mut self, bytes: u64) {
        #[cfg(not(feature = "gpu"))]
        let _ = bytes;
        #[cfg(feature = "gpu")]
        if let Backend::Gpu(g) = self {
            g.max_gpu_bytes = bytes;
        }
    }

    /// Opens the chosen backend for a `cols × rows` map with at most `max_gpu_bytes`
    /// of GPU memory, deciding before any work whether the GPU can hold it: `auto`
    /// falls back to the CPU with a notice when the map exceeds the bound or the
    /// adapter's limits (or there is no adapter); `gpu` fails then, naming the limit.
    pub fn open_for(
        choice: BackendChoice,
        verbose: bool,
        cols: usize,
        rows: usize,
        max_gpu_bytes: u64,
    ) -> Result<Backend> {
        let mut backend = Backend::open(choice, verbose)?;
        backend.set_max_gpu_bytes(max_gpu_bytes);
        #[cfg(not(feature = "gpu"))]
        let _ = (cols, rows);
        #[cfg(feature = "gpu")]
        if let Backend::Gpu(m) = &backend {
            if let Err(why) = m.fits(cols, rows) {
                if choice == BackendChoice::Gpu {
                    return Err(crate::Error::Usage(format!(
                        "--backend gpu: {why}; use --backend cpu (or auto), coarser cells or a larger --max-gpu-mb"
                    )));
                }
                eprintln!("gridfuse: notice: {why}; mapping on the CPU");
                return Ok(Backend::Cpu);
            }
        }
        Ok(backend)
    }

    /// Whether this backend can hold a `cols × rows` map (the CPU always can; the GPU
    /// within its memory bound and the adapter's limits); the reason when not.
    pub fn fits(&self, cols: usize, rows: usize) -> std::result::Result<(), String> {
        match self {
            #[cfg(feature = "gpu")]
            Backend::Gpu(m) => m.fits(cols, rows),
            _ => {
                let _ = (cols, rows);
                Ok(())
            }
        }
    }

    /// Where this backend scores the pose refiner's candidates: the GPU kernel on the
    /// GPU backend, the CPU otherwise.
    pub fn scorer(&self) -> Result<Box<dyn crate::refine::Scorer>> {
        match self {
            #[cfg(feature = "gpu")]
            Backend::Gpu(m) => Ok(Box::new(crate::gpu::GpuScorer::new(m.context())?)),
            _ => Ok(Box::new(crate::refine::CpuScorer)),
        }
    }

    /// Fusion pipelines the GPU backend has compiled (0 on the CPU).
    pub fn pipelines_compiled(&self) -> u64 {
        match self {
            #[cfg(feature = "gpu")]
            Backend::Gpu(m) => m.pipelines_compiled,
            _ => 0,
        }
    }

    /// A short name for messages.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu => format!("cpu ({} threads)", rayon::current_num_threads()),
            Backend::CpuRef => "cpu-ref (1 thread)".into(),
            #[cfg(feature = "gpu")]
            Backend::Gpu(m) => format!("gpu ({})", m.context().adapter_description()),
        }
    }

    /// Fuses stops (in order) into the map. The analytic model has no GPU kernel: it
    /// always runs on the CPU (all cores, or the reference with `CpuRef`).
    pub fn fuse(
        &mut self,
        map: &mut GlobalMap,
        model: &SensorModel,
        params: &FusionParams,
        stops: &[MapStop],
    ) -> Result<()> {
        self.fuse_many(
            std::slice::from_mut(map),
            model,
            std::slice::from_ref(params),
            stops,
        )
    }

    /// Fuses stops (in order) into several maps of one grid, one rule each, from one
    /// network evaluation per (cell, stop): for each map what [`Backend::fuse`] gives
    /// it alone (bit for bit on the CPU, within the GPU tolerances on the GPU).
    pub fn fuse_many(
        &mut self,
        maps: &mut [GlobalMap],
        model: &SensorModel,
        params: &[FusionParams],
        stops: &[MapStop],
    ) -> Result<()> {
        self.fuse_groups(
            model,
            &mut [FuseGroup {
                maps,
                params,
                stops,
            }],
        )
    }

    /// Fuses many map groups with one model (see [`FuseGroup`]): on the GPU in
    /// batches, stop k of every group of a batch in one dispatch; on the CPU on all
    /// cores (groups and bands of rows in parallel); with `CpuRef`, one after another.
    pub fn fuse_groups(&mut self, model: &SensorModel, groups: &mut [FuseGroup<'_>]) -> Result<()> {
        for (i, g) in groups.iter().enumerate() {
            g.check(i)?;
        }
        match (self, model) {
            (Backend::CpuRef, SensorModel::Learned(m)) => {
                cpu_mapper::fuse_groups_ref(&m.network, groups)
            }
            (Backend::CpuRef, SensorModel::Analytic(a)) => cpu_mapper::fuse_groups_ref(a, groups),
            (Backend::Cpu, SensorModel::Learned(m)) => cpu_mapper::fuse_groups(&m.network, groups),
            (_, SensorModel::Analytic(a)) => cpu_mapper::fuse_groups(a, groups),
            #[cfg(feature = "gpu")]
            (Backend::Gpu(g), SensorModel::Learned(m)) => {
                g.fuse_groups(&m.network, groups)?;
            }
        }
        Ok(())
    }

    /// Where a map with `model` actually runs, for messages.
    pub fn describe_for(&self, model: &SensorModel) -> String {
        match (self, model) {
            (Backend::CpuRef, _) => self.describe(),
            (_, SensorModel::Analytic(_)) => format!(
                "cpu ({} threads; the analytic model has no GPU kernel)",
                rayon::current_num_threads()
            ),
            (_, SensorModel::Learned(_)) => self.describe(),
        }
    }
}
