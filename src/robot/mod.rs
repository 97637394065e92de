//! The simulated Khepera I: body and sensor geometry, IR proximity model, wheels,
//! exploration (Braitenberg, and the default frontier explorer with its visit memory)
//! and the stop-and-sense simulation loop.

pub mod braitenberg;
pub mod calibration_rig;
pub mod frontier;
pub mod ir_sensor;
pub mod khepera;
pub mod pose;
pub mod simulator;
pub mod visit_memory;
pub mod wheels;

pub use ir_sensor::IrModel;
pub use pose::Pose;
