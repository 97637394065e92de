// Struct layouts shared with Rust: the twins of src/gpu/layout.rs. The test
// tests/gpu_shaders.rs checks every member offset and struct size against Rust.

// Per-batch constants (uniform): the grid every map of the batch shares.
struct FuseParams {
    origin_mm: vec2<f32>,
    cell_mm: f32,
    radius_mm: f32,
    cols: u32,
    rows: u32,
    groups_x: u32,
    n_items: u32,
    map_cells: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// One stop of one map group: pose, the sensor half of the first layer, its span
// table and where the group's maps start.
struct GpuStop {
    pos_mm: vec2<f32>,
    cos_sin: vec2<f32>,
    pre: array<vec4<f32>, HIDDEN_VEC4>,
    row0: u32,
    n_rows: u32,
    span_base: u32,
    map_base: u32,
}

// One fusion dispatch: its work items.
struct GpuDispatch {
    work_base: u32,
    n_work: u32,
    groups_x: u32,
    _pad: u32,
}

// A point for the network kernel: world position and stop index.
struct EvalPoint {
    pos_mm: vec2<f32>,
    stop: u32,
    _pad: u32,
}
