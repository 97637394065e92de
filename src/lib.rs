//! gridfuse: occupancy-grid maps for Khepera-class robots from 8 IR proximity sensors.
//!
//! The pipeline, one module per stage (see ARCHITECTURE.md):
//! `world` → `robot` (simulator) → `odometry` → `runlog` → `ism` (12-10-1 network)
//! → `fusion` (CPU reference) / `gpu` (WGSL kernels) → `output`; `pipeline` ties
//! them into a mapping job and `batch` runs many of them on one backend.
//!
//! Units: millimetres and radians inside the code; degrees only in files and on
//! the command line. World frame: x right, y up, origin at the map's lower-left
//! corner, heading counter-clockwise from +x. Robot frame: x forward, y left.

// Loops over fixed-size arrays are indexed on purpose: the CPU reference keeps the
// shaders' loop shape so the two read side by side (STYLE.md).
#![allow(clippy::needless_range_loop)]

pub mod batch;
pub mod cli;
pub mod constants;
pub mod error;
pub mod eval;
pub mod fusion;
pub mod gpu;
pub mod ism;
pub mod odometry;
pub mod output;
pub mod pipeline;
pub mod robot;
pub mod runlog;
pub mod world;

pub use error::{Error, Result};
