//! The repeat rule: a stop that barely moved and reads the same as one already fused is
//! not new independent evidence (`--repeats skip`, the default); `--repeats fuse` keeps
//! the paper's behaviour.

use std::path::Path;

use gridfuse::fusion::cpu_mapper::fuse_stops;
use gridfuse::fusion::{FusionParams, FusionRule, GlobalMap, PriorMode};
use gridfuse::ism::Model;
use gridfuse::pipeline::stop_selection::select_stops;
use gridfuse::pipeline::{PoseSource, RepeatPolicy, SaturationPolicy, StopPolicy};
use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::{IrModel, Pose};
use gridfuse::runlog::RunLog;
use gridfuse::world::World;

fn policy(repeats: RepeatPolicy) -> StopPolicy {
    StopPolicy {
        poses: PoseSource::Odometry,
        saturation: SaturationPolicy::Skip,
        repeats,
    }
}

/// A run whose robot is stuck: the first stop, then 200 copies of the same place with
/// fresh sensor noise, then one stop elsewhere.
fn stuck_log() -> RunLog {
    let world = World::builtin("four_boxes").unwrap();
    let (mut log, _) = simulate(
        &world,
        &IrModel::default(),
        &SimConfig {
            stops: 2,
            ..SimConfig::default()
        },
    );
    let ir = IrModel::default();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7);
    let first = log.stops[0].clone();
    let last = log.stops[1].clone();
    log.stops.truncate(1);
    let pose = first.odom_pose;
    for k in 0..200 {
        let mut s = first.clone();
        s.stop = k + 1;
        // The robot jitters by a millimetre and a degree: still the same view.
        let p = Pose::new(
            pose.x + (k % 3) as f64 * 0.5,
            pose.y,
            pose.theta + (k % 2) as f64 * 0.01,
        );
        s.odom_pose = p;
        s.true_pose = Some(p);
        let (r, a) = ir.read_stop(&world, p, &mut rng);
        s.readings = r;
        s.sensors = a;
        log.stops.push(s);
    }
    let mut l = last;
    l.stop = 201;
    log.stops.push(l);
    log
}

#[test]
fn a_stuck_robot_is_fused_once() {
    let log = stuck_log();
    let skip = select_stops(&log, &policy(RepeatPolicy::default()), Path::new("t")).unwrap();
    let fuse = select_stops(&log, &policy(RepeatPolicy::Fuse), Path::new("t")).unwrap();
    assert_eq!(fuse.stops.len() + fuse.skipped_saturated, 202);
    assert_eq!(fuse.skipped_repeats, 0);
    assert!(
        skip.stops.len() <= 3 + skip.skipped_saturated,
        "fused {} of 202 with the repeat rule",
        skip.stops.len()
    );
    assert_eq!(
        skip.stops.len() + skip.skipped_repeats + skip.skipped_saturated,
        202
    );
    // The stop elsewhere is always fused.
    assert_eq!(skip.stops.last(), fuse.stops.last());

    // The map: repeats drive the stuck view's cells to certainty; one view does not.
    let model = Model::default_model();
    let params = FusionParams::new(
        FusionRule::Bayes,
        PriorMode::Model,
        model.reference(),
        1e-3,
        None,
        model.radius_mm,
    );
    let map_of = |stops: &[gridfuse::fusion::MapStop]| {
        let mut m = GlobalMap::new(200, 200, 4.0, [0.0, 0.0]);
        fuse_stops(&mut m, &model.network, &params, stops);
        m.sum.iter().map(|s| s.abs()).fold(0.0f32, f32::max)
    };
    let (once, many) = (map_of(&skip.stops), map_of(&fuse.stops));
    assert!(
        many > 20.0 * once,
        "200 repeats: max |S| {many}; once: {once}"
    );
}

#[test]
fn stops_that_moved_turned_or_read_otherwise_are_fused() {
    let world = World::builtin("four_boxes").unwrap();
    let (log, _) = simulate(
        &world,
        &IrModel::default(),
        &SimConfig {
            stops: 300,
            ..SimConfig::default()
        },
    );
    let skip = select_stops(&log, &policy(RepeatPolicy::default()), Path::new("t")).unwrap();
    // A run that explores (four_boxes) has few repeats.
    assert!(
        skip.skipped_repeats * 20 < log.stops.len(),
        "{} of {} skipped as repeats",
        skip.skipped_repeats,
        log.stops.len()
    );
    // Every skipped stop really repeats a fused one within the rule's limits.
    let rule = gridfuse::pipeline::RepeatRule::default();
    let fused = skip.stops.clone();
    let all = select_stops(&log, &policy(RepeatPolicy::Fuse), Path::new("t")).unwrap();
    for s in &all.stops {
        if !fused.contains(s) {
            assert!(fused.iter().any(|f| rule.repeats(f, s)), "{s:?}");
        }
    }
}
