// Kernel: correlative scan matching — every candidate rigid motion of a window's points
// scored against a match field, one invocation per candidate, a batch of searches at a
// time (workgroup z = search, y = rotation). A complete file: nothing is prepended.
// CPU twin: src/refine/correlative.rs (`score_grid`), same sums in the same order.
//
// Candidate c of a search is (k, iy, ix), c = (k·side + iy)·side + ix: the points turned
// about the pivot by rotation k and shifted by (ix − n, iy − n) whole field cells. Each
// point adds a·occ + b·free of the cell it lands in; nothing outside the field. The
// turned points' cells depend on k alone, so the CPU finds them once per rotation with
// the twin's own `rotated_cell` (as the twin does) and the kernel only shifts and sums:
// on Mesa's llvmpipe this ran 42 M look-ups/s against 30 M for turning the points in
// the kernel (shared memory, barriers) and 20 M for turning them per candidate.

struct GpuMatchSearch {
    // Lower-left corner of field cell (0, 0), mm.
    origin_mm: vec2<f32>,
    // Rotation pivot, mm.
    pivot_mm: vec2<f32>,
    // Field cell edge, mm.
    cell_mm: f32,
    // Field columns and rows.
    cols: u32,
    rows: u32,
    // First cell of this search's field in `fields`.
    field_offset: u32,
    // First point in `weights`, and points.
    weight_offset: u32,
    n_points: u32,
    // First entry in `cells` (rotation-major, n_points per rotation), and rotations.
    cell_offset: u32,
    n_rot: u32,
    // Shifts span −half_cells..=half_cells; side = 2·half_cells + 1.
    half_cells: u32,
    side: u32,
    // First score of this search in `scores`.
    out_offset: u32,
    _pad: u32,
}

@group(0) @binding(0) var<storage, read> searches: array<GpuMatchSearch>;
// (occ, free) per cell, every search's field one after another.
@group(0) @binding(1) var<storage, read> fields: array<vec2<f32>>;
// (a, b) per point.
@group(0) @binding(2) var<storage, read> weights: array<vec2<f32>>;
// Per rotation and point: the point's field cell (column, row) before any shift.
@group(0) @binding(3) var<storage, read> cells: array<vec2<i32>>;
@group(0) @binding(4) var<storage, read_write> scores: array<f32>;

const MATCH_WORKGROUP: u32 = 64u;

// Workgroup (x, k, search): 64 shifts (iy, ix) of rotation k. Every lane adds the
// points at its own shift; the points' cells under rotation k (`cells`) were found
// once, on the CPU, by the twin's own `rotated_cell`.
@compute @workgroup_size(64, 1, 1)
fn correlative_match(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let s = searches[wid.z];
    let k = wid.y;
    let plane = s.side * s.side;
    let c = gid.x;
    if (c >= plane || k >= s.n_rot) {
        return;
    }
    let iy = i32(c / s.side) - i32(s.half_cells);
    let ix = i32(c % s.side) - i32(s.half_cells);
    let first = s.cell_offset + k * s.n_points;
    var total = 0.0;
    for (var p = 0u; p < s.n_points; p = p + 1u) {
        let cell = cells[first + p] + vec2<i32>(ix, iy);
        if (cell.x >= 0 && cell.y >= 0 && cell.x < i32(s.cols) && cell.y < i32(s.rows)) {
            let f = fields[s.field_offset + u32(cell.y) * s.cols + u32(cell.x)];
            let ab = weights[s.weight_offset + p];
            total = total + (ab.x * f.x + ab.y * f.y);
        }
    }
    scores[s.out_offset + k * plane + c] = total;
}
