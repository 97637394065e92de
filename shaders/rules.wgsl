// Fusion rules J(p) and the per-cell update. CPU twin: src/fusion/rule.rs (j) and
// src/fusion/cpu_mapper.rs (FusionParams::update). Every argument but `s` and
// `p_raw` is a pipeline constant at each call, so the branches fold away and
// variants with the same input clamp share the clamped p (and its logit).

fn logit(p: f32) -> f32 {
    return log(p / (1.0 - p));
}

fn rule_j(rule: u32, k: f32, p: f32) -> f32 {
    if (rule == RULE_BAYES) {
        return logit(p);
    } else if (rule == RULE_PIM_TAN) {
        return tan(PI * (p - 0.5));
    } else if (rule == RULE_PIM_ODDS) {
        return p / (1.0 - p) - (1.0 - p) / p;
    } else {
        let l = logit(p);
        return sign(l) * pow(abs(l), k);
    }
}

// One cell's J-sum s updated by a network output p, for one variant: its rule, input
// clamp eps, J(p0) subtracted, belief clamp (on, [lo, hi]) and pim-power's k.
fn fuse_update(
    rule: u32,
    eps: f32,
    j_prior: f32,
    clamp_on: bool,
    lo: f32,
    hi: f32,
    k: f32,
    s: f32,
    p_raw: f32,
) -> f32 {
    let p = clamp(p_raw, eps, 1.0 - eps);
    var t = s + (rule_j(rule, k, p) - j_prior);
    if (clamp_on) {
        t = clamp(t, lo, hi);
    }
    return t;
}
