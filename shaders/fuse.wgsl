// Kernel: rotated fusion of many stops into the global map of J-sums.
// CPU twin: cpu_mapper::fuse_stops.
//
// One workgroup per tile of TILE_W × TILE_H cells, one invocation per cell. The CPU
// lists, per tile, the stops whose disc covers a cell of it, in log order, and for
// each stop and map row the span of columns inside its disc (the CPU's own disc
// test, so both paths select the same cells bit for bit). Each invocation reads its
// cell's J-sum once, applies the tile's stops in order in a register, writes it once.

@group(0) @binding(0) var<uniform> params: FuseParams;
@group(0) @binding(1) var<uniform> net: NetUniform;
@group(0) @binding(2) var<storage, read> stops: array<GpuStop>;
@group(0) @binding(3) var<storage, read> tiles: array<TileWork>;
@group(0) @binding(4) var<storage, read> tile_stops: array<u32>;
// Per stop and row: [first column, one past the last column] inside the disc.
@group(0) @binding(5) var<storage, read> spans: array<vec2<u32>>;
@group(0) @binding(6) var map: texture_storage_2d<r32float, read_write>;

@compute @workgroup_size(TILE_W, TILE_H, 1)
fn fuse(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let t = wg.x + wg.y * params.groups_x;
    if (t >= params.n_items) {
        return;
    }
    let work = tiles[t];
    let col = work.tile_x * TILE_W + lid.x;
    let row = work.tile_y * TILE_H + lid.y;
    let in_map = col < params.cols && row < params.rows;
    let texel = vec2<i32>(i32(col), i32(row));
    var s = 0.0;
    if (in_map) {
        s = textureLoad(map, texel).x;
    }
    // Cell centre, in GlobalMap::cell_center's order.
    let c = vec2<f32>(
        params.origin_mm.x + (f32(col) + 0.5) * params.cell_mm,
        params.origin_mm.y + (f32(row) + 0.5) * params.cell_mm,
    );
    for (var i = 0u; i < work.count; i++) {
        let si = tile_stops[work.start + i];
        let st = stops[si];
        let dr = row - st.row0; // wraps for rows below row0: caught by the test below
        if (dr >= st.n_rows) {
            continue;
        }
        let span = spans[st.span_base + dr];
        if (col < span.x || col >= span.y) {
            continue;
        }
        let l = to_robot_frame(c - st.pos_mm, st.cos_sin);
        let p = ism_eval_stop(si, position_features(l.x, l.y, params.radius_mm));
        s = fuse_update(s, p);
    }
    if (in_map) {
        textureStore(map, texel, vec4<f32>(s, 0.0, 0.0, 0.0));
    }
}
