//! Data shared between the CPU and the WGSL kernels: `#[repr(C)]` + `bytemuck::Pod`
//! structs whose WGSL twins live in `shaders/layout.wgsl`, the constants fed into the
//! shaders, and the assembly of each kernel's source.
//!
//! This module does not depend on wgpu: the layout test (`tests/gpu_shaders.rs`)
//! parses the assembled WGSL with naga and checks every struct's member offsets
//! and size against [`std::mem::offset_of!`] / [`std::mem::size_of`] here.

use bytemuck::{Pod, Zeroable};

use crate::constants::{ISM_HIDDEN, ISM_INPUTS, N_SENSORS};
use crate::fusion::rule::FusionRule;
use crate::ism::network::Network;

/// Tile (= workgroup) width of the fusion kernel, cells.
pub const TILE_W: u32 = 16;
/// Tile (= workgroup) height of the fusion kernel, cells.
pub const TILE_H: u32 = 16;
/// Workgroup size of the network-evaluation kernel, invocations.
pub const EVAL_WORKGROUP: u32 = 64;
/// Hidden units padded to a multiple of 4 (vec4 groups in uniform buffers).
pub const HIDDEN_PAD: usize = ISM_HIDDEN.div_ceil(4) * 4;
/// Number of vec4 groups holding the hidden units.
pub const HIDDEN_VEC4: usize = HIDDEN_PAD / 4;
/// Most workgroups a dispatch may have along one dimension (WebGPU's default limit).
pub const MAX_WORKGROUPS_PER_DIM: u32 = 65_535;

/// Per-dispatch constants of the fusion and evaluation kernels (uniform buffer).
///
/// WGSL twin: `struct FuseParams` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FuseParams {
    /// World position of the lower-left corner of cell (0, 0), mm.
    pub origin_mm: [f32; 2],
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// Local-map radius R, mm.
    pub radius_mm: f32,
    /// Map columns (along x).
    pub cols: u32,
    /// Map rows (along y).
    pub rows: u32,
    /// Workgroups along x in the current dispatch (to flatten a 2-D dispatch).
    pub groups_x: u32,
    /// Number of work items (tiles or points) in the current dispatch.
    pub n_items: u32,
    /// Input clamp ε: outputs are clamped to [ε, 1 − ε].
    pub eps: f32,
    /// J(p0) subtracted from each update (0 for the plain rule).
    pub j_prior: f32,
    /// Belief clamp, lower J-sum bound (used only by pipelines built with the clamp).
    pub clamp_lo: f32,
    /// Belief clamp, upper J-sum bound.
    pub clamp_hi: f32,
    /// pim-power's exponent k (1 for the other rules; unused there).
    pub k: f32,
    pub _pad: [f32; 3],
}

/// The position half of the network's first layer and its second layer (uniform buffer).
///
/// WGSL twin: `struct NetUniform`. The sensor half (inputs f0..f7) and b1 are folded
/// into each stop's `pre` ([`GpuStop::pre`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct NetUniform {
    /// `w_pos[j] = w1[j][8..12]`: weights of (f8, f9, f10, f11) for hidden unit j.
    pub w_pos: [[f32; 4]; ISM_HIDDEN],
    /// Output weights w2, zero-padded to vec4 groups.
    pub w2: [[f32; 4]; HIDDEN_VEC4],
    /// Output bias b2 in `.x`; the rest is padding.
    pub b2: [f32; 4],
}

impl NetUniform {
    /// Packs a network's per-cell weights.
    pub fn from_network(net: &Network) -> Self {
        let mut u = NetUniform::zeroed();
        for j in 0..ISM_HIDDEN {
            u.w_pos[j].copy_from_slice(&net.w1[j][N_SENSORS..ISM_INPUTS]);
            u.w2[j / 4][j % 4] = net.w2[j];
        }
        u.b2[0] = net.b2;
        u
    }
}

/// One stop as the kernels see it (storage buffer, one per stop).
///
/// WGSL twin: `struct GpuStop`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuStop {
    /// Robot position, mm (world frame).
    pub pos_mm: [f32; 2],
    /// (cos θ, sin θ) of the heading, computed on the CPU with `f32::sin_cos`.
    pub cos_sin: [f32; 2],
    /// Sensor half of the first layer, `Network::stop_pre`, zero-padded.
    pub pre: [f32; HIDDEN_PAD],
    /// First map row of this stop's span table.
    pub row0: u32,
    /// Rows in the span table (0: the disc misses the map).
    pub n_rows: u32,
    /// Index of row `row0`'s span in the span buffer.
    pub span_base: u32,
    pub _pad: u32,
}

/// A tile of the fusion kernel's work list: which stops (in log order) touch it.
///
/// WGSL twin: `struct TileWork`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct TileWork {
    /// Tile column (cells `tile_x·TILE_W ..`).
    pub tile_x: u32,
    /// Tile row (cells `tile_y·TILE_H ..`).
    pub tile_y: u32,
    /// First entry of this tile's stop list in the tile-stop buffer.
    pub start: u32,
    /// Entries in this tile's stop list.
    pub count: u32,
}

/// One point of the network-evaluation kernel: a stop and a world position.
///
/// WGSL twin: `struct EvalPoint`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct EvalPoint {
    /// World position, mm.
    pub pos_mm: [f32; 2],
    /// Index of the stop in the stop buffer.
    pub stop: u32,
    pub _pad: u32,
}

/// The kernels in `shaders/`, one WGSL file each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// `shaders/ism_eval.wgsl`: the network at given world points of given stops.
    /// CPU twin: [`crate::fusion::cpu_mapper::to_robot_frame`] + [`Network::eval_cell`].
    IsmEval,
    /// `shaders/fuse.wgsl`: the rotated fusion of many stops into the global map.
    /// CPU twin: [`crate::fusion::cpu_mapper::fuse_stops`].
    Fuse,
}

impl Kernel {
    /// Every kernel.
    pub const ALL: [Kernel; 2] = [Kernel::IsmEval, Kernel::Fuse];

    /// Entry-point name.
    pub fn entry_point(self) -> &'static str {
        match self {
            Kernel::IsmEval => "ism_eval",
            Kernel::Fuse => "fuse",
        }
    }

    /// The kernel's own WGSL file name (under `shaders/`).
    pub fn file_name(self) -> &'static str {
        match self {
            Kernel::IsmEval => "ism_eval.wgsl",
            Kernel::Fuse => "fuse.wgsl",
        }
    }

    fn body(self) -> &'static str {
        match self {
            Kernel::IsmEval => include_str!("../../shaders/ism_eval.wgsl"),
            Kernel::Fuse => include_str!("../../shaders/fuse.wgsl"),
        }
    }
}

/// Shared WGSL files, in the order they are concatenated before each kernel.
pub const SHARED_SOURCES: [(&str, &str); 3] = [
    ("layout.wgsl", include_str!("../../shaders/layout.wgsl")),
    ("ism.wgsl", include_str!("../../shaders/ism.wgsl")),
    ("rules.wgsl", include_str!("../../shaders/rules.wgsl")),
];

/// Names of the pipeline-overridable constants (WGSL `override`), set per pipeline.
pub mod overrides {
    /// `u32`: the fusion rule's id ([`crate::fusion::FusionRule::id`]).
    pub const RULE: &str = "RULE";
    /// `bool`: apply the belief clamp after each update.
    pub const BELIEF_CLAMP: &str = "BELIEF_CLAMP";
}

/// The generated WGSL prelude: every constant the shaders share with Rust.
pub fn prelude() -> String {
    let rules = FusionRule::all(2.0)
        .iter()
        .map(|r| {
            format!(
                "const RULE_{}: u32 = {}u;\n",
                r.name().to_uppercase().replace('-', "_"),
                r.id()
            )
        })
        .collect::<String>();
    format!(
        "// Generated by src/gpu/layout.rs: constants shared with Rust.\n\
         const ISM_HIDDEN: u32 = {ISM_HIDDEN}u;\n\
         const HIDDEN_PAD: u32 = {HIDDEN_PAD}u;\n\
         const HIDDEN_VEC4: u32 = {HIDDEN_VEC4}u;\n\
         const TILE_W: u32 = {TILE_W}u;\n\
         const TILE_H: u32 = {TILE_H}u;\n\
         const EVAL_WORKGROUP: u32 = {EVAL_WORKGROUP}u;\n\
         const PI: f32 = {pi:?};\n\
         {rules}",
        pi = std::f32::consts::PI,
    )
}

/// The pieces of one kernel's source, in order, as (file name, text): the generated
/// prelude (named `src/gpu/layout.rs`), the shared files, then the kernel's own file.
pub fn kernel_parts(kernel: Kernel) -> Vec<(String, String)> {
    let mut parts = vec![("src/gpu/layout.rs (prelude)".to_string(), prelude())];
    for (name, src) in SHARED_SOURCES {
        parts.push((format!("shaders/{name}"), src.to_string()));
    }
    parts.push((
        format!("shaders/{}", kernel.file_name()),
        kernel.body().to_string(),
    ));
    parts
}

/// The full WGSL source of one kernel: the [`kernel_parts`] joined by newlines.
pub fn kernel_source(kernel: Kernel) -> String {
    let mut s = String::new();
    for (_, text) in kernel_parts(kernel) {
        s.push_str(&text);
        if !text.ends_with('\n') {
            s.push('\n');
        }
    }
    s
}

/// Maps a 1-based line of [`kernel_source`] back to (file name, 1-based line in it).
pub fn locate_line(kernel: Kernel, line: usize) -> (String, usize) {
    let mut first = 1;
    let parts = kernel_parts(kernel);
    let last = parts.len() - 1;
    for (i, (name, text)) in parts.into_iter().enumerate() {
        let n = text.lines().count().max(1);
        if line < first + n || i == last {
            return (name, line + 1 - first);
        }
        first += n;
    }
    unreachable!("kernel_parts is never empty")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn net_uniform_packs_position_weights_and_output_layer() {
        let mut net = Network {
            w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
            b1: [0.0; ISM_HIDDEN],
            w2: [0.0; ISM_HIDDEN],
            b2: 0.25,
        };
        for j in 0..ISM_HIDDEN {
            for k in 0..ISM_INPUTS {
                net.w1[j][k] = (j * 100 + k) as f32;
            }
            net.w2[j] = j as f32 + 0.5;
        }
        let u = NetUniform::from_network(&net);
        assert_eq!(u.w_pos[3], [308.0, 309.0, 310.0, 311.0]);
        assert_eq!(u.w2[2], [8.5, 9.5, 0.0, 0.0]);
        assert_eq!(u.b2, [0.25, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn prelude_names_every_rule_id() {
        let p = prelude();
        assert!(p.contains("const RULE_BAYES: u32 = 0u;"));
        assert!(p.contains("const RULE_PIM_POWER: u32 = 3u;"));
        assert!(p.contains("const PI: f32 = 3.1415927;"));
    }

    #[test]
    fn source_lines_map_back_to_their_files() {
        let src = kernel_source(Kernel::Fuse);
        let (i, _) = src
            .lines()
            .enumerate()
            .find(|(_, l)| l.starts_with("fn fuse_update"))
            .expect("fuse_update in the source");
        let (file, line) = locate_line(Kernel::Fuse, i + 1);
        assert_eq!(file, "shaders/rules.wgsl");
        let own = include_str!("../../shaders/rules.wgsl")
            .lines()
            .nth(line - 1);
        assert_eq!(own, Some(src.lines().nth(i).unwrap_or_default()));
    }
}
