// Fusion rules J(p) and the per-cell update. CPU twin: src/fusion/rule.rs (j) and
// src/fusion/cpu_mapper.rs (FusionParams::update). `rule` and `clamp_on` are
// pipeline constants at every call, so the branches fold away.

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

// One cell's J-sum s updated by a network output p, for one variant.
fn fuse_update(rule: u32, clamp_on: bool, v: VariantParams, s: f32, p_raw: f32) -> f32 {
    let p = clamp(p_raw, v.eps, 1.0 - v.eps);
    var t = s + (rule_j(rule, v.k, p) - v.j_prior);
    if (clamp_on) {
        t = clamp(t, v.clamp_lo, v.clamp_hi);
    }
    return t;
}
