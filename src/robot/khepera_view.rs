//! What the explorers see of another robot: its readings turned into the Khepera's.
//!
//! The explorers ([`crate::robot::frontier`], [`crate::robot::braitenberg`]) were
//! written for the Khepera's sensor ring and reading scale (Webots' Braitenberg matrix,
//! thresholds in 0..1023 counts, speeds in Khepera encoder counts). For another robot
//! each Khepera sensor slot takes the robot's sensor nearest in direction and position
//! (the sum of the two angle differences), and its reading goes through the distance
//! it stands for: the robot's response curve inverted, then the Khepera's curve for the
//! slot at that distance. Wheel commands are scaled from Khepera counts to the robot's
//! (same millimetres per step). For the Khepera itself nothing is converted.

use crate::constants::{IR_MAX, MM_PER_COUNT, N_SENSORS};
use crate::robot_description::RobotDescription;

/// The conversion for one robot (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct KheperaView {
    /// The robot's sensor behind each Khepera slot.
    pub slot_sensor: [usize; N_SENSORS],
    /// Per slot: the Khepera reading for each robot reading 0..=max.
    table: Vec<Vec<u16>>,
    /// Robot encoder counts per Khepera count.
    count_scale: f64,
}

impl KheperaView {
    /// `None` for the Khepera's own description (its readings drive as they are).
    pub fn for_robot(robot: &RobotDescription) -> Option<KheperaView> {
        let khepera = RobotDescription::khepera();
        if *robot == khepera {
            return None;
        }
        let slot_sensor = std::array::from_fn(|k| {
            let (kp, _) = khepera.mount(k);
            let k_pos = kp[1].atan2(kp[0]).to_degrees();
            let k_dir = khepera.sensor[k].direction_deg;
            (0..N_SENSORS)
                .min_by(|&a, &b| {
                    let cost = |j: usize| {
                        let (p, _) = robot.mount(j);
                        angle_diff(p[1].atan2(p[0]).to_degrees(), k_pos)
                            + angle_diff(robot.sensor[j].direction_deg, k_dir)
                    };
                    cost(a).total_cmp(&cost(b))
                })
                .expect("8 sensors")
        });
        let max = robot.readings.max;
        let table = (0..N_SENSORS)
            .map(|k| {
                let j: usize = slot_sensor[k];
                (0..=max)
                    .map(|r| {
                        let r = f64::from(r);
                        if r <= robot.readings.baseline {
                            return 0;
                        }
                        let d = robot.invert_response(j, r);
                        khepera
                            .response_curve(k, d)
                            .round()
                            .clamp(0.0, f64::from(IR_MAX)) as u16
                    })
                    .collect()
            })
            .collect();
        Some(KheperaView {
            slot_sensor,
            table,
            count_scale: MM_PER_COUNT / robot.mm_per_count,
        })
    }

    /// The Khepera readings the explorer sees for the robot's `reading`.
    pub fn readings(&self, reading: &[u16; N_SENSORS]) -> [u16; N_SENSORS] {
        std::array::from_fn(|k| {
            let t = &self.table[k];
            t[usize::from(reading[self.slot_sensor[k]]).min(t.len() - 1)]
        })
    }

    /// The robot's wheel counts for the explorer's Khepera counts.
    pub fn counts(&self, (l, r): (i32, i32)) -> (i32, i32) {
        (
            (f64::from(l) * self.count_scale).round() as i32,
            (f64::from(r) * self.count_scale).round() as i32,
        )
    }
}

fn angle_diff(a: f64, b: f64) -> f64 {
    crate::geometry::wrap_angle((a - b).to_radians())
        .abs()
        .to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_khepera_sees_itself_and_the_epuck_maps_its_ring() {
        assert!(KheperaView::for_robot(&RobotDescription::khepera()).is_none());
        let v = KheperaView::for_robot(&RobotDescription::builtin("epuck").unwrap()).unwrap();
        // Khepera slots left 90°, 45°, front-left, front-right, −45°, right, rear right,
        // rear left ← e-puck ps5, ps6, ps7, ps0, ps1, ps2, ps3, ps4.
        assert_eq!(v.slot_sensor, [5, 6, 7, 0, 1, 2, 3, 4]);
        // Nothing in range reads nothing; a near wall saturates.
        let far = v.readings(&[67; 8]);
        assert_eq!(far, [0; 8]);
        let near = v.readings(&[2133; 8]);
        assert!(near.iter().all(|&r| r == IR_MAX), "{near:?}");
        // Same millimetres per step.
        let (l, _) = v.counts((20, 20));
        assert_eq!(l, (20.0 * MM_PER_COUNT / 0.128f64).round() as i32);
    }
}
