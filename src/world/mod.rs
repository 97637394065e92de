//! Worlds: the TOML description, geometry (ray casting, point-in-obstacle, disc
//! overlap) and ground-truth rasters.

pub mod file;
pub mod geometry;
pub mod index;
pub mod raster;
pub mod shape;
#[allow(clippy::module_inception)]
pub mod world;

pub use geometry::RayHit;
pub use raster::TruthRaster;
pub use shape::{Shape, ShapeKind};
pub use world::World;
