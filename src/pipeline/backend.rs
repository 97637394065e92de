//! Where the fusion runs: the CPU reference or the GPU kernels.

use std::str::FromStr;

use crate::fusion::{cpu_mapper, FusionParams, GlobalMap, MapStop};
#[cfg(feature = "gpu")]
use crate::gpu::{GpuContext, GpuMapper};
use crate::ism::SensorModel;
use crate::Result;

/// `--backend`: `gpu`, `cpu` or `auto` (the GPU when an adapter exists, else the CPU).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// The GPU kernels; an error when no adapter can be had.
    Gpu,
    /// The CPU reference.
    Cpu,
    /// The GPU when an adapter exists, else the CPU with a notice.
    #[default]
    Auto,
}

impl FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "gpu" => Ok(BackendChoice::Gpu),
            "cpu" => Ok(BackendChoice::Cpu),
            "auto" => Ok(BackendChoice::Auto),
            o => Err(format!("unknown backend {o:?} (gpu, cpu, auto)")),
        }
    }
}

/// A ready backend. The GPU one holds its context, pipelines and buffers, built once.
pub enum Backend {
    /// The CPU reference ([`cpu_mapper::fuse_stops`]).
    Cpu,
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
                BackendChoice::Gpu => Err(crate::Error::NoAdapter(
                    "this build of gridfuse has no GPU backend (cargo feature `gpu`)".into(),
                )),
                BackendChoice::Auto => Ok(Backend::Cpu),
            }
        }
        #[cfg(feature = "gpu")]
        match choice {
            BackendChoice::Cpu => Ok(Backend::Cpu),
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

    /// Opens the chosen backend for a `cols × rows` map, deciding before any work
    /// whether the GPU can hold it: `auto` falls back to the CPU with a notice when the
    /// map exceeds the adapter's limits (or there is no adapter); `gpu` fails then,
    /// naming the limit.
    pub fn open_for(
        choice: BackendChoice,
        verbose: bool,
        cols: usize,
        rows: usize,
    ) -> Result<Backend> {
        let backend = Backend::open(choice, verbose)?;
        #[cfg(not(feature = "gpu"))]
        let _ = (cols, rows);
        #[cfg(feature = "gpu")]
        if let Backend::Gpu(m) = &backend {
            if let Err(why) = m.fits(cols, rows) {
                if choice == BackendChoice::Gpu {
                    return Err(crate::Error::Usage(format!(
                        "--backend gpu: {why}; use --backend cpu (or auto) or coarser cells"
                    )));
                }
                eprintln!("gridfuse: notice: {why}; mapping on the CPU");
                return Ok(Backend::Cpu);
            }
        }
        Ok(backend)
    }

    /// A short name for messages.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu => "cpu".into(),
            #[cfg(feature = "gpu")]
            Backend::Gpu(m) => format!("gpu ({})", m.context().adapter_description()),
        }
    }

    /// Fuses stops (in order) into the map. The analytic model has no GPU kernel: it
    /// always runs on the CPU reference.
    pub fn fuse(
        &mut self,
        map: &mut GlobalMap,
        model: &SensorModel,
        params: &FusionParams,
        stops: &[MapStop],
    ) -> Result<()> {
        match (self, model) {
            (Backend::Cpu, SensorModel::Learned(m)) => {
                cpu_mapper::fuse_stops(map, &m.network, params, stops);
                Ok(())
            }
            (_, SensorModel::Analytic(a)) => {
                cpu_mapper::fuse_stops(map, a, params, stops);
                Ok(())
            }
            #[cfg(feature = "gpu")]
            (Backend::Gpu(g), SensorModel::Learned(m)) => {
                g.fuse(map, &m.network, params, stops).map(|_| ())
            }
        }
    }

    /// Where a map with `model` actually runs, for messages.
    pub fn describe_for(&self, model: &SensorModel) -> String {
        match model {
            SensorModel::Analytic(_) => "cpu (the analytic model has no GPU kernel)".into(),
            SensorModel::Learned(_) => self.describe(),
        }
    }
}
