//! The paper's product: a 1000-stop map of four_boxes with the shipped model.

use crate::common;

use std::path::Path;

use gridfuse::fusion::{FusionRule, PriorMode};
use gridfuse::ism::{Model, SensorModel};
use gridfuse::pipeline::map_job::{select_stops, MapResult};
use gridfuse::pipeline::{Backend, MapJob, MapOptions, PoseSource, RepeatPolicy, SaturationPolicy};

fn maps(poses: PoseSource, variants: Vec<(FusionRule, PriorMode)>) -> Vec<MapResult> {
    let (world, log) = common::default_four_boxes_run();
    let model = SensorModel::Learned(Model::default_model());
    let options = MapOptions {
        variants,
        eps: 0.001,
        clamp_belief: None,
        saturation: SaturationPolicy::Skip,
        poses,
        repeats: RepeatPolicy::default(),
        cell_mm: 1.0,
        cols: 800,
        rows: 800,
        origin_mm: [0.0, 0.0],
    };
    let sel = select_stops(&log, &options.stop_policy(), Path::new("sim")).unwrap();
    assert!(
        sel.stops.len() > 900,
        "only {} stops fused",
        sel.stops.len()
    );
    let job = MapJob {
        model: &model,
        options,
        world: Some(&world),
    };
    job.run(&sel.stops, &mut Backend::Cpu).unwrap()
}

#[test]
fn bayes_with_true_poses_meets_the_quality_bar() {
    let r = maps(
        PoseSource::Truth,
        vec![
            (FusionRule::Bayes, PriorMode::Model),
            (FusionRule::Bayes, PriorMode::None),
        ],
    );
    let m = r[0].metrics.as_ref().unwrap();
    eprintln!("bayes/model prior: {m:?}");
    assert!(m.accuracy.unwrap() >= 0.90, "accuracy {:?}", m.accuracy);
    assert!(m.roc_auc.unwrap() >= 0.93, "AUC {:?}", m.roc_auc);
    assert!(m.iou_occupied.unwrap() >= 0.25, "IoU {:?}", m.iou_occupied);
    assert!(m.coverage > 0.8, "coverage {}", m.coverage);
    // The paper's plain prior erodes obstacles (docs/quality.md): worse IoU.
    let plain = r[1].metrics.as_ref().unwrap();
    eprintln!("bayes/plain prior: {plain:?}");
    assert!(plain.iou_occupied.unwrap_or(0.0) < m.iou_occupied.unwrap());
}

#[test]
fn odometry_poses_give_a_usable_map() {
    let r = maps(
        PoseSource::Odometry,
        vec![(FusionRule::Bayes, PriorMode::Model)],
    );
    let m = r[0].metrics.as_ref().unwrap();
    eprintln!("bayes/odometry: {m:?}");
    assert!(
        m.accuracy.unwrap() >= 0.85 && m.roc_auc.unwrap() >= 0.85,
        "{m:?}"
    );
}
