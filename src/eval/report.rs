//! The suite's tables: per world for one (model, rule), and the means over worlds for
//! every (model, rule), as Markdown; and the quality floor the default mapping is held to.

use serde::Serialize;

use crate::eval::suite::{MapEntry, SuiteReport};

/// The quality floor (what `gridfuse eval` checks for the default mapping).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Floor {
    /// Every world's accuracy at least the all-free map's plus this.
    pub accuracy_margin: f64,
    /// Mean IoU of the occupied class at least this.
    pub mean_iou: f64,
    /// No world's IoU below this.
    pub min_iou: f64,
    /// Every qualifying obstacle's recall at least this.
    pub min_recall: f64,
}

impl Default for Floor {
    fn default() -> Self {
        Floor {
            accuracy_margin: 0.02,
            mean_iou: 0.55,
            min_iou: 0.40,
            min_recall: 0.5,
        }
    }
}

/// Means and extremes of one (model, rule) over the suite's worlds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    /// Sensor model.
    pub model: String,
    /// Rule.
    pub rule: String,
    /// Worlds scored.
    pub worlds: usize,
    /// Mean accuracy.
    pub mean_accuracy: f64,
    /// Mean all-free accuracy.
    pub mean_all_free_accuracy: f64,
    /// Smallest accuracy − all-free accuracy over worlds.
    pub min_accuracy_margin: f64,
    /// Mean IoU of the occupied class (a world without one counts 0).
    pub mean_iou: f64,
    /// Smallest IoU.
    pub min_iou: f64,
    /// Mean ROC AUC.
    pub mean_auc: f64,
    /// Mean Brier score.
    pub mean_brier: f64,
    /// Mean map coverage (observed share of the evaluation region).
    pub mean_coverage: f64,
    /// Qualifying obstacles (over all worlds).
    pub qualifying_obstacles: usize,
    /// Of those, with recall below the floor's.
    pub obstacles_below_recall: usize,
    /// Worlds whose accuracy margin is below the floor's.
    pub worlds_below_margin: usize,
    /// Worlds whose IoU is below the floor's minimum.
    pub worlds_below_min_iou: usize,
    /// Does it meet the floor?
    pub meets_floor: bool,
}

fn entries<'a>(r: &'a SuiteReport, model: &'a str, rule: &'a str) -> Vec<&'a MapEntry> {
    r.worlds
        .iter()
        .filter_map(|w| w.maps.iter().find(|m| m.model == model && m.rule == rule))
        .collect()
}

/// The (model, rule) pairs of a report, in the order the first world has them.
pub fn variants(r: &SuiteReport) -> Vec<(String, String)> {
    r.worlds.first().map_or(Vec::new(), |w| {
        w.maps
            .iter()
            .map(|m| (m.model.clone(), m.rule.clone()))
            .collect()
    })
}

/// The aggregate of one (model, rule) against `floor`.
pub fn aggregate(r: &SuiteReport, model: &str, rule: &str, floor: &Floor) -> Aggregate {
    let e = entries(r, model, rule);
    let n = e.len().max(1) as f64;
    let mean = |f: &dyn Fn(&MapEntry) -> f64| e.iter().map(|m| f(m)).sum::<f64>() / n;
    let margin = |m: &MapEntry| {
        m.quality.metrics.accuracy.unwrap_or(0.0) - m.quality.all_free_accuracy.unwrap_or(1.0)
    };
    let iou = |m: &MapEntry| m.quality.metrics.iou_occupied.unwrap_or(0.0);
    let qualifying: Vec<f64> = e
        .iter()
        .flat_map(|m| m.quality.obstacles.iter())
        .filter(|o| o.qualifies)
        .filter_map(|o| o.recall)
        .collect();
    let min_margin = e.iter().map(|m| margin(m)).fold(f64::INFINITY, f64::min);
    let min_iou = e.iter().map(|m| iou(m)).fold(f64::INFINITY, f64::min);
    let mean_iou = mean(&iou);
    let obstacles_below_recall = qualifying.iter().filter(|&&v| v < floor.min_recall).count();
    let worlds_below_margin = e
        .iter()
        .filter(|m| margin(m) < floor.accuracy_margin)
        .count();
    let worlds_below_min_iou = e.iter().filter(|m| iou(m) < floor.min_iou).count();
    Aggregate {
        model: model.to_string(),
        rule: rule.to_string(),
        worlds: e.len(),
        mean_accuracy: mean(&|m| m.quality.metrics.accuracy.unwrap_or(0.0)),
        mean_all_free_accuracy: mean(&|m| m.quality.all_free_accuracy.unwrap_or(0.0)),
        min_accuracy_margin: min_margin,
        mean_iou,
        min_iou,
        mean_auc: mean(&|m| m.quality.metrics.roc_auc.unwrap_or(0.5)),
        mean_brier: mean(&|m| m.quality.metrics.brier.unwrap_or(1.0)),
        mean_coverage: mean(&|m| m.quality.metrics.coverage),
        qualifying_obstacles: qualifying.len(),
        obstacles_below_recall,
        worlds_below_margin,
        worlds_below_min_iou,
        meets_floor: !e.is_empty()
            && worlds_below_margin == 0
            && worlds_below_min_iou == 0
            && mean_iou >= floor.mean_iou
            && obstacles_below_recall == 0,
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.3}"))
}

/// Markdown: one row per world for (model, rule), then a mean row.
pub fn world_table(r: &SuiteReport, model: &str, rule: &str) -> String {
    let mut s = String::from(
        "| world | kind | obstacles | passage mm | fused/stops | accuracy | all-free | margin | IoU occ | AUC | Brier | map coverage | min recall |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for w in &r.worlds {
        let Some(m) = w.maps.iter().find(|m| m.model == model && m.rule == rule) else {
            continue;
        };
        let q = &m.quality;
        let margin = q
            .metrics
            .accuracy
            .zip(q.all_free_accuracy)
            .map(|(a, b)| a - b);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {:.3} | {} |\n",
            w.name,
            w.kind,
            w.obstacles,
            w.min_passage_mm.map_or("-".into(), |v| format!("{v:.0}")),
            w.run.stops_fused,
            w.run.stops,
            opt(q.metrics.accuracy),
            opt(q.all_free_accuracy),
            margin.map_or("-".into(), |v| format!("{v:+.3}")),
            opt(q.metrics.iou_occupied),
            opt(q.metrics.roc_auc),
            opt(q.metrics.brier),
            q.metrics.coverage,
            opt(q.min_qualifying_recall()),
        ));
    }
    let a = aggregate(r, model, rule, &Floor::default());
    s.push_str(&format!(
        "| **mean** | | | | | {:.3} | {:.3} | min {:+.3} | {:.3} (min {:.3}) | {:.3} | {:.3} | {:.3} | {} of {} below 0.5 |\n",
        a.mean_accuracy,
        a.mean_all_free_accuracy,
        a.min_accuracy_margin,
        a.mean_iou,
        a.min_iou,
        a.mean_auc,
        a.mean_brier,
        a.mean_coverage,
        a.obstacles_below_recall,
        a.qualifying_obstacles,
    ));
    s
}

/// Markdown: one row per (model, rule) with the means over worlds.
pub fn summary_table(r: &SuiteReport, floor: &Floor) -> String {
    let mut s = String::from(
        "| model | rule | accuracy | all-free | min margin | IoU occ | min IoU | AUC | Brier | obstacles below recall | meets floor |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (model, rule) in variants(r) {
        let a = aggregate(r, &model, &rule, floor);
        s.push_str(&format!(
            "| {} | {} | {:.3} | {:.3} | {:+.3} | {:.3} | {:.3} | {:.3} | {:.3} | {}/{} | {} |\n",
            a.model,
            a.rule,
            a.mean_accuracy,
            a.mean_all_free_accuracy,
            a.min_accuracy_margin,
            a.mean_iou,
            a.min_iou,
            a.mean_auc,
            a.mean_brier,
            a.obstacles_below_recall,
            a.qualifying_obstacles,
            if a.meets_floor { "yes" } else { "no" },
        ));
    }
    s
}

/// Markdown: one row per world with the default mapping's IoU and the path error under
/// each pose source of `reports` (the same worlds and runs, fused at different poses),
/// and the means; the last columns compare each source's IoU with the true poses'.
pub fn poses_table(reports: &[SuiteReport], model: &str, rule: &str) -> String {
    let Some(first) = reports.first() else {
        return String::new();
    };
    let mut head = String::from("| world | seed |");
    let mut rule_line = String::from("|---|---|");
    for r in reports {
        head.push_str(&format!(" IoU {} |", r.poses));
        rule_line.push_str("---|");
    }
    for r in reports {
        if r.poses != "truth" {
            head.push_str(&format!(" path error {} mm / ° |", r.poses));
            rule_line.push_str("---|");
        }
    }
    let mut s = format!("{head}\n{rule_line}\n");
    let iou = |r: &SuiteReport, wi: usize| -> Option<f64> {
        r.worlds
            .get(wi)?
            .maps
            .iter()
            .find(|m| m.model == model && m.rule == rule)
            .map(|m| m.quality.metrics.iou_occupied.unwrap_or(0.0))
    };
    let n = first.worlds.len();
    let mut sums = vec![0.0; reports.len()];
    let mut err_sums = vec![(0.0, 0.0, 0usize); reports.len()];
    for (wi, w) in first.worlds.iter().enumerate() {
        s.push_str(&format!("| {} | {} |", w.name, w.seed));
        for (k, r) in reports.iter().enumerate() {
            let v = iou(r, wi);
            sums[k] += v.unwrap_or(0.0);
            s.push_str(&format!(" {} |", opt(v)));
        }
        for (k, r) in reports.iter().enumerate() {
            if r.poses == "truth" {
                continue;
            }
            match r.worlds.get(wi).and_then(|w| w.run.path_error) {
                Some(e) => {
                    err_sums[k].0 += e.rmse_mm;
                    err_sums[k].1 += e.mean_heading_deg;
                    err_sums[k].2 += 1;
                    s.push_str(&format!(" {:.1} / {:.2} |", e.rmse_mm, e.mean_heading_deg));
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s.push_str("| **mean** | |");
    for v in &sums {
        s.push_str(&format!(" {:.3} |", v / n.max(1) as f64));
    }
    for (k, r) in reports.iter().enumerate() {
        if r.poses == "truth" {
            continue;
        }
        let (mm, deg, c) = err_sums[k];
        let c = c.max(1) as f64;
        s.push_str(&format!(" {:.1} / {:.2} |", mm / c, deg / c));
    }
    s.push('\n');
    s
}
