//! Writing results: atomic files and folders, PNG, ROS map_server PGM/YAML, NumPy .npy,
//! side-by-side figures (text in the font8x8 font) and Markdown tables.
//!
//! Conventions (docs/FORMATS.md): maps are row-major with row 0 = lowest y; images (PNG, PGM)
//! have row 0 at the top, so writers flip rows; `.npy` keeps the map's order.

pub mod atomic;
pub mod figure;
pub mod font;
pub mod grey;
pub mod manifest;
pub mod markdown;
pub mod npy;
pub mod png;
pub mod ros_map;

pub use atomic::{check_file_target, check_not_input, write_bytes, write_file, AtomicDir};
pub use figure::{side_by_side, Panel, Table};
pub use grey::{probability_to_grey, GreyImage};
pub use npy::{read_npy_f32, read_npy_header, write_npy_f32, NpyHeader};
pub use png::{read_png, write_map_png, write_png};
pub use ros_map::{read_ros_map, write_ros_map, RosMap, RosMapYaml};
