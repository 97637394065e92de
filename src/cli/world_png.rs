//! `gridfuse world-png`: the ground truth of a world, to look at.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::output::grey::GreyImage;
use crate::output::png::write_png;
use crate::world::{TruthRaster, World};
use crate::{Error, Result};

/// Renders a world's ground truth (occupied dark) as a PNG.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// A world file or builtin:NAME (default: builtin:four_boxes).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Cell size, mm per pixel.
    #[arg(long, default_value_t = 1.0, value_parser = |s: &str| crate::limits::parse_cell_mm(s).map(f64::from))]
    pub cell_mm: f64,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub memory: crate::limits::MemoryArg,
}

pub fn run(a: Args) -> Result<()> {
    if !(a.cell_mm.is_finite() && a.cell_mm > 0.0) {
        return Err(Error::Usage(format!(
            "--cell-mm must be positive, got {}",
            a.cell_mm
        )));
    }
    let world = World::load_or_builtin(a.world.as_deref())?;
    let (cols, rows) = TruthRaster::world_cells(&world, a.cell_mm)
        .map_err(|e| Error::Usage(format!("--cell-mm {}: {e}", a.cell_mm)))?;
    // The raster, the image and the PNG encoder's rows.
    let est = crate::limits::BASE_BYTES
        .saturating_add(crate::limits::bytes(&[crate::limits::cells(cols, rows), 3]));
    a.memory.budget().check(
        &format!(
            "--cell-mm {} ({cols}x{rows} pixels for {})",
            a.cell_mm, world.name
        ),
        est,
        "use a larger --cell-mm",
    )?;
    let inputs: Vec<&std::path::Path> = a.world.as_deref().into_iter().collect();
    crate::output::check_not_input("--out", &a.out, &inputs)?;
    crate::output::check_file_target(&a.out)?;
    let r = TruthRaster::of_world(&world, a.cell_mm);
    write_png(&a.out, &GreyImage::from_truth(&r.cells, r.cols, r.rows))?;
    println!(
        "{}: {} × {} px at {} mm/px -> {}",
        world.name,
        r.cols,
        r.rows,
        a.cell_mm,
        a.out.display()
    );
    Ok(())
}
