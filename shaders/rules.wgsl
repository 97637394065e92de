// Fusion rules J(p) and the per-cell update. CPU twin: src/fusion/rule.rs (j) and
// src/fusion/cpu_mapper.rs (FusionParams::update).

// Which rule this pipeline fuses with: one of the RULE_* constants of the prelude.
override RULE: u32 = 0u;
// Whether this pipeline clamps the stored J-sum after each update.
override BELIEF_CLAMP: bool = false;

fn logit(p: f32) -> f32 {
    return log(p / (1.0 - p));
}

fn rule_j(p: f32) -> f32 {
    if (RULE == RULE_BAYES) {
        return logit(p);
    } else if (RULE == RULE_PIM_TAN) {
        return tan(PI * (p - 0.5));
    } else if (RULE == RULE_PIM_ODDS) {
        return p / (1.0 - p) - (1.0 - p) / p;
    } else {
        let l = logit(p);
        return sign(l) * pow(abs(l), params.k);
    }
}

// One cell's J-sum s updated by a network output p.
fn fuse_update(s: f32, p_raw: f32) -> f32 {
    let p = clamp(p_raw, params.eps, 1.0 - params.eps);
    var t = s + (rule_j(p) - params.j_prior);
    if (BELIEF_CLAMP) {
        t = clamp(t, params.clamp_lo, params.clamp_hi);
    }
    return t;
}
