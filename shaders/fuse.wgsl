// Kernel: rotated fusion of one stop into the global map of J-sums.
// CPU twin: cpu_mapper::fuse_stop.
//
// One dispatch per stop (in log order, so the belief clamp sees the CPU's order),
// one workgroup per tile of TILE_W × TILE_H cells that the stop's disc covers, one
// invocation per cell. The stop arrives as a uniform block bound at a dynamic
// offset. For each map row of its disc the CPU lists the span of columns inside
// it, found with the CPU reference's own disc test, so both paths update the same
// cells bit for bit whatever the GPU compiler does with the arithmetic.

@group(0) @binding(0) var<uniform> params: FuseParams;
@group(0) @binding(1) var<uniform> stop: GpuStop;
// The stop's tiles, packed x | y << 16.
@group(0) @binding(2) var<storage, read> stop_tiles: array<u32>;
// Per stop and row: [first column, one past the last column] inside the disc.
@group(0) @binding(3) var<storage, read> spans: array<vec2<u32>>;
// The J-sums, row-major, row 0 = lowest y (GlobalMap::sum).
@group(0) @binding(4) var<storage, read_write> map: array<f32>;

@compute @workgroup_size(TILE_W, TILE_H, 1)
fn fuse(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let t = wg.x + wg.y * stop.groups_x;
    if (t >= stop.n_tiles) {
        return;
    }
    let tile = stop_tiles[stop.tile_base + t];
    let col = (tile & 0xffffu) * TILE_W + lid.x;
    let row = (tile >> 16u) * TILE_H + lid.y;
    let dr = row - stop.row0; // wraps for rows below row0: caught by the test below
    if (dr >= stop.n_rows) {
        return;
    }
    let span = spans[stop.span_base + dr];
    if (col < span.x || col >= span.y) {
        return;
    }
    // Cell centre, in GlobalMap::cell_center's order.
    let c = vec2<f32>(
        params.origin_mm.x + (f32(col) + 0.5) * params.cell_mm,
        params.origin_mm.y + (f32(row) + 0.5) * params.cell_mm,
    );
    let l = to_robot_frame(c - stop.pos_mm, stop.cos_sin);
    let p = ism_output(stop.pre, position_features(l.x, l.y, params.radius_mm));
    let i = row * params.cols + col;
    map[i] = fuse_update(map[i], p);
}
