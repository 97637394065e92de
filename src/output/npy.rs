//! NumPy `.npy` files (format version 1.0) of a map's raw probabilities:
//! float32 little-endian (`'<f4'`), shape (rows, cols), C order, row 0 = lowest y
//! (docs/quality.md), so `np.load("map.npy")[row, col]` is the map's cell (col, row) and
//! `np.flipud` of it is the picture.
//!
//! Hand-written on purpose (checked against the maintained crates): `npyz` 0.9 pads
//! the header to 16 bytes, where the current NumPy format (and `np.save`) pads it to
//! 64 so that the data can be memory-mapped aligned — `tests/it/output_npy.rs` pins that —
//! and it brings a Python-literal parser (pest, a proc macro, a second `syn`: some 15
//! crates) for a header this file writes in 15 lines and reads in 50; `ndarray-npy`
//! needs `ndarray`. The cell size and origin of a map's `.npy` are in the `map.yaml`
//! beside it.

use std::fs;
use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};
use crate::output::atomic;

/// The magic string that starts every `.npy` file.
pub const NPY_MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Header alignment: magic + version + length + header is a multiple of this.
pub const NPY_ALIGN: usize = 64;

/// The header of an `.npy` file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyHeader {
    /// Format version (major, minor).
    pub version: (u8, u8),
    /// Data type, e.g. `<f4`.
    pub descr: String,
    /// Fortran (column-major) order.
    pub fortran_order: bool,
    /// Shape, outermost first.
    pub shape: Vec<usize>,
    /// Byte offset of the data from the start of the file.
    pub data_offset: usize,
}

/// The header bytes (magic to the final `\n`) of a v1.0 float32 C-order array.
fn header_bytes(rows: usize, cols: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // 6 magic + 2 version + 2 length, then the dict, spaces, '\n'.
    let unpadded = 10 + dict.len() + 1;
    let pad = (NPY_ALIGN - unpadded % NPY_ALIGN) % NPY_ALIGN;
    let header_len = dict.len() + pad + 1;
    let mut out = Vec::with_capacity(10 + header_len);
    out.extend_from_slice(NPY_MAGIC);
    out.extend_from_slice(&[1, 0]);
    // Always fits: the dict is well under 65 535 bytes for any usize shape.
    out.extend_from_slice(&(header_len as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(out.len() + pad, b' ');
    out.push(b'\n');
    out
}

/// Writes `data` (row-major, `rows × cols`, row 0 = lowest y) as a v1.0 `.npy` of
/// float32, atomically.
///
/// # Panics
/// If `data.len() != rows·cols`.
pub fn write_npy_f32(path: impl AsRef<Path>, data: &[f32], rows: usize, cols: usize) -> Result<()> {
    assert_eq!(data.len(), rows * cols, "write_npy_f32: size mismatch");
    let header = header_bytes(rows, cols);
    atomic::write_file(path, |w| {
        w.write_all(&header)?;
        let mut buf = Vec::with_capacity(cols.max(1) * 4);
        for row in data.chunks(cols.max(1)) {
            buf.clear();
            for v in row {
                buf.extend_from_slice(&v.to_le_bytes());
            }
            w.write_all(&buf)?;
        }
        Ok(())
    })
}

/// Reads and parses the header of an `.npy` file (versions 1.0, 2.0 and 3.0).
pub fn read_npy_header(path: impl AsRef<Path>) -> Result<NpyHeader> {
    let path = path.as_ref();
    let mut f = fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut pre = [0u8; 12];
    let n = read_up_to(&mut f, &mut pre).map_err(|e| Error::io(path, e))?;
    if n < 10 || &pre[..6] != NPY_MAGIC {
        return Err(Error::invalid(path, "not a .npy file (bad magic)"));
    }
    let version = (pre[6], pre[7]);
    let (len, start) = match version.0 {
        1 => (u16::from_le_bytes([pre[8], pre[9]]) as usize, 10),
        2 | 3 if n >= 12 => (
            u32::from_le_bytes([pre[8], pre[9], pre[10], pre[11]]) as usize,
            12,
        ),
        _ => {
            return Err(Error::invalid(
                path,
                format!("unsupported .npy version {}.{}", version.0, version.1),
            ))
        }
    };
    let mut all = pre[..n].to_vec();
    let mut rest = vec![0u8; (start + len).saturating_sub(n)];
    f.read_exact(&mut rest)
        .map_err(|_| Error::invalid(path, "header shorter than its stated length"))?;
    all.extend_from_slice(&rest);
    let text = std::str::from_utf8(&all[start..start + len])
        .map_err(|_| Error::invalid(path, "header is not text"))?;
    let (descr, fortran_order, shape) =
        parse_header_dict(text).map_err(|m| Error::invalid(path, m))?;
    Ok(NpyHeader {
        version,
        descr,
        fortran_order,
        shape,
        data_offset: start + len,
    })
}

/// Reads a 2-D float32 C-order `.npy` written by [`write_npy_f32`]: (header, data).
pub fn read_npy_f32(path: impl AsRef<Path>) -> Result<(NpyHeader, Vec<f32>)> {
    let path = path.as_ref();
    let header = read_npy_header(path)?;
    if header.descr != "<f4" || header.fortran_order {
        return Err(Error::invalid(
            path,
            format!(
                "expected little-endian float32 in C order, found descr {:?}, fortran_order {}",
                header.descr, header.fortran_order
            ),
        ));
    }
    let count: usize = header.shape.iter().product();
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    let data = &bytes[header.data_offset.min(bytes.len())..];
    if data.len() != count * 4 {
        return Err(Error::invalid(
            path,
            format!(
                "expected {} data bytes for shape {:?}, found {}",
                count * 4,
                header.shape,
                data.len()
            ),
        ));
    }
    let values = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok((header, values))
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// Parses the Python-literal dict of an `.npy` header: (descr, fortran_order, shape).
fn parse_header_dict(text: &str) -> std::result::Result<(String, bool, Vec<usize>), String> {
    let t = text.trim_end_matches(['\n', ' ', '\0']).trim();
    let inner = t
        .strip_prefix('{')
        .and_then(|s| s.strip_suffix('}'))
        .ok_or_else(|| format!("header is not a dict: {t:?}"))?;
    let value_after = |key: &str| -> std::result::Result<&str, String> {
        let k1 = format!("'{key}'");
        let k2 = format!("\"{key}\"");
        let at = inner
            .find(&k1)
            .map(|i| i + k1.len())
            .or_else(|| inner.find(&k2).map(|i| i + k2.len()))
            .ok_or_else(|| format!("header has no {key:?}"))?;
        let rest = inner[at..].trim_start();
        rest.strip_prefix(':')
            .map(str::trim_start)
            .ok_or_else(|| format!("header: no ':' after {key:?}"))
    };
    let d = value_after("descr")?;
    let quote = d
        .chars()
        .next()
        .filter(|c| *c == '\'' || *c == '"')
        .ok_or("descr is not a string")?;
    let descr_end = d[1..].find(quote).ok_or("descr: unterminated string")?;
    let descr = d[1..1 + descr_end].to_string();
    let f = value_after("fortran_order")?;
    let fortran_order = if f.starts_with("True") {
        true
    } else if f.starts_with("False") {
        false
    } else {
        return Err("fortran_order is not True/False".into());
    };
    let s = value_after("shape")?;
    let s = s.strip_prefix('(').ok_or("shape is not a tuple")?;
    let close = s.find(')').ok_or("shape: unterminated tuple")?;
    let shape = s[..close]
        .split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| {
            x.parse::<usize>()
                .map_err(|_| format!("shape: bad dimension {x:?}"))
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    Ok((descr, fortran_order, shape))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_ends_in_newline() {
        for (r, c) in [(1, 1), (800, 800), (3, 12345678)] {
            let h = header_bytes(r, c);
            assert_eq!(h.len() % NPY_ALIGN, 0);
            assert_eq!(*h.last().unwrap(), b'\n');
            let len = u16::from_le_bytes([h[8], h[9]]) as usize;
            assert_eq!(len + 10, h.len());
            let (d, f, s) = parse_header_dict(std::str::from_utf8(&h[10..]).unwrap()).unwrap();
            assert_eq!((d.as_str(), f, s), ("<f4", false, vec![r, c]));
        }
    }

    #[test]
    fn header_dict_parser_accepts_numpy_spellings() {
        let (d, f, s) =
            parse_header_dict("{'descr': '<f8', 'fortran_order': True, 'shape': (7,), }   \n")
                .unwrap();
        assert_eq!((d.as_str(), f, s), ("<f8", true, vec![7]));
        let (_, _, s) =
            parse_header_dict("{'descr': '|u1', 'fortran_order': False, 'shape': (), }").unwrap();
        assert!(s.is_empty());
        assert!(parse_header_dict("{'descr': '<f4'}").is_err());
    }
}
