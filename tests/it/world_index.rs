//! The obstacle index: the same answers as a linear scan over every obstacle (same
//! hit, same tie-breaking: lowest distance, then lowest shape index), on random worlds
//! and rays; and the speed it is there for (10 000 obstacles).

use std::time::Instant;

use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::{IrModel, Pose};
use gridfuse::world::{Shape, ShapeKind, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn shape(kind: ShapeKind, i: usize) -> Shape {
    Shape {
        kind,
        reflectivity: 1.0 + (i % 3) as f64 * 0.5,
        label: format!("s[{i}]"),
    }
}

/// A random world: walls round the edge, boxes (some at quarter turns, some rotated),
/// circles, a few exact duplicates (ties) and shapes that touch.
fn random_world(rng: &mut ChaCha8Rng, n: usize) -> World {
    let size = [rng.gen_range(200.0..3000.0), rng.gen_range(200.0..3000.0)];
    let mut shapes = vec![
        ShapeKind::wall([0.0, 0.0], [size[0], 0.0], 10.0),
        ShapeKind::wall([size[0], 0.0], [size[0], size[1]], 10.0),
        ShapeKind::wall([size[0], size[1]], [0.0, size[1]], 10.0),
        ShapeKind::wall([0.0, size[1]], [0.0, 0.0], 10.0),
    ];
    while shapes.len() < n {
        let c = [rng.gen_range(0.0..size[0]), rng.gen_range(0.0..size[1])];
        let k = match rng.gen_range(0..6) {
            0 | 1 => ShapeKind::Circle {
                center: c,
                radius: rng.gen_range(0.5..40.0),
            },
            2 => ShapeKind::Box {
                center: c,
                half: [rng.gen_range(0.5..60.0), rng.gen_range(0.5..60.0)],
                angle: f64::from(rng.gen_range(0..4)) * std::f64::consts::FRAC_PI_2,
            },
            3 => ShapeKind::Box {
                center: c,
                half: [rng.gen_range(0.5..60.0), rng.gen_range(0.5..60.0)],
                angle: rng.gen_range(-4.0..4.0),
            },
            4 => {
                let to = [
                    (c[0] + rng.gen_range(-400.0..400.0)).clamp(0.0, size[0]),
                    (c[1] + rng.gen_range(-400.0..400.0)).clamp(0.0, size[1]),
                ];
                if to == c {
                    continue;
                }
                ShapeKind::wall(c, to, rng.gen_range(1.0..20.0))
            }
            _ => match shapes.last() {
                // A duplicate of an earlier shape: rays hit both at the same t.
                Some(&prev) => prev,
                None => continue,
            },
        };
        shapes.push(k);
    }
    let shapes = shapes
        .into_iter()
        .enumerate()
        .map(|(i, k)| shape(k, i))
        .collect();
    World::from_shapes(
        "random",
        size,
        Pose::new(size[0] / 2.0, size[1] / 2.0, 0.0),
        shapes,
    )
}

/// A random query point: anywhere in and around the world, on an obstacle's centre,
/// or on a grid-friendly round number (cell boundaries are likely there).
fn random_point(rng: &mut ChaCha8Rng, w: &World) -> [f64; 2] {
    match rng.gen_range(0..4) {
        0 => {
            let s = &w.shapes[rng.gen_range(0..w.shapes.len())];
            let b = s.kind.bounds();
            [b[0], rng.gen_range(b[1]..=b[3])]
        }
        1 => [
            (rng.gen_range(0.0..w.size_mm[0]) / 10.0).round() * 10.0,
            (rng.gen_range(0.0..w.size_mm[1]) / 10.0).round() * 10.0,
        ],
        _ => [
            rng.gen_range(-100.0..w.size_mm[0] + 100.0),
            rng.gen_range(-100.0..w.size_mm[1] + 100.0),
        ],
    }
}

fn random_dir(rng: &mut ChaCha8Rng) -> [f64; 2] {
    if rng.gen_bool(0.2) {
        // Axis-aligned and diagonal rays (along cell edges and through corners).
        let a = f64::from(rng.gen_range(0..8)) * std::f64::consts::FRAC_PI_4;
        [a.cos(), a.sin()]
    } else {
        let a: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        [a.cos(), a.sin()]
    }
}

#[test]
fn index_answers_equal_the_linear_scan_on_random_worlds() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut hits = 0;
    for round in 0..40 {
        let n = [17, 40, 200, 1500][round % 4];
        let w = random_world(&mut rng, n);
        for _ in 0..2500 {
            let o = random_point(&mut rng, &w);
            let d = random_dir(&mut rng);
            let max = if rng.gen_bool(0.1) {
                f64::INFINITY
            } else {
                rng.gen_range(0.0..w.size_mm[0].max(w.size_mm[1]) * 1.5)
            };
            let got = w.ray_cast(o, d, max);
            let want = w.ray_cast_linear(o, d, max);
            assert_eq!(
                got, want,
                "round {round}: ray from {o:?} dir {d:?} max {max}"
            );
            hits += usize::from(got.is_some());

            let p = random_point(&mut rng, &w);
            let inside = w.shapes.iter().any(|s| s.kind.contains(p));
            assert_eq!(w.in_obstacle(p), inside, "round {round}: point {p:?}");

            let r = rng.gen_range(0.0..80.0);
            let fits = p[0] - r >= 0.0
                && p[1] - r >= 0.0
                && p[0] + r <= w.size_mm[0]
                && p[1] + r <= w.size_mm[1]
                && w.shapes.iter().all(|s| s.kind.signed_distance(p) >= r);
            assert_eq!(
                w.disc_fits(p[0], p[1], r),
                fits,
                "round {round}: disc {p:?} r {r}"
            );
        }
    }
    assert!(
        hits > 20_000,
        "the rays must hit things to test anything: {hits}"
    );
}

#[test]
fn ties_go_to_the_lowest_index_and_odd_rays_match() {
    // Forty copies of one circle, then other shapes: every ray that hits reports 0..
    let mut shapes: Vec<Shape> = (0..40)
        .map(|i| {
            shape(
                ShapeKind::Circle {
                    center: [500.0, 500.0],
                    radius: 20.0,
                },
                i,
            )
        })
        .collect();
    for i in 0..30 {
        let x = 50.0 + 30.0 * i as f64;
        shapes.push(shape(
            ShapeKind::Box {
                center: [x, 100.0],
                half: [10.0, 10.0],
                angle: 0.0,
            },
            40 + i,
        ));
    }
    let w = World::from_shapes("ties", [1000.0, 1000.0], Pose::default(), shapes);
    let hit = w.ray_cast([100.0, 500.0], [1.0, 0.0], 1000.0).unwrap();
    assert_eq!(hit.shape, 0);
    assert_eq!(
        Some(hit),
        w.ray_cast_linear([100.0, 500.0], [1.0, 0.0], 1000.0)
    );
    // Along the boxes' shared top face, from outside the world, zero and non-finite
    // directions, negative and infinite ranges.
    for (o, d, max) in [
        ([-50.0, 110.0], [1.0, 0.0], 2000.0),
        ([-50.0, 90.0], [1.0, 0.0], 2000.0),
        ([2000.0, 500.0], [-1.0, 0.0], f64::INFINITY),
        ([500.0, 500.0], [0.0, 0.0], 100.0),
        ([100.0, 500.0], [1.0, 0.0], -5.0),
        ([100.0, 500.0], [f64::NAN, 0.0], 100.0),
        ([f64::INFINITY, 500.0], [1.0, 0.0], 100.0),
        ([-1e300, 500.0], [1.0, 0.0], f64::INFINITY),
    ] {
        assert_eq!(
            w.ray_cast(o, d, max),
            w.ray_cast_linear(o, d, max),
            "{o:?} {d:?} {max}"
        );
    }
    for p in [
        [f64::NAN, 1.0],
        [f64::INFINITY, 100.0],
        [60.0, 110.0],
        [500.0, 520.0],
    ] {
        assert_eq!(
            w.in_obstacle(p),
            w.shapes.iter().any(|s| s.kind.contains(p)),
            "{p:?}"
        );
    }
}

#[test]
fn a_changed_shape_list_is_noticed() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut w = random_world(&mut rng, 100);
    let probe = ([w.size_mm[0] / 2.0, 20.0], [0.0, 1.0]);
    let _ = w.ray_cast(probe.0, probe.1, 5000.0); // builds the index
                                                  // A new obstacle right in front of the probe: a grown list is scanned.
    w.shapes.push(shape(
        ShapeKind::Circle {
            center: [probe.0[0], 60.0],
            radius: 5.0,
        },
        999,
    ));
    let hit = w.ray_cast(probe.0, probe.1, 5000.0).unwrap();
    assert_eq!(hit, w.ray_cast_linear(probe.0, probe.1, 5000.0).unwrap());
    // A shape moved in place is seen after reindex().
    let last = w.shapes.len() - 1;
    w.shapes[last].kind = ShapeKind::Circle {
        center: [probe.0[0], 40.0],
        radius: 5.0,
    };
    w.reindex();
    assert_eq!(
        w.ray_cast(probe.0, probe.1, 5000.0),
        w.ray_cast_linear(probe.0, probe.1, 5000.0)
    );
    // Equality and Debug ignore the index.
    let c = w.clone();
    let _ = c.in_obstacle([1.0, 1.0]);
    assert_eq!(c, w);
    assert!(format!("{c:?}").contains("random"));
}

/// 10 000 small circles and rotated boxes on a jittered 80 mm grid in an 8 m square.
fn many_obstacles_world() -> World {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut toml = String::from(
        "name = \"many\"\nsize_mm = [8000.0, 8000.0]\nstart = { pose = [4040.0, 4040.0, 30.0] }\n",
    );
    let mut n = 0;
    'grid: for i in 0..101 {
        for j in 0..100 {
            if n == 10_000 {
                break 'grid;
            }
            let x = 40.0 + 80.0 * f64::from(i % 100) + rng.gen_range(-10.0..10.0);
            let y =
                40.0 + 80.0 * f64::from(j) + rng.gen_range(-10.0..10.0) + f64::from(i / 100) * 40.0;
            if (x - 4040.0).abs() < 60.0 && (y - 4040.0).abs() < 60.0 {
                continue;
            }
            if (i + j) % 2 == 0 {
                toml.push_str(&format!(
                    "[[circle]]\ncenter = [{x}, {y}]\nradius_mm = {}\n",
                    rng.gen_range(3.0..8.0)
                ));
            } else {
                toml.push_str(&format!(
                    "[[rect]]\ncenter = [{x}, {y}]\nsize = [{}, {}]\nangle_deg = {}\n",
                    rng.gen_range(4.0..12.0),
                    rng.gen_range(4.0..12.0),
                    rng.gen_range(0.0..90.0)
                ));
            }
            n += 1;
        }
    }
    World::parse(&toml, std::path::Path::new("many.toml")).unwrap()
}

#[test]
fn ten_thousand_obstacles_simulate_100_stops_in_under_a_second() {
    let w = many_obstacles_world();
    assert_eq!(w.shapes.len(), 10_000);
    let cfg = SimConfig {
        stops: 100,
        ..SimConfig::default()
    };
    let t = Instant::now();
    let (log, summary) = simulate(&w, &IrModel::default(), &cfg);
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(log.stops.len(), 100);
    assert!(
        summary.bumps > 0,
        "the robot must meet obstacles to test anything"
    );
    // A linear scan took 10 s for 9,471 circles; the index ~0.03 s here.
    assert!(
        secs < 1.0,
        "100 stops among 10 000 obstacles took {secs:.2} s"
    );
}

#[test]
fn four_boxes_simulates_1000_stops_in_under_a_second() {
    let w = World::builtin("four_boxes").unwrap();
    let t = Instant::now();
    let (log, _) = simulate(&w, &IrModel::default(), &SimConfig::default());
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(log.stops.len(), 1000);
    assert!(secs < 1.0, "1000 stops in four_boxes took {secs:.2} s");
}

#[test]
fn a_world_of_100k_rectangles_rasterises_in_seconds() {
    // Issue 10: world-png and map took ≈ 15 min on such a world (a linear scan per
    // cell and per ray); the parse now dominates.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut toml =
        String::from("size_mm = [20000.0, 20000.0]\nstart = { pose = [10030.0, 10030.0, 30.0] }\n");
    let mut n = 0;
    'grid: for i in 0..317 {
        for j in 0..317 {
            if n == 100_000 {
                break 'grid;
            }
            let x = 30.0 + 63.0 * f64::from(i) + rng.gen_range(-5.0..5.0);
            let y = 30.0 + 63.0 * f64::from(j) + rng.gen_range(-5.0..5.0);
            if (x - 10030.0f64).abs() < 60.0 && (y - 10030.0f64).abs() < 60.0 {
                continue;
            }
            toml.push_str(&format!(
                "[[rect]]\ncenter = [{x:.1}, {y:.1}]\nsize = [{:.1}, {:.1}]\nangle_deg = {:.0}\n",
                rng.gen_range(3.0..9.0),
                rng.gen_range(3.0..9.0),
                rng.gen_range(0.0..90.0)
            ));
            n += 1;
        }
    }
    let t = Instant::now();
    let w = World::parse(&toml, std::path::Path::new("rects.toml")).unwrap();
    assert_eq!(w.shapes.len(), 100_000);
    let r = gridfuse::world::TruthRaster::of_world(&w, 10.0);
    let occupied = r.cells.iter().filter(|&&c| c == 1).count();
    let ir = IrModel::default();
    let mut seen = 0.0;
    for k in 0..1000 {
        let p = Pose::new(10030.0, 10030.0, f64::from(k) * 0.01);
        seen += ir.expected_all(&w, p).iter().sum::<f64>();
    }
    let secs = t.elapsed().as_secs_f64();
    assert!(occupied > 10_000, "{occupied}");
    assert!(seen.is_finite());
    assert!(
        secs < 15.0,
        "parse, 2000x2000 raster and 1000 readings took {secs:.1} s"
    );
}
