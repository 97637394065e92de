//! PNG maps: 8-bit grey, occupied dark, value = round(254·(1 − p)) (docs/quality.md);
//! image row 0 is the top of the map (the map's row 0 is the lowest y).

use std::path::Path;

use image::{ExtendedColorType, ImageEncoder};

use crate::error::{Error, Result};
use crate::output::atomic;
use crate::output::grey::GreyImage;

/// Writes `img` as an 8-bit grey PNG, atomically (see [`atomic::write_file`]).
pub fn write_png(path: impl AsRef<Path>, img: &GreyImage) -> Result<()> {
    let path = path.as_ref();
    let (w, h) = dims(path, img)?;
    atomic::write_file(path, |out| {
        image::codecs::png::PngEncoder::new(out)
            .write_image(&img.pixels, w, h, ExtendedColorType::L8)
            .map_err(std::io::Error::other)
    })
}

/// Writes a map's probabilities (row-major, row 0 = lowest y) as `map.png`-style
/// grey PNG: round(254·(1 − p)), top row = highest y. Atomic.
///
/// # Panics
/// If `probs.len() != cols·rows`.
pub fn write_map_png(
    path: impl AsRef<Path>,
    probs: &[f32],
    cols: usize,
    rows: usize,
) -> Result<()> {
    write_png(path, &GreyImage::from_map(probs, cols, rows))
}

/// Reads a PNG (any colour type, converted to 8-bit grey) into a [`GreyImage`].
/// A missing file is an I/O error naming it; an undecodable one an `Invalid` error.
pub fn read_png(path: impl AsRef<Path>) -> Result<GreyImage> {
    let path = path.as_ref();
    let reader = image::ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let reader = reader
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    let decoded = reader
        .decode()
        .map_err(|e| Error::invalid(path, format!("not a readable image: {e}")))?;
    let grey = decoded.into_luma8();
    Ok(GreyImage {
        width: grey.width() as usize,
        height: grey.height() as usize,
        pixels: grey.into_raw(),
    })
}

/// A PNG's (width, height) from its header, without decoding it.
pub fn read_png_size(path: impl AsRef<Path>) -> Result<(usize, usize)> {
    let path = path.as_ref();
    let reader = image::ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let (w, h) = reader
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?
        .into_dimensions()
        .map_err(|e| Error::invalid(path, format!("not a readable image: {e}")))?;
    Ok((w as usize, h as usize))
}

fn dims(path: &Path, img: &GreyImage) -> Result<(u32, u32)> {
    if img.pixels.len() != img.width * img.height {
        return Err(Error::invalid(path, "image buffer does not match its size"));
    }
    let w = u32::try_from(img.width).map_err(|_| Error::invalid(path, "image too wide"))?;
    let h = u32::try_from(img.height).map_err(|_| Error::invalid(path, "image too tall"))?;
    if w == 0 || h == 0 {
        return Err(Error::invalid(path, "cannot write an empty image"));
    }
    Ok((w, h))
}
