//! ROS map_server / nav2 maps: a PGM (P5) image plus a YAML description (docs/quality.md).
//!
//! The YAML holds `image` (relative to the YAML file), `resolution` (metres per pixel),
//! `origin: [x, y, 0.0]` (metres: the lower-left corner of the lower-left pixel),
//! `negate: 0`, `occupied_thresh: 0.65`, `free_thresh: 0.196`, `mode: trinary`.
//! Image row 0 is the top of the map.
//!
//! map_server (ROS 1 `image_loader.cpp`, nav2 `map_io.cpp`) reads a pixel v as
//! occ = (255 − v)/255 for `negate: 0`, then occupied if occ > occupied_thresh, free if
//! occ < free_thresh, unknown otherwise. We save trinary pixels so that this reading
//! gives back our classes: a cell with p > 0.65 is saved 0 (occ = 1, occupied), a cell
//! with p < 0.196 is saved 254 (occ ≈ 0.004, free), any other 205 (occ ≈ 0.196078, not
//! below 0.196 and not above 0.65: unknown) — the values map_saver writes.

use std::fs;
use std::path::{Path, PathBuf};

use image::codecs::pnm::{PnmDecoder, PnmEncoder, PnmSubtype, SampleEncoding};
use image::{ExtendedColorType, ImageDecoder, ImageEncoder};

use crate::error::{Error, Result};
use crate::output::atomic;
use crate::output::grey::GreyImage;

/// `occupied_thresh` written to the YAML and used to classify p (strictly above: occupied).
pub const OCCUPIED_THRESH: f64 = 0.65;
/// `free_thresh` written to the YAML and used to classify p (strictly below: free).
pub const FREE_THRESH: f64 = 0.196;
/// Saved pixel of a free cell.
pub const PIXEL_FREE: u8 = 254;
/// Saved pixel of an occupied cell.
pub const PIXEL_OCCUPIED: u8 = 0;
/// Saved pixel of an unknown cell.
pub const PIXEL_UNKNOWN: u8 = 205;

/// Occupancy values of a ROS `nav_msgs/OccupancyGrid`.
pub const OCC_OCCUPIED: i8 = 100;
/// Free in a ROS `OccupancyGrid`.
pub const OCC_FREE: i8 = 0;
/// Unknown in a ROS `OccupancyGrid`.
pub const OCC_UNKNOWN: i8 = -1;

/// The trinary pixel saved for a cell of probability `p`: 0 if p > 0.65, 254 if
/// p < 0.196, 205 otherwise (and for NaN).
#[inline]
pub fn trinary_pixel(p: f32) -> u8 {
    // Compared in f32, the probabilities' type: p = 0.65 exactly is not occupied.
    if p > OCCUPIED_THRESH as f32 {
        PIXEL_OCCUPIED
    } else if p < FREE_THRESH as f32 {
        PIXEL_FREE
    } else {
        PIXEL_UNKNOWN
    }
}

/// The content of a map_server YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct RosMapYaml {
    /// Image file, relative to the YAML file's folder (or absolute).
    pub image: String,
    /// Metres per pixel.
    pub resolution_m: f64,
    /// Pose of the lower-left pixel's lower-left corner: x, y (metres), yaw (rad).
    pub origin_m: [f64; 3],
    /// `negate`: if true, white is occupied.
    pub negate: bool,
    /// Pixels with occ above this are occupied.
    pub occupied_thresh: f64,
    /// Pixels with occ below this are free.
    pub free_thresh: f64,
    /// `trinary`, `scale` or `raw` (`trinary` when absent).
    pub mode: String,
}

/// A map read back from a YAML + PGM pair.
#[derive(Debug, Clone, PartialEq)]
pub struct RosMap {
    /// The YAML description.
    pub yaml: RosMapYaml,
    /// The image, row 0 = top of the map.
    pub image: GreyImage,
}

impl RosMap {
    /// Map width, cells.
    pub fn cols(&self) -> usize {
        self.image.width
    }

    /// Map height, cells.
    pub fn rows(&self) -> usize {
        self.image.height
    }

    /// The occupancy grid map_server would publish (trinary reading: 100 occupied,
    /// 0 free, −1 unknown), row-major with row 0 = lowest y like our maps.
    pub fn occupancy(&self) -> Vec<i8> {
        let (w, h) = (self.image.width, self.image.height);
        let mut out = vec![OCC_UNKNOWN; w * h];
        for y in 0..h {
            let row = h - 1 - y;
            for x in 0..w {
                let mut v = f64::from(self.image.pixels[y * w + x]);
                if self.yaml.negate {
                    v = 255.0 - v;
                }
                let occ = (255.0 - v) / 255.0;
                out[row * w + x] = if occ > self.yaml.occupied_thresh {
                    OCC_OCCUPIED
                } else if occ < self.yaml.free_thresh {
                    OCC_FREE
                } else {
                    OCC_UNKNOWN
                };
            }
        }
        out
    }
}

/// Writes a map as a map_server pair: `yaml_path` and, beside it, the image with the
/// same stem and extension `.pgm` (the YAML names it relatively). `probs` is row-major
/// with row 0 = lowest y; `cell_mm` the cell edge (mm); `origin_mm` the world position
/// (mm) of cell (0, 0)'s lower-left corner. Each file is written atomically, the image
/// first so that a YAML never names a missing image.
///
/// # Panics
/// If `probs.len() != cols·rows`.
pub fn write_ros_map(
    yaml_path: impl AsRef<Path>,
    probs: &[f32],
    cols: usize,
    rows: usize,
    cell_mm: f32,
    origin_mm: [f32; 2],
) -> Result<()> {
    let yaml_path = yaml_path.as_ref();
    assert_eq!(probs.len(), cols * rows, "write_ros_map: size mismatch");
    if !(cell_mm.is_finite() && cell_mm > 0.0) {
        return Err(Error::invalid(
            yaml_path,
            format!("cell size {cell_mm} mm is not positive"),
        ));
    }
    if !origin_mm.iter().all(|v| v.is_finite()) {
        return Err(Error::invalid(yaml_path, "map origin is not finite"));
    }
    let stem = yaml_path
        .file_stem()
        .ok_or_else(|| Error::invalid(yaml_path, "no file name"))?;
    let mut image_name = stem.to_os_string();
    image_name.push(".pgm");
    let image_path = yaml_path.with_file_name(&image_name);
    let image_name = image_name.to_str().ok_or_else(|| {
        Error::invalid(
            yaml_path,
            "the image name is not valid UTF-8 (cannot be put in YAML)",
        )
    })?;

    let mut img = GreyImage::new(cols, rows, PIXEL_UNKNOWN);
    for row in 0..rows {
        let y = rows - 1 - row;
        for col in 0..cols {
            img.pixels[y * cols + col] = trinary_pixel(probs[row * cols + col]);
        }
    }
    write_pgm(&image_path, &img)?;

    let yaml = format!(
        "image: {}\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {}\nfree_thresh: {}\nmode: trinary\n",
        yaml_string(image_name),
        mm_to_m(cell_mm),
        mm_to_m(origin_mm[0]),
        mm_to_m(origin_mm[1]),
        yaml_float(OCCUPIED_THRESH),
        yaml_float(FREE_THRESH),
    );
    atomic::write_bytes(yaml_path, yaml.as_bytes())
}

/// Writes `img` as binary PGM (P5, maxval 255; the `image` crate's encoder, whose
/// header is `P5\nWIDTH HEIGHT 255\n`), atomically; row 0 is the top.
pub fn write_pgm(path: impl AsRef<Path>, img: &GreyImage) -> Result<()> {
    let path = path.as_ref();
    if img.pixels.len() != img.width * img.height {
        return Err(Error::invalid(path, "image buffer does not match its size"));
    }
    let (w, h) = (
        u32::try_from(img.width).map_err(|_| Error::invalid(path, "image too wide"))?,
        u32::try_from(img.height).map_err(|_| Error::invalid(path, "image too tall"))?,
    );
    atomic::write_file(path, |out| {
        PnmEncoder::new(out)
            .with_subtype(PnmSubtype::Graymap(SampleEncoding::Binary))
            .write_image(&img.pixels, w, h, ExtendedColorType::L8)
            .map_err(std::io::Error::other)
    })
}

/// Reads a PGM (binary P5 or plain P2, comments allowed; the `image` crate's decoder)
/// as 8 bits: samples are scaled from 0..maxval to 0..255 (a 16-bit one is reduced).
pub fn read_pgm(path: impl AsRef<Path>) -> Result<GreyImage> {
    let path = path.as_ref();
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |e: image::ImageError| Error::parse(path, 1, "(image)", e.to_string());
    let decoder = PnmDecoder::new(std::io::Cursor::new(&bytes[..])).map_err(bad)?;
    if !matches!(decoder.subtype(), PnmSubtype::Graymap(_)) {
        return Err(Error::parse(
            path,
            1,
            "magic",
            "not a greyscale PGM (expected P5 or P2)",
        ));
    }
    let (width, height) = decoder.dimensions();
    let img = image::DynamicImage::from_decoder(decoder).map_err(bad)?;
    let pixels = img.into_luma8().into_raw();
    Ok(GreyImage {
        width: width as usize,
        height: height as usize,
        pixels,
    })
}

/// Reads a map_server YAML file and the image it names.
pub fn read_ros_map(yaml_path: impl AsRef<Path>) -> Result<RosMap> {
    let yaml_path = yaml_path.as_ref();
    let yaml = read_ros_yaml(yaml_path)?;
    let image_path = {
        let p = PathBuf::from(&yaml.image);
        if p.is_absolute() {
            p
        } else {
            yaml_path.parent().unwrap_or(Path::new(".")).join(p)
        }
    };
    let image = read_pgm(&image_path)?;
    Ok(RosMap { yaml, image })
}

/// Parses a map_server YAML file (the flat `key: value` subset map_server uses).
pub fn read_ros_yaml(path: impl AsRef<Path>) -> Result<RosMapYaml> {
    let path = path.as_ref();
    let text = fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut negate = None;
    let mut occ = None;
    let mut free = None;
    let mut mode = None;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = strip_comment(raw).trim();
        if line.is_empty() || line == "---" {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(Error::parse(path, line_no, "", "expected `key: value`"));
        };
        let key = key.trim();
        let value = unquote(value.trim());
        let float = |v: &str| -> Result<f64> {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| Error::parse(path, line_no, key, format!("not a number: {v:?}")))
        };
        match key {
            "image" => image = Some(value.to_string()),
            "resolution" => {
                let r = float(value)?;
                if r <= 0.0 {
                    return Err(Error::parse(path, line_no, key, "must be positive"));
                }
                resolution = Some(r);
            }
            "origin" => {
                let inner = value
                    .strip_prefix('[')
                    .and_then(|v| v.strip_suffix(']'))
                    .ok_or_else(|| Error::parse(path, line_no, key, "expected [x, y, yaw]"))?;
                let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
                if parts.len() != 3 {
                    return Err(Error::parse(
                        path,
                        line_no,
                        key,
                        "expected three numbers [x, y, yaw]",
                    ));
                }
                origin = Some([float(parts[0])?, float(parts[1])?, float(parts[2])?]);
            }
            "negate" => {
                negate = Some(match value {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    _ => return Err(Error::parse(path, line_no, key, "expected 0 or 1")),
                })
            }
            "occupied_thresh" => occ = Some(float(value)?),
            "free_thresh" => free = Some(float(value)?),
            "mode" => {
                if !matches!(value, "trinary" | "scale" | "raw") {
                    return Err(Error::parse(
                        path,
                        line_no,
                        key,
                        "expected trinary, scale or raw",
                    ));
                }
                mode = Some(value.to_string());
            }
            _ => {} // map_server ignores other keys too
        }
    }
    let missing = |field: &str| Error::parse(path, text.lines().count().max(1), field, "missing");
    Ok(RosMapYaml {
        image: image.ok_or_else(|| missing("image"))?,
        resolution_m: resolution.ok_or_else(|| missing("resolution"))?,
        origin_m: origin.ok_or_else(|| missing("origin"))?,
        negate: negate.ok_or_else(|| missing("negate"))?,
        occupied_thresh: occ.ok_or_else(|| missing("occupied_thresh"))?,
        free_thresh: free.ok_or_else(|| missing("free_thresh"))?,
        mode: mode.unwrap_or_else(|| "trinary".to_string()),
    })
}

/// Cuts a YAML comment (`#` at the start or after whitespace, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote = None;
    let mut prev_space = true;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '\'' | '"') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') if prev_space => return &line[..i],
            _ => {}
        }
        prev_space = c.is_whitespace();
    }
    line
}

fn unquote(v: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = v.strip_prefix(q).and_then(|s| s.strip_suffix(q)) {
            return inner;
        }
    }
    v
}

/// A file name as a YAML scalar: plain when safe, else double-quoted.
fn yaml_string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-/".contains(c))
        && !s.starts_with(['-', '.']);
    if plain {
        s.to_string()
    } else {
        format!("{s:?}")
    }
}

/// A float as a YAML 1.1 float (always with a decimal point, never an exponent).
fn yaml_float(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') {
        s
    } else {
        format!("{s}.0")
    }
}

/// Millimetres (an f32, taken at its shortest decimal form) to metres as an exact
/// decimal string: 1 → "0.001", 0.1 → "0.0001", −25.5 → "-0.0255".
fn mm_to_m(mm: f32) -> String {
    let s = format!("{mm}"); // Display: plain decimal, no exponent
    let (neg, digits) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s.as_str()),
    };
    let (int, frac) = digits.split_once('.').unwrap_or((digits, ""));
    let all: String = format!("{int}{frac}");
    // Decimal point moves three places left.
    let point = int.len() as i64 - 3;
    let (int_part, frac_part) = if point <= 0 {
        (
            "0".to_string(),
            format!("{}{all}", "0".repeat((-point) as usize)),
        )
    } else {
        (
            all[..point as usize].to_string(),
            all[point as usize..].to_string(),
        )
    };
    let int_part = int_part.trim_start_matches('0');
    let int_part = if int_part.is_empty() { "0" } else { int_part };
    let frac_part = frac_part.trim_end_matches('0');
    let frac_part = if frac_part.is_empty() { "0" } else { frac_part };
    let zero = int_part == "0" && frac_part == "0";
    format!(
        "{}{int_part}.{frac_part}",
        if neg && !zero { "-" } else { "" }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn millimetres_become_exact_metre_decimals() {
        assert_eq!(mm_to_m(1.0), "0.001");
        assert_eq!(mm_to_m(0.1), "0.0001");
        assert_eq!(mm_to_m(2.5), "0.0025");
        assert_eq!(mm_to_m(0.0), "0.0");
        assert_eq!(mm_to_m(-0.0), "0.0");
        assert_eq!(mm_to_m(-25.5), "-0.0255");
        assert_eq!(mm_to_m(800.0), "0.8");
        assert_eq!(mm_to_m(12345.0), "12.345");
        assert_eq!(mm_to_m(1000.0), "1.0");
    }

    #[test]
    fn trinary_pixels_read_back_as_the_same_class_in_map_server() {
        // map_server: occ = (255 − v)/255; occupied if occ > 0.65, free if occ < 0.196.
        let class = |v: u8| {
            let occ = (255.0 - f64::from(v)) / 255.0;
            if occ > OCCUPIED_THRESH {
                OCC_OCCUPIED
            } else if occ < FREE_THRESH {
                OCC_FREE
            } else {
                OCC_UNKNOWN
            }
        };
        assert_eq!(class(PIXEL_OCCUPIED), OCC_OCCUPIED);
        assert_eq!(class(PIXEL_FREE), OCC_FREE);
        assert_eq!(class(PIXEL_UNKNOWN), OCC_UNKNOWN);
        assert_eq!(trinary_pixel(0.66), PIXEL_OCCUPIED);
        assert_eq!(trinary_pixel(0.65), PIXEL_UNKNOWN);
        assert_eq!(trinary_pixel(0.5), PIXEL_UNKNOWN);
        assert_eq!(trinary_pixel(0.196), PIXEL_UNKNOWN);
        assert_eq!(trinary_pixel(0.19), PIXEL_FREE);
        assert_eq!(trinary_pixel(f32::NAN), PIXEL_UNKNOWN);
    }

    #[test]
    fn yaml_comments_and_quotes() {
        assert_eq!(strip_comment("image: a.pgm # note"), "image: a.pgm ");
        assert_eq!(strip_comment("image: 'a#b.pgm'"), "image: 'a#b.pgm'");
        assert_eq!(unquote("\"map.pgm\""), "map.pgm");
        assert_eq!(yaml_string("map.pgm"), "map.pgm");
        assert_eq!(yaml_string("my map.pgm"), "\"my map.pgm\"");
        assert_eq!(yaml_float(0.65), "0.65");
        assert_eq!(yaml_float(1.0), "1.0");
    }
}
