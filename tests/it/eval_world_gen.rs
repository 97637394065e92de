//! Generated worlds (`gridfuse world-gen`): valid, deterministic, varied, and each kind
//! of its own character; the reachable-space raster and the passage-rule checker on
//! hand-made worlds.

use crate::common;

use std::path::Path;

use gridfuse::eval::reachable::{clear_space, reachable_space};
use gridfuse::eval::world_gen::{
    gap_violations, generate, narrowest_passage, GenConfig, GeneratedWorld, WorldKind,
    MIN_REACHABLE_SHARE, START_CLEARANCE_MM,
};
use gridfuse::robot::Pose;
use gridfuse::world::{Shape, ShapeKind, World};
use gridfuse::Error;

const SEEDS: u64 = 40;

fn gen(kind: WorldKind, seed: u64) -> GeneratedWorld {
    generate(&GenConfig {
        kind,
        seed,
        ..GenConfig::default()
    })
    .unwrap_or_else(|e| panic!("{kind} seed {seed}: {e}"))
}

fn count(v: &[bool]) -> usize {
    v.iter().filter(|b| **b).count()
}

/// Points every ~0.5 mm on the outline of a shape.
fn outline(kind: &ShapeKind) -> Vec<[f64; 2]> {
    match *kind {
        ShapeKind::Circle { center, radius } => {
            let n = (std::f64::consts::TAU * radius / 0.5).ceil() as usize;
            (0..n)
                .map(|k| {
                    let t = k as f64 / n as f64 * std::f64::consts::TAU;
                    [center[0] + radius * t.cos(), center[1] + radius * t.sin()]
                })
                .collect()
        }
        ShapeKind::Box {
            center,
            half,
            angle,
        } => {
            let (s, c) = angle.sin_cos();
            let local = [
                [-half[0], -half[1]],
                [half[0], -half[1]],
                [half[0], half[1]],
                [-half[0], half[1]],
            ];
            let mut pts = Vec::new();
            for k in 0..4 {
                let (a, b) = (local[k], local[(k + 1) % 4]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                let n = (len / 0.5).ceil().max(1.0) as usize;
                for i in 0..n {
                    let t = i as f64 / n as f64;
                    let x = a[0] + t * (b[0] - a[0]);
                    let y = a[1] + t * (b[1] - a[1]);
                    pts.push([center[0] + c * x - s * y, center[1] + s * x + c * y]);
                }
            }
            pts
        }
    }
}

/// The distance between two shapes by sampling one's outline against the other's
/// signed distance (0 when they overlap): independent of the generator's exact one.
fn sampled_distance(a: &Shape, b: &Shape) -> f64 {
    let d = outline(&a.kind)
        .iter()
        .map(|p| b.kind.signed_distance(*p))
        .fold(f64::INFINITY, f64::min);
    let back = outline(&b.kind)
        .iter()
        .map(|p| a.kind.signed_distance(*p))
        .fold(f64::INFINITY, f64::min);
    d.min(back).max(0.0)
}

/// Distance between bounding boxes (a lower bound of the shapes' distance).
fn bounds_gap(a: &Shape, b: &Shape) -> f64 {
    let (p, q) = (a.kind.bounds(), b.kind.bounds());
    let dx = (q[0] - p[2]).max(p[0] - q[2]).max(0.0);
    let dy = (q[1] - p[3]).max(p[1] - q[3]).max(0.0);
    dx.hypot(dy)
}

/// Checks every guarantee of one generated world; returns its pairwise distances.
fn check_world(g: &GeneratedWorld, kind: WorldKind, seed: u64) {
    let what = format!("{kind} seed {seed}");
    let w = &g.world;

    // The file reads back into the same world, and says what made it.
    let mut back =
        World::parse(&g.toml, Path::new("gen.toml")).unwrap_or_else(|e| panic!("{what}: {e}"));
    back.path = None;
    assert_eq!(
        &back, w,
        "{what}: the TOML does not read back into the same world"
    );
    let header: String = g
        .toml
        .lines()
        .take_while(|l| l.starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n");
    assert!(header.contains("gridfuse world-gen"), "{what}: {header}");
    assert!(header.contains(&format!("kind {kind}")), "{what}: {header}");
    assert!(
        header.contains(&format!("seed {seed},")),
        "{what}: {header}"
    );
    assert!(
        header.contains(&format!("Narrowest passage: {:.1} mm", g.min_passage_mm)),
        "{what}: {header}"
    );

    // The start is well clear of everything.
    let clearance = w
        .shapes
        .iter()
        .map(|s| s.kind.signed_distance([w.start.x, w.start.y]))
        .fold(f64::INFINITY, f64::min);
    assert!(
        clearance >= START_CLEARANCE_MM,
        "{what}: start {clearance:.1} mm from an obstacle"
    );

    // One reachable piece, holding the start, and a large share of the free space.
    let (clear, cols, rows) = clear_space(w, 5.0, 30.0);
    let (reach, rc, rr) = reachable_space(w, 5.0, 30.0);
    assert_eq!((cols, rows), (rc, rr));
    let (free, _, _) = reachable_space(w, 5.0, 0.0);
    let (n_clear, n_reach, n_free) = (count(&clear), count(&reach), count(&free));
    assert!(n_reach > 0, "{what}: nothing reachable");
    assert_eq!(
        n_reach,
        n_clear,
        "{what}: {} clear cells cut off from the start",
        n_clear - n_reach
    );
    let share = n_reach as f64 / n_free as f64;
    assert!(
        share >= MIN_REACHABLE_SHARE,
        "{what}: reachable share {share:.2}"
    );
    assert!((share - g.reachable_share).abs() < 1e-12, "{what}");

    // The passage rule: the checker finds nothing, and sampled distances between
    // obstacles are crevices or at least P.
    let p = g.passage_mm;
    let v = gap_violations(w, p, 2.5);
    assert!(v.is_empty(), "{what}: passage rule broken (P = {p}): {v:?}");
    let mut near_min = false;
    for i in 0..w.shapes.len() {
        for j in i + 1..w.shapes.len() {
            let (a, b) = (&w.shapes[i], &w.shapes[j]);
            if bounds_gap(a, b) >= p + 1.0 {
                continue;
            }
            let d = sampled_distance(a, b);
            assert!(
                !(50.0..p - 0.05).contains(&d),
                "{what}: {} and {} are {d:.2} mm apart (P = {p})",
                a.label,
                b.label
            );
            near_min |= (d - g.min_passage_mm).abs() < 0.3;
        }
    }
    assert!(
        g.min_passage_mm >= p - 1e-6,
        "{what}: narrowest {} < P {p}",
        g.min_passage_mm
    );
    assert!(
        near_min || g.min_passage_mm >= p + 1.0,
        "{what}: no pair of obstacles {} mm apart",
        g.min_passage_mm
    );

    // Ranges: sizes, radii, reflectivity; the outer walls' insets and thicknesses.
    assert_eq!(w.size_mm, [800.0, 800.0]);
    for s in &w.shapes {
        assert!(
            (0.3..=2.5).contains(&s.reflectivity),
            "{what}: {} reflectivity {}",
            s.label,
            s.reflectivity
        );
        if let ShapeKind::Circle { radius, .. } = s.kind {
            assert!(
                (12.0..=60.0).contains(&radius),
                "{what}: {} radius {radius}",
                s.label
            );
        }
    }
    for (k, s) in w.shapes[..4].iter().enumerate() {
        let ShapeKind::Box { center, half, .. } = s.kind else {
            panic!("{what}: outer wall {k} is not a wall");
        };
        let t = 2.0 * half[1];
        assert!(
            (6.0..=20.0).contains(&t),
            "{what}: outer wall {k} {t} mm thick"
        );
        // Bottom, right, top, left: distance of the outer face from the map's edge.
        let inset = match k {
            0 => center[1] - half[1],
            1 => w.size_mm[0] - center[0] - half[1],
            2 => w.size_mm[1] - center[1] - half[1],
            _ => center[0] - half[1],
        };
        assert!(
            (-1e-9..=40.0 + 1e-9).contains(&inset),
            "{what}: outer wall {k} inset {inset}"
        );
    }
    let n = g.obstacles.inner();
    assert!((2..=40).contains(&n), "{what}: {n} obstacles inside");
    assert_eq!(g.obstacles.total(), w.shapes.len());
}

#[test]
fn every_kind_gives_valid_worlds_for_many_seeds() {
    let mut wood = 0usize;
    let mut all = 0usize;
    for kind in WorldKind::ALL {
        for seed in 0..SEEDS {
            let g = gen(kind, seed);
            check_world(&g, kind, seed);
            wood += g
                .world
                .shapes
                .iter()
                .filter(|s| s.reflectivity == 1.0)
                .count();
            all += g.world.shapes.len();
        }
    }
    // Wood stays the most common material.
    let share = wood as f64 / all as f64;
    assert!(
        share > 0.4,
        "wood is {:.0} % of the obstacles",
        100.0 * share
    );
}

#[test]
fn same_config_same_bytes_and_seeds_differ() {
    for kind in WorldKind::ALL {
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..8 {
            let a = gen(kind, seed);
            let b = gen(kind, seed);
            assert_eq!(a.toml, b.toml, "{kind} seed {seed} is not deterministic");
            // Everything but the header and name must differ between seeds.
            let body: String = a
                .toml
                .lines()
                .filter(|l| !l.starts_with('#') && !l.starts_with("name"))
                .collect();
            assert!(
                seen.insert(body),
                "{kind} seed {seed} repeats an earlier seed"
            );
        }
    }
}

#[test]
fn kinds_have_their_own_character() {
    let stats = |kind| {
        let worlds: Vec<GeneratedWorld> = (0..SEEDS).map(|s| gen(kind, s)).collect();
        let mean = |f: &dyn Fn(&GeneratedWorld) -> f64| {
            worlds.iter().map(f).sum::<f64>() / worlds.len() as f64
        };
        (
            worlds.clone(),
            mean(&|g| g.obstacles.inner() as f64),
            mean(&|g| g.obstacles.inner_walls as f64),
            mean(&|g| g.min_passage_mm),
        )
    };
    let (rooms, room_n, room_walls, _) = stats(WorldKind::Room);
    let (clutter, clutter_n, _, _) = stats(WorldKind::Clutter);
    let (corridors, _, corridor_walls, corridor_min) = stats(WorldKind::Corridor);
    let (mixed, ..) = stats(WorldKind::Mixed);

    // Clutter: many obstacles, few walls; circles small and large.
    assert!(
        clutter_n > 1.6 * room_n,
        "clutter {clutter_n:.1} vs room {room_n:.1} obstacles"
    );
    assert!(
        clutter.iter().all(|g| g.obstacles.inner() >= 10),
        "a sparse clutter world"
    );
    let loose = |ws: &[GeneratedWorld]| {
        ws.iter()
            .map(|g| (g.obstacles.boxes + g.obstacles.circles) as f64)
            .sum::<f64>()
            / ws.len() as f64
    };
    let (clutter_loose, room_loose) = (loose(&clutter), loose(&rooms));
    assert!(
        clutter_loose > 2.5 * room_loose,
        "clutter {clutter_loose:.1} vs room {room_loose:.1} boxes and circles"
    );
    let radii: Vec<f64> = clutter
        .iter()
        .flat_map(|g| g.world.shapes.iter())
        .filter_map(|s| match s.kind {
            ShapeKind::Circle { radius, .. } => Some(radius),
            _ => None,
        })
        .collect();
    assert!(radii.iter().any(|r| *r <= 15.0) && radii.iter().any(|r| *r >= 50.0));
    // Rooms: inner walls in every world, some of them diagonal.
    assert!(rooms.iter().all(|g| g.obstacles.inner_walls >= 1));
    let diagonal = |s: &Shape| match s.kind {
        ShapeKind::Box { angle, .. } => {
            let a = angle.rem_euclid(std::f64::consts::FRAC_PI_2);
            a > 0.1 && a < std::f64::consts::FRAC_PI_2 - 0.1
        }
        _ => false,
    };
    let with_diagonal = rooms
        .iter()
        .filter(|g| {
            g.world.shapes[..4 + g.obstacles.inner_walls]
                .iter()
                .any(diagonal)
        })
        .count();
    assert!(
        with_diagonal >= SEEDS as usize / 2,
        "{with_diagonal} room worlds with a diagonal wall"
    );
    // Corridors: many walls and narrow passages, pinched to exactly P.
    assert!(
        corridor_walls > 2.0 * room_walls,
        "corridor {corridor_walls:.1} vs room {room_walls:.1} walls"
    );
    assert!(
        corridor_min < 121.0,
        "corridor narrowest passage {corridor_min:.1} mm on average"
    );
    assert!(corridors
        .iter()
        .all(|g| g.passage_mm <= 120.0 && (g.min_passage_mm - g.passage_mm).abs() < 1e-6));
    // Mixed: all four layouts appear.
    for layout in WorldKind::ALL {
        assert!(
            mixed.iter().any(|g| g.layout == layout),
            "mixed never made {layout}"
        );
    }
    // Passage widths vary over the allowed range.
    let ps: Vec<f64> = rooms.iter().map(|g| g.passage_mm).collect();
    assert!(ps.iter().all(|p| (90.0..=160.0).contains(p)));
    assert!(ps.iter().any(|p| *p < 110.0) && ps.iter().any(|p| *p > 140.0));
}

#[test]
fn options_are_honoured_and_checked() {
    for kind in WorldKind::ALL {
        for (size, passage) in [
            ([600.0, 1000.0], Some(70.0)),
            ([1200.0, 1200.0], Some(200.0)),
            ([500.0, 500.0], None),
        ] {
            let cfg = GenConfig {
                kind,
                seed: 5,
                size_mm: size,
                min_passage_mm: passage,
            };
            let g = generate(&cfg).unwrap_or_else(|e| panic!("{kind} {size:?} {passage:?}: {e}"));
            assert_eq!(g.world.size_mm, size);
            if let Some(p) = passage {
                assert_eq!(g.passage_mm, p);
            }
            assert!(
                gap_violations(&g.world, g.passage_mm, 2.5).is_empty(),
                "{kind} {size:?}"
            );
            assert!(g.min_passage_mm >= g.passage_mm - 1e-6);
            let mut back = World::parse(&g.toml, Path::new("gen.toml")).unwrap();
            back.path = None;
            assert_eq!(back, g.world);
        }
    }
    let bad = |cfg: GenConfig| match generate(&cfg) {
        Err(Error::Usage(m)) => m,
        other => panic!("{cfg:?} gave {other:?}"),
    };
    let m = bad(GenConfig {
        size_mm: [300.0, 800.0],
        ..GenConfig::default()
    });
    assert!(m.contains("500") && m.contains("300"), "{m}");
    let m = bad(GenConfig {
        min_passage_mm: Some(60.0),
        ..GenConfig::default()
    });
    assert!(m.contains("70") && m.contains("60"), "{m}");
    assert!("maze".parse::<WorldKind>().is_err());
    for kind in WorldKind::ALL {
        assert_eq!(kind.to_string().parse::<WorldKind>().unwrap(), kind);
    }
}

/// A walled 400 × 400 mm box with the given obstacles inside.
fn boxed(shapes: Vec<ShapeKind>) -> World {
    let mut all = vec![
        ShapeKind::wall([5.0, 5.0], [395.0, 5.0], 10.0),
        ShapeKind::wall([395.0, 5.0], [395.0, 395.0], 10.0),
        ShapeKind::wall([395.0, 395.0], [5.0, 395.0], 10.0),
        ShapeKind::wall([5.0, 395.0], [5.0, 5.0], 10.0),
    ];
    all.extend(shapes);
    let shapes = all
        .into_iter()
        .enumerate()
        .map(|(i, kind)| Shape {
            kind,
            reflectivity: 1.0,
            label: format!("s{i}"),
        })
        .collect();
    World::from_shapes("t", [400.0, 400.0], Pose::new(100.0, 100.0, 0.0), shapes)
}

#[test]
fn the_passage_checker_finds_pinches_and_tapering_channels() {
    // The shipped passage world: a 90 mm door in the inner wall.
    let w = World::builtin("passage").unwrap();
    let n = narrowest_passage(&w).unwrap();
    assert!((n.width_mm - 90.0).abs() < 1e-9, "{n:?}");
    assert_eq!(
        (
            w.shapes[n.shapes[0]].label.as_str(),
            w.shapes[n.shapes[1]].label.as_str()
        ),
        ("wall[4]", "wall[5]")
    );
    assert!(gap_violations(&w, 90.0, 2.0).is_empty());
    let v = gap_violations(&w, 100.0, 2.0);
    assert_eq!(v.len(), 1, "{v:?}");
    assert_eq!(v[0].shapes, n.shapes);

    // A box parallel to a wall: 40 mm is a crevice, 70 mm a squeeze, 120 mm a passage.
    let bx = |gap: f64| ShapeKind::Box {
        center: [200.0, 10.0 + gap + 30.0],
        half: [60.0, 30.0],
        angle: 0.0,
    };
    assert!(gap_violations(&boxed(vec![bx(40.0)]), 100.0, 2.0).is_empty());
    let v = gap_violations(&boxed(vec![bx(70.0)]), 100.0, 2.0);
    assert_eq!(v.len(), 1, "{v:?}");
    assert_eq!(v[0].shapes, [0, 4]);
    assert!((v[0].width_mm - 70.0).abs() < 1e-9);
    assert!(gap_violations(&boxed(vec![bx(120.0)]), 100.0, 2.0).is_empty());
    // A third obstacle filling the squeeze makes it no gap.
    let filler = ShapeKind::Box {
        center: [200.0, 45.0],
        half: [70.0, 36.0],
        angle: 0.0,
    };
    let v = gap_violations(&boxed(vec![bx(70.0), filler]), 100.0, 2.0);
    assert!(v.iter().all(|v| v.shapes != [0, 4]), "{v:?}");

    // A wall leaning on the floor at 20°: a tapering channel whose pinch is a crevice.
    let th = 20f64.to_radians();
    let lean = ShapeKind::wall(
        [60.0, 10.0],
        [60.0 + 200.0 * th.cos(), 10.0 + 200.0 * th.sin()],
        8.0,
    );
    let v = gap_violations(&boxed(vec![lean]), 100.0, 2.0);
    assert!(
        v.iter()
            .any(|v| v.shapes == [0, 4] && v.width_mm >= 58.0 && v.width_mm < 100.0),
        "{v:?}"
    );
    // At 60° it makes an ordinary corner.
    let th = 60f64.to_radians();
    let steep = ShapeKind::wall(
        [200.0, 10.0],
        [200.0 + 150.0 * th.cos(), 10.0 + 150.0 * th.sin()],
        8.0,
    );
    let v = gap_violations(&boxed(vec![steep]), 100.0, 2.0);
    assert!(v.is_empty(), "{v:?}");
}

#[test]
fn reachable_space_is_the_clear_space_connected_to_the_start() {
    // The passage world: the 90 mm door joins both halves at 30 mm clearance (a 30 mm
    // band of centres), not at 46 mm.
    let w = World::builtin("passage").unwrap();
    let (reach, cols, rows) = reachable_space(&w, 5.0, 30.0);
    assert_eq!((cols, rows), (160, 160));
    let at = |r: &[bool], x: f64, y: f64| r[(y / 5.0) as usize * cols + (x / 5.0) as usize];
    assert!(at(&reach, 200.0, 150.0) && at(&reach, 450.0, 600.0));
    assert!(at(&reach, 400.0, 420.0) && !at(&reach, 300.0, 420.0) && !at(&reach, 10.0, 10.0));
    let (clear, _, _) = clear_space(&w, 5.0, 30.0);
    assert_eq!(count(&reach), count(&clear));
    let (reach46, _, _) = reachable_space(&w, 5.0, 46.0);
    assert!(at(&reach46, 200.0, 150.0) && !at(&reach46, 450.0, 600.0));
    // Clearance 0: the free space inside the walls, and nothing outside them.
    let (free, _, _) = reachable_space(&w, 5.0, 0.0);
    assert!(at(&free, 400.0, 423.0 + 5.0) && !at(&free, 10.0, 10.0) && !at(&free, 250.0, 620.0));
}

#[test]
fn cli_writes_the_world_and_says_what_it_made() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w.toml");
    let png = dir.path().join("w.png");
    let (rc, stdout, stderr) = common::gridfuse(&[
        "world-gen",
        "--seed",
        "3",
        "--kind",
        "corridor",
        "--out",
        out.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]);
    assert_eq!(rc, 0, "{stderr}");
    let g = gen(WorldKind::Corridor, 3);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), g.toml);
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let line = stdout.trim();
    assert!(line.starts_with(out.to_str().unwrap()), "{line}");
    assert!(line.contains("corridor"), "{line}");
    assert!(
        line.contains(&format!("{} obstacles", g.obstacles.total())),
        "{line}"
    );
    assert!(
        line.contains(&format!("narrowest passage {:.1} mm", g.min_passage_mm)),
        "{line}"
    );
    let img = gridfuse::output::read_png(&png).unwrap();
    assert_eq!((img.width, img.height), (800, 800));
    // The file is a world the other commands take.
    World::load(&out).unwrap();

    // Size and passage options reach the generator.
    let (rc, _, stderr) = common::gridfuse(&[
        "world-gen",
        "--seed",
        "4",
        "--kind",
        "room",
        "--size-mm",
        "1000x600",
        "--min-passage-mm",
        "120",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(rc, 0, "{stderr}");
    let w = World::load(&out).unwrap();
    assert_eq!(w.size_mm, [1000.0, 600.0]);
    assert!(std::fs::read_to_string(&out)
        .unwrap()
        .contains("at least 120.0 mm wide"));

    // Bad options: one clear message, nothing written.
    let other = dir.path().join("x.toml");
    for (args, says) in [
        (vec!["--kind", "maze"], "maze"),
        (vec!["--size-mm", "800"], "WxH"),
        (vec!["--size-mm", "100x800"], "500"),
        (vec!["--min-passage-mm", "40"], "70"),
    ] {
        let mut a = vec!["world-gen", "--seed", "1", "--out", other.to_str().unwrap()];
        a.extend(args.iter().copied());
        let (rc, _, stderr) = common::gridfuse(&a);
        assert_ne!(rc, 0, "{args:?}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!other.exists());
    }
}

/// Not a check: redraws docs/worlds_generated.png, one world of each kind with its
/// reachable space shaded and the robot at the start
/// (`cargo test --release --test eval_world_gen -- --ignored`).
#[test]
#[ignore]
fn redraw_docs_picture() {
    use gridfuse::output::GreyImage;
    use gridfuse::world::TruthRaster;
    let picks = [
        (WorldKind::Room, 2),
        (WorldKind::Clutter, 1),
        (WorldKind::Corridor, 2),
        (WorldKind::Mixed, 5),
    ];
    let (px, mm_px, pad, label) = (400usize, 2.0, 10usize, 16usize);
    let mut out = GreyImage::new(picks.len() * (px + pad) + pad, px + label + 2 * pad, 255);
    for (n, (kind, seed)) in picks.into_iter().enumerate() {
        let g = gen(kind, seed);
        let r = TruthRaster::of_world(&g.world, mm_px);
        let mut img = GreyImage::from_truth(&r.cells, r.cols, r.rows);
        let (reach, cols, _) = reachable_space(&g.world, 5.0, 30.0);
        let s = g.world.start;
        for y in 0..r.rows {
            for x in 0..r.cols {
                let (mx, my) = ((x as f64 + 0.5) * mm_px, (y as f64 + 0.5) * mm_px);
                let top = (r.rows - 1 - y) as i64;
                if (mx - s.x).hypot(my - s.y) <= 29.0 {
                    img.put(x as i64, top, 110);
                } else if r.cells[y * r.cols + x] == 0
                    && reach[(my / 5.0) as usize * cols + (mx / 5.0) as usize]
                {
                    img.put(x as i64, top, 215);
                }
            }
        }
        let x = (pad + n * (px + pad)) as i64;
        out.blit(&img, x, (pad + label) as i64);
        let name = if kind == WorldKind::Mixed {
            format!(
                "mixed/{}",
                if g.layout == WorldKind::Mixed {
                    "blend".into()
                } else {
                    g.layout.to_string()
                }
            )
        } else {
            kind.to_string()
        };
        let text = format!(
            "{name} seed {seed}: P {} mm, {} obstacles",
            g.passage_mm,
            g.obstacles.total()
        );
        out.draw_text(x, pad as i64, &text, 1, 0);
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/worlds_generated.png");
    gridfuse::output::write_png(&path, &out).unwrap();
}
