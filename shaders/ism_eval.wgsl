// Kernel: the network at world points of given stops, one invocation per point.
// CPU twin: cpu_mapper::to_robot_frame followed by Network::eval_cell.

@group(0) @binding(0) var<uniform> params: FuseParams;
@group(0) @binding(1) var<storage, read> stops: array<GpuStop>;
@group(0) @binding(2) var<storage, read> points: array<EvalPoint>;
@group(0) @binding(3) var<storage, read_write> out_p: array<f32>;

@compute @workgroup_size(EVAL_WORKGROUP, 1, 1)
fn ism_eval(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.groups_x * EVAL_WORKGROUP;
    if (i >= params.n_items) {
        return;
    }
    let pt = points[i];
    let st = stops[pt.stop];
    let l = to_robot_frame(pt.pos_mm - st.pos_mm, st.cos_sin);
    out_p[i] = ism_output(st.pre, position_features(l.x, l.y, params.radius_mm));
}
