// The maps of a map group and their per-request parameters: one network output
// updates every variant map (CPU twin: cpu_mapper::fuse_stops_multi, and
// FusionParams for each record). The input clamp, prior, belief clamp and k are
// data (a uniform record per variant), so requests that vary them share one
// pipeline; the rule of each variant (with pim-power's k), whether it clamps, and
// their number are pipeline constants (N_VARIANTS, RULE_v, K_v, CLAMP_v), so a
// pipeline is compiled once per (network, rules, clamps on)
// and each map evaluates its own J only: with the rule read from the uniform too,
// llvmpipe evaluated every rule's J for every map (measured: 2.4× slower for one
// map, 10× for the five of --fusion all). SAME_EPS (all variants share one input
// clamp, as --fusion all's do) lets them share the clamped p and its logit: without
// it the five maps of --fusion all ran 13 % slower than with every value constant.

// One variant's parameters (Rust twin: gpu::layout::GpuVariant).
struct GpuVariant {
    // Fusion rule id (FusionRule::id).
    rule: u32,
    // 1 when the J-sum is clamped to [clamp_lo, clamp_hi] after each update (the
    // kernel takes it from CLAMP_v).
    clamp_on: u32,
    // Input clamp ε.
    eps: f32,
    // J(p0), subtracted from each update.
    j_prior: f32,
    clamp_lo: f32,
    clamp_hi: f32,
    // pim-power's exponent (1 for the other rules); the kernel takes it from K_v.
    k: f32,
    _pad: f32,
}

// The variants of the groups of one batch (Rust twin: gpu::layout::GpuVariants).
struct GpuVariants {
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    v: array<GpuVariant, MAX_VARIANTS>,
}

@group(0) @binding(6) var<uniform> variants: GpuVariants;

override N_VARIANTS: u32 = 1u;
override SAME_EPS: bool = false;
override RULE_0: u32 = 0u;
override RULE_1: u32 = 0u;
override RULE_2: u32 = 0u;
override RULE_3: u32 = 0u;
override RULE_4: u32 = 0u;
override RULE_5: u32 = 0u;
override RULE_6: u32 = 0u;
override RULE_7: u32 = 0u;
// pim-power's exponent per variant (part of its rule: pow with a constant 2 is a
// square; with k read from the uniform --fusion all ran 11 % slower).
override K_0: f32 = 1.0;
override K_1: f32 = 1.0;
override K_2: f32 = 1.0;
override K_3: f32 = 1.0;
override K_4: f32 = 1.0;
override K_5: f32 = 1.0;
override K_6: f32 = 1.0;
override K_7: f32 = 1.0;
// Whether variant v clamps its J-sum (the bounds are data): a clamp that is off
// costs nothing then.
override CLAMP_0: bool = false;
override CLAMP_1: bool = false;
override CLAMP_2: bool = false;
override CLAMP_3: bool = false;
override CLAMP_4: bool = false;
override CLAMP_5: bool = false;
override CLAMP_6: bool = false;
override CLAMP_7: bool = false;

// J of the clamped output pc, its logit l given (rules.wgsl's rule_j, the same
// operations).
fn rule_j_of(rule: u32, k: f32, pc: f32, l: f32) -> f32 {
    if (rule == RULE_BAYES) {
        return l;
    } else if (rule == RULE_PIM_TAN) {
        return tan(PI * (pc - 0.5));
    } else if (rule == RULE_PIM_ODDS) {
        return pc / (1.0 - pc) - (1.0 - pc) / pc;
    } else {
        return sign(l) * pow(abs(l), k);
    }
}

// The clamped output and its logit for variant v (its own ε).
fn clamped(vars: GpuVariants, v: u32, p: f32) -> vec2<f32> {
    let eps = vars.v[v].eps;
    let pc = clamp(p, eps, 1.0 - eps);
    return vec2<f32>(pc, logit(pc));
}

// Updates cell `i` of variant v's map (rule `rule`) with the clamped output and
// its logit `pl` (fuse_update's operations).
fn fuse_variant(vars: GpuVariants, v: u32, rule: u32, k: f32, clamp_on: bool, i: u32, pl: vec2<f32>) {
    let x = vars.v[v];
    let j = i + v * params.map_cells;
    var t = maps[j] + (rule_j_of(rule, k, pl.x, pl.y) - x.j_prior);
    if (clamp_on) {
        t = clamp(t, x.clamp_lo, x.clamp_hi);
    }
    maps[j] = t;
}

// Updates cell `i` of a group's first map and the same cell of each further map.
// `vars` is the kernel's copy of `variants`, read once per invocation (on llvmpipe
// every buffer read is a per-lane gather; read per cell they cost 10 % of
// --fusion all).
fn fuse_variants(vars: GpuVariants, i: u32, p: f32) {
    let pl0 = clamped(vars, 0u, p);
    fuse_variant(vars, 0u, RULE_0, K_0, CLAMP_0, i, pl0);
    if (N_VARIANTS > 1u) {
        fuse_variant(vars, 1u, RULE_1, K_1, CLAMP_1, i, select(clamped(vars, 1u, p), pl0, SAME_EPS));
    }
    if (N_VARIANTS > 2u) {
        fuse_variant(vars, 2u, RULE_2, K_2, CLAMP_2, i, select(clamped(vars, 2u, p), pl0, SAME_EPS));
    }
    if (N_VARIANTS > 3u) {
        fuse_variant(vars, 3u, RULE_3, K_3, CLAMP_3, i, select(clamped(vars, 3u, p), pl0, SAME_EPS));
    }
    if (N_VARIANTS > 4u) {
        fuse_variant(vars, 4u, RULE_4, K_4, CLAMP_4, i, select(clamped(vars, 4u, p), pl0, SAME_EPS));
    }
    if (N_VARIANTS > 5u) {
        fuse_variant(vars, 5u, RULE_5, K_5, CLAMP_5, i, select(clamped(vars, 5u, p), pl0, SAME_EPS));
    }
    if (N_VARIANTS > 6u) {
        fuse_variant(vars, 6u, RULE_6, K_6, CLAMP_6, i, select(clamped(vars, 6u, p), pl0, SAME_EPS));
    }
    if (N_VARIANTS > 7u) {
        fuse_variant(vars, 7u, RULE_7, K_7, CLAMP_7, i, select(clamped(vars, 7u, p), pl0, SAME_EPS));
    }
}
