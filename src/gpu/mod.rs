//! The GPU mapper: WGSL kernels for the network and the rotated fusion (shaders/).
//!
//! - [`context`]: [`GpuContext`], the adapter (from `WGPU_BACKEND` /
//!   `WGPU_ADAPTER_NAME`), device and queue, built once.
//! - [`mapper`]: [`GpuMapper`], fusing stops into [`crate::fusion::GlobalMap`]s with
//!   `shaders/fuse.wgsl`: groups of maps sharing stops and grid updated from one
//!   network evaluation, many groups per batch, one dispatch per stop index for a
//!   whole batch (in log order, over the 8 × 8-cell tiles each disc covers; the
//!   J-sums in a storage buffer); twin of [`crate::fusion::cpu_mapper::fuse_stops`]
//!   per map, same cells, same J-sums to rounding.
//! - [`ism_eval`]: [`GpuIsm`], the network alone (`shaders/ism_eval.wgsl`).
//! - [`layout`]: the `#[repr(C)]` structs and constants shared with the WGSL (no wgpu).
//! - [`binning`]: CPU-side preparation of a batch: per-stop network half, disc spans
//!   found with the CPU reference's own disc test, and the tiles each disc covers.
//! - [`buffers`]: reusable storage buffers and read-back helpers.
//!
//! Typical use (the `--backend gpu` path of `map` / `fuse`):
//! ```no_run
//! # fn main() -> gridfuse::Result<()> {
//! use gridfuse::fusion::{FusionParams, FusionRule, GlobalMap, PriorMode};
//! use gridfuse::gpu::{GpuContext, GpuMapper};
//! let model = gridfuse::ism::Model::default_model();
//! let ctx = GpuContext::new(true)?; // Error::NoAdapter when there is no GPU
//! let mut gpu = GpuMapper::new(&ctx)?;
//! let params = FusionParams::new(FusionRule::Bayes, PriorMode::Model, model.reference(), 1e-3, None, model.radius_mm);
//! let mut map = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
//! let stops = []; // the run's MapStops, in log order
//! gpu.fuse(&mut map, &model.network, &params, &stops)?;
//! # Ok(()) }
//! ```

pub mod binning;
pub mod buffers;
pub mod context;
pub mod ism_eval;
pub mod layout;
pub mod mapper;
pub mod scorer;

pub use context::{adapter_available, GpuContext};
pub use ism_eval::GpuIsm;
pub use mapper::{FuseGroup, FuseStats, GpuMapper};
pub use scorer::GpuScorer;
