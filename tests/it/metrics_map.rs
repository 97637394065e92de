//! Map metrics (docs/quality.md) through the public API: JSON form, AUC against a brute-force
//! pair count, and the evaluation region of a walled arena.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use gridfuse::fusion::metrics::{
    evaluation_region, map_metrics, region_metrics, roc_auc, MapMetrics,
};

/// A 60 × 40 arena of 1 mm cells: 2-cell outer wall, a solid 28 × 24 box inside,
/// and a sealed 6 × 6 closet whose inside is free but unreachable.
fn arena() -> (Vec<u8>, usize, usize) {
    let (cols, rows) = (60, 40);
    let mut t = vec![0u8; cols * rows];
    for row in 0..rows {
        for col in 0..cols {
            let wall = col < 2 || row < 2 || col >= cols - 2 || row >= rows - 2;
            let boxed = (24..52).contains(&col) && (6..30).contains(&row);
            let closet_wall = (6..14).contains(&col) && (26..34).contains(&row);
            let closet_in = (7..13).contains(&col) && (27..33).contains(&row);
            if wall || boxed || (closet_wall && !closet_in) {
                t[row * cols + col] = 1;
            }
        }
    }
    (t, cols, rows)
}

#[test]
fn region_excludes_box_interior_closet_and_outer_wall_back() {
    let (t, c, r) = arena();
    let region = evaluation_region(&t, c, r, (20, 5), 1.0).unwrap();
    let at = |col: usize, row: usize| region[row * c + col];
    assert!(at(20, 5), "start");
    assert!(
        at(1, 20) && at(0, 20),
        "outer wall within 2 mm of free space"
    );
    assert!(
        at(24, 18) && at(33, 18),
        "box cells up to 10 mm from its face (free col 23)"
    );
    assert!(
        !at(34, 18),
        "11 mm from the left face, 12+ from the others: out"
    );
    assert!(!at(38, 18), "box centre: out");
    assert!(!at(10, 30), "sealed closet inside: out");
    assert!(at(6, 30), "closet's outer wall face: in");
}

#[test]
fn metrics_json_round_trip_and_nulls() {
    let (t, c, r) = arena();
    let probs: Vec<f32> = t.iter().map(|&g| if g != 0 { 0.8 } else { 0.1 }).collect();
    let observed = vec![true; c * r];
    let m = map_metrics(&probs, &t, c, r, (20, 5), 1.0, &observed).unwrap();
    assert_eq!(m.accuracy, Some(1.0));
    let json = serde_json::to_string(&m).unwrap();
    for key in [
        "accuracy",
        "brier",
        "roc_auc",
        "iou_occupied",
        "martin_moravec",
        "baron_correlation",
        "coverage",
    ] {
        assert!(json.contains(&format!("\"{key}\":")), "{key} in {json}");
    }
    let back: MapMetrics = serde_json::from_str(&json).unwrap();
    // serde_json's default float parsing may differ in the last bit.
    let close = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => (a - b).abs() <= 1e-12 * a.abs().max(1.0),
        (a, b) => a == b,
    };
    assert!(close(back.baron_correlation, m.baron_correlation) && close(back.brier, m.brier));
    assert!(close(Some(back.martin_moravec), Some(m.martin_moravec)));
    assert_eq!(
        (back.accuracy, back.roc_auc, back.iou_occupied),
        (m.accuracy, m.roc_auc, m.iou_occupied)
    );
    assert_eq!(
        (back.region_cells, back.observed_cells),
        (m.region_cells, m.observed_cells)
    );

    // Only free cells observed: AUC undefined → null.
    let free_only: Vec<bool> = t.iter().map(|&g| g == 0).collect();
    let m = map_metrics(&probs, &t, c, r, (20, 5), 1.0, &free_only).unwrap();
    assert_eq!(m.roc_auc, None);
    assert!(serde_json::to_string(&m)
        .unwrap()
        .contains("\"roc_auc\":null"));
}

#[test]
fn auc_equals_the_share_of_correctly_ordered_pairs() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20 {
        let n = rng.gen_range(2..200);
        // Coarse values so that ties are common.
        let cells: Vec<(f64, bool)> = (0..n)
            .map(|_| (f64::from(rng.gen_range(0..10u8)) / 10.0, rng.gen_bool(0.3)))
            .collect();
        let pos: Vec<f64> = cells.iter().filter(|c| c.1).map(|c| c.0).collect();
        let neg: Vec<f64> = cells.iter().filter(|c| !c.1).map(|c| c.0).collect();
        let got = roc_auc(&cells);
        if pos.is_empty() || neg.is_empty() {
            assert_eq!(got, None);
            continue;
        }
        let mut wins = 0.0;
        for &a in &pos {
            for &b in &neg {
                wins += if a > b {
                    1.0
                } else if a == b {
                    0.5
                } else {
                    0.0
                };
            }
        }
        let brute = wins / (pos.len() * neg.len()) as f64;
        assert!((got.unwrap() - brute).abs() < 1e-12, "{got:?} vs {brute}");
    }
}

#[test]
fn unobserved_region_cells_lower_coverage_not_accuracy() {
    let (t, c, r) = arena();
    let region = evaluation_region(&t, c, r, (20, 5), 1.0).unwrap();
    let probs: Vec<f32> = t.iter().map(|&g| if g != 0 { 0.9 } else { 0.05 }).collect();
    // Observe the left half only; the right half stays at p = ½ in a real map.
    let observed: Vec<bool> = (0..c * r).map(|i| i % c < c / 2).collect();
    let mut probs_half = probs.clone();
    for i in 0..c * r {
        if !observed[i] {
            probs_half[i] = 0.5;
        }
    }
    let m = region_metrics(&probs_half, &t, &region, &observed);
    assert_eq!(m.accuracy, Some(1.0));
    assert!(m.coverage > 0.3 && m.coverage < 0.7, "{}", m.coverage);
}
