//! Pose refinement without a pose oracle: a run's poses estimated again from its own
//! readings, so that drifting odometry still gives a sharp map (`--poses refined`,
//! `gridfuse refine`; docs/poses.md).
//!
//! The parts, in the order they are used: [`evidence`] (readings → hits and free
//! points), [`window`] (runs of stops matched as one), [`match_field`] (the raster a
//! window is matched against), [`correlative`] (exhaustive candidate scoring, the CPU
//! reference of the GPU kernel), [`scorer`] (CPU or GPU), [`pose_graph`] (the graph and
//! its solver), [`odometry_noise`] (edge covariances), and [`refiner`], which ties
//! them together.

pub mod correlative;
pub mod evidence;
pub mod match_field;
pub mod odometry_noise;
pub mod point_alignment;
pub mod pose_graph;
pub mod refiner;
pub mod scorer;
pub mod se2;
pub mod self_calibration;
pub mod window;

pub use match_field::MatchField;
pub use refiner::{PoseRefiner, RefineInput, RefineParams, RefineReport, Refined};
pub use scorer::{CpuScorer, Scorer};
