//! What each kind of world is made of: proposals that the [`Builder`] keeps or drops.
//!
//! Walls that meet (partitions on the outer walls, maze walls at their nodes) have
//! end points on a ¼ mm grid and thicknesses on a ½ mm grid, so door widths come out
//! exact; free-standing rotated pieces are rounded to 0.1 mm and 0.1°.

use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::builder::{Builder, Palette, Spec};

/// Rounded to 0.1 (and never −0).
pub(crate) fn q1(v: f64) -> f64 {
    (v * 10.0).round() / 10.0 + 0.0
}

/// Rounded to 0.5.
fn q_half(v: f64) -> f64 {
    (v * 2.0).round() / 2.0 + 0.0
}

fn q_pt(p: [f64; 2]) -> [f64; 2] {
    [q1(p[0]), q1(p[1])]
}

/// A uniform draw in [lo, hi] (lo when the range is empty).
fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.gen_range(lo..=hi)
    } else {
        lo
    }
}

/// A wall thickness, mm: 6–20 on a ½ mm grid.
fn thickness(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    q_half(uniform(rng, lo, hi))
}

/// The outer walls: per side an inset of 0–40 mm from the map's edge and a thickness of
/// 6–20 mm; mostly wood. Returns the walls and the free rectangle inside them.
pub(crate) fn outer_walls(
    rng: &mut ChaCha8Rng,
    palette: &Palette,
    size: [f64; 2],
) -> (Vec<Spec>, [f64; 4]) {
    // Left, bottom, right, top. A third of the worlds keep one inset and thickness.
    let same = rng.gen_bool(1.0 / 3.0);
    let mut inset = [0.0; 4];
    let mut thick = [0.0; 4];
    for k in 0..4 {
        if same && k > 0 {
            inset[k] = inset[0];
            thick[k] = thick[0];
        } else {
            inset[k] = if rng.gen_bool(0.2) {
                0.0
            } else {
                rng.gen_range(1..=40) as f64
            };
            thick[k] = thickness(rng, 6.0, 20.0);
        }
    }
    let xl = inset[0] + thick[0] / 2.0;
    let yb = inset[1] + thick[1] / 2.0;
    let xr = size[0] - inset[2] - thick[2] / 2.0;
    let yt = size[1] - inset[3] - thick[3] / 2.0;
    let corners = [[xl, yb], [xr, yb], [xr, yt], [xl, yt]];
    let mut walls = Vec::new();
    // Bottom, right, top, left: from corner k to corner k + 1.
    for (k, side) in [1usize, 2, 3, 0].iter().enumerate() {
        let material = if rng.gen_bool(0.25) {
            palette.pick(rng)
        } else {
            0
        };
        walls.push(Spec::Wall {
            from: corners[k],
            to: corners[(k + 1) % 4],
            thickness: thick[*side],
            material,
            outer: true,
        });
    }
    let arena = [
        xl + thick[0] / 2.0,
        yb + thick[1] / 2.0,
        xr - thick[2] / 2.0,
        yt - thick[3] / 2.0,
    ];
    (walls, arena)
}

/// One side of the arena: a point on it at `u` along it, the inward direction, the
/// arena's extent inward and along.
struct Side {
    base: [f64; 2],
    inward: [f64; 2],
    along: [f64; 2],
    depth: f64,
    length: f64,
}

/// Side `k` (0 bottom, 1 top, 2 left, 3 right) at fraction `f` along it, the point put
/// on the ¼ mm grid.
fn side(arena: [f64; 4], k: usize, f: f64) -> Side {
    let [x0, y0, x1, y1] = arena;
    let (w, h) = (x1 - x0, y1 - y0);
    let quarter = |v: f64| (v * 4.0).round() / 4.0 + 0.0;
    match k {
        0 => Side {
            base: [quarter(x0 + f * w), y0],
            inward: [0.0, 1.0],
            along: [1.0, 0.0],
            depth: h,
            length: w,
        },
        1 => Side {
            base: [quarter(x0 + f * w), y1],
            inward: [0.0, -1.0],
            along: [1.0, 0.0],
            depth: h,
            length: w,
        },
        2 => Side {
            base: [x0, quarter(y0 + f * h)],
            inward: [1.0, 0.0],
            along: [0.0, 1.0],
            depth: w,
            length: h,
        },
        _ => Side {
            base: [x1, quarter(y0 + f * h)],
            inward: [-1.0, 0.0],
            along: [0.0, 1.0],
            depth: w,
            length: h,
        },
    }
}

fn add(p: [f64; 2], d: [f64; 2], t: f64) -> [f64; 2] {
    [p[0] + d[0] * t, p[1] + d[1] * t]
}

fn wall(b: &mut Builder, from: [f64; 2], to: [f64; 2], t: f64) -> Spec {
    let material = b.palette.pick(&mut b.rng);
    Spec::Wall {
        from,
        to,
        thickness: t,
        material,
        outer: false,
    }
}

/// A partition from an outer wall into the arena: a stub with a free end, an L (a stub
/// with a 90° bend: two concave corners), or a wall across the arena with a door.
fn partition(b: &mut Builder) -> Option<Vec<Spec>> {
    let rng = &mut b.rng;
    let k = rng.gen_range(0..4);
    let f = rng.gen_range(0.2..0.8);
    let s = side(b.arena, k, f);
    let t = thickness(rng, 6.0, 20.0);
    let shape: f64 = rng.gen();
    // Lengths on the ½ mm grid keep the end points on the ¼ mm grid.
    if shape < 0.45 {
        let len = q_half(s.depth * rng.gen_range(0.3..0.72));
        let to = add(s.base, s.inward, len);
        Some(vec![wall(b, s.base, to, t)])
    } else if shape < 0.75 {
        let l1 = q_half(s.depth * rng.gen_range(0.25..0.6));
        let l2 = q_half(uniform(rng, 80.0, 0.45 * s.length));
        let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        let corner = add(s.base, s.inward, l1);
        let end = add(corner, s.along, sign * l2);
        let m = b.palette.pick(&mut b.rng);
        let w = |from, to| Spec::Wall {
            from,
            to,
            thickness: t,
            material: m,
            outer: false,
        };
        Some(vec![w(s.base, corner), w(corner, end)])
    } else {
        // Across, with a door at least P wide; stubs of at least 30 mm.
        let door = (b.passage + rng.gen_range(0.0..60.0)).ceil();
        let lo = 30.0 + t / 2.0 + door / 2.0;
        let hi = s.depth - lo;
        if hi <= lo {
            return None;
        }
        let c = q_half(rng.gen_range(lo..hi));
        let a = add(s.base, s.inward, c - door / 2.0 - t / 2.0);
        let z = add(s.base, s.inward, c + door / 2.0 + t / 2.0);
        let end = add(s.base, s.inward, s.depth);
        let m = b.palette.pick(&mut b.rng);
        let w = |from, to| Spec::Wall {
            from,
            to,
            thickness: t,
            material: m,
            outer: false,
        };
        Some(vec![w(s.base, a), w(z, end)])
    }
}

/// A diagonal wall: free-standing at 20–70° (or 110–160°), or leaning off an outer
/// wall at 45–80° to it (sharper would make a tapering channel).
fn diagonal(b: &mut Builder) -> Option<Vec<Spec>> {
    let [x0, y0, x1, y1] = b.arena;
    let rng = &mut b.rng;
    let t = thickness(rng, 6.0, 16.0);
    if rng.gen_bool(0.5) {
        let len = rng.gen_range(120.0..320.0);
        let deg: f64 = rng.gen_range(20.0..70.0) + if rng.gen_bool(0.5) { 90.0 } else { 0.0 };
        let (s, c) = deg.to_radians().sin_cos();
        let ex = (c * len / 2.0).abs();
        let ey = (s * len / 2.0).abs();
        let cx = uniform(rng, x0 + ex + 40.0, x1 - ex - 40.0);
        let cy = uniform(rng, y0 + ey + 40.0, y1 - ey - 40.0);
        let from = q_pt([cx - c * len / 2.0, cy - s * len / 2.0]);
        let to = q_pt([cx + c * len / 2.0, cy + s * len / 2.0]);
        let w = wall(b, from, to, t);
        // Free-standing: touching nothing.
        (!b.touches(&w, false)).then(|| vec![w])
    } else {
        let k = rng.gen_range(0..4);
        let sd = side(b.arena, k, rng.gen_range(0.15..0.85));
        let alpha = rng.gen_range(45.0f64..80.0).to_radians();
        let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        let len = uniform(rng, 100.0, 0.5 * sd.depth);
        let dir = [
            sd.inward[0] * alpha.sin() + sign * sd.along[0] * alpha.cos(),
            sd.inward[1] * alpha.sin() + sign * sd.along[1] * alpha.cos(),
        ];
        let to = q_pt(add(sd.base, dir, len));
        let w = wall(b, sd.base, to, t);
        // Leaning on its outer wall only.
        (!b.touches(&w, true)).then(|| vec![w])
    }
}

/// How an obstacle is placed.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Anywhere in the arena.
    Free,
    /// Against an outer wall: touching it or a crevice (3–45 mm) away, parallel to it.
    NearWall,
    /// Overlapping an inner obstacle already placed (compound, concave shapes).
    Cluster,
}

/// What sort of obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Sort {
    Box,
    Circle,
    Stub,
}

/// A box, a circle (radius 12–60 mm, a third of them small: 12–20 mm) or a short
/// wall, placed by `mode`. `small` draws smaller boxes (clutter).
fn obstacle(b: &mut Builder, sort: Sort, mode: Mode, small: bool) -> Option<Vec<Spec>> {
    let [x0, y0, x1, y1] = b.arena;
    let material = b.palette.pick(&mut b.rng);
    let rng = &mut b.rng;
    // The shape first: a box's size, a circle's radius, a short wall's length and
    // thickness; then where it goes.
    let (size, radius, t) = match sort {
        Sort::Box => {
            let hi = if small { 120 } else { 150 };
            let lo = if small { 20 } else { 30 };
            (
                [rng.gen_range(lo..=hi) as f64, rng.gen_range(lo..=hi) as f64],
                0.0,
                0.0,
            )
        }
        Sort::Circle => {
            let r = if rng.gen_bool(1.0 / 3.0) {
                rng.gen_range(12.0..=20.0)
            } else {
                rng.gen_range(20.0..=60.0)
            };
            ([0.0; 2], q_half(r), 0.0)
        }
        Sort::Stub => (
            [rng.gen_range(40..=160) as f64, 0.0],
            0.0,
            thickness(rng, 6.0, 20.0),
        ),
    };
    let (center, angle_deg) = match mode {
        Mode::Free => {
            let deg = if sort == Sort::Box && rng.gen_bool(0.35) {
                0.0
            } else {
                q1(rng.gen_range(0.0..180.0))
            };
            let r = match sort {
                Sort::Box => size[0].hypot(size[1]) / 2.0,
                Sort::Circle => radius,
                Sort::Stub => size[0] / 2.0 + t,
            };
            (
                [
                    uniform(rng, x0 + r + 5.0, x1 - r - 5.0),
                    uniform(rng, y0 + r + 5.0, y1 - r - 5.0),
                ],
                deg,
            )
        }
        Mode::NearWall => {
            let k = rng.gen_range(0..4);
            let f = rng.gen_range(0.08..0.92);
            let sd = side(b.arena, k, f);
            let gap = if rng.gen_bool(0.3) {
                0.0
            } else {
                rng.gen_range(3..=45) as f64
            };
            // Depth of the obstacle across the wall's face.
            let (deg, across) = match sort {
                Sort::Box => {
                    // Box x along the wall.
                    let deg = if sd.along[0] != 0.0 { 0.0 } else { 90.0 };
                    (deg, size[1])
                }
                Sort::Circle => (0.0, 2.0 * radius),
                Sort::Stub => (if sd.along[0] != 0.0 { 0.0 } else { 90.0 }, t),
            };
            (q_pt(add(sd.base, sd.inward, gap + across / 2.0)), deg)
        }
        Mode::Cluster => {
            let inner: Vec<usize> = b
                .specs
                .iter()
                .enumerate()
                .filter(|(_, s)| !matches!(s, Spec::Wall { .. }))
                .map(|(i, _)| i)
                .collect();
            let &i = inner.choose(rng)?;
            let other = b.specs[i].kind();
            // A point on the other's outline, seen from its centre at a random angle.
            let th = rng.gen_range(0.0..std::f64::consts::TAU);
            let oc = match other {
                crate::world::ShapeKind::Box { center, .. }
                | crate::world::ShapeKind::Circle { center, .. } => center,
            };
            let far = add(oc, [th.cos(), th.sin()], 400.0);
            let rim = super::gaps::nearest_point(&other, far);
            let deg = q1(rng.gen_range(0.0..180.0));
            (q_pt(rim), deg)
        }
    };
    let spec = match sort {
        Sort::Box => Spec::Rect {
            center,
            size,
            angle_deg,
            material,
        },
        Sort::Circle => Spec::Circle {
            center,
            radius,
            material,
        },
        Sort::Stub => {
            let (s, c) = angle_deg.to_radians().sin_cos();
            let h = size[0] / 2.0;
            let from = q_pt([center[0] - c * h, center[1] - s * h]);
            let to = q_pt([center[0] + c * h, center[1] + s * h]);
            Spec::Wall {
                from,
                to,
                thickness: t,
                material,
                outer: false,
            }
        }
    };
    // Inner obstacles stay in the arena (their centre inside it).
    let kc = match spec.kind() {
        crate::world::ShapeKind::Box { center, .. }
        | crate::world::ShapeKind::Circle { center, .. } => center,
    };
    let inside = kc[0] > x0 && kc[0] < x1 && kc[1] > y0 && kc[1] < y1;
    // Free ones stand apart; the others touch what they were put against.
    (inside && !(mode == Mode::Free && b.touches(&spec, false))).then_some(vec![spec])
}

fn draw_sort(rng: &mut ChaCha8Rng, stubs: bool) -> Sort {
    let r: f64 = rng.gen();
    if r < 0.45 {
        Sort::Box
    } else if r < 0.85 || !stubs {
        Sort::Circle
    } else {
        Sort::Stub
    }
}

fn draw_mode(rng: &mut ChaCha8Rng, near: f64, cluster: f64) -> Mode {
    let r: f64 = rng.gen();
    if r < near {
        Mode::NearWall
    } else if r < near + cluster {
        Mode::Cluster
    } else {
        Mode::Free
    }
}

/// How many obstacles a world of this arena area gets, for `n` at 800 × 800 mm.
fn scaled(b: &Builder, n: usize) -> usize {
    let area = (b.arena[2] - b.arena[0]) * (b.arena[3] - b.arena[1]);
    ((n as f64) * (area / (760.0 * 760.0)).clamp(0.4, 2.5)).round() as usize
}

/// Rooms: 1–3 partitions (stubs, L-shapes, walls with doors), 1–2 diagonal walls and
/// 2–6 boxes and circles.
pub(crate) fn room(b: &mut Builder) {
    let n = b.rng.gen_range(1..=3);
    for _ in 0..n {
        b.place(30, partition);
    }
    let n = b.rng.gen_range(1..=2);
    for _ in 0..n {
        b.place(30, diagonal);
    }
    let n = {
        let k = b.rng.gen_range(2..=6);
        scaled(b, k)
    }
    .max(2);
    for _ in 0..n {
        b.place(30, |b| {
            let sort = draw_sort(&mut b.rng, false);
            let mode = draw_mode(&mut b.rng, 0.25, 0.0);
            obstacle(b, sort, mode, false)
        });
    }
}

/// Clutter: an open room (sometimes one partition stub) with many obstacles of all
/// sorts, a third against the walls, some overlapping each other.
pub(crate) fn clutter(b: &mut Builder) {
    if b.rng.gen_bool(0.3) {
        b.place(20, partition);
    }
    let n = {
        let k = b.rng.gen_range(16..=30);
        scaled(b, k)
    }
    .clamp(3, 36);
    for _ in 0..n {
        b.place(25, |b| {
            let sort = draw_sort(&mut b.rng, true);
            let mode = draw_mode(&mut b.rng, 0.3, 0.15);
            obstacle(b, sort, mode, true)
        });
    }
}

/// A blend: room partitions and a diagonal with clutter in between.
pub(crate) fn blend(b: &mut Builder) {
    let n = b.rng.gen_range(1..=2);
    for _ in 0..n {
        b.place(30, partition);
    }
    if b.rng.gen_bool(0.6) {
        b.place(30, diagonal);
    }
    let n = {
        let k = b.rng.gen_range(8..=16);
        scaled(b, k)
    };
    for _ in 0..n {
        b.place(25, |b| {
            let sort = draw_sort(&mut b.rng, true);
            let mode = draw_mode(&mut b.rng, 0.3, 0.1);
            obstacle(b, sort, mode, true)
        });
    }
}

/// One opening of the maze: no wall, or a door of some width centred at some place.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Edge {
    Closed,
    Open,
    /// Door width and centre (coordinate along the line), mm.
    Door(f64, f64),
}

/// Corridors: a maze on a jittered grid of cells (a random depth-first spanning tree:
/// winding corridors with dead-end branches, plus a loop or two), walls between cells
/// that the tree does not join, doors narrowed to the passage width P (at least one
/// pinch of exactly P), boxes that pinch corridors to P, and 45° chamfers in corners.
/// Returns false when the arena is too small for two cells.
pub(crate) fn corridor(b: &mut Builder) -> bool {
    let [x0, y0, x1, y1] = b.arena;
    let rng = &mut b.rng;
    let tw = thickness(rng, 6.0, 16.0);
    // Corridors 60–120 mm wider than P: room for a pinch door with 20 mm stubs
    // even where the jittered grid narrows a cell by 16 %.
    let s_min = b.passage + 60.0 + tw;
    let s = uniform(rng, s_min, s_min + 60.0);
    let cells = |extent: f64| -> usize {
        let n = (extent / s).round().max(1.0) as usize;
        n.min((extent / s_min).floor().max(1.0) as usize).min(6)
    };
    let (nc, nr) = (cells(x1 - x0), cells(y1 - y0));
    if nc * nr < 2 {
        return false;
    }
    let lines = |rng: &mut ChaCha8Rng, lo: f64, hi: f64, n: usize| -> Vec<f64> {
        let step = (hi - lo) / n as f64;
        (0..=n)
            .map(|i| {
                if i == 0 {
                    lo
                } else if i == n {
                    hi
                } else {
                    q_half(lo + step * (i as f64 + rng.gen_range(-0.08..0.08)))
                }
            })
            .collect()
    };
    let xs = lines(rng, x0, x1, nc);
    let ys = lines(rng, y0, y1, nr);

    // Edges: v[i][j] on line x = xs[i] (i in 1..nc) between cells (i-1, j) and (i, j);
    // h[j][i] on line y = ys[j] (j in 1..nr) between cells (i, j-1) and (i, j).
    let mut v = vec![vec![Edge::Closed; nr]; nc + 1];
    let mut h = vec![vec![Edge::Closed; nc]; nr + 1];
    let mut seen = vec![false; nc * nr];
    let start = rng.gen_range(0..nc * nr);
    let mut stack = vec![start];
    seen[start] = true;
    while let Some(&cell) = stack.last() {
        let (i, j) = (cell % nc, cell / nc);
        let mut next = Vec::new();
        if i > 0 && !seen[cell - 1] {
            next.push(0);
        }
        if i + 1 < nc && !seen[cell + 1] {
            next.push(1);
        }
        if j > 0 && !seen[cell - nc] {
            next.push(2);
        }
        if j + 1 < nr && !seen[cell + nc] {
            next.push(3);
        }
        let Some(&dir) = next.choose(rng) else {
            stack.pop();
            continue;
        };
        let to = match dir {
            0 => {
                v[i][j] = Edge::Open;
                cell - 1
            }
            1 => {
                v[i + 1][j] = Edge::Open;
                cell + 1
            }
            2 => {
                h[j][i] = Edge::Open;
                cell - nc
            }
            _ => {
                h[j + 1][i] = Edge::Open;
                cell + nc
            }
        };
        seen[to] = true;
        stack.push(to);
    }
    // Loops: open a few more interior edges.
    let mut closed: Vec<(bool, usize, usize)> = Vec::new();
    for (i, col) in v.iter().enumerate().take(nc).skip(1) {
        for (j, e) in col.iter().enumerate() {
            if *e == Edge::Closed {
                closed.push((true, i, j));
            }
        }
    }
    for (j, row) in h.iter().enumerate().take(nr).skip(1) {
        for (i, e) in row.iter().enumerate() {
            if *e == Edge::Closed {
                closed.push((false, i, j));
            }
        }
    }
    closed.shuffle(rng);
    let extra = rng.gen_range(0..=(nc * nr / 5).max(1)).min(closed.len());
    for &(vert, i, j) in &closed[..extra] {
        if vert {
            v[i][j] = Edge::Open;
        } else {
            h[j][i] = Edge::Open;
        }
    }
    // Doors: most openings get one; the first is a pinch of exactly P.
    let p = b.passage;
    let mut pinched = false;
    let mut door = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| -> Edge {
        let len = hi - lo;
        let room = len - tw - 40.0; // stubs of at least 20 mm on both sides
        if room < p || (pinched && rng.gen_bool(0.6)) {
            return Edge::Open;
        }
        let width = if !pinched || rng.gen_bool(0.3) {
            p
        } else {
            uniform(rng, p + 10.0, room).floor()
        };
        pinched |= width == p;
        let half = width / 2.0 + tw / 2.0 + 20.0;
        let c = q_half(uniform(rng, lo + half, hi - half));
        Edge::Door(width, c)
    };
    for i in 1..nc {
        for j in 0..nr {
            if v[i][j] == Edge::Open {
                v[i][j] = door(rng, ys[j], ys[j + 1]);
            }
        }
    }
    for j in 1..nr {
        for i in 0..nc {
            if h[j][i] == Edge::Open {
                h[j][i] = door(rng, xs[i], xs[i + 1]);
            }
        }
    }

    // Walls: the solid runs along each interior line, merged.
    let mut maze = Vec::new();
    let mut runs = |edges: &[Edge], nodes: &[f64], at: &dyn Fn(f64) -> [f64; 2]| {
        let mut solid: Vec<(f64, f64)> = Vec::new();
        let mut push = |a: f64, z: f64| match solid.last_mut() {
            Some(last) if last.1 == a => last.1 = z,
            _ => solid.push((a, z)),
        };
        for (k, e) in edges.iter().enumerate() {
            let (a, z) = (nodes[k], nodes[k + 1]);
            match *e {
                Edge::Closed => push(a, z),
                Edge::Open => {}
                Edge::Door(w, c) => {
                    push(a, c - w / 2.0 - tw / 2.0);
                    push(c + w / 2.0 + tw / 2.0, z);
                }
            }
        }
        for (a, z) in solid {
            maze.push((at(a), at(z)));
        }
    };
    for (i, col) in v.iter().enumerate().take(nc).skip(1) {
        let x = xs[i];
        runs(col, &ys, &|y| [x, y]);
    }
    for (j, row) in h.iter().enumerate().take(nr).skip(1) {
        let y = ys[j];
        runs(row, &xs, &|x| [x, y]);
    }
    let m = b.palette.pick(&mut b.rng);
    let group: Vec<Spec> = maze
        .into_iter()
        .map(|(from, to)| Spec::Wall {
            from,
            to,
            thickness: tw,
            // A few walls of another material.
            material: if b.rng.gen_bool(0.2) {
                b.palette.pick(&mut b.rng)
            } else {
                m
            },
            outer: false,
        })
        .collect();
    if !b.try_add(&group) {
        return false;
    }

    // A cell's free rectangle (inside the walls around it).
    let cell_rect = |i: usize, j: usize| -> [f64; 4] {
        let inset = |k: usize, n: usize| if k == 0 || k == n { 0.0 } else { tw / 2.0 };
        [
            xs[i] + inset(i, nc),
            ys[j] + inset(j, nr),
            xs[i + 1] - inset(i + 1, nc),
            ys[j + 1] - inset(j + 1, nr),
        ]
    };
    // Is side k (0 left, 1 right, 2 bottom, 3 top) of cell (i, j) a whole wall?
    let solid = |i: usize, j: usize, k: usize| -> bool {
        match k {
            0 => i == 0 || v[i][j] == Edge::Closed,
            1 => i + 1 == nc || v[i + 1][j] == Edge::Closed,
            2 => j == 0 || h[j][i] == Edge::Closed,
            _ => j + 1 == nr || h[j + 1][i] == Edge::Closed,
        }
    };
    // Pinch boxes: against a cell's side, leaving exactly P to the opposite side.
    let n = b.rng.gen_range(1..=3);
    for _ in 0..n {
        b.place(12, |b| {
            let rng = &mut b.rng;
            let (i, j) = (rng.gen_range(0..nc), rng.gen_range(0..nr));
            let r = cell_rect(i, j);
            let k = rng.gen_range(0..4);
            if !solid(i, j, k) {
                return None;
            }
            let along = rng.gen_range(30.0..80.0f64).round();
            let material = b.palette.pick(&mut b.rng);
            let rng = &mut b.rng;
            let (w, hgt) = (r[2] - r[0], r[3] - r[1]);
            let spec = |center: [f64; 2], size: [f64; 2]| Spec::Rect {
                center,
                size,
                angle_deg: 0.0,
                material,
            };
            // The box reaches back to the wall's centre line (or the arena's face).
            let back = |edge_k: usize, n: usize| {
                if edge_k == 0 || edge_k == n {
                    0.0
                } else {
                    tw / 2.0
                }
            };
            match k {
                0 | 1 => {
                    let depth = w - p;
                    if depth < 15.0 || hgt < along + 40.0 {
                        return None;
                    }
                    let y = q_half(uniform(
                        rng,
                        r[1] + along / 2.0 + 20.0,
                        r[3] - along / 2.0 - 20.0,
                    ));
                    let bk = if k == 0 { back(i, nc) } else { back(i + 1, nc) };
                    let size = [depth + bk, along];
                    let x = if k == 0 {
                        r[0] - bk + size[0] / 2.0
                    } else {
                        r[2] + bk - size[0] / 2.0
                    };
                    Some(vec![spec([x, y], size)])
                }
                _ => {
                    let depth = hgt - p;
                    if depth < 15.0 || w < along + 40.0 {
                        return None;
                    }
                    let x = q_half(uniform(
                        rng,
                        r[0] + along / 2.0 + 20.0,
                        r[2] - along / 2.0 - 20.0,
                    ));
                    let bk = if k == 2 { back(j, nr) } else { back(j + 1, nr) };
                    let size = [along, depth + bk];
                    let y = if k == 2 {
                        r[1] - bk + size[1] / 2.0
                    } else {
                        r[3] + bk - size[1] / 2.0
                    };
                    Some(vec![spec([x, y], size)])
                }
            }
        });
    }
    // Chamfers: a 45° wall across an inner corner of a cell.
    let n = b.rng.gen_range(0..=3);
    for _ in 0..n {
        b.place(12, |b| {
            let rng = &mut b.rng;
            let (i, j) = (rng.gen_range(0..nc), rng.gen_range(0..nr));
            let r = cell_rect(i, j);
            let (right, top) = (rng.gen_bool(0.5), rng.gen_bool(0.5));
            if !(solid(i, j, right as usize) && solid(i, j, 2 + top as usize)) {
                return None;
            }
            let a = rng.gen_range(50.0..90.0f64).round();
            let cx = if right { r[2] } else { r[0] };
            let cy = if top { r[3] } else { r[1] };
            let sx = if right { -1.0 } else { 1.0 };
            let sy = if top { -1.0 } else { 1.0 };
            Some(vec![wall(b, [cx + sx * a, cy], [cx, cy + sy * a], tw)])
        });
    }
    // A free obstacle or two in the corridors.
    let n = b.rng.gen_range(0..=2);
    for _ in 0..n {
        b.place(20, |b| {
            let sort = if b.rng.gen_bool(0.5) {
                Sort::Circle
            } else {
                Sort::Box
            };
            obstacle(b, sort, Mode::Free, true)
        });
    }
    true
}
