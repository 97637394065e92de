// Struct layouts shared with Rust: the twins of src/gpu/layout.rs. The test
// tests/gpu_shaders.rs checks every member offset and struct size against Rust.

// Per-map constants (uniform).
struct FuseParams {
    origin_mm: vec2<f32>,
    cell_mm: f32,
    radius_mm: f32,
    cols: u32,
    rows: u32,
    groups_x: u32,
    n_items: u32,
    eps: f32,
    j_prior: f32,
    clamp_lo: f32,
    clamp_hi: f32,
    k: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

// One stop: pose, the sensor half of the first layer, its span table and its tiles.
struct GpuStop {
    pos_mm: vec2<f32>,
    cos_sin: vec2<f32>,
    pre: array<vec4<f32>, HIDDEN_VEC4>,
    row0: u32,
    n_rows: u32,
    span_base: u32,
    tile_base: u32,
    n_tiles: u32,
    groups_x: u32,
    _pad0: u32,
    _pad1: u32,
}

// A point for the network kernel: world position and stop index.
struct EvalPoint {
    pos_mm: vec2<f32>,
    stop: u32,
    _pad: u32,
}
