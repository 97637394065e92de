//! PNG maps: grey value round(254·(1 − p)), image row 0 = top of the map.

use gridfuse::output::figure::{side_by_side, Panel, Table};
use gridfuse::output::grey::{probability_to_grey, GreyImage};
use gridfuse::output::png::{read_png, write_map_png, write_png};

#[test]
fn grey_levels_follow_design_section_8() {
    assert_eq!(probability_to_grey(0.0), 254);
    assert_eq!(probability_to_grey(1.0), 0);
    assert_eq!(probability_to_grey(0.5), 127);
    assert_eq!(probability_to_grey(0.25), 191); // 190.5 rounds up
    assert_eq!(probability_to_grey(0.9), 25); // 25.4
    assert_eq!(probability_to_grey(-1.0), 254);
    assert_eq!(probability_to_grey(2.0), 0);
}

#[test]
fn map_png_puts_the_highest_row_on_top() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("map.png");
    // 3 cols × 2 rows; row 0 (lowest y) is occupied at col 0 only.
    let probs = [1.0, 0.0, 0.0, 0.0, 0.5, 0.0f32];
    write_map_png(&path, &probs, 3, 2).unwrap();
    let img = read_png(&path).unwrap();
    assert_eq!((img.width, img.height), (3, 2));
    // Image row 1 (bottom) = map row 0; image row 0 (top) = map row 1.
    assert_eq!(img.pixels, vec![254, 127, 254, 0, 254, 254]);
}

#[test]
fn truth_image_and_region_image() {
    let truth = [1u8, 0, 0, 1];
    let img = GreyImage::from_truth(&truth, 2, 2);
    assert_eq!(img.pixels, vec![254, 0, 0, 254]);
    let region = [true, true, false, false];
    let img = GreyImage::from_truth_region(&truth, &region, 2, 2);
    assert_eq!(img.pixels, vec![205, 96, 0, 254]);
}

#[test]
fn figure_writes_and_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("fig.png");
    let map = GreyImage::from_map(&vec![0.2f32; 40 * 30], 40, 30);
    let panels = vec![
        Panel {
            label: "bayes".into(),
            image: map.clone(),
        },
        Panel {
            label: "pim-tan".into(),
            image: map,
        },
    ];
    let table = Table {
        row_labels: vec!["accuracy".into()],
        cells: vec![vec!["0.9100".into()], vec!["0.8800".into()]],
    };
    let fig = side_by_side(&panels, Some(&table), None);
    write_png(&path, &fig).unwrap();
    let back = read_png(&path).unwrap();
    assert_eq!(back, fig);
    assert!(fig.width >= 80 && fig.height >= 30 + 2 * 9);
    // Some ink (labels and table text) was drawn.
    assert!(fig.pixels.contains(&0));
}

#[test]
fn empty_image_is_refused_with_the_path() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("empty.png");
    let err = write_png(&path, &GreyImage::new(0, 0, 0)).unwrap_err();
    assert!(err.to_string().contains("empty.png"));
    assert!(!path.exists());
}
