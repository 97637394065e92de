//! `gridfuse world-gen`: a seeded world in the world file format.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::eval::world_gen::{generate, GenConfig, WorldKind};
use crate::output::grey::GreyImage;
use crate::output::png::write_png;
use crate::output::write_bytes;
use crate::world::TruthRaster;
use crate::{Error, Result};

/// Generates a valid world (room, clutter, corridor or mixed) from a seed and writes
/// its TOML atomically; prints the path, kind, obstacle count and narrowest passage.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Seed of every random choice: the same options give the same file.
    #[arg(long)]
    pub seed: u64,
    /// What to make: room, clutter, corridor or mixed.
    #[arg(long, default_value = "mixed")]
    pub kind: WorldKind,
    /// Map extent WxH, mm (each side 500–1600).
    #[arg(long = "size-mm", default_value = "800x800", value_parser = parse_size)]
    pub size_mm: [f64; 2],
    /// Passage width, mm (70–200): every gap is a crevice (< 50 mm) or at least this
    /// wide. Drawn per world when absent (90–160; corridor 90–120).
    #[arg(long = "min-passage-mm")]
    pub min_passage_mm: Option<f64>,
    /// The world file to write (TOML).
    #[arg(long)]
    pub out: PathBuf,
    /// Also render its ground truth here (PNG, 1 mm per pixel, occupied dark).
    #[arg(long)]
    pub png: Option<PathBuf>,
}

/// `WxH` in mm (`800x800`; `×` works too).
fn parse_size(s: &str) -> std::result::Result<[f64; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("expected WxH in mm (e.g. 800x800), got {s:?}"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("expected WxH in mm (e.g. 800x800), got {s:?}"))
    };
    Ok([num(w)?, num(h)?])
}

pub fn run(a: Args) -> Result<()> {
    if a.out.is_dir() {
        return Err(Error::Usage(format!(
            "--out {} is a folder; give a file name",
            a.out.display()
        )));
    }
    let cfg = GenConfig {
        kind: a.kind,
        seed: a.seed,
        size_mm: a.size_mm,
        min_passage_mm: a.min_passage_mm,
    };
    let g = generate(&cfg)?;
    write_bytes(&a.out, g.toml.as_bytes())?;
    if let Some(png) = &a.png {
        let r = TruthRaster::of_world(&g.world, 1.0);
        write_png(png, &GreyImage::from_truth(&r.cells, r.cols, r.rows))?;
    }
    let layout = if a.kind == WorldKind::Mixed {
        format!(
            "mixed/{}",
            if g.layout == WorldKind::Mixed {
                "blend".to_string()
            } else {
                g.layout.to_string()
            }
        )
    } else {
        a.kind.to_string()
    };
    println!(
        "{}: {layout}, {} obstacles, narrowest passage {:.1} mm (passage width {} mm)",
        a.out.display(),
        g.obstacles.total(),
        g.min_passage_mm,
        g.passage_mm
    );
    Ok(())
}
