//! Data shared between the CPU and the WGSL kernels: `#[repr(C)]` + `bytemuck::Pod`
//! structs whose WGSL twins live in `shaders/layout.wgsl`, the constants fed into the
//! shaders, the network's weights as pipeline-overridable constants, and the assembly
//! of each kernel's source.
//!
//! This module does not depend on wgpu: the layout test (`tests/it/gpu_shaders.rs`)
//! parses the assembled WGSL with naga and checks every struct's member offsets
//! and size against [`std::mem::offset_of!`] / [`std::mem::size_of`] here.
//!
//! Why the weights are override constants and the network function is generated
//! here, unrolled: on Mesa's llvmpipe (lavapipe) every uniform- or storage-buffer
//! read in a kernel is a per-lane gather, while an override becomes an immediate
//! operand. Measured on the paper's workload (1000 stops, 800 × 800 cells, 2 cores):
//! 1.17 CPU-s per map with the weights in a uniform buffer, 0.91 with them as
//! constants. One pipeline per network (and rule) is built and cached.

use bytemuck::{Pod, Zeroable};
use glam::Vec2;

use crate::constants::{ISM_HIDDEN, N_SENSORS};
use crate::fusion::rule::FusionRule;
use crate::ism::network::Network;

/// Invocations along a map row in a fusion workgroup: they step along the row's
/// span of disc cells `FUSE_WG_COLS` columns at a time (the lane width of a 256-bit
/// CPU; a multiple of it on GPUs, with [`fuse_wg_rows`] rows).
pub const FUSE_WG_COLS: u32 = 8;
/// Map rows per work item of the fusion kernel (a band of one stop's disc). On
/// lavapipe, CPU-s per 1000-stop map with one row of 8 invocations per workgroup:
/// bands of 4 rows 0.383, 8 rows 0.347, 16 rows 0.353 (the per-workgroup start-up
/// of llvmpipe against fewer, longer items); tiles of 8 × 8 cells, one workgroup
/// each as in the first kernel, took 0.578.
pub const FUSE_BAND_ROWS: u32 = 8;
/// Workgroup size of the network-evaluation kernel, invocations.
pub const EVAL_WORKGROUP: u32 = 64;
/// Hidden units padded to a multiple of 4 (vec4 groups in uniform buffers).
pub const HIDDEN_PAD: usize = ISM_HIDDEN.div_ceil(4) * 4;
/// Number of vec4 groups holding the hidden units.
pub const HIDDEN_VEC4: usize = HIDDEN_PAD / 4;
/// Most workgroups a dispatch may have along one dimension (WebGPU's default limit).
pub const MAX_WORKGROUPS_PER_DIM: u32 = 65_535;

/// Most maps one network evaluation updates in the fusion kernel (variants of one
/// map group: rules, priors, belief clamps on the same grid and stops). Groups with
/// more are split.
pub const MAX_VARIANTS: usize = 8;

/// Per-batch constants of the kernels (uniform buffer): the grid every map of the
/// batch shares, and the network kernel's item counts.
///
/// WGSL twin: `struct FuseParams` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FuseParams {
    /// World position of the lower-left corner of cell (0, 0), mm.
    pub origin_mm: Vec2,
    /// Cell edge, mm.
    pub cell_mm: f32,
    /// Local-map radius R, mm.
    pub radius_mm: f32,
    /// Map columns (along x).
    pub cols: u32,
    /// Map rows (along y).
    pub rows: u32,
    /// Workgroups along x of the current dispatch (network kernel: to flatten 2-D).
    pub groups_x: u32,
    /// Work items of the current dispatch (network kernel: points).
    pub n_items: u32,
    /// Cells of one map (`cols · rows`): the stride between a group's variant maps
    /// in the maps buffer.
    pub map_cells: u32,
    /// Padding to the WGSL struct's size; always 0.
    pub _pad: [u32; 3],
}

/// One stop of one map group as the kernels see it: an element of the slot array
/// of a submit in the fusion kernel (one slot per (group, stop)), of the stop array
/// in the network kernel.
///
/// WGSL twin: `struct GpuStop`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuStop {
    /// Robot position, mm (world frame).
    pub pos_mm: Vec2,
    /// (cos θ, sin θ) of the heading, computed on the CPU with `f32::sin_cos`
    /// ([`crate::fusion::MapStop::cos_sin`]).
    pub cos_sin: Vec2,
    /// Sensor half of the first layer, `Network::stop_pre`, zero-padded, in vec4s.
    pub pre: [[f32; 4]; HIDDEN_VEC4],
    /// First map row of this stop's span table.
    pub row0: u32,
    /// Rows in the span table (0: the disc misses the map).
    pub n_rows: u32,
    /// Index of row `row0`'s span in the span buffer.
    pub span_base: u32,
    /// Index in the maps buffer of cell (0, 0) of the group's first map; variant v's
    /// map starts [`FuseParams::map_cells`] · v further on.
    pub map_base: u32,
}

/// One dispatch of the fusion kernel (a uniform block bound at a dynamic offset):
/// which work items it runs.
///
/// WGSL twin: `struct GpuDispatch`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuDispatch {
    /// Index of the dispatch's first work item in the work buffer.
    pub work_base: u32,
    /// Work items (= workgroups) of the dispatch.
    pub n_work: u32,
    /// Workgroups along x (the rest go along y).
    pub groups_x: u32,
    /// Padding to the WGSL struct's size; always 0.
    pub _pad: u32,
}

impl GpuStop {
    /// The `pre` values as a flat array (hidden unit j at index j).
    pub fn pre_flat(&self) -> [f32; HIDDEN_PAD] {
        bytemuck::cast(self.pre)
    }
}

/// One point of the network-evaluation kernel: a stop and a world position.
///
/// WGSL twin: `struct EvalPoint`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct EvalPoint {
    /// World position, mm.
    pub pos_mm: Vec2,
    /// Index of the stop in the stop buffer.
    pub stop: u32,
    /// Padding to the WGSL struct's size; always 0.
    pub _pad: u32,
}

/// One search of the correlative-matching kernel: where its field, points, rotations
/// and scores sit in the batch's buffers, and its candidate grid.
///
/// WGSL twin: `struct MatchSearch` in `shaders/correlative_match.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuMatchSearch {
    /// Lower-left corner of field cell (0, 0), mm.
    pub origin_mm: [f32; 2],
    /// Rotation pivot, mm.
    pub pivot_mm: [f32; 2],
    /// Field cell edge, mm.
    pub cell_mm: f32,
    /// Field columns.
    pub cols: u32,
    /// Field rows.
    pub rows: u32,
    /// First cell of the field in the fields buffer.
    pub field_offset: u32,
    /// First point in the weights buffer.
    pub weight_offset: u32,
    /// Points.
    pub n_points: u32,
    /// First entry in the cells buffer (rotation-major, `n_points` per rotation).
    pub cell_offset: u32,
    /// Rotations.
    pub n_rot: u32,
    /// Shifts span −half_cells..=half_cells.
    pub half_cells: u32,
    /// 2·half_cells + 1.
    pub side: u32,
    /// First score in the scores buffer.
    pub out_offset: u32,
    /// Padding; always 0.
    pub _pad: u32,
}

/// Workgroup size of the correlative-matching kernel (`MATCH_WORKGROUP` in its file).
pub const MATCH_WORKGROUP: u32 = 64;

/// The kernels in `shaders/`, one WGSL file each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// `shaders/fusion.wgsl`, entry point `ism_eval`: the network at given world
    /// points of given stops. CPU twin: [`crate::fusion::cpu_mapper::to_robot_frame`]
    /// + [`Network::eval_cell`].
    IsmEval,
    /// `shaders/fusion.wgsl`, entry point `fuse`: the rotated fusion of stop k of every
    /// map group of a batch into its maps. CPU twin:
    /// [`crate::fusion::cpu_mapper::fuse_stops_multi`].
    Fuse,
    /// `shaders/correlative_match.wgsl`: candidate rigid motions of a window's points
    /// scored against a match field (pose refinement). CPU twin:
    /// [`crate::refine::correlative::score_grid`].
    CorrelativeMatch,
}

impl Kernel {
    /// Every kernel.
    pub const ALL: [Kernel; 3] = [Kernel::IsmEval, Kernel::Fuse, Kernel::CorrelativeMatch];

    /// Entry-point name.
    pub fn entry_point(self) -> &'static str {
        match self {
            Kernel::IsmEval => "ism_eval",
            Kernel::Fuse => "fuse",
            Kernel::CorrelativeMatch => "correlative_match",
        }
    }

    /// The kernel's WGSL file name (under `shaders/`): a complete module, compiled
    /// as it stands.
    pub fn file_name(self) -> &'static str {
        match self {
            Kernel::IsmEval | Kernel::Fuse => "fusion.wgsl",
            Kernel::CorrelativeMatch => "correlative_match.wgsl",
        }
    }

    /// The kernel's WGSL source: its file, as it is in `shaders/`.
    pub fn source(self) -> &'static str {
        match self {
            Kernel::IsmEval | Kernel::Fuse => include_str!("../../shaders/fusion.wgsl"),
            Kernel::CorrelativeMatch => include_str!("../../shaders/correlative_match.wgsl"),
        }
    }
}

/// Names of the pipeline-overridable constants (WGSL `override`) other than the
/// network's weights ([`network_overrides`]).
pub mod overrides {
    /// `u32`: variants (maps) per group in this fusion pipeline, 1..=MAX_VARIANTS.
    pub const N_VARIANTS: &str = "N_VARIANTS";

    /// `f32`: variant `v`'s pim-power exponent k (1 for the other rules).
    pub fn k(v: usize) -> String {
        format!("K_{v}")
    }

    /// `bool`: whether variant `v` clamps its J-sum after each update.
    pub fn clamp(v: usize) -> String {
        format!("CLAMP_{v}")
    }

    /// `bool`: every variant of the pipeline's groups has the same input clamp ε.
    pub const SAME_EPS: &str = "SAME_EPS";

    /// `u32`: variant `v`'s fusion rule id ([`crate::fusion::FusionRule::id`]).
    pub fn rule(v: usize) -> String {
        format!("RULE_{v}")
    }

    /// `u32`: invocations along y of a fusion workgroup; they share out the rows
    /// of a band ([`super::fuse_wg_rows`]).
    pub const FUSE_WG_ROWS: &str = "FUSE_WG_ROWS";
}

/// Invocations along y of a fusion workgroup on an adapter of this type: on a GPU
/// one per row of a band ([`FUSE_BAND_ROWS`], 64 invocations); on a CPU adapter
/// (lavapipe) one row of [`FUSE_WG_COLS`] invocations (one SIMD vector) that loops
/// over the band's rows, so the stop record, gathered lane by lane there, is read
/// once per item (0.347 CPU-s per map against 0.396 with 8 rows of invocations).
pub fn fuse_wg_rows(cpu_adapter: bool) -> u32 {
    if cpu_adapter {
        1
    } else {
        FUSE_BAND_ROWS
    }
}

/// One variant's per-request parameters, as the fusion kernel reads them (a uniform
/// array: one pipeline serves every rule, clamp and prior).
///
/// WGSL twin: `struct GpuVariant` in `shaders/variants.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuVariant {
    /// Fusion rule id ([`FusionRule::id`]).
    pub rule: u32,
    /// 1 when the J-sum is clamped after each update.
    pub clamp_on: u32,
    /// Input clamp ε.
    pub eps: f32,
    /// J(p0), subtracted from each update.
    pub j_prior: f32,
    /// Belief clamp, lower J-sum bound.
    pub clamp_lo: f32,
    /// Belief clamp, upper J-sum bound.
    pub clamp_hi: f32,
    /// pim-power's exponent k (1 for the other rules).
    pub k: f32,
    /// Padding; always 0.
    pub _pad: f32,
}

/// The variants of one batch's map groups (uniform).
///
/// WGSL twin: `struct GpuVariants` in `shaders/variants.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuVariants {
    /// Variants in use, 1..=[`MAX_VARIANTS`].
    pub n: u32,
    /// Padding; always 0.
    pub _pad0: u32,
    /// Padding; always 0.
    pub _pad1: u32,
    /// Padding; always 0.
    pub _pad2: u32,
    /// The variants (the first `n`).
    pub v: [GpuVariant; MAX_VARIANTS],
}

/// Override name of w1[j][k] (k ≥ 8: the position inputs only).
fn w1_name(j: usize, k: usize) -> String {
    format!("ISM_W1_{j}_{k}")
}

/// Override name of w2[j].
fn w2_name(j: usize) -> String {
    format!("ISM_W2_{j}")
}

const B2_NAME: &str = "ISM_B2";

/// The per-cell weights of `net` as (override name, value) pairs: `w1[j][8..12]`,
/// `w2[j]` and `b2`, the `override`s of `shaders/fusion.wgsl`'s `ism_output`. (The
/// sensor half of w1 and b1 go into each stop's `pre`.)
pub fn network_overrides(net: &Network) -> Vec<(String, f64)> {
    let mut v = Vec::with_capacity(ISM_HIDDEN * 5 + 1);
    for j in 0..ISM_HIDDEN {
        for k in N_SENSORS..N_SENSORS + 4 {
            v.push((w1_name(j, k), f64::from(net.w1[j][k])));
        }
        v.push((w2_name(j), f64::from(net.w2[j])));
    }
    v.push((B2_NAME.to_string(), f64::from(net.b2)));
    v
}

/// The constants the WGSL files state and Rust owns, as (WGSL name, value): the
/// tests check each file's `const` lines against them.
pub fn shared_constants() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = vec![
        ("ISM_HIDDEN".into(), format!("{ISM_HIDDEN}u")),
        ("HIDDEN_PAD".into(), format!("{HIDDEN_PAD}u")),
        ("HIDDEN_VEC4".into(), format!("{HIDDEN_VEC4}u")),
        ("FUSE_WG_COLS".into(), format!("{FUSE_WG_COLS}u")),
        ("FUSE_BAND_ROWS".into(), format!("{FUSE_BAND_ROWS}u")),
        ("EVAL_WORKGROUP".into(), format!("{EVAL_WORKGROUP}u")),
        ("MAX_VARIANTS".into(), format!("{MAX_VARIANTS}u")),
        ("PI".into(), format!("{:?}", std::f32::consts::PI)),
    ];
    for r in FusionRule::all(2.0) {
        v.push((
            format!("RULE_{}", r.name().to_uppercase().replace('-', "_")),
            format!("{}u", r.id()),
        ));
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::ISM_INPUTS;

    #[test]
    fn network_overrides_name_every_per_cell_weight_once() {
        let mut net = Network {
            w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
            b1: [0.0; ISM_HIDDEN],
            w2: [0.0; ISM_HIDDEN],
            b2: 0.25,
            reading_max: 1023.0,
        };
        for j in 0..ISM_HIDDEN {
            for k in 0..ISM_INPUTS {
                net.w1[j][k] = (j * 100 + k) as f32;
            }
            net.w2[j] = j as f32 + 0.5;
        }
        let o = network_overrides(&net);
        assert_eq!(o.len(), ISM_HIDDEN * 5 + 1);
        let get = |n: &str| o.iter().find(|(k, _)| k == n).map(|(_, v)| *v);
        assert_eq!(get("ISM_W1_3_10"), Some(310.0));
        assert_eq!(get("ISM_W2_9"), Some(9.5));
        assert_eq!(get("ISM_B2"), Some(0.25));
        let wgsl = Kernel::Fuse.source();
        for (name, _) in &o {
            assert_eq!(
                wgsl.matches(&format!("override {name}: f32;")).count(),
                1,
                "{name}"
            );
        }
    }

    #[test]
    fn the_shaders_state_rusts_constants() {
        for k in Kernel::ALL {
            let src = k.source();
            for (name, value) in shared_constants() {
                let decl = src
                    .lines()
                    .find(|l| l.starts_with(&format!("const {name}: ")));
                // The matching kernel states only what it uses.
                if k == Kernel::CorrelativeMatch && decl.is_none() {
                    continue;
                }
                let decl = decl.unwrap_or_else(|| panic!("{}: no const {name}", k.file_name()));
                assert!(
                    decl.trim_end_matches(';').ends_with(&format!("= {value}")),
                    "{}: `{decl}`, Rust has {value}",
                    k.file_name()
                );
            }
        }
    }

    #[test]
    fn pre_flat_is_hidden_unit_order() {
        let mut s = GpuStop::zeroed();
        s.pre[2][1] = 9.0;
        assert_eq!(s.pre_flat()[9], 9.0);
    }
}
