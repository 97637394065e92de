//! The simulated Khepera I: body and sensor geometry, IR proximity model, wheels,
//! Braitenberg exploration and the stop-and-sense simulation loop.

pub mod pose;

pub use pose::Pose;
