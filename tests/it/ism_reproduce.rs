//! Retraining with the paper's setup, the default settings and seed reproduces the
//! shipped paper model (fixtures/ism_paper.json, `builtin:paper`) bit for bit — the same
//! file as `gridfuse train --targets <its mode> --out m.json` writes.

use gridfuse::ism::model_file::Model;
use gridfuse::ism::trainer::{train_model, Provenance, TrainConfig};
use gridfuse::ism::training_set::{
    self, SetConfig, TargetMode, TRAINING_POSITIONS_PATH, TRAINING_WORLD_PATH,
};
use indicatif::ProgressBar;

#[test]
fn retraining_the_paper_setup_reproduces_the_paper_model_bit_for_bit() {
    let shipped = Model::builtin("paper").unwrap();
    let mode: TargetMode = shipped
        .target_mode()
        .expect("trained.targets")
        .parse()
        .unwrap();
    let cfg = TrainConfig::default();
    assert_eq!(
        shipped.trained["seed"], cfg.seed,
        "the shipped model uses the default seed"
    );
    let set_cfg = SetConfig {
        seed: cfg.seed,
        mode,
        ..SetConfig::default()
    };
    let prov = Provenance {
        world: TRAINING_WORLD_PATH.into(),
        positions: TRAINING_POSITIONS_PATH.into(),
    };
    let (model, _) = train_model(
        &training_set::default_world(),
        &training_set::default_positions(),
        &prov,
        set_cfg,
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    let bits = |m: &Model| {
        let n = &m.network;
        let mut v: Vec<u32> = n.w1.iter().flatten().map(|w| w.to_bits()).collect();
        v.extend(n.b1.iter().chain(&n.w2).map(|w| w.to_bits()));
        v.push(n.b2.to_bits());
        v.push(m.prior.to_bits());
        v
    };
    assert_eq!(
        bits(&model),
        bits(&shipped),
        "weights and prior, bit for bit"
    );
    assert_eq!(model.trained, shipped.trained, "training record");
    assert_eq!(
        model.to_json().unwrap(),
        shipped.to_json().unwrap(),
        "the file text"
    );
}

#[test]
fn retraining_in_generated_worlds_reproduces_the_default_model_bit_for_bit() {
    use gridfuse::eval::generated_training::{train_in_generated_worlds, GeneratedTraining};
    let shipped = Model::default_model();
    assert_eq!(shipped.target_mode(), Some("truth"));
    let cfg = TrainConfig {
        min_samples: 20_000_000,
        max_samples: 20_000_000,
        ..TrainConfig::default()
    };
    let set_cfg = SetConfig {
        seed: cfg.seed,
        mode: TargetMode::Truth,
        ..SetConfig::default()
    };
    let (model, _) = train_in_generated_worlds(
        &GeneratedTraining::default(),
        set_cfg,
        &cfg,
        &gridfuse::progress::NoProgress,
    )
    .unwrap();
    assert_eq!(model.trained, shipped.trained, "training record");
    assert_eq!(
        model.to_json().unwrap(),
        shipped.to_json().unwrap(),
        "the file text (weights, prior and fusion reference bit for bit)"
    );
}
