//! Fusion of local maps into the global map, on the CPU (the reference).

pub mod cpu_mapper;
pub mod global_map;
pub mod metrics;
pub mod rule;

pub use cpu_mapper::{FusionParams, MapStop, PriorMode};
pub use global_map::GlobalMap;
pub use rule::FusionRule;
