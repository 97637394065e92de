//! ROS map_server / nav2 pair: write, read back, check it the way map_server reads it.

use std::fs;

use gridfuse::output::npy::{read_npy_f32, write_npy_f32};
use gridfuse::output::ros_map::{
    read_ros_map, read_ros_yaml, trinary_pixel, write_ros_map, OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN,
    PIXEL_FREE, PIXEL_OCCUPIED, PIXEL_UNKNOWN,
};

/// A 4 × 3 map whose rows differ, so a row flip would show.
fn sample() -> (Vec<f32>, usize, usize) {
    let probs = vec![
        0.9, 0.1, 0.5, 0.66, // row 0 (lowest y)
        0.1, 0.1, 0.2, 0.19, // row 1
        0.99, 0.65, 0.196, 0.0, // row 2 (highest y)
    ];
    (probs, 4, 3)
}

#[test]
fn yaml_has_the_map_server_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let yaml = tmp.path().join("map.yaml");
    let (p, c, r) = sample();
    write_ros_map(&yaml, &p, c, r, 2.5, [-100.0, 40.0]).unwrap();
    let text = fs::read_to_string(&yaml).unwrap();
    assert_eq!(
        text,
        "image: map.pgm\nresolution: 0.0025\norigin: [-0.1, 0.04, 0.0]\nnegate: 0\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    );
    let m = read_ros_yaml(&yaml).unwrap();
    assert_eq!(m.resolution_m, 0.0025);
    assert_eq!(m.origin_m, [-0.1, 0.04, 0.0]);
    assert!(!m.negate);
    assert_eq!((m.occupied_thresh, m.free_thresh), (0.65, 0.196));
    assert_eq!(m.mode, "trinary");
}

#[test]
fn pair_reads_back_with_trinary_pixels_and_top_row_first() {
    let tmp = tempfile::tempdir().unwrap();
    let yaml = tmp.path().join("map.yaml");
    let npy = tmp.path().join("map.npy");
    let (p, c, r) = sample();
    write_ros_map(&yaml, &p, c, r, 1.0, [0.0, 0.0]).unwrap();
    write_npy_f32(&npy, &p, r, c).unwrap();

    let m = read_ros_map(&yaml).unwrap();
    assert_eq!((m.cols(), m.rows()), (4, 3));
    assert_eq!(m.yaml.resolution_m, 0.001);
    assert_eq!(m.yaml.origin_m, [0.0, 0.0, 0.0]);
    // Every pixel is one of the three saved values.
    assert!(m
        .image
        .pixels
        .iter()
        .all(|v| [PIXEL_FREE, PIXEL_OCCUPIED, PIXEL_UNKNOWN].contains(v)));
    // Image row 0 is the map's top row (row 2).
    assert_eq!(&m.image.pixels[0..4], &[0, 205, 205, 254]);
    assert_eq!(&m.image.pixels[8..12], &[0, 254, 205, 0]);

    // Against map.npy (row 0 = lowest y): pixel (x, rows−1−row) classifies p[row][x].
    let (h, probs) = read_npy_f32(&npy).unwrap();
    assert_eq!(h.shape, vec![3, 4]);
    for row in 0..r {
        for col in 0..c {
            let px = m.image.pixels[(r - 1 - row) * c + col];
            assert_eq!(
                px,
                trinary_pixel(probs[row * c + col]),
                "cell ({col}, {row})"
            );
        }
    }

    // map_server's reading, (255 − v)/255 against the thresholds, gives our classes.
    let occ = m.occupancy();
    for (i, &pv) in p.iter().enumerate() {
        let expect = if pv > 0.65 {
            OCC_OCCUPIED
        } else if pv < 0.196 {
            OCC_FREE
        } else {
            OCC_UNKNOWN
        };
        assert_eq!(occ[i], expect, "cell {i}, p = {pv}");
    }
}

#[test]
fn pgm_header_is_p5_255() {
    let tmp = tempfile::tempdir().unwrap();
    let yaml = tmp.path().join("office.yaml");
    let (p, c, r) = sample();
    write_ros_map(&yaml, &p, c, r, 1.0, [0.0, 0.0]).unwrap();
    let bytes = fs::read(tmp.path().join("office.pgm")).unwrap();
    // The image crate's PGM encoder puts maxval on the size line (it used to be a line
    // of its own): both are the same netpbm header, read alike by map_server and nav2.
    assert!(bytes.starts_with(b"P5\n4 3 255\n"));
    assert_eq!(bytes.len(), b"P5\n4 3 255\n".len() + 12);
    // A plain (P2) PGM with a comment and maxval 15 reads, scaled to 0..255.
    let plain = tmp.path().join("plain.pgm");
    fs::write(&plain, "P2\n# made by hand\n3 1\n15\n0 5 15\n").unwrap();
    let img = gridfuse::output::ros_map::read_pgm(&plain).unwrap();
    assert_eq!(
        (img.width, img.height, img.pixels),
        (3, 1, vec![0, 85, 255])
    );
    assert!(fs::read_to_string(&yaml)
        .unwrap()
        .starts_with("image: office.pgm\n"));
}

#[test]
fn bad_yaml_names_the_line_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let yaml = tmp.path().join("bad.yaml");
    fs::write(&yaml, "image: m.pgm\nresolution: fast\n").unwrap();
    let err = read_ros_yaml(&yaml).unwrap_err().to_string();
    assert!(err.contains("bad.yaml:2: resolution"), "{err}");
    fs::write(
        &yaml,
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\nfree_thresh: 0.2\n",
    )
    .unwrap();
    let err = read_ros_yaml(&yaml).unwrap_err().to_string();
    assert!(err.contains("occupied_thresh"), "{err}");
}
