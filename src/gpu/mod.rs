//! The GPU mapper: WGSL kernels for the network and the rotated fusion (shaders/).
//!
//! - [`context`]: [`GpuContext`], the adapter (from `WGPU_BACKEND` /
//!   `WGPU_ADAPTER_NAME`), device and queue, built once.
//! - [`mapper`]: [`GpuMapper`], fusing stops into a [`crate::fusion::GlobalMap`] with
//!   `shaders/fuse.wgsl`; twin of [`crate::fusion::cpu_mapper::fuse_stops`].
//! - [`ism_eval`]: [`GpuIsm`], the network alone (`shaders/ism_eval.wgsl`).
//! - [`layout`]: the `#[repr(C)]` structs and constants shared with the WGSL (no wgpu).
//! - [`binning`]: CPU-side preparation of a batch: span tables and per-tile stop lists.

pub mod binning;
pub mod buffers;
pub mod context;
pub mod ism_eval;
pub mod layout;
pub mod mapper;

pub use context::{adapter_available, GpuContext};
pub use ism_eval::GpuIsm;
pub use mapper::{FuseStats, GpuMapper};
