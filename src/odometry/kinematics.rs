//! The nominal drive geometry a wheel model integrates with: wheelbase and encoder
//! resolution. The Khepera I's are the paper's (§II); a robot description
//! (`robot_description`) gives another robot's.

use crate::constants::{MM_PER_COUNT, WHEELBASE_MM};

/// Nominal wheelbase and encoder resolution of a two-wheel robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Nominal wheelbase b, mm.
    pub wheelbase_mm: f64,
    /// Wheel travel per encoder count (or stepper step), mm.
    pub mm_per_count: f64,
}

impl Kinematics {
    /// The Khepera I: b = 53 mm, 1/12 mm per count (paper §II).
    pub const KHEPERA: Kinematics = Kinematics {
        wheelbase_mm: WHEELBASE_MM,
        mm_per_count: MM_PER_COUNT,
    };
}

impl Default for Kinematics {
    fn default() -> Self {
        Kinematics::KHEPERA
    }
}
