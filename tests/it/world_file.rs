//! World files: the shipped fixtures load, and malformed worlds give one clear error
//! naming the file, line and field.

use std::path::Path;

use gridfuse::world::{TruthRaster, World};
use gridfuse::Error;

const GOOD: &str = r#"name = "t"
size_mm = [400.0, 300.0]
start = { pose = [100.0, 100.0, 90.0] }
[[wall]]
from = [5.0, 5.0]
to = [395.0, 5.0]
[[rect]]
center = [250.0, 150.0]
size = [60.0, 40.0]
angle_deg = 30.0
[[circle]]
center = [300.0, 250.0]
radius_mm = 20.0
material = "foam"
[materials]
foam = 1.5
"#;

fn parse(text: &str) -> gridfuse::Result<World> {
    World::parse(text, Path::new("bad.toml"))
}

fn expect_parse_error(text: &str, line: usize, field: &str) -> String {
    match parse(text) {
        Err(Error::Parse {
            path,
            line: l,
            field: f,
            message,
        }) => {
            assert_eq!(path, Path::new("bad.toml"));
            assert_eq!(l, line, "line for {field}: {message}");
            assert!(
                f.contains(field),
                "field {f:?} should name {field:?} ({message})"
            );
            message
        }
        other => panic!("expected a parse error for {field}, got {other:?}"),
    }
}

#[test]
fn shipped_worlds_load() {
    for name in ["training", "four_boxes", "passage"] {
        let p = format!("{}/fixtures/worlds/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        let w = World::load(Path::new(&p)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(w.name, name);
        assert!(!w.shapes.is_empty());
    }
}

#[test]
fn good_world_parses_with_materials_and_angles() {
    let w = parse(GOOD).unwrap();
    assert_eq!(w.shapes.len(), 3);
    assert_eq!(w.shapes[2].reflectivity, 1.5);
    assert!((w.start.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    // The rotated rectangle's corner region: (250,150) is inside, a point just past
    // its unrotated corner is outside once turned 30°.
    assert!(w.in_obstacle([250.0, 150.0]));
    assert!(!w.in_obstacle([279.0, 169.0]));
    assert!(w.in_obstacle([300.0, 250.0]));
}

#[test]
fn unknown_key_is_an_error() {
    let text = GOOD.replace("radius_mm = 20.0", "radius_mm = 20.0\nradius = 3.0");
    let msg = expect_parse_error(&text, 14, "radius");
    assert!(msg.contains("unknown field"), "{msg}");
}

#[test]
fn missing_field_is_an_error() {
    let text = GOOD.replace("to = [395.0, 5.0]\n", "");
    expect_parse_error(&text, 4, "to");
}

#[test]
fn negative_size_is_an_error() {
    expect_parse_error(
        &GOOD.replace("size = [60.0, 40.0]", "size = [-60.0, 40.0]"),
        7,
        "rect[0].size",
    );
    expect_parse_error(
        &GOOD.replace("size_mm = [400.0, 300.0]", "size_mm = [400.0, -1.0]"),
        2,
        "size_mm",
    );
    expect_parse_error(
        &GOOD.replace("radius_mm = 20.0", "radius_mm = 0.0"),
        11,
        "circle[0].radius_mm",
    );
}

#[test]
fn obstacle_outside_the_map_is_an_error() {
    let msg = expect_parse_error(
        &GOOD.replace("center = [300.0, 250.0]", "center = [390.0, 250.0]"),
        11,
        "circle[0]",
    );
    assert!(msg.contains("outside the map"), "{msg}");
}

#[test]
fn walls_may_run_edge_to_edge() {
    // The square caps that close corners stick out past the map; the wall itself fits.
    let text = "size_mm = [300.0, 200.0]\nstart = { pose = [150.0, 100.0, 0.0] }\n[[wall]]\nfrom = [0.0, 5.0]\nto = [300.0, 5.0]\n";
    let w = parse(text).unwrap();
    assert!(w.in_obstacle([0.5, 5.0]) && w.in_obstacle([299.5, 5.0]));
    // But a wall whose thickness leaves the map is an error.
    let text = text
        .replace("[0.0, 5.0]", "[0.0, 2.0]")
        .replace("[300.0, 5.0]", "[300.0, 2.0]");
    expect_parse_error(&text, 3, "wall[0]");
}

#[test]
fn start_inside_an_obstacle_is_an_error() {
    let msg = expect_parse_error(
        &GOOD.replace("pose = [100.0, 100.0, 90.0]", "pose = [250.0, 150.0, 0.0]"),
        3,
        "start.pose",
    );
    assert!(msg.contains("rect[0]"), "{msg}");
    // Touching a wall with the body is an error too.
    expect_parse_error(
        &GOOD.replace("pose = [100.0, 100.0, 90.0]", "pose = [100.0, 20.0, 0.0]"),
        3,
        "start.pose",
    );
}

#[test]
fn unknown_material_and_wrong_type_are_errors() {
    expect_parse_error(
        &GOOD.replace("material = \"foam\"", "material = \"steel\""),
        11,
        "circle[0].material",
    );
    expect_parse_error(
        &GOOD.replace("radius_mm = 20.0", "radius_mm = \"big\""),
        13,
        "radius_mm",
    );
}

#[test]
fn error_message_names_file_line_and_field() {
    let text = GOOD.replace("angle_deg = 30.0", "angel_deg = 30.0");
    let e = parse(&text).unwrap_err().to_string();
    assert!(e.starts_with("bad.toml:10: angel_deg:"), "{e}");
}

#[test]
fn raster_matches_geometry() {
    let w = parse(GOOD).unwrap();
    let r = TruthRaster::of_world(&w, 5.0);
    assert_eq!((r.cols, r.rows), (80, 60));
    // Row 0 is the lowest y: the wall along y = 5 is in row 0/1.
    assert_eq!(r.cells[40], 1);
    assert_eq!(r.cells[30 * r.cols + 10], 0);
    let (c, row) = r.cell_of([250.0, 150.0]).unwrap();
    assert_eq!(r.cells[row * r.cols + c], 1);
}
