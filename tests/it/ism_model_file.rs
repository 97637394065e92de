//! The model file (docs/FORMATS.md, inverse sensor model): the shipped default, exact save/load, and clear errors for
//! wrong shapes, NaN weights, unknown formats, bad radius or prior.

use std::path::Path;

use gridfuse::constants::{ISM_HIDDEN, ISM_INPUTS, ISM_RADIUS_MM};
use gridfuse::ism::model_file::{Model, DEFAULT_MODEL_PATH, FORMAT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

fn fixture_text() -> String {
    std::fs::read_to_string(DEFAULT_MODEL_PATH).unwrap()
}

#[test]
fn the_shipped_model_is_valid_and_says_how_it_was_trained() {
    let m = Model::default_model();
    assert_eq!(
        m,
        Model::load(Path::new(DEFAULT_MODEL_PATH)).unwrap(),
        "embedded = file"
    );
    m.validate().unwrap();
    assert_eq!(m.radius_mm, ISM_RADIUS_MM);
    assert!(m.prior > 0.0 && m.prior < 0.2, "prior {}", m.prior);
    let t = &m.trained;
    for key in [
        "seed",
        "targets",
        "patterns",
        "mse",
        "set_mse",
        "samples_trained",
    ] {
        assert!(t.get(key).is_some(), "trained.{key} missing");
    }
    assert!(matches!(
        m.target_mode(),
        Some("truth" | "visible" | "sensed")
    ));
    // Trained in generated worlds, its fusion reference calibrated on others.
    assert!(t["worlds"].as_str().unwrap().starts_with("generated: 80"));
    let r = m.fusion_reference.expect("a calibrated fusion reference");
    assert!(r > m.prior && r < 0.5, "p_ref {r}");
    assert_eq!(
        t["calibration"]["fusion_reference"].as_f64().unwrap() as f32,
        r
    );
    // The paper-setup model: one world, 78 positions × 72 headings, no reference.
    let paper = Model::builtin("paper").unwrap();
    paper.validate().unwrap();
    assert_eq!(paper.trained["patterns"], 78 * 72);
    assert_eq!(paper.trained["world"], "fixtures/worlds/training.toml");
    assert_eq!(paper.fusion_reference, None);
    assert_eq!(paper.reference(), paper.prior);
    // The recorded prior is the targets' occupied share.
    let share = t["occupied_share"].as_f64().unwrap();
    assert_eq!(share as f32, m.prior);
    let v: Value = serde_json::from_str(&fixture_text()).unwrap();
    assert_eq!(v["format"], FORMAT);
    assert_eq!(v["hidden"], ISM_HIDDEN);
}

#[test]
fn save_then_load_is_exact_and_the_fixture_is_in_canonical_form() {
    let m = Model::default_model();
    assert_eq!(
        m.to_json().unwrap(),
        fixture_text(),
        "fixture is what save writes"
    );
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.json");
    m.save(&p).unwrap();
    let back = Model::load(&p).unwrap();
    assert_eq!(back, m);
    // No temporary file left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

#[test]
fn any_f32_weight_survives_save_and_load() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut m = Model::default_model();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("r.json");
    for _ in 0..200 {
        for row in m.network.w1.iter_mut() {
            for w in row.iter_mut() {
                // Random finite bit patterns within the weight limit (±1e4): every
                // exponent up to 2^13, subnormals included.
                *w = loop {
                    let v = f32::from_bits(rng.gen::<u32>());
                    if v.is_finite() && f64::from(v.abs()) <= gridfuse::limits::MAX_WEIGHT {
                        break v;
                    }
                };
            }
        }
        m.save(&p).unwrap();
        let back = Model::load(&p).unwrap();
        for j in 0..ISM_HIDDEN {
            for k in 0..ISM_INPUTS {
                assert_eq!(
                    back.network.w1[j][k].to_bits(),
                    m.network.w1[j][k].to_bits()
                );
            }
        }
    }
}

/// The fixture with one edit applied to its JSON value.
fn edited(edit: impl FnOnce(&mut Value)) -> String {
    let mut v: Value = serde_json::from_str(&fixture_text()).unwrap();
    edit(&mut v);
    serde_json::to_string_pretty(&v).unwrap()
}

fn err_of(text: &str) -> String {
    Model::parse(text, Path::new("models/bad.json"))
        .unwrap_err()
        .to_string()
}

fn assert_err(text: &str, field: &str, words: &str) {
    let m = err_of(text);
    assert!(m.starts_with("models/bad.json:"), "names the file: {m}");
    assert!(
        m.contains(&format!(": {field}: ")),
        "names the field {field}: {m}"
    );
    assert!(m.contains(words), "says {words:?}: {m}");
}

#[test]
fn wrong_shapes_are_clear_errors() {
    assert_err(
        &edited(|v| {
            v["w1"].as_array_mut().unwrap().pop();
        }),
        "w1",
        "expected 10 rows",
    );
    assert_err(
        &edited(|v| {
            v["w1"][3].as_array_mut().unwrap().push(0.5.into());
        }),
        "w1[3]",
        "expected 12 weights",
    );
    assert_err(
        &edited(|v| {
            v["b1"].as_array_mut().unwrap().pop();
        }),
        "b1",
        "expected 10 biases",
    );
    assert_err(
        &edited(|v| v["w2"] = 1.0.into()),
        "w2",
        "expected an array of 10",
    );
    assert_err(
        &edited(|v| v["b2"] = Value::Array(vec![])),
        "b2",
        "expected a finite number",
    );
    assert_err(
        &edited(|v| v["w1"][2][5] = "0.1".into()),
        "w1[2][5]",
        "expected a finite number",
    );
    assert_err(
        &edited(|v| v["hidden"] = 8.into()),
        "hidden",
        "8 hidden units",
    );
    assert_err(
        &edited(|v| {
            v.as_object_mut().unwrap().remove("b1");
        }),
        "b1",
        "missing field",
    );
}

#[test]
fn nan_weights_are_clear_errors() {
    // serde_json (and many writers) write NaN as null.
    assert_err(
        &edited(|v| v["w1"][4][7] = Value::Null),
        "w1[4][7]",
        "NaN or infinite",
    );
    // Python's json writes the bare token NaN, which is not JSON.
    let t = fixture_text();
    let b2_line = t
        .lines()
        .find(|l| l.trim_start().starts_with("\"b2\""))
        .unwrap();
    let bad = t.replacen(b2_line, "  \"b2\": NaN,", 1);
    let line = t.lines().position(|l| l == b2_line).unwrap() + 1;
    let m = err_of(&bad);
    assert!(
        m.starts_with(&format!("models/bad.json:{line}: b2: ")),
        "{m}"
    );
    assert!(m.contains("non-finite"), "{m}");
    let bad = t.replacen(b2_line, "  \"b2\": -Infinity,", 1);
    assert!(err_of(&bad).contains("non-finite"));
    // A number too large for f32.
    assert_err(
        &edited(|v| v["b2"] = 1e39.into()),
        "b2",
        "does not fit a finite f32",
    );
    // And a NaN network cannot be saved.
    let mut m = Model::default_model();
    m.network.w2[3] = f32::NAN;
    let dir = tempfile::tempdir().unwrap();
    let e = m
        .save(&dir.path().join("nan.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("w2[3]"), "{e}");
    assert!(!dir.path().join("nan.json").exists());
}

#[test]
fn unknown_format_bad_radius_and_prior_are_clear_errors() {
    assert_err(
        &edited(|v| v["format"] = "gridfuse-ism/2".into()),
        "format",
        "unknown format \"gridfuse-ism/2\"",
    );
    assert_err(
        &edited(|v| v["format"] = 1.into()),
        "format",
        "expected the string",
    );
    assert_err(
        &edited(|v| v["radius_mm"] = 0.0.into()),
        "radius_mm",
        "must be positive",
    );
    assert_err(
        &edited(|v| v["radius_mm"] = (-85.0).into()),
        "radius_mm",
        "must be positive",
    );
    assert_err(
        &edited(|v| v["prior"] = 0.0.into()),
        "prior",
        "strictly between 0 and 1",
    );
    assert_err(
        &edited(|v| v["prior"] = 1.5.into()),
        "prior",
        "strictly between 0 and 1",
    );
    assert_err(
        &edited(|v| v["fusion_reference"] = 1.0.into()),
        "fusion_reference",
        "strictly between 0 and 1",
    );
    assert_err(
        &edited(|v| v["fusion_reference"] = "high".into()),
        "fusion_reference",
        "",
    );
    assert_err(
        &edited(|v| v["trained"] = "yesterday".into()),
        "trained",
        "expected an object",
    );
    assert_err("[1, 2]", "(top level)", "expected a JSON object");
    let m = err_of("{\"format\": ");
    assert!(m.contains("invalid JSON"), "{m}");
}

#[test]
fn error_lines_point_at_the_key() {
    let t = edited(|v| v["radius_mm"] = 0.0.into());
    let line = t.lines().position(|l| l.contains("\"radius_mm\"")).unwrap() + 1;
    assert!(err_of(&t).starts_with(&format!("models/bad.json:{line}: radius_mm:")));
}

#[test]
fn extra_keys_are_ignored_and_trained_is_optional() {
    let t = edited(|v| {
        v["comment"] = "from another tool".into();
        v.as_object_mut().unwrap().remove("trained");
    });
    let m = Model::parse(&t, Path::new("x.json")).unwrap();
    assert_eq!(m.network, Model::default_model().network);
    assert!(m.trained.as_object().unwrap().is_empty());
}

#[test]
fn a_missing_file_names_it() {
    let e = Model::load(Path::new("no/such/model.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no/such/model.json"), "{e}");
}
