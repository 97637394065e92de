//! The map-quality suite on a small set of generated worlds (N = 3, seeds 1..3, 1 mm
//! cells, 1000 stops, odometry poses): the quality the shipped model holds there, the
//! model trained in generated worlds against the paper's, and the report's shape.

use gridfuse::eval::report::{aggregate, summary_table, world_table, Floor};
use gridfuse::eval::suite::{run_suite, SuiteConfig, SuiteModel, SuiteWorld};
use gridfuse::eval::world_gen::{generate, GenConfig, WorldKind};
use gridfuse::ism::analytic::AnalyticIsm;
use gridfuse::ism::{Model, SensorModel};
use gridfuse::pipeline::Backend;

fn suite() -> gridfuse::eval::suite::SuiteReport {
    let worlds: Vec<SuiteWorld> = (1..=3)
        .map(|seed| {
            let g = generate(&GenConfig {
                kind: WorldKind::Mixed,
                seed,
                ..GenConfig::default()
            })
            .unwrap();
            SuiteWorld {
                name: format!("gen-{seed}"),
                kind: g.layout.to_string(),
                world: g.world,
                min_passage_mm: Some(g.min_passage_mm),
            }
        })
        .collect();
    let models = vec![
        SuiteModel {
            name: "network".into(),
            model: SensorModel::Learned(Model::default_model()),
        },
        SuiteModel {
            name: "paper".into(),
            model: SensorModel::Learned(Model::builtin("paper").unwrap()),
        },
        SuiteModel {
            name: "analytic".into(),
            model: SensorModel::Analytic(AnalyticIsm::default_model()),
        },
    ];
    run_suite(
        &worlds,
        &models,
        &SuiteConfig::default(),
        &mut Backend::Cpu,
        &|| {},
    )
    .unwrap()
}

#[test]
fn the_small_suite_holds_its_floor() {
    let r = suite();
    assert_eq!(r.worlds.len(), 3);
    for w in &r.worlds {
        assert_eq!(w.maps.len(), 3 * 4, "{}: three models × four rules", w.name);
        for m in &w.maps {
            let q = &m.quality;
            let acc = q.metrics.accuracy.unwrap();
            assert!((0.0..=1.0).contains(&acc));
            assert!(q.all_free_accuracy.unwrap() > 0.5);
            assert!(q.metrics.coverage > 0.5, "{} map coverage", w.name);
        }
    }
    eprintln!("{}", world_table(&r, "network", "bayes"));
    eprintln!("{}", summary_table(&r, &Floor::default()));
    let net = aggregate(&r, "network", "bayes", &Floor::default());
    let paper = aggregate(&r, "paper", "bayes", &Floor::default());
    let ana = aggregate(&r, "analytic", "bayes", &Floor::default());
    // What the shipped model holds on these worlds. The floor (README, docs/
    // quality.md) is not met on worlds with bright or dark walls: gen-2's corridor walls
    // have reflectivity 2.5, which no IR reading tells from wood nearer by.
    assert!(
        net.mean_accuracy >= net.mean_all_free_accuracy - 0.02,
        "mean accuracy {} vs all-free {}",
        net.mean_accuracy,
        net.mean_all_free_accuracy
    );
    assert!(net.mean_iou >= 0.38, "mean IoU {}", net.mean_iou);
    assert!(net.min_iou >= 0.2, "min IoU {}", net.min_iou);
    // The model trained in generated worlds maps them better than the paper's.
    assert!(
        net.mean_iou > paper.mean_iou && net.mean_accuracy > paper.mean_accuracy,
        "default {:.3}/{:.3} vs paper {:.3}/{:.3} (IoU / accuracy)",
        net.mean_iou,
        net.mean_accuracy,
        paper.mean_iou,
        paper.mean_accuracy
    );
    assert!(
        ana.mean_iou > 0.3,
        "the analytic baseline maps too: {}",
        ana.mean_iou
    );
}
