//! The pose refiner: a run's odometric poses and readings in, better poses out.
//!
//! 1. Every stop's readings become hits and free points ([`EvidenceModel`]).
//! 2. Consecutive stops are cut into windows (at most [`RefineParams::window_stops`]
//!    stops or [`RefineParams::window_travel_mm`] of travel), each rigid in its
//!    odometric shape, with a match field at two resolutions.
//! 3. A pose graph has one node per window (its anchor stop), the first fixed where the
//!    odometry puts it, and odometry edges whose covariance grows with the travel
//!    between anchors ([`OdometryNoise`]).
//! 4. Windows are taken in run order. Each is matched against the earlier windows it
//!    overlaps (correlative search, coarse then fine, around where the graph puts it;
//!    the search range widens with the travel since the last accepted match), each
//!    accepted match becomes an edge under a Cauchy kernel, and the graph is solved.
//! 5. Then every overlapping pair is matched again around the solved poses with a
//!    narrow range, and the graph solved again, [`RefineParams::final_rounds`] times.
//! 6. Every stop's pose follows from a chain over all stops: odometry edges between
//!    consecutive stops, the anchors held at their solved poses, so a correction is
//!    spread over the stops where the odometry could have gone wrong.

use std::time::Instant;

use rayon::prelude::*;

use crate::geometry::pose::wrap_angle;
use crate::geometry::Pose;
use crate::refine::correlative::{CandidateGrid, MatchPoint};
use crate::refine::evidence::{EvidenceModel, EvidenceParams, StopEvidence};
use crate::refine::match_field::{FieldParams, MatchField};
use crate::refine::odometry_noise::OdometryNoise;
use crate::refine::point_alignment::{align_stops, AlignParams};
use crate::refine::pose_graph::{Edge, PoseGraph, Prior};
use crate::refine::scorer::{ScoreJob, Scorer};
use crate::refine::se2::{between, compose, congruence, diag, inverse3, mat_scale, rot3, Mat3};
use crate::refine::window::{PointParams, Window};
use crate::Result;

/// Search ranges and steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchParams {
    /// Coarse rotation step, degrees.
    pub coarse_step_deg: f32,
    /// Fine rotation step, degrees.
    pub fine_step_deg: f32,
    /// Fine search: ± this many fine cells.
    pub fine_half_cells: u32,
    /// Fine search: ± this many fine rotation steps.
    pub fine_half_steps: u32,
    /// Narrowest and widest translation range of the first pass, mm.
    pub range_mm: (f64, f64),
    /// Narrowest and widest rotation range of the first pass, degrees.
    pub range_deg: (f64, f64),
    /// Ranges of the final passes, mm and degrees.
    pub final_range: (f64, f64),
    /// A search wider than this (mm, degrees) starts with a decimated search.
    pub wide: (f64, f64),
    /// Rotation step of the decimated search, degrees.
    pub decimated_step_deg: f32,
    /// Peaks of the decimated search searched further.
    pub peaks: usize,
}

impl Default for SearchParams {
    fn default() -> Self {
        SearchParams {
            coarse_step_deg: 1.0,
            fine_step_deg: 0.25,
            fine_half_cells: 3,
            fine_half_steps: 3,
            range_mm: (20.0, 100.0),
            range_deg: (4.0, 15.0),
            final_range: (12.0, 3.0),
            wide: (16.0, 4.0),
            decimated_step_deg: 3.0,
            peaks: 6,
        }
    }
}

/// Everything the refiner can be told (defaults: [`RefineParams::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// Readings to points.
    pub evidence: EvidenceParams,
    /// Point weights and thinning.
    pub points: PointParams,
    /// The coarse fields.
    pub coarse: FieldParams,
    /// The fine fields.
    pub fine: FieldParams,
    /// Most stops in one window.
    pub window_stops: usize,
    /// Most travel in one window, mm.
    pub window_travel_mm: f64,
    /// Most stops in the first window, which is anchored at the first stop and so
    /// fixes the refined path's frame: short, so that its odometric shape is still
    /// close to true.
    pub first_window_stops: usize,
    /// The odometry's uncertainty.
    pub odometry: OdometryNoise,
    /// Search ranges and steps.
    pub search: SearchParams,
    /// The decimated fields of wide searches.
    pub decimated: FieldParams,
    /// Score units per unit of log-likelihood (τ): candidate weights are
    /// exp((score − best)/τ).
    pub temperature: f32,
    /// Least fine score of an accepted match.
    pub min_score: f32,
    /// Least overlap (moving hits on the other field + moving free points on its hits)
    /// for a pair to be matched.
    pub min_overlap: usize,
    /// Most pairs matched per window in the first pass.
    pub max_pairs: usize,
    /// Cauchy kernel scale of match edges, Mahalanobis units.
    pub robust_scale: f64,
    /// Final re-matching rounds.
    pub final_rounds: usize,
    /// σ of a fix (a corrected stop's logged pose) per position axis, mm (default 1:
    /// the simulator's placement error).
    pub fix_sigma_mm: f64,
    /// σ of a fix's heading, degrees (default 1).
    pub fix_sigma_deg: f64,
    /// The per-stop alignment that follows the graph.
    pub align: AlignParams,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams {
            evidence: EvidenceParams::default(),
            points: PointParams::default(),
            coarse: FieldParams {
                cell_mm: 4.0,
                hit_sigma_mm: 4.0,
                free_sigma_mm: 4.0,
                margin_mm: 24.0,
            },
            fine: FieldParams {
                cell_mm: 1.0,
                hit_sigma_mm: 2.5,
                free_sigma_mm: 2.5,
                margin_mm: 24.0,
            },
            window_stops: 30,
            window_travel_mm: 1200.0,
            first_window_stops: 12,
            odometry: OdometryNoise::default(),
            search: SearchParams::default(),
            decimated: FieldParams {
                cell_mm: 12.0,
                hit_sigma_mm: 8.0,
                free_sigma_mm: 8.0,
                margin_mm: 24.0,
            },
            temperature: 1.0,
            min_score: 1.0,
            min_overlap: 6,
            max_pairs: 10,
            robust_scale: 3.0,
            final_rounds: 2,
            fix_sigma_mm: 1.0,
            fix_sigma_deg: 1.0,
            align: AlignParams::default(),
        }
    }
}

/// What a refinement did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RefineReport {
    /// Stops refined.
    pub stops: usize,
    /// Windows (graph nodes).
    pub windows: usize,
    /// Window pairs matched (all passes).
    pub matches_tried: usize,
    /// Matches accepted as edges (all passes).
    pub matches_accepted: usize,
    /// Edges in the final graph between windows that are not neighbours in the run.
    pub loop_closures: usize,
    /// Edges in the final graph.
    pub match_edges: usize,
    /// Root mean square Mahalanobis distance of the final match edges.
    pub rms_match_residual: f64,
    /// Final match edges beyond 3 (Mahalanobis): treated as outliers by the kernel.
    pub outlier_edges: usize,
    /// Mean and largest change of a stop's position, mm.
    pub mean_correction_mm: f64,
    /// See `mean_correction_mm`.
    pub max_correction_mm: f64,
    /// Where the candidates were scored.
    pub scorer: String,
    /// Time spent building match fields, s.
    pub field_seconds: f64,
    /// Time spent scoring candidates, s.
    pub score_seconds: f64,
    /// Time spent in the per-stop alignment, s.
    pub align_seconds: f64,
    /// Wall time, s.
    pub seconds: f64,
}

/// Refined poses and the report.
#[derive(Debug, Clone)]
pub struct Refined {
    /// One pose per input stop.
    pub poses: Vec<Pose>,
    /// What was done.
    pub report: RefineReport,
    /// Every match tried, in order (for diagnostics).
    pub trials: Vec<MatchTrial>,
    /// The poses after each stage, named (`odometry`, `first pass`, `graph`,
    /// `aligned`, …), for reports.
    pub stages: Vec<(String, Vec<Pose>)>,
}

/// One pair matched: windows `i` (field) and `j` (moving) by their anchor stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchTrial {
    /// Pass: 0 the first, 1.. the final rounds.
    pub pass: usize,
    /// Anchor stop of the field window.
    pub anchor_i: usize,
    /// Anchor stop of the moving window.
    pub anchor_j: usize,
    /// The starting guess of j's anchor in i's frame.
    pub t0: Pose,
    /// The match, when accepted: j's anchor in i's frame, and its covariance (of the
    /// edge error).
    pub accepted: Option<(Pose, Mat3)>,
    /// Why it was refused, when it was.
    pub refused: Option<&'static str>,
    /// Best fine score (NaN when the coarse search refused it).
    pub score: f32,
}

/// A run as the refiner sees it: one entry per stop, in run order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RefineInput {
    /// The logged (odometric) pose, mm and radians.
    pub odom: Vec<Pose>,
    /// The averaged readings.
    pub sensors: Vec<[f32; 8]>,
    /// Stops whose pose was put right since the previous stop (a manual correction,
    /// or any external fix): `Some(jump)` with the correction applied, `[dx_mm, dy_mm,
    /// dθ_rad]` (after − before, world frame; zeros when unknown, `jump_known` false).
    /// The logged pose of such a stop is an absolute fix.
    pub fixes: Vec<Option<[f64; 3]>>,
    /// Per stop: whether its `fixes` jump is known (a log's `correction` field).
    pub jump_known: Vec<bool>,
    /// The robot whose readings these are (default: the Khepera).
    pub robot: crate::robot_description::RobotDescription,
}

impl RefineInput {
    /// The stops of a run log (`calibrated` stops are fixes, their `correction` the
    /// jump).
    pub fn from_log(log: &crate::runlog::RunLog) -> RefineInput {
        let mut r = RefineInput::default();
        for s in &log.stops {
            r.odom.push(s.odom_pose);
            r.sensors.push(s.sensors);
            r.fixes.push(s.calibrated.then(|| {
                s.correction
                    .map_or([0.0; 3], |c| [c[0], c[1], c[2].to_radians()])
            }));
            r.jump_known.push(s.correction.is_some());
        }
        r
    }

    /// A run without fixes.
    pub fn from_poses(odom: &[Pose], sensors: &[[f32; 8]]) -> RefineInput {
        RefineInput {
            odom: odom.to_vec(),
            sensors: sensors.to_vec(),
            fixes: vec![None; odom.len()],
            jump_known: vec![false; odom.len()],
            robot: Default::default(),
        }
    }

    /// The dead-reckoned path (the odometry with the fixes' jumps taken out, from the
    /// first logged pose), each increment's extra covariance (a jump that is only
    /// approximately undone, or not known at all), and the fixes as (stop, pose).
    pub fn dead_reckoning(&self) -> (Vec<Pose>, Vec<Mat3>, Vec<(usize, Pose)>) {
        let n = self.odom.len();
        let mut dr = Vec::with_capacity(n);
        let mut extra = vec![crate::refine::se2::ZERO3; n];
        let mut fixes = Vec::new();
        for s in 0..n {
            if s == 0 {
                dr.push(self.odom[0]);
                continue;
            }
            let mut to = self.odom[s];
            if let Some(j) = self.fixes.get(s).copied().flatten() {
                fixes.push((s, self.odom[s]));
                to = Pose::new(to.x - j[0], to.y - j[1], wrap_angle(to.theta - j[2]));
                extra[s] = if self.jump_known.get(s).copied().unwrap_or(false) {
                    // The motion after the correction turned with it: a few mm, a
                    // few tenths of a degree.
                    diag([4.0, 4.0, 0.5f64.to_radians().powi(2)])
                } else {
                    diag([1e6, 1e6, 10.0])
                };
            }
            let u = between(self.odom[s - 1], to);
            dr.push(compose(dr[s - 1], u));
        }
        (dr, extra, fixes)
    }
}

/// One window to match against the map of others: window `k`, starting where the
/// graph puts its anchor (`x0`, world frame), within `range` (mm, degrees), against
/// the evidence of `sources` at their current poses.
#[derive(Debug, Clone)]
struct MapSearch {
    k: usize,
    sources: Vec<usize>,
    x0: Pose,
    range_mm: f64,
    range_deg: f64,
}

/// An accepted match: window `k`'s anchor in the world, and the covariance of that
/// pose (world frame, x y θ).
#[derive(Debug, Clone, Copy)]
struct MapMatch {
    k: usize,
    x: Pose,
    cov: Mat3,
}

/// The refiner (see the module docs).
pub struct PoseRefiner<'s> {
    /// Settings.
    pub params: RefineParams,
    scorer: &'s mut dyn Scorer,
    trials: Vec<MatchTrial>,
    pass: usize,
    field_seconds: f64,
    score_seconds: f64,
}

fn transform_points(pts: &[MatchPoint], t: Pose) -> Vec<MatchPoint> {
    let (s, c) = (t.theta as f32).sin_cos();
    let (tx, ty) = (t.x as f32, t.y as f32);
    pts.iter()
        .map(|p| MatchPoint {
            x: c * p.x - s * p.y + tx,
            y: s * p.x + c * p.y + ty,
            ..*p
        })
        .collect()
}

fn transform_xy(pts: &[[f32; 2]], t: Pose) -> impl Iterator<Item = [f32; 2]> + '_ {
    let (s, c) = (t.theta as f32).sin_cos();
    let (tx, ty) = (t.x as f32, t.y as f32);
    pts.iter()
        .map(move |p| [c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty])
}

fn pivot_of(pts: &[MatchPoint]) -> [f32; 2] {
    let hits: Vec<&MatchPoint> = pts.iter().filter(|p| p.a > 0.0).collect();
    let use_pts: Vec<&MatchPoint> = if hits.is_empty() {
        pts.iter().collect()
    } else {
        hits
    };
    let n = use_pts.len().max(1) as f32;
    use_pts
        .iter()
        .fold([0.0; 2], |a, p| [a[0] + p.x / n, a[1] + p.y / n])
}

/// The transform of candidate `(dθ, shift)` applied after `t0` with pivot `c`.
fn candidate_pose(t0: Pose, c: [f32; 2], dtheta: f32, shift: [f32; 2]) -> Pose {
    let (s, co) = (dtheta as f64).sin_cos();
    let (vx, vy) = (t0.x - c[0] as f64, t0.y - c[1] as f64);
    Pose::new(
        co * vx - s * vy + c[0] as f64 + shift[0] as f64,
        s * vx + co * vy + c[1] as f64 + shift[1] as f64,
        wrap_angle(t0.theta + dtheta as f64),
    )
}

impl<'s> PoseRefiner<'s> {
    /// A refiner scoring on `scorer`.
    pub fn new(params: RefineParams, scorer: &'s mut dyn Scorer) -> PoseRefiner<'s> {
        PoseRefiner {
            params,
            scorer,
            trials: Vec::new(),
            pass: 0,
            field_seconds: 0.0,
            score_seconds: 0.0,
        }
    }

    /// Refines a run's poses from its readings. The first stop keeps its pose: the
    /// refined path lives in the odometry's frame. Fixes (corrected stops) are held
    /// near their logged poses.
    pub fn refine(&mut self, input: &RefineInput) -> Result<Refined> {
        let t_start = Instant::now();
        let p = self.params;
        let n = input.odom.len();
        let sensors = &input.sensors;
        let (dr, extra, fixes) = input.dead_reckoning();
        let odom = &dr[..];
        let noise = StepNoise {
            model: p.odometry,
            extra: &extra,
        };
        self.trials.clear();
        self.field_seconds = 0.0;
        self.score_seconds = 0.0;
        let mut report = RefineReport {
            stops: n,
            scorer: self.scorer.describe(),
            ..Default::default()
        };
        if n < 2 {
            report.seconds = t_start.elapsed().as_secs_f64();
            return Ok(Refined {
                poses: input.odom.clone(),
                report,
                trials: Vec::new(),
                stages: Vec::new(),
            });
        }
        let model = EvidenceModel::for_robot(&input.robot, p.evidence);
        let evidence: Vec<StopEvidence> = sensors.iter().map(|s| model.stop(s)).collect();
        let windows = split_windows(odom, &evidence, &p);
        report.windows = windows.len();
        // Each window's own coarse field: how much of another window it overlaps.
        let own: Vec<MatchField> = windows
            .iter()
            .map(|w| w.field(&p.coarse).expect("a window has points"))
            .collect();

        let anchors: Vec<usize> = windows.iter().map(|w| w.anchor).collect();
        let mut graph = PoseGraph::new(anchors.iter().map(|&a| odom[a]).collect());
        graph.fixed[0] = true;
        let mut odo_z = Vec::new();
        for k in 1..windows.len() {
            let (z, cov) = noise.between(odom, anchors[k - 1], anchors[k]);
            let info = inverse3(&cov).unwrap_or(diag([1e6, 1e6, 1e9]));
            graph.edges.push(Edge {
                i: k - 1,
                j: k,
                z,
                info,
                robust: None,
            });
            odo_z.push(z);
        }
        let n_odo = graph.edges.len();
        // Fixes: the window's anchor where the fix puts it.
        let fix_cov = diag([
            p.fix_sigma_mm * p.fix_sigma_mm,
            p.fix_sigma_mm * p.fix_sigma_mm,
            p.fix_sigma_deg.to_radians().powi(2),
        ]);
        let mut has_prior = vec![false; windows.len()];
        for &(s, pose) in &fixes {
            let k = windows.partition_point(|w| w.end <= s);
            let a = anchors[k];
            let (rel, cov) = if a >= s {
                noise.between(odom, s, a)
            } else {
                let (r, c) = noise.between(odom, a, s);
                (crate::refine::se2::inverse(r), c)
            };
            if let Some(info) = inverse3(&crate::refine::se2::mat_add(
                &fix_cov,
                &congruence(&rot3(pose.theta), &cov),
            )) {
                graph.priors.push(Prior {
                    i: k,
                    z: compose(pose, rel),
                    info,
                    robust: None,
                });
                has_prior[k] = true;
            }
        }

        // First pass: windows in run order, each against the map of the earlier ones.
        let mut travel_since_match = 0.0f64;
        for k in 1..windows.len() {
            for m in k..windows.len() {
                graph.nodes[m] = compose(graph.nodes[m - 1], odo_z[m - 1]);
            }
            travel_since_match += path_length(odom, anchors[k - 1], anchors[k]);
            let (range_mm, range_deg) = self.first_pass_range(travel_since_match);
            let search = MapSearch {
                k,
                sources: near(&windows, &graph.nodes, k, 0..k, range_mm),
                x0: graph.nodes[k],
                range_mm,
                range_deg,
            };
            if search.sources.is_empty() {
                if has_prior[k] {
                    graph.solve(10);
                }
                continue;
            }
            report.matches_tried += 1;
            let found = self.match_to_maps(&windows, &graph.nodes, &[search])?;
            if let Some(m) = found[0] {
                let edges = self.map_edges(&windows, &own, &graph.nodes, &m, 0..k);
                if !edges.is_empty() {
                    report.matches_accepted += 1;
                    travel_since_match = 0.0;
                    graph.edges.extend(edges);
                }
            }
            if has_prior[k] || graph.edges.len() > n_odo {
                graph.solve(10);
            }
        }
        graph.solve(50);
        let mut stages = vec![("odometry".to_string(), input.odom.clone())];
        stages.push((
            "first pass".into(),
            spread_to_stops(odom, &anchors, &graph.nodes, &noise),
        ));

        // Final passes: every window against the map of all the others.
        for round in 0..p.final_rounds {
            self.pass = round + 1;
            graph.edges.truncate(n_odo);
            let (r_mm, r_deg) = p.search.final_range;
            let searches: Vec<MapSearch> = (0..windows.len())
                .map(|k| MapSearch {
                    k,
                    sources: near(&windows, &graph.nodes, k, 0..windows.len(), r_mm),
                    x0: graph.nodes[k],
                    range_mm: r_mm,
                    range_deg: r_deg,
                })
                .filter(|s| !s.sources.is_empty())
                .collect();
            report.matches_tried += searches.len();
            let found = self.match_to_maps(&windows, &graph.nodes, &searches)?;
            let nodes = graph.nodes.clone();
            for m in found.into_iter().flatten() {
                let edges = self.map_edges(&windows, &own, &nodes, &m, 0..windows.len());
                if !edges.is_empty() {
                    report.matches_accepted += 1;
                    graph.edges.extend(edges);
                }
            }
            graph.solve(50);
        }

        let match_edges = n_odo..graph.edges.len();
        report.match_edges = match_edges.len();
        report.loop_closures = graph.edges[match_edges.clone()]
            .iter()
            .filter(|e| e.j.abs_diff(e.i) > 1)
            .count();
        let chi2: Vec<f64> = match_edges.clone().map(|k| graph.edge_chi2(k)).collect();
        if !chi2.is_empty() {
            report.rms_match_residual = (chi2.iter().sum::<f64>() / chi2.len() as f64).sqrt();
            report.outlier_edges = chi2.iter().filter(|&&c| c > 9.0).count();
        }

        let poses = spread_to_stops(odom, &anchors, &graph.nodes, &noise);
        stages.push(("graph".into(), poses.clone()));
        let t_align = Instant::now();
        let fix_priors: Vec<(usize, Pose, Mat3)> =
            fixes.iter().map(|&(s, pose)| (s, pose, fix_cov)).collect();
        let poses = align_stops(odom, &evidence, &poses, &noise, &fix_priors, &p.align);
        report.align_seconds = t_align.elapsed().as_secs_f64();
        report.field_seconds = self.field_seconds;
        report.score_seconds = self.score_seconds;
        stages.push(("aligned".into(), poses.clone()));
        let corr: Vec<f64> = poses
            .iter()
            .zip(&input.odom)
            .map(|(a, b)| a.distance(*b))
            .collect();
        report.mean_correction_mm = corr.iter().sum::<f64>() / n as f64;
        report.max_correction_mm = corr.iter().copied().fold(0.0, f64::max);
        report.seconds = t_start.elapsed().as_secs_f64();
        Ok(Refined {
            poses,
            report,
            trials: std::mem::take(&mut self.trials),
            stages,
        })
    }

    fn first_pass_range(&self, travel_mm: f64) -> (f64, f64) {
        let o = &self.params.odometry;
        let s = &self.params.search;
        let var_theta = o.theta_var_per_mm * travel_mm;
        let sigma_xy =
            (o.xy_var_per_mm * travel_mm + var_theta * travel_mm * travel_mm / 3.0).sqrt();
        (
            (3.0 * sigma_xy).clamp(s.range_mm.0, s.range_mm.1),
            (3.0 * var_theta.sqrt().to_degrees()).clamp(s.range_deg.0, s.range_deg.1),
        )
    }

    /// The edges a map match gives: one to every source window the matched window
    /// overlaps, the match's information shared among them by overlap.
    fn map_edges(
        &mut self,
        windows: &[Window],
        own: &[MatchField],
        nodes: &[Pose],
        m: &MapMatch,
        sources: std::ops::Range<usize>,
    ) -> Vec<Edge> {
        let p = self.params;
        let parts: Vec<(usize, usize)> = sources
            .filter(|&i| i != m.k)
            .filter_map(|i| {
                let ov = overlap(&own[i], &windows[m.k], between(nodes[i], m.x));
                (ov >= p.min_overlap).then_some((i, ov))
            })
            .collect();
        let total: usize = parts.iter().map(|&(_, ov)| ov).sum();
        let r = rot3(-m.x.theta);
        let Some(info) = inverse3(&congruence(&r, &m.cov)) else {
            return Vec::new();
        };
        parts
            .iter()
            .map(|&(i, ov)| {
                let z = between(nodes[i], m.x);
                let share = ov as f64 / total as f64;
                self.trials.push(MatchTrial {
                    pass: self.pass,
                    anchor_i: windows[i].anchor,
                    anchor_j: windows[m.k].anchor,
                    t0: between(nodes[i], nodes[m.k]),
                    accepted: Some((z, mat_scale(&congruence(&r, &m.cov), 1.0 / share))),
                    refused: None,
                    score: share as f32,
                });
                Edge {
                    i,
                    j: m.k,
                    z,
                    info: mat_scale(&info, share),
                    robust: Some(p.robust_scale),
                }
            })
            .collect()
    }

    /// Matches each search's window against its map: coarse search of every search in
    /// one batch, then fine search in one batch.
    /// Matches each search's window against its map, all searches of a stage in one
    /// batch: a decimated search over the whole range for wide searches (their best
    /// few peaks kept), the coarse search (over the whole range, or around each peak),
    /// then the fine search around the coarse best.
    fn match_to_maps(
        &mut self,
        windows: &[Window],
        nodes: &[Pose],
        searches: &[MapSearch],
    ) -> Result<Vec<Option<MapMatch>>> {
        let p = self.params;
        let tau = p.temperature;
        let moving: Vec<Vec<MatchPoint>> = searches
            .iter()
            .map(|s| transform_points(&windows[s.k].points, s.x0))
            .collect();
        let wide: Vec<bool> = searches
            .iter()
            .map(|s| s.range_mm > p.search.wide.0 || s.range_deg > p.search.wide.1)
            .collect();
        let trial_of = |s: &MapSearch| MatchTrial {
            pass: self.pass,
            anchor_i: usize::MAX,
            anchor_j: windows[s.k].anchor,
            t0: s.x0,
            accepted: None,
            refused: None,
            score: f32::NAN,
        };
        // Per search: the starting poses of its coarse grids.
        let mut starts: Vec<Vec<Pose>> = searches.iter().map(|s| vec![s.x0]).collect();
        // Per search: the covariance from the decimated grid, when there is one.
        let mut decimated_cov: Vec<Option<Mat3>> = vec![None; searches.len()];
        let mut refused: Vec<Option<&'static str>> = vec![None; searches.len()];

        // Level 0: the decimated search of the wide ones.
        let wide_ix: Vec<usize> = (0..searches.len()).filter(|&i| wide[i]).collect();
        if !wide_ix.is_empty() {
            let t0 = Instant::now();
            let fields: Vec<MatchField> = wide_ix
                .par_iter()
                .map(|&i| {
                    let s = &searches[i];
                    map_field(
                        windows,
                        nodes,
                        &s.sources,
                        &moving[i],
                        s.range_mm as f32 + p.decimated.margin_mm,
                        &p.decimated,
                    )
                })
                .collect();
            let jobs: Vec<ScoreJob> = wide_ix
                .iter()
                .enumerate()
                .map(|(f, &i)| {
                    let s = &searches[i];
                    self.grid_job(
                        f,
                        &moving[i],
                        s.range_mm,
                        s.range_deg,
                        p.decimated.cell_mm,
                        p.search.decimated_step_deg,
                    )
                })
                .collect();
            self.field_seconds += t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let scores = self.scorer.score(&fields, &jobs)?;
            self.score_seconds += t1.elapsed().as_secs_f64();
            for ((&i, job), sc) in wide_ix.iter().zip(&jobs).zip(&scores) {
                let s = &searches[i];
                let g = &job.grid;
                let cell = p.decimated.cell_mm;
                let prior = prior_weights(s);
                let peaks = peaks(sc, g, cell, tau, prior, p.search.peaks);
                if on_border(g, peaks[0]) {
                    refused[i] = Some("border");
                    continue;
                }
                decimated_cov[i] = Some(pose_covariance(s.x0, g, cell, sc, peaks[0], tau));
                starts[i] = peaks
                    .iter()
                    .map(|&c| {
                        let (dt, d) = g.motion(c, cell);
                        candidate_pose(s.x0, g.pivot_mm, dt, d)
                    })
                    .collect();
            }
        }

        // Level 1: coarse grids, the whole range or around each peak.
        let t0 = Instant::now();
        let live: Vec<usize> = (0..searches.len())
            .filter(|&i| refused[i].is_none())
            .collect();
        let coarse_fields: Vec<MatchField> = live
            .par_iter()
            .map(|&i| {
                let s = &searches[i];
                let reach = if wide[i] {
                    p.decimated.cell_mm * 2.0
                } else {
                    s.range_mm as f32
                };
                let pts: Vec<MatchPoint> = starts[i]
                    .iter()
                    .flat_map(|&x| transform_points(&windows[s.k].points, x))
                    .collect();
                map_field(
                    windows,
                    nodes,
                    &s.sources,
                    &pts,
                    reach + p.coarse.margin_mm,
                    &p.coarse,
                )
            })
            .collect();
        let mut jobs = Vec::new();
        let mut owner = Vec::new();
        for (f, &i) in live.iter().enumerate() {
            let s = &searches[i];
            for &x in &starts[i] {
                let pts = transform_points(&windows[s.k].points, x);
                let (r_mm, r_deg) = if wide[i] {
                    (
                        f64::from(p.decimated.cell_mm),
                        f64::from(p.search.decimated_step_deg),
                    )
                } else {
                    (s.range_mm, s.range_deg)
                };
                jobs.push(self.grid_job(
                    f,
                    &pts,
                    r_mm,
                    r_deg,
                    p.coarse.cell_mm,
                    p.search.coarse_step_deg,
                ));
                owner.push((i, x));
            }
        }
        self.field_seconds += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let coarse_scores = self.scorer.score(&coarse_fields, &jobs)?;
        self.score_seconds += t1.elapsed().as_secs_f64();
        // The best coarse candidate of each search over its grids.
        let mut best: Vec<Option<(f32, Pose, Mat3)>> = vec![None; searches.len()];
        for ((job, sc), &(i, x)) in jobs.iter().zip(&coarse_scores).zip(&owner) {
            let s = &searches[i];
            let g = &job.grid;
            let cell = p.coarse.cell_mm;
            let prior = prior_weights(s);
            let c = peaks(sc, g, cell, tau, prior, 1)[0];
            if !wide[i] && on_border(g, c) {
                refused[i] = Some("border");
                continue;
            }
            let (dt, d) = g.motion(c, cell);
            let pose = candidate_pose(x, g.pivot_mm, dt, d);
            let value = sc[c] / tau - prior_penalty(s, pose);
            if best[i].is_none_or(|b| value > b.0) {
                let cov =
                    decimated_cov[i].unwrap_or_else(|| pose_covariance(x, g, cell, sc, c, tau));
                best[i] = Some((value, pose, cov));
            }
        }

        // Level 2: fine grids around the coarse best.
        let mut fine_jobs = Vec::new();
        let mut stage = Vec::new();
        for (i, b) in best.iter().enumerate() {
            let Some((_, x, cov)) = *b else { continue };
            if refused[i].is_some() {
                continue;
            }
            let pts = transform_points(&windows[searches[i].k].points, x);
            let pivot = pivot_of(&pts);
            fine_jobs.push(ScoreJob {
                field: stage.len(),
                points: pts,
                grid: CandidateGrid {
                    pivot_mm: pivot,
                    half_cells: p.search.fine_half_cells,
                    half_steps_theta: p.search.fine_half_steps,
                    theta_step_rad: p.search.fine_step_deg.to_radians(),
                },
            });
            stage.push((i, x, cov));
        }
        let t_f = Instant::now();
        let fine_fields: Vec<MatchField> = stage
            .par_iter()
            .zip(&fine_jobs)
            .map(|(&(i, ..), job)| {
                map_field(
                    windows,
                    nodes,
                    &searches[i].sources,
                    &job.points,
                    p.fine.margin_mm,
                    &p.fine,
                )
            })
            .collect();
        self.field_seconds += t_f.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let fine_scores = self.scorer.score(&fine_fields, &fine_jobs)?;
        self.score_seconds += t2.elapsed().as_secs_f64();
        let mut out = vec![None; searches.len()];
        for (i, r) in refused.iter().enumerate() {
            if let Some(why) = r {
                self.trials.push(MatchTrial {
                    refused: Some(why),
                    ..trial_of(&searches[i])
                });
            }
        }
        for ((i, t1, cov), (job, scores)) in
            stage.into_iter().zip(fine_jobs.iter().zip(&fine_scores))
        {
            let (c, &sb) = scores
                .iter()
                .enumerate()
                .fold(
                    (0, &f32::NEG_INFINITY),
                    |a, b| if b.1 > a.1 { b } else { a },
                );
            let trial = MatchTrial {
                score: sb,
                ..trial_of(&searches[i])
            };
            if sb < p.min_score {
                self.trials.push(MatchTrial {
                    refused: Some("score"),
                    ..trial
                });
                continue;
            }
            let (dt, d) = job.grid.motion(c, p.fine.cell_mm);
            let x = candidate_pose(t1, job.grid.pivot_mm, dt, d);
            self.trials.push(MatchTrial {
                accepted: Some((x, cov)),
                ..trial
            });
            out[i] = Some(MapMatch {
                k: searches[i].k,
                x,
                cov,
            });
        }
        Ok(out)
    }

    /// A search grid of `pts` (in the field's frame) over ± `range_mm` in cells of
    /// `cell_mm` and ± `range_deg` in steps of `step_deg`.
    fn grid_job(
        &self,
        field: usize,
        pts: &[MatchPoint],
        range_mm: f64,
        range_deg: f64,
        cell_mm: f32,
        step_deg: f32,
    ) -> ScoreJob {
        ScoreJob {
            field,
            points: pts.to_vec(),
            grid: CandidateGrid {
                pivot_mm: pivot_of(pts),
                half_cells: (range_mm / f64::from(cell_mm)).ceil().max(1.0) as u32,
                half_steps_theta: (range_deg / f64::from(step_deg)).ceil().max(1.0) as u32,
                theta_step_rad: step_deg.to_radians(),
            },
        }
    }
}

/// σ of the prior towards a search's starting pose: half its range, (mm, rad).
fn prior_weights(s: &MapSearch) -> (f32, f32) {
    (
        (s.range_mm / 2.0) as f32,
        (s.range_deg.to_radians() / 2.0) as f32,
    )
}

/// The prior's penalty of `pose` for search `s` (½ Mahalanobis distance from the
/// start).
fn prior_penalty(s: &MapSearch, pose: Pose) -> f32 {
    let (sx, st) = prior_weights(s);
    let d2 = ((pose.x - s.x0.x).powi(2) + (pose.y - s.x0.y).powi(2)) as f32;
    let dt = wrap_angle(pose.theta - s.x0.theta) as f32;
    0.5 * (d2 / (sx * sx) + dt * dt / (st * st))
}

/// The `k` best candidates of a grid by score/τ less the prior's penalty, each more
/// than one step in some direction from the better ones (best first).
fn peaks(
    scores: &[f32],
    g: &CandidateGrid,
    cell: f32,
    tau: f32,
    (sx, st): (f32, f32),
    k: usize,
) -> Vec<usize> {
    let value = |c: usize| {
        let (dt, d) = g.motion(c, cell);
        scores[c] / tau - 0.5 * ((d[0] * d[0] + d[1] * d[1]) / (sx * sx) + dt * dt / (st * st))
    };
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| value(b).total_cmp(&value(a)).then(a.cmp(&b)));
    let mut out: Vec<usize> = Vec::new();
    for c in order {
        let (kc, yc, xc) = g.unpack(c);
        let near = out.iter().any(|&o| {
            let (ko, yo, xo) = g.unpack(o);
            kc.abs_diff(ko) <= 1 && yc.abs_diff(yo) <= 1 && xc.abs_diff(xo) <= 1
        });
        if !near {
            out.push(c);
            if out.len() >= k.max(1) {
                break;
            }
        }
    }
    out
}

/// Whether candidate `c` lies on the grid's border (its true peak may lie outside).
fn on_border(g: &CandidateGrid, c: usize) -> bool {
    let (k, iy, ix) = g.unpack(c);
    let edge = |i: usize, n: usize| i == 0 || i + 1 == n;
    edge(k, g.thetas()) || edge(iy, g.side()) || edge(ix, g.side())
}

/// The covariance (world frame, x y θ) of the pose a grid's candidate `best` gives,
/// from the second moments of the candidates about it weighted by
/// exp((score − best)/τ) (Olson 2009), plus each step's own spread; `x0` is the pose
/// the grid started from.
fn pose_covariance(
    x0: Pose,
    g: &CandidateGrid,
    cell: f32,
    scores: &[f32],
    best: usize,
    tau: f32,
) -> Mat3 {
    let (dtb, db) = g.motion(best, cell);
    let sb = scores[best];
    let mut wsum = 0.0f64;
    let mut m = [[0.0f64; 3]; 3];
    for (c, &v) in scores.iter().enumerate() {
        let w = (f64::from((v - sb) / tau)).exp();
        if w < 1e-6 {
            continue;
        }
        let (dt, d) = g.motion(c, cell);
        let e = [
            f64::from(d[0] - db[0]),
            f64::from(d[1] - db[1]),
            f64::from(dt - dtb),
        ];
        wsum += w;
        for r in 0..3 {
            for q in 0..3 {
                m[r][q] += w * e[r] * e[q];
            }
        }
    }
    let mut cov_p: Mat3 = std::array::from_fn(|r| std::array::from_fn(|q| m[r][q] / wsum));
    cov_p[0][0] += f64::from(cell * cell) / 12.0;
    cov_p[1][1] += f64::from(cell * cell) / 12.0;
    cov_p[2][2] += f64::from(g.theta_step_rad * g.theta_step_rad) / 12.0;
    // The pose's translation is t = R(dθ)(t0 − c) + c + d.
    let (sn, cs) = f64::from(dtb).sin_cos();
    let (vx, vy) = (
        x0.x - f64::from(g.pivot_mm[0]),
        x0.y - f64::from(g.pivot_mm[1]),
    );
    let jac = [
        [1.0, 0.0, -sn * vx - cs * vy],
        [0.0, 1.0, cs * vx - sn * vy],
        [0.0, 0.0, 1.0],
    ];
    congruence(&jac, &cov_p)
}

/// The field of the map of `sources` (windows at `nodes`) that `moving` (points in the
/// world) can reach when shifted up to `reach_mm`: the sources' evidence cropped to
/// the moving points' bounding box grown by `reach_mm`.
fn map_field(
    windows: &[Window],
    nodes: &[Pose],
    sources: &[usize],
    moving: &[MatchPoint],
    reach_mm: f32,
    fp: &FieldParams,
) -> MatchField {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for q in moving {
        lo = [lo[0].min(q.x), lo[1].min(q.y)];
        hi = [hi[0].max(q.x), hi[1].max(q.y)];
    }
    let (lo, hi) = (
        [lo[0] - reach_mm, lo[1] - reach_mm],
        [hi[0] + reach_mm, hi[1] + reach_mm],
    );
    // Only source points near some moving point can be reached: a mask of 16 mm
    // cells round the moving points, grown by the reach.
    const MASK_MM: f32 = 16.0;
    let grow = (reach_mm / MASK_MM).ceil() as i64 + 1;
    let mcols = (((hi[0] - lo[0]) / MASK_MM).ceil() as i64 + 1).max(1);
    let mrows = (((hi[1] - lo[1]) / MASK_MM).ceil() as i64 + 1).max(1);
    let mut mask = vec![false; (mcols * mrows) as usize];
    let cell_of = |x: f32, y: f32| {
        (
            ((x - lo[0]) / MASK_MM).floor() as i64,
            ((y - lo[1]) / MASK_MM).floor() as i64,
        )
    };
    for q in moving {
        let (cx, cy) = cell_of(q.x, q.y);
        for r in (cy - grow).max(0)..=(cy + grow).min(mrows - 1) {
            for c in (cx - grow).max(0)..=(cx + grow).min(mcols - 1) {
                mask[(r * mcols + c) as usize] = true;
            }
        }
    }
    let inside = |q: &[f32; 2]| {
        if !(q[0] >= lo[0] && q[0] <= hi[0] && q[1] >= lo[1] && q[1] <= hi[1]) {
            return false;
        }
        let (c, r) = cell_of(q[0], q[1]);
        c < mcols && r < mrows && mask[(r * mcols + c) as usize]
    };
    let mut hits = Vec::new();
    let mut free = Vec::new();
    for &i in sources {
        hits.extend(transform_xy(&windows[i].hits, nodes[i]).filter(|q| inside(q)));
        free.extend(transform_xy(&windows[i].free, nodes[i]).filter(|q| inside(q)));
    }
    // The field covers the crop even where it holds no evidence.
    let frame = FieldParams {
        margin_mm: 0.0,
        ..*fp
    };
    let mut field = MatchField::build(&hits, &free, &frame)
        .unwrap_or_else(|| MatchField::empty([lo, hi], &frame));
    field.clip_to([lo, hi]);
    field
}

/// The windows of `among` (other than `k`) whose points come within `range_mm` of
/// window `k`'s, at the current poses (bounding circles).
fn near(
    windows: &[Window],
    nodes: &[Pose],
    k: usize,
    among: std::ops::Range<usize>,
    range_mm: f64,
) -> Vec<usize> {
    let c =
        |i: usize| nodes[i].to_world([windows[i].centre[0] as f64, windows[i].centre[1] as f64]);
    let ck = c(k);
    among
        .filter(|&i| i != k)
        .filter(|&i| {
            let ci = c(i);
            (ci[0] - ck[0]).hypot(ci[1] - ck[1])
                < (windows[i].radius + windows[k].radius) as f64 + range_mm
        })
        .collect()
}

/// The odometry noise model with per-increment extras (undone jumps).
pub struct StepNoise<'a> {
    /// The model.
    pub model: OdometryNoise,
    /// Extra covariance of increment s (from stop s − 1 to s).
    pub extra: &'a [Mat3],
}

impl StepNoise<'_> {
    /// Covariance of the increment into stop `s` of the dead-reckoned path `dr`.
    pub fn step(&self, dr: &[Pose], s: usize) -> Mat3 {
        let u = between(dr[s - 1], dr[s]);
        crate::refine::se2::mat_add(&self.model.step(u), &self.extra[s])
    }

    /// The odometry edges of a chain over every stop of `dr` (stop s − 1 to s).
    pub fn chain_edges(&self, dr: &[Pose]) -> Vec<Edge> {
        (1..dr.len())
            .map(|s| Edge {
                i: s - 1,
                j: s,
                z: between(dr[s - 1], dr[s]),
                info: inverse3(&self.step(dr, s)).unwrap_or(diag([1e6, 1e6, 1e9])),
                robust: None,
            })
            .collect()
    }

    /// Pose of stop `b` in stop `a`'s frame along `dr` (a ≤ b), and its covariance.
    pub fn between(&self, dr: &[Pose], a: usize, b: usize) -> (Pose, Mat3) {
        let mut t = Pose::default();
        let mut cov = crate::refine::se2::ZERO3;
        for s in a + 1..=b {
            let u = between(dr[s - 1], dr[s]);
            (t, cov) = crate::refine::se2::compose_cov(t, &cov, u, &self.step(dr, s));
        }
        (t, cov)
    }
}

/// Path length driven between stops `a` and `b` by the odometry, mm.
fn path_length(odom: &[Pose], a: usize, b: usize) -> f64 {
    (a..b).map(|s| odom[s].distance(odom[s + 1])).sum()
}

/// Cuts the run into windows of consecutive stops.
fn split_windows(odom: &[Pose], evidence: &[StopEvidence], p: &RefineParams) -> Vec<Window> {
    let mut out = Vec::new();
    let mut first = 0;
    let mut travel = 0.0;
    for s in 0..odom.len() {
        if s > first {
            travel += odom[s - 1].distance(odom[s]);
        }
        let most = if first == 0 {
            p.first_window_stops
        } else {
            p.window_stops
        };
        let full = s + 1 - first >= most.max(1) || travel >= p.window_travel_mm;
        if full || s + 1 == odom.len() {
            // The first window is anchored at the run's first stop, whose odometric
            // pose is the most certain of all (it defines the refined path's frame);
            // the others in their middle.
            let anchor = if first == 0 { 0 } else { (first + s) / 2 };
            out.push(Window::new(first, s + 1, anchor, odom, evidence, &p.points));
            first = s + 1;
            travel = 0.0;
        }
    }
    out
}

/// How much `w`'s points at `t` (its anchor in the field's frame) can say against
/// `field`: its hits on the field plus its free points on the field's hits.
fn overlap(field: &MatchField, w: &Window, t: Pose) -> usize {
    let pts = transform_points(&w.points, t);
    pts.iter()
        .filter(|q| {
            let (occ, free) = field.at([q.x, q.y]);
            if q.a > 0.0 {
                occ + free > 0.1
            } else {
                occ > 0.1
            }
        })
        .count()
}

/// Every stop's pose from the solved anchors: a chain over the stops with odometry
/// edges, each anchor held at its solved pose.
fn spread_to_stops(
    odom: &[Pose],
    anchors: &[usize],
    solved: &[Pose],
    noise: &StepNoise,
) -> Vec<Pose> {
    // Start from each stop moved rigidly with the nearest earlier anchor.
    let mut init = Vec::with_capacity(odom.len());
    let mut k = 0;
    for s in 0..odom.len() {
        while k + 1 < anchors.len() && anchors[k + 1] <= s {
            k += 1;
        }
        init.push(compose(solved[k], between(odom[anchors[k]], odom[s])));
    }
    let mut g = PoseGraph::new(init);
    g.edges = noise.chain_edges(odom);
    let stiff = diag([1e4, 1e4, 1e8]);
    for (k, &a) in anchors.iter().enumerate() {
        g.priors.push(Prior {
            i: a,
            z: solved[k],
            info: stiff,
            robust: None,
        });
    }
    g.solve(10);
    g.nodes
}
