//! Evaluation: generated worlds, exploration coverage and the map-quality suite.
//!
//! This layer sits beside the pipeline, not inside it: it makes worlds to test on
//! ([`world_gen`]), measures how well a run explored a world ([`coverage`]), and
//! scores maps against the ground truth over many generated worlds.

pub mod coverage;
pub mod reachable;
pub mod world_gen;
