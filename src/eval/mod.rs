//! Evaluation: generated worlds, exploration coverage and the map-quality suite.
//!
//! This layer sits beside the pipeline, not inside it: it makes worlds to test on
//! ([`world_gen`]), measures how well a run explored a world ([`coverage`]), and
//! scores maps against the ground truth over many generated worlds ([`quality`],
//! [`suite`], [`report`]).

pub mod calibration;
pub mod coverage;
pub mod generated_training;
pub mod quality;
pub mod reachable;
pub mod report;
pub mod suite;
pub mod world_gen;
