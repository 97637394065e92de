//! Robot descriptions: what the simulator, the network's input scaling, the analytic
//! model, pose refinement and the GPU kernel need to know about an 8-sensor robot
//! (docs/robots.md). `builtin:khepera` (the default) and `builtin:epuck` ship with the
//! crate; any other robot is a `robot.toml`.

pub mod description;
pub mod ir_calibration;
pub mod noise;

pub use description::{RobotDescription, SensorSpec, BUILTIN_ROBOTS, DEFAULT_ROBOT, ROBOT_FORMAT};
pub use noise::{IrNoise, NoiseSpec, NoiseTable};
