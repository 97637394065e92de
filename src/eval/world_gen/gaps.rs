//! The passage rule, measured: exact distances between obstacles and a sampled search
//! for places where a disc touches two obstacle surfaces that face each other.
//!
//! A **gap** between two obstacles is where a disc fits between them touching both;
//! its width is the disc's diameter. Its narrowest place (the **pinch**) is the
//! shortest segment between the two obstacles, found exactly (boxes and circles are
//! convex). The rule for a world with passage width P:
//!
//! 1. every pinch that is not blocked by a third obstacle is narrower than
//!    [`CREVICE_MAX_MM`] (a crevice the robot cannot enter) or at least P wide;
//! 2. nowhere between two surfaces that face each other (the directions from the two
//!    touching points to the disc's centre differ by at least [`FACING_MIN_DEG`]) is
//!    there room for the robot (58 mm) but less than P: this catches tapering channels
//!    (two walls meeting at a sharp angle, a box tilted against a wall) whose pinch
//!    is a crevice but whose mouth is a squeeze. Concave corners of 90° and more, and
//!    the mouths of crevices against flat faces, are not gaps by this measure.
//!
//! Rule 2 is checked on a grid of disc centres (the medial axis of the free space,
//! sampled); rule 1 and the narrowest passage use the exact distances.

use crate::constants::ROBOT_RADIUS_MM;
use crate::world::shape::rotation;
use crate::world::{ShapeKind, World};

/// Gaps narrower than this are crevices, mm: the 58 mm robot cannot get in.
pub const CREVICE_MAX_MM: f64 = 50.0;
/// Two surfaces face each other across a gap when the directions from them to the
/// centre of a disc touching both differ by at least this angle, degrees.
pub const FACING_MIN_DEG: f64 = 140.0;

/// A gap that breaks the passage rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapViolation {
    /// The two obstacles, as indexes into [`World::shapes`], lower first.
    pub shapes: [usize; 2],
    /// The gap's width there, mm.
    pub width_mm: f64,
    /// A point of the gap (the pinch's mid-point, or the disc's centre), mm.
    pub at: [f64; 2],
}

/// A passable gap: the shortest free segment between two obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Passage {
    /// The two obstacles, as indexes into [`World::shapes`], lower first.
    pub shapes: [usize; 2],
    /// Width, mm: the distance between the two obstacles.
    pub width_mm: f64,
    /// The closest points, on `shapes[0]` and on `shapes[1]`, mm.
    pub ends: [[f64; 2]; 2],
}

/// The shortest distance between two obstacles and a closest point on each, mm
/// (0 when they touch or overlap; the points are then both a point of the overlap).
pub fn closest_points(a: &ShapeKind, b: &ShapeKind) -> (f64, [f64; 2], [f64; 2]) {
    match (*a, *b) {
        (
            ShapeKind::Circle {
                center: ca,
                radius: ra,
            },
            ShapeKind::Circle {
                center: cb,
                radius: rb,
            },
        ) => {
            let d = (cb[0] - ca[0]).hypot(cb[1] - ca[1]);
            if d <= ra + rb {
                let t = if d > 0.0 { ra / (ra + rb) } else { 0.0 };
                let p = [ca[0] + t * (cb[0] - ca[0]), ca[1] + t * (cb[1] - ca[1])];
                return (0.0, p, p);
            }
            let u = [(cb[0] - ca[0]) / d, (cb[1] - ca[1]) / d];
            (
                d - ra - rb,
                [ca[0] + ra * u[0], ca[1] + ra * u[1]],
                [cb[0] - rb * u[0], cb[1] - rb * u[1]],
            )
        }
        (ShapeKind::Box { .. }, ShapeKind::Circle { center, radius }) => {
            let sd = a.signed_distance(center) - radius;
            if sd <= 0.0 {
                return (0.0, center, center);
            }
            let pa = nearest_point(a, center);
            let d = sd + radius;
            let pb = [
                center[0] + (pa[0] - center[0]) * radius / d,
                center[1] + (pa[1] - center[1]) * radius / d,
            ];
            (sd, pa, pb)
        }
        (ShapeKind::Circle { .. }, ShapeKind::Box { .. }) => {
            let (d, pb, pa) = closest_points(b, a);
            (d, pa, pb)
        }
        (ShapeKind::Box { .. }, ShapeKind::Box { .. }) => {
            let va = vertices(a);
            let vb = vertices(b);
            if boxes_overlap(&va, &vb) {
                // A point of the overlap: a vertex of one inside the other, else the
                // centre of the first (crossing boxes without a vertex inside).
                let p = va
                    .iter()
                    .find(|v| b.contains(**v))
                    .or_else(|| vb.iter().find(|v| a.contains(**v)))
                    .copied()
                    .unwrap_or_else(|| center_of(a));
                return (0.0, p, p);
            }
            let mut best = (f64::INFINITY, [0.0; 2], [0.0; 2]);
            for v in va {
                let d = b.signed_distance(v);
                if d < best.0 {
                    best = (d, v, nearest_point(b, v));
                }
            }
            for v in vb {
                let d = a.signed_distance(v);
                if d < best.0 {
                    best = (d, nearest_point(a, v), v);
                }
            }
            best
        }
    }
}

/// The point of a shape nearest to `p` ([`ShapeKind::nearest_point`]).
pub(crate) fn nearest_point(kind: &ShapeKind, p: [f64; 2]) -> [f64; 2] {
    kind.nearest_point(p)
}

/// The four corners of a box, counter-clockwise (a circle gives its centre four times).
pub(crate) fn vertices(kind: &ShapeKind) -> [[f64; 2]; 4] {
    match *kind {
        ShapeKind::Box {
            center,
            half,
            angle,
        } => {
            let (s, c) = rotation(angle);
            let corner = |sx: f64, sy: f64| {
                let (x, y) = (sx * half[0], sy * half[1]);
                [center[0] + c * x - s * y, center[1] + s * x + c * y]
            };
            [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ]
        }
        ShapeKind::Circle { center, .. } => [center; 4],
    }
}

fn center_of(kind: &ShapeKind) -> [f64; 2] {
    match *kind {
        ShapeKind::Box { center, .. } | ShapeKind::Circle { center, .. } => center,
    }
}

/// Separating-axis test for two convex quadrilaterals (touching counts as overlap).
fn boxes_overlap(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..2 {
            let e = [poly[i + 1][0] - poly[i][0], poly[i + 1][1] - poly[i][1]];
            let n = [-e[1], e[0]];
            let proj = |q: &[[f64; 2]; 4]| {
                q.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        let t = v[0] * n[0] + v[1] * n[1];
                        (lo.min(t), hi.max(t))
                    })
            };
            let (alo, ahi) = proj(a);
            let (blo, bhi) = proj(b);
            if ahi < blo || bhi < alo {
                return false;
            }
        }
    }
    true
}

/// Is the open segment `from`–`to` clear of every shape but the two `skip`ped ones?
/// Sampled every 1 mm; a sample strictly inside a shape blocks it.
pub(crate) fn segment_clear(
    shapes: &[ShapeKind],
    bounds: &[[f64; 4]],
    skip: [usize; 2],
    from: [f64; 2],
    to: [f64; 2],
) -> bool {
    let len = (to[0] - from[0]).hypot(to[1] - from[1]);
    let n = (len.ceil() as usize).max(1);
    for k in 1..n {
        let t = k as f64 / n as f64;
        let p = [
            from[0] + t * (to[0] - from[0]),
            from[1] + t * (to[1] - from[1]),
        ];
        for (i, (s, b)) in shapes.iter().zip(bounds).enumerate() {
            if skip.contains(&i) || p[0] < b[0] || p[0] > b[2] || p[1] < b[1] || p[1] > b[3] {
                continue;
            }
            if s.signed_distance(p) < 0.0 {
                return false;
            }
        }
    }
    true
}

/// The thresholds of rule 2 (facing surfaces), with the generator's safety margins
/// or the checker's exact values.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FacingRule {
    /// A gap of at least this width (mm) counts: room for the robot.
    pub min_width: f64,
    /// ... and below this width (mm) it breaks the rule: the world's passage width.
    pub max_width: f64,
    /// cos of the smallest angle between the two directions that counts as facing.
    pub cos_facing: f64,
    /// Grid step, mm.
    pub cell: f64,
}

impl FacingRule {
    /// The rule as documented (a robot's diameter up to `passage_mm`, 140°).
    pub fn exact(passage_mm: f64, cell_mm: f64) -> Self {
        FacingRule {
            min_width: 2.0 * ROBOT_RADIUS_MM,
            max_width: passage_mm,
            cos_facing: FACING_MIN_DEG.to_radians().cos(),
            cell: cell_mm,
        }
    }

    /// Stricter by a margin (2 mm wider band, 3° wider angle), so that what the
    /// generator accepts on its grid also passes [`FacingRule::exact`] on another.
    pub fn with_margin(passage_mm: f64, cell_mm: f64) -> Self {
        FacingRule {
            min_width: 2.0 * ROBOT_RADIUS_MM - 2.0,
            max_width: passage_mm,
            cos_facing: (FACING_MIN_DEG - 3.0).to_radians().cos(),
            cell: cell_mm,
        }
    }
}

/// Scans grid points (centres `(k + ½)·cell`) in `region` = `[xmin, ymin, xmax, ymax]`
/// for discs that touch two facing surfaces with a width in the rule's band; calls
/// `hit` for each (stop by returning false). With `involve`, only pairs that include a
/// shape of index ≥ `involve` count (the shapes just added).
pub(crate) fn scan_facing(
    shapes: &[ShapeKind],
    bounds: &[[f64; 4]],
    region: [f64; 4],
    rule: &FacingRule,
    involve: Option<usize>,
    mut hit: impl FnMut(GapViolation) -> bool,
) {
    let cell = rule.cell;
    // Points within tol of the nearest distance count as touched (the grid misses the
    // medial axis by up to a cell's half-diagonal, where distances differ by ≤ √2·cell).
    let tol = 1.5 * cell;
    let reach = rule.max_width / 2.0 + tol;
    let k0 = (region[0] / cell - 0.5).ceil().max(0.0) as i64;
    let k1 = (region[2] / cell - 0.5).floor() as i64;
    let j0 = (region[1] / cell - 0.5).ceil().max(0.0) as i64;
    let j1 = (region[3] / cell - 0.5).floor() as i64;
    let mut near: Vec<(usize, f64)> = Vec::with_capacity(8);
    for j in j0..=j1 {
        let y = (j as f64 + 0.5) * cell;
        for k in k0..=k1 {
            let x = (k as f64 + 0.5) * cell;
            near.clear();
            let mut dmin = f64::INFINITY;
            for (i, (s, b)) in shapes.iter().zip(bounds).enumerate() {
                if x < b[0] - reach || x > b[2] + reach || y < b[1] - reach || y > b[3] + reach {
                    continue;
                }
                let d = s.signed_distance([x, y]);
                if d < 0.0 {
                    dmin = d;
                    break;
                }
                dmin = dmin.min(d);
                if d <= reach {
                    near.push((i, d));
                }
            }
            if dmin < rule.min_width / 2.0 - tol || dmin >= rule.max_width / 2.0 {
                continue;
            }
            near.retain(|&(_, d)| d <= dmin + tol);
            for a in 0..near.len() {
                for b in a + 1..near.len() {
                    let (ia, da) = near[a];
                    let (ib, db) = near[b];
                    if let Some(n) = involve {
                        if ia < n && ib < n {
                            continue;
                        }
                    }
                    let w = da + db;
                    if w < rule.min_width || w >= rule.max_width - 1e-6 {
                        continue;
                    }
                    let pa = nearest_point(&shapes[ia], [x, y]);
                    let pb = nearest_point(&shapes[ib], [x, y]);
                    let ua = [(x - pa[0]) / da, (y - pa[1]) / da];
                    let ub = [(x - pb[0]) / db, (y - pb[1]) / db];
                    if ua[0] * ub[0] + ua[1] * ub[1] <= rule.cos_facing {
                        let v = GapViolation {
                            shapes: [ia.min(ib), ia.max(ib)],
                            width_mm: w,
                            at: [x, y],
                        };
                        if !hit(v) {
                            return;
                        }
                    }
                }
            }
        }
    }
}

/// The narrowest passable gap of a world: over all pairs of obstacles at least
/// [`CREVICE_MAX_MM`] apart, the shortest whose closest-point segment no third obstacle
/// blocks (exact distances; blocking sampled every 1 mm). `None` for fewer than two
/// obstacles or when every such segment is blocked.
pub fn narrowest_passage(world: &World) -> Option<Passage> {
    let shapes: Vec<ShapeKind> = world.shapes.iter().map(|s| s.kind).collect();
    narrowest_passage_of(&shapes)
}

pub(crate) fn narrowest_passage_of(shapes: &[ShapeKind]) -> Option<Passage> {
    let bounds: Vec<[f64; 4]> = shapes.iter().map(|s| s.bounds()).collect();
    let mut pairs = Vec::new();
    for i in 0..shapes.len() {
        for j in i + 1..shapes.len() {
            let (d, pa, pb) = closest_points(&shapes[i], &shapes[j]);
            if d >= CREVICE_MAX_MM {
                pairs.push((d, i, j, pa, pb));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    pairs
        .into_iter()
        .find(|&(_, i, j, pa, pb)| segment_clear(shapes, &bounds, [i, j], pa, pb))
        .map(|(d, i, j, pa, pb)| Passage {
            shapes: [i, j],
            width_mm: d,
            ends: [pa, pb],
        })
}

/// Every break of the passage rule for passage width `passage_mm` (see the module
/// notes): pinches in `[CREVICE_MAX_MM, passage_mm)` that no third obstacle blocks, and
/// facing surfaces with room for the robot but less than `passage_mm`, sampled on a
/// `cell_mm` grid over the map (2 mm is a good step: ~10 ms for an 800 mm map).
/// At most one violation per pair of obstacles (the narrowest found), sorted by pair.
pub fn gap_violations(world: &World, passage_mm: f64, cell_mm: f64) -> Vec<GapViolation> {
    let shapes: Vec<ShapeKind> = world.shapes.iter().map(|s| s.kind).collect();
    let bounds: Vec<[f64; 4]> = shapes.iter().map(|s| s.bounds()).collect();
    let mut found: Vec<GapViolation> = Vec::new();
    let mut add = |v: GapViolation| match found.iter_mut().find(|f| f.shapes == v.shapes) {
        Some(f) if v.width_mm < f.width_mm => *f = v,
        Some(_) => {}
        None => found.push(v),
    };
    for i in 0..shapes.len() {
        for j in i + 1..shapes.len() {
            let (d, pa, pb) = closest_points(&shapes[i], &shapes[j]);
            if (CREVICE_MAX_MM..passage_mm).contains(&d)
                && segment_clear(&shapes, &bounds, [i, j], pa, pb)
            {
                add(GapViolation {
                    shapes: [i, j],
                    width_mm: d,
                    at: [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0],
                });
            }
        }
    }
    let rule = FacingRule::exact(passage_mm, cell_mm);
    let region = [0.0, 0.0, world.size_mm[0], world.size_mm[1]];
    scan_facing(&shapes, &bounds, region, &rule, None, |v| {
        add(v);
        true
    });
    found.sort_by_key(|v| v.shapes);
    found
}
