// Kernel: rotated fusion of stop k of every map group of a batch into the groups'
// maps of J-sums. CPU twin: cpu_mapper::fuse_stops_multi (for each group).
//
// One dispatch per stop index k (in log order, so the belief clamp sees the CPU's
// order and a group's overlapping discs never race); its work items are the bands
// of FUSE_BAND_ROWS rows that stop k's disc covers in each group, one workgroup
// each (different groups write different maps). A workgroup is FUSE_WG_COLS ×
// FUSE_WG_ROWS invocations: they share out the band's rows and step along each
// row's span FUSE_WG_COLS columns at a time. The CPU lists, per map row of a disc,
// the span of columns inside it, found with the CPU reference's own disc test, so
// both paths update the same cells bit for bit whatever the GPU compiler does with
// the arithmetic. The network is evaluated once per cell and updates every variant
// map of the group (fuse_variants, shaders/variants.wgsl).

@group(0) @binding(0) var<uniform> params: FuseParams;
@group(0) @binding(1) var<uniform> dispatch: GpuDispatch;
// Per work item: (slot, index of the band's first row in the slot's span table).
@group(0) @binding(2) var<storage, read> work: array<vec2<u32>>;
// One record per (group, stop) of this submit.
@group(0) @binding(3) var<storage, read> slots: array<GpuStop>;
// Per slot and row: [first column, one past the last column] inside the disc.
@group(0) @binding(4) var<storage, read> spans: array<vec2<u32>>;
// Every map of the batch, each row-major with row 0 = lowest y (GlobalMap::sum).
@group(0) @binding(5) var<storage, read_write> maps: array<f32>;

// Invocations along y (1 on CPU adapters, FUSE_BAND_ROWS on GPUs; set from Rust).
override FUSE_WG_ROWS: u32 = 1u;

@compute @workgroup_size(FUSE_WG_COLS, FUSE_WG_ROWS, 1)
fn fuse(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let w = wg.x + wg.y * dispatch.groups_x;
    if (w >= dispatch.n_work) {
        return;
    }
    let item = work[dispatch.work_base + w];
    let st = slots[item.x];
    let vars = variants;
    let dr_end = min(item.y + FUSE_BAND_ROWS, st.n_rows);
    for (var dr = item.y + lid.y; dr < dr_end; dr += FUSE_WG_ROWS) {
        let span = spans[st.span_base + dr];
        let row = st.row0 + dr;
        // Cell centres, in GlobalMap::cell_center's order.
        let cy = params.origin_mm.y + (f32(row) + 0.5) * params.cell_mm;
        let row_base = st.map_base + row * params.cols;
        for (var col = span.x + lid.x; col < span.y; col += FUSE_WG_COLS) {
            let c = vec2<f32>(params.origin_mm.x + (f32(col) + 0.5) * params.cell_mm, cy);
            let l = to_robot_frame(c - st.pos_mm, st.cos_sin);
            let p = ism_output(st.pre, position_features(l.x, l.y, params.radius_mm));
            fuse_variants(vars, row_base + col, p);
        }
    }
}
