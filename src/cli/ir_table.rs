//! `gridfuse ir-table`: the simulator's own Table I (paper §III-A).

use clap::Args as ClapArgs;

use crate::constants::N_SENSORS;
use crate::robot::calibration_rig::ir_table;
use crate::robot::IrModel;
use crate::world::World;
use crate::{Error, Result};

/// Sensor I turned 90° to a flat wall at each distance; prints CSV
/// `distance_mm,mean,min,max,std`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Sensor index 0..7 (paper sensor I+1).
    #[arg(long)]
    pub sensor: usize,
    /// Wall material: a built-in name (wood, polystyrene).
    #[arg(long, default_value = "wood")]
    pub material: String,
    /// First distance, mm.
    #[arg(long, default_value_t = 10.0)]
    pub from: f64,
    /// Last distance, mm.
    #[arg(long, default_value_t = 70.0)]
    pub to: f64,
    /// Distance step, mm.
    #[arg(long, default_value_t = 5.0)]
    pub step: f64,
    /// Readings per distance.
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The robot: builtin:khepera (the default), builtin:epuck, or a description file.
    #[arg(long, value_name = "ROBOT", default_value = "builtin:khepera")]
    pub robot: String,
    /// Print every reading as `distance_mm,sensor,reading` (the table `calibrate-ir`
    /// reads) instead of the statistics.
    #[arg(long)]
    pub raw: bool,
}

pub fn run(a: Args) -> Result<()> {
    if a.sensor >= N_SENSORS {
        return Err(Error::Usage(format!(
            "--sensor must be 0..{}, got {}",
            N_SENSORS - 1,
            a.sensor
        )));
    }
    if !(a.step > 0.0 && a.from >= 0.0 && a.to >= a.from) {
        return Err(Error::Usage(
            "need 0 <= --from <= --to and --step > 0".into(),
        ));
    }
    if a.samples == 0 {
        return Err(Error::Usage("--samples must be at least 1".into()));
    }
    crate::limits::check_count("--samples", a.samples as u64, 1_000_000)?;
    let rows = (a.to - a.from) / a.step;
    if !(rows.is_finite() && rows <= 100_000.0) {
        return Err(Error::Usage(format!(
            "--from {} --to {} --step {} gives more than the limit of 100000 rows (a fixed limit of gridfuse)",
            a.from, a.to, a.step
        )));
    }
    let refl = World::builtin_material(&a.material).ok_or_else(|| {
        Error::Usage(format!(
            "unknown material {:?} (wood, polystyrene)",
            a.material
        ))
    })?;
    let n = ((a.to - a.from) / a.step + 1e-9).floor() as usize + 1;
    let distances: Vec<f64> = (0..n).map(|k| a.from + k as f64 * a.step).collect();
    let ir = IrModel::for_robot(&crate::robot_description::RobotDescription::resolve(
        &a.robot,
    )?);
    if a.raw {
        println!("distance_mm,sensor,reading");
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(a.seed);
        for &d in &distances {
            let (world, pose) =
                crate::robot::calibration_rig::wall_rig_for(ir.robot(), a.sensor, d, refl, 0.0);
            let m = ir.expected(&world, pose, a.sensor);
            for _ in 0..a.samples {
                println!("{d},{},{}", a.sensor, ir.sample(m, &mut rng));
            }
        }
        return Ok(());
    }
    let rows = ir_table(&ir, a.sensor, refl, &distances, a.samples, a.seed);
    println!("distance_mm,mean,min,max,std");
    for r in rows {
        println!(
            "{},{:.1},{},{},{:.1}",
            r.distance_mm, r.mean, r.min, r.max, r.std
        );
    }
    Ok(())
}
