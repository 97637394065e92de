//! The paper's Table I experiment: one sensor turned 90° to a flat wall (paper §III-A).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::geometry::Pose;
use crate::robot::IrModel;
use crate::robot_description::RobotDescription;
use crate::world::{Shape, ShapeKind, World};

/// A world holding one long flat wall, and the robot pose that puts sensor `i`
/// `distance_mm` from it, facing it at 90° (plus `turn_rad` of wall rotation about
/// the axis point, and `offset_mm` of the wall moved along itself).
pub fn wall_rig(i: usize, distance_mm: f64, reflectivity: f64, turn_rad: f64) -> (World, Pose) {
    wall_rig_for(
        &RobotDescription::khepera(),
        i,
        distance_mm,
        reflectivity,
        turn_rad,
    )
}

/// [`wall_rig`] for sensor `i` of a described robot.
pub fn wall_rig_for(
    robot: &RobotDescription,
    i: usize,
    distance_mm: f64,
    reflectivity: f64,
    turn_rad: f64,
) -> (World, Pose) {
    let (pos, dir) = robot.mount(i);
    // Robot at the origin of a large world's centre, heading +x; the sensor ray in world frame.
    let heading = 0.0;
    let c = [1000.0, 1000.0];
    let pose = Pose::new(c[0], c[1], heading);
    let sp = pose.to_world(pos);
    let hit = [sp[0] + dir[0] * distance_mm, sp[1] + dir[1] * distance_mm];
    let thickness = 10.0;
    // The wall's face passes through `hit`, normal = −dir turned by `turn_rad`.
    let ang = dir[1].atan2(dir[0]) + turn_rad;
    let n = [ang.cos(), ang.sin()];
    let center = [
        hit[0] + n[0] * thickness / 2.0,
        hit[1] + n[1] * thickness / 2.0,
    ];
    let shape = Shape {
        kind: ShapeKind::Box {
            center,
            half: [thickness / 2.0, 400.0],
            angle: ang,
        },
        reflectivity,
        label: "wall".into(),
    };
    (
        World::from_shapes("ir-rig", [2000.0, 2000.0], pose, vec![shape]),
        pose,
    )
}

/// Statistics of `samples` readings of sensor `i` at one rig distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadingStats {
    /// Distance from the sensor to the wall, mm.
    pub distance_mm: f64,
    /// Mean reading, counts.
    pub mean: f64,
    /// Smallest reading.
    pub min: u16,
    /// Largest reading.
    pub max: u16,
    /// Standard deviation, counts.
    pub std: f64,
}

/// Table I for sensor `i`: `samples` readings at each distance, seeded.
pub fn ir_table(
    model: &IrModel,
    i: usize,
    reflectivity: f64,
    distances: &[f64],
    samples: usize,
    seed: u64,
) -> Vec<ReadingStats> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    distances
        .iter()
        .map(|&d| {
            let (world, pose) = wall_rig_for(model.robot(), i, d, reflectivity, 0.0);
            let m = model.expected(&world, pose, i);
            let v: Vec<u16> = (0..samples).map(|_| model.sample(m, &mut rng)).collect();
            stats(d, &v)
        })
        .collect()
}

/// Mean, min, max and (population) σ of readings.
pub fn stats(distance_mm: f64, v: &[u16]) -> ReadingStats {
    let n = v.len().max(1) as f64;
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
    ReadingStats {
        distance_mm,
        mean,
        min: v.iter().copied().min().unwrap_or(0),
        max: v.iter().copied().max().unwrap_or(0),
        std: var.sqrt(),
    }
}
