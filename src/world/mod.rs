//! Worlds: TOML description, geometry (ray casting, point-in-obstacle) and ground-truth rasters.
