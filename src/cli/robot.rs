//! `gridfuse robot-show` and `gridfuse calibrate-ir`: robot descriptions (docs/robots.md).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::output::atomic;
use crate::robot_description::ir_calibration::{fit, parse_table};
use crate::robot_description::RobotDescription;
use crate::Result;

/// `gridfuse robot-show ROBOT`: prints a description as TOML.
#[derive(Debug, ClapArgs)]
pub struct ShowArgs {
    /// builtin:khepera, builtin:epuck, or a robot description file.
    pub robot: String,
}

/// Runs `robot-show`.
pub fn show(a: ShowArgs) -> Result<()> {
    let d = RobotDescription::resolve(&a.robot)?;
    print!("{}", d.to_toml());
    Ok(())
}

/// `gridfuse calibrate-ir`: fits a description's response curves and noise from a
/// calibration table and writes the new description.
#[derive(Debug, ClapArgs)]
pub struct CalibrateArgs {
    /// The description to start from (body, drive, mounts, cone, reading range).
    #[arg(long, value_name = "ROBOT")]
    pub robot: String,
    /// The calibration table: CSV with columns distance_mm, sensor, reading.
    #[arg(long)]
    pub table: PathBuf,
    /// Name of the fitted robot [default: the base description's].
    #[arg(long)]
    pub name: Option<String>,
    /// The description file to write (TOML, atomically).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `calibrate-ir`.
pub fn calibrate(a: CalibrateArgs) -> Result<()> {
    let base = RobotDescription::resolve(&a.robot)?;
    atomic::check_not_input("--out", &a.out, &[a.table.as_path()])?;
    atomic::check_file_target(&a.out)?;
    let text = crate::limits::read_text_file(&a.table)?;
    let rows = parse_table(&text, &a.table, base.readings.max)?;
    let mut d = fit(&base, &rows, &a.table)?;
    if let Some(n) = a.name {
        crate::robot_description::description::check_name(&n).map_err(crate::Error::Usage)?;
        d.name = n;
    }
    let text = format!(
        "# Fitted by gridfuse calibrate-ir from {} ({} readings) on {}.\n{}",
        a.table.display(),
        rows.len(),
        a.robot,
        d.to_toml()
    );
    atomic::write_bytes(&a.out, text.as_bytes())?;
    println!(
        "{}: {} distances ({}..{} mm), {} readings; wrote {}",
        d.name,
        d.response_distance_mm.len(),
        d.response_distance_mm[0],
        d.response_distance_mm[d.response_distance_mm.len() - 1],
        rows.len(),
        a.out.display()
    );
    Ok(())
}
