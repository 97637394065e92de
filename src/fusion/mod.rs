//! Fusion of local maps into the global map, on the CPU: the single-threaded
//! reference and its parallel twin (bit for bit equal).

pub mod cpu_mapper;
pub mod global_map;
pub mod group;
pub mod metrics;
pub mod rule;

pub use cpu_mapper::{FusionParams, MapStop, PriorMode};
pub use global_map::GlobalMap;
pub use group::FuseGroup;
pub use rule::FusionRule;
