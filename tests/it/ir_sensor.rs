//! The IR model against the paper's Table I and Table II, and its geometry.

use gridfuse::robot::calibration_rig::{ir_table, stats, wall_rig};
use gridfuse::robot::IrModel;
use gridfuse::world::{Shape, ShapeKind, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Row {
    sensor: usize,
    distance: f64,
    mean: f64,
    std: f64,
    min: f64,
    max: f64,
}

fn paper_table() -> Vec<Row> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/paper_table1.csv"
    ))
    .unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("sensor"))
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            Row {
                sensor: v[0] as usize,
                distance: v[1],
                mean: v[2],
                std: v[3],
                min: v[4],
                max: v[5],
            }
        })
        .collect()
}

#[test]
fn reproduces_table_one() {
    let model = IrModel::default();
    let rows = paper_table();
    assert_eq!(rows.len(), 26);
    for paper_sensor in [2usize, 7] {
        let idx = paper_sensor - 1;
        let mine: Vec<&Row> = rows.iter().filter(|r| r.sensor == paper_sensor).collect();
        let ds: Vec<f64> = mine.iter().map(|r| r.distance).collect();
        let sim = ir_table(&model, idx, 1.0, &ds, 100, 7);
        for (p, s) in mine.iter().zip(&sim) {
            let tol = (0.05 * p.mean).max(10.0);
            assert!(
                (s.mean - p.mean).abs() <= tol,
                "sensor {paper_sensor} at {} mm: mean {} vs paper {}",
                p.distance,
                s.mean,
                p.mean
            );
            if p.std >= 2.0 {
                assert!(
                    s.std >= p.std / 2.0 && s.std <= p.std * 2.0,
                    "sensor {paper_sensor} at {} mm: σ {} vs paper {}",
                    p.distance,
                    s.std,
                    p.std
                );
            }
            let spread_p = p.max - p.min;
            let spread_s = (s.max - s.min) as f64;
            if spread_p >= 1.0 {
                // Within a factor of 2, with one count of slack for the rows where the
                // span is a count or two (readings almost all 0 or 1023).
                assert!(
                    spread_s >= spread_p / 2.0 - 1.0 && spread_s <= spread_p * 2.0 + 1.0,
                    "sensor {paper_sensor} at {} mm: spread {} vs paper {}",
                    p.distance,
                    spread_s,
                    spread_p
                );
            }
            if p.distance <= 20.0 && paper_sensor == 2 {
                assert_eq!(s.mean, 1023.0, "saturated at {} mm", p.distance);
            }
        }
    }
}

#[test]
fn saturated_at_twenty_mm_and_closer_for_every_sensor() {
    let model = IrModel::default();
    for i in 0..8 {
        for s in ir_table(&model, i, 1.0, &[10.0, 15.0], 100, 3) {
            assert_eq!(s.min, 1023, "sensor {i} at {} mm", s.distance_mm);
        }
        // Sensor 7's row sits right at the edge at 20 mm (1012.4); all are near it or above.
        let s = ir_table(&model, i, 1.0, &[20.0], 100, 3)[0];
        assert!(s.mean > 980.0, "sensor {i} at 20 mm: {}", s.mean);
    }
}

#[test]
fn sensors_differ_between_the_two_rows() {
    let model = IrModel::default();
    let at35: Vec<f64> = (0..8)
        .map(|i| ir_table(&model, i, 1.0, &[35.0], 200, 5)[0].mean)
        .collect();
    for (i, m) in at35.iter().enumerate() {
        assert!(*m >= 245.6 - 10.0 && *m <= 425.2 + 10.0, "sensor {i}: {m}");
    }
    let distinct = at35
        .iter()
        .map(|m| m.round() as i64)
        .collect::<std::collections::BTreeSet<_>>();
    assert!(distinct.len() >= 6, "sensors should differ: {at35:?}");
}

/// Table II's independence check: the mean |Δ| of successive readings is within 20 % of
/// the mean |Δ| over all pairs.
#[test]
fn readings_independent_in_time() {
    let model = IrModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for d in [30.0, 40.0, 50.0] {
        let (world, pose) = wall_rig(4, d, 1.0, 0.0);
        let v: Vec<f64> = model
            .read_many(&world, pose, 500, &mut rng)
            .iter()
            .map(|r| r[4] as f64)
            .collect();
        let succ = v.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (v.len() - 1) as f64;
        let mut all = 0.0;
        let mut n = 0usize;
        for i in 0..v.len() {
            for j in i + 1..v.len() {
                all += (v[i] - v[j]).abs();
                n += 1;
            }
        }
        let all = all / n as f64;
        assert!(
            (succ - all).abs() <= 0.2 * all,
            "at {d} mm: successive {succ:.2} vs all pairs {all:.2}"
        );
    }
}

#[test]
fn turned_or_off_axis_walls_read_less() {
    let model = IrModel::default();
    for i in [1usize, 2, 4, 6] {
        for d in [30.0, 40.0] {
            let (w0, p0) = wall_rig(i, d, 1.0, 0.0);
            let straight = model.expected(&w0, p0, i);
            for turn_deg in [20.0f64, 40.0, -30.0] {
                let (w, p) = wall_rig(i, d, 1.0, turn_deg.to_radians());
                let turned = model.expected(&w, p, i);
                assert!(
                    turned < straight,
                    "sensor {i} {d} mm turned {turn_deg}°: {turned} vs {straight}"
                );
            }
        }
    }
    // Off the axis: the same perpendicular wall, but the robot turned so that the
    // sensor looks at it 25° off its axis.
    let (w, mut p) = wall_rig(2, 35.0, 1.0, 0.0);
    let straight = model.expected(&w, p, 2);
    p.theta += 25f64.to_radians();
    assert!(model.expected(&w, p, 2) < straight);
}

#[test]
fn concave_corner_reads_at_least_either_wall() {
    let model = IrModel::default();
    // Robot heading +x at (100, 100); front sensors face a corner made of a wall at
    // x = 160 (vertical) and a wall at y = 130 (horizontal).
    let vertical = Shape {
        kind: ShapeKind::wall([165.0, 0.0], [165.0, 300.0], 10.0),
        reflectivity: 1.0,
        label: "v".into(),
    };
    let horizontal = Shape {
        kind: ShapeKind::wall([0.0, 145.0], [300.0, 145.0], 10.0),
        reflectivity: 1.0,
        label: "h".into(),
    };
    let pose = gridfuse::robot::Pose::new(100.0, 100.0, 0.3);
    let only_v = World::from_shapes("v", [400.0, 400.0], pose, vec![vertical.clone()]);
    let only_h = World::from_shapes("h", [400.0, 400.0], pose, vec![horizontal.clone()]);
    let corner = World::from_shapes("c", [400.0, 400.0], pose, vec![vertical, horizontal]);
    for i in 0..8 {
        let c = model.expected(&corner, pose, i);
        let v = model.expected(&only_v, pose, i);
        let h = model.expected(&only_h, pose, i);
        assert!(
            c >= v.max(h) - 1e-9,
            "sensor {i}: corner {c} vs walls {v}, {h}"
        );
    }
    // And the corner matters somewhere: the front-left sensor sees both.
    assert!(model.expected(&corner, pose, 1) > model.expected(&only_v, pose, 1));
}

#[test]
fn polystyrene_reads_brighter_than_wood() {
    let model = IrModel::default();
    let poly = World::builtin_material("polystyrene").unwrap();
    let wood = ir_table(&model, 4, 1.0, &[40.0], 200, 9)[0].mean;
    let bright = ir_table(&model, 4, poly, &[40.0], 200, 9)[0].mean;
    // Table II: sensor 5 at 40 mm reads 706.5 on polystyrene vs about 290 on wood.
    assert!(bright > 2.0 * wood, "polystyrene {bright} vs wood {wood}");
    assert!(
        (wood - 290.0).abs() < 30.0 && (bright - 706.5).abs() < 70.0,
        "{wood} {bright}"
    );
}

#[test]
fn stats_are_population_statistics() {
    let s = stats(10.0, &[1, 2, 3, 4]);
    assert_eq!((s.min, s.max), (1, 4));
    assert!((s.mean - 2.5).abs() < 1e-12 && (s.std - 1.25f64.sqrt()).abs() < 1e-12);
}
