//! Odometry: the wheel model (paper (1)–(3)), UMBmark calibration ((4)–(6)) and
//! periodic pose correction (paper §IV, §VI).
//!
//! - [`kinematics`]: the nominal wheelbase and mm per count (the Khepera's, or a
//!   described robot's).
//! - [`wheel_model`]: (1)–(3) in our convention and literally, corrected by a
//!   [`Calibration`].
//! - [`pose_estimate`]: the sample-model pose [`Odometry`] and its quality [`Travel`].
//! - [`calibration`]: E_d, E_b and the `gridfuse-calib/1` file.
//! - [`mod@umbmark`]: the bidirectional square-path experiment.
//! - [`recalibration`]: the periodic manual pose correction of §VI.
//! - [`wheels`]: the true motion the odometry tries to follow (the wheels' real
//!   diameters, wheelbase and slip), which the simulator drives and UMBmark measures.

pub mod calibration;
pub mod kinematics;
pub mod pose_estimate;
pub mod recalibration;
pub mod umbmark;
pub mod wheel_model;
pub mod wheels;

pub use calibration::{Calibration, CalibrationFile, CALIBRATION_FORMAT};
pub use kinematics::Kinematics;
pub use pose_estimate::{Odometry, Travel};
pub use recalibration::{PoseCorrection, RecalibrationPolicy, DEFAULT_RECALIBRATE_MM};
pub use umbmark::{umbmark, Direction, Experiment, UmbmarkConfig, UmbmarkReport};
pub use wheel_model::{odometry_step, odometry_step_with, paper_wheel_model, PaperPose};
