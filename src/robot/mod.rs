//! The simulated robot (the Khepera I, or any described 8-sensor robot): body and sensor geometry, IR proximity model, wheels,
//! exploration (Braitenberg, and the default frontier explorer with its visit memory)
//! and the stop-and-sense simulation loop.

pub mod braitenberg;
pub mod calibration_rig;
pub mod frontier;
pub mod ir_sensor;
pub mod khepera;
pub mod khepera_view;
pub mod simulator;
pub mod visit_memory;

/// The pose and the true wheels live below the robot (the world, the odometry and the
/// run log use them too); re-exported here, where the simulator's users look.
pub use crate::geometry::pose;
pub use crate::geometry::Pose;
pub use crate::odometry::wheels;
pub use ir_sensor::IrModel;
