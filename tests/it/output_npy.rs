//! NumPy .npy v1.0 of float32 probabilities: header, alignment, data order.

use std::fs;

use gridfuse::output::npy::{read_npy_f32, read_npy_header, write_npy_f32};

#[test]
fn header_reads_back_as_float32_c_order_rows_cols() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("map.npy");
    let (rows, cols) = (3, 5);
    let data: Vec<f32> = (0..rows * cols).map(|i| i as f32 / 100.0).collect();
    write_npy_f32(&path, &data, rows, cols).unwrap();
    let h = read_npy_header(&path).unwrap();
    assert_eq!(h.version, (1, 0));
    assert_eq!(h.descr, "<f4");
    assert!(!h.fortran_order);
    assert_eq!(h.shape, vec![rows, cols]);
    assert_eq!(h.data_offset % 64, 0, "header padded to 64 bytes");

    let bytes = fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    assert_eq!(bytes[h.data_offset - 1], b'\n');
    assert_eq!(bytes.len(), h.data_offset + 4 * rows * cols);
    // Row 0 first, little-endian.
    assert_eq!(
        &bytes[h.data_offset + 4..h.data_offset + 8],
        &0.01f32.to_le_bytes()
    );

    let (_, back) = read_npy_f32(&path).unwrap();
    assert_eq!(back, data);
}

#[test]
fn not_npy_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("fake.npy");
    fs::write(&path, b"hello world, not numpy").unwrap();
    let err = read_npy_header(&path).unwrap_err().to_string();
    assert!(err.contains("fake.npy") && err.contains("magic"), "{err}");
}
