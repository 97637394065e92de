//! gridfuse: occupancy-grid maps for Khepera-class robots from 8 IR proximity sensors.
//!
//! A 12-10-1 neural inverse sensor model turns each stop's 8 averaged readings into a
//! local map (a disc of radius R = 85 mm round the robot), and Bayesian or
//! pseudo-information fusion adds the local maps into a global grid, on the CPU (the
//! reference) or the GPU (WGSL compute shaders through wgpu; the `gpu` feature). A
//! simulator, odometry with UMBmark calibration, quality metrics and the `gridfuse`
//! command line come with it.
//!
//! The pipeline, one module per stage, each importing only those before it:
//! [`geometry`] (poses) → [`world`] → [`odometry`] → [`robot_description`] → [`runlog`] → [`robot`] (sensors,
//! simulator) → [`ism`] (the network)
//! → [`fusion`] (CPU reference) / `gpu` (kernels) → [`output`], tied together by
//! [`pipeline`]; `batch` (with the `world-files` feature) runs many of them on one backend.
//! File formats: `docs/FORMATS.md` in the repository.
//!
//! Units: millimetres and radians inside the code; degrees only in files and on the
//! command line. World frame: x right, y up, heading counter-clockwise from +x. Robot
//! frame: x forward, y left. Maps are row-major with row 0 at the lowest y.
//!
//! # Fusing your own stops
//!
//! ```
//! use gridfuse::fusion::{cpu_mapper, FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
//! use gridfuse::ism::model_file::Model;
//!
//! // A stop: pose (mm, radians) and the 8 averaged readings (0..1023, larger = nearer).
//! let stops = [MapStop { x_mm: 100.0, y_mm: 100.0, theta_rad: 0.0,
//!                        sensors: [0.0, 0.0, 300.0, 320.0, 0.0, 0.0, 0.0, 0.0] }];
//! let model = Model::default_model(); // the shipped network
//! let params = FusionParams::new(FusionRule::Bayes, PriorMode::Model, model.reference(),
//!                                0.001, None, model.radius_mm);
//! let mut map = GlobalMap::new(200, 200, 1.0, [0.0, 0.0]); // 200 x 200 cells of 1 mm
//! cpu_mapper::fuse_stops(&mut map, &model.network, &params, &stops);
//! let p = map.probabilities(FusionRule::Bayes);
//! // Something lies ahead of the front sensors (from x ≈ 160 mm), nothing behind the robot.
//! assert!(p[100 * 200 + 170] > 0.5);
//! assert!(p[100 * 200 + 60] < 0.5);
//! ```
//!
//! `examples/fuse_my_stops.rs` does the same on the CPU and the GPU, sizes the map to
//! follow the stops ([`pipeline::MapExtent`]) and saves a ROS map and a `.npy`. A whole
//! run log maps with [`runlog::RunLog::read`] and [`pipeline::MapJob`].
//!
//! # Cargo features
//!
//! - `cli` (default): the `gridfuse` binary (clap, indicatif); its module is not a
//!   library API. Turns on `gpu` and `world-files`.
//! - `gpu`: the wgpu backend (`gpu` module, [`pipeline::Backend`]'s GPU variant). The
//!   adapter comes from `WGPU_BACKEND`, `WGPU_ADAPTER_NAME` and `WGPU_POWER_PREF`.
//! - `world-files`: world TOML files and the built-in worlds (`World::load`, `World::parse`); the `batch` module.
//! - `serve` (default): `gridfuse serve`, the HTTP mapping service (the `service`
//!   module; axum, tokio). Turns on `cli`.
//!
//! As a library without the command line:
//! `gridfuse = { version = "0.1", default-features = false, features = ["gpu"] }`.

// Loops over fixed-size arrays are indexed on purpose: the CPU reference keeps the
// shaders' loop shape so the two read side by side.
#![allow(clippy::needless_range_loop)]
#![warn(missing_docs)]

#[cfg(feature = "world-files")]
pub mod batch;
#[cfg(feature = "cli")]
#[doc(hidden)]
pub mod cli;
pub mod constants;
pub mod error;
pub mod eval;
pub mod fusion;
pub mod geometry;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod ism;
pub mod limits;
pub mod odometry;
pub mod output;
pub mod pipeline;
pub mod progress;
pub mod refine;
pub mod robot;
pub mod robot_description;
#[cfg(feature = "rosbag")]
pub mod rosbag;
pub mod runlog;
#[cfg(feature = "serve")]
pub mod service;
pub mod strict_json;
pub mod world;

pub use error::{Error, Result};
/// The vector types of the public API ([`glam::Vec2`]: cell centres, robot-frame points).
pub use glam;
