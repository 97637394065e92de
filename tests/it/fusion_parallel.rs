//! The parallel CPU mapper (`--backend cpu`) equals the single-threaded reference
//! (`--backend cpu-ref`) bit for bit: every rule and prior, the belief clamp, odd
//! grids, stops at and beyond the edges, several maps from one network evaluation,
//! many groups, the analytic model, and any number of threads.

use crate::gpu_support;

use gridfuse::constants::{FUSION_EPS, ISM_RADIUS_MM};
use gridfuse::fusion::cpu_mapper::{
    fuse_groups, fuse_groups_ref, fuse_stops, fuse_stops_multi, fuse_stops_multi_par,
    fuse_stops_par,
};
use gridfuse::fusion::{FuseGroup, FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use gridfuse::ism::analytic::AnalyticIsm;
use gridfuse::ism::{Model, SensorModel};
use gridfuse::pipeline::{Backend, BackendChoice};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn all_params(clamp: bool) -> Vec<FusionParams> {
    let mut v = Vec::new();
    for rule in FusionRule::all(0.7) {
        for prior in [PriorMode::Model, PriorMode::None] {
            v.push(FusionParams::new(
                rule,
                prior,
                0.05,
                FUSION_EPS,
                clamp.then_some((0.12, 0.97)),
                ISM_RADIUS_MM,
            ));
        }
    }
    v
}

fn stops_on(rng: &mut ChaCha8Rng, g: &GlobalMap, n: usize) -> Vec<MapStop> {
    let (w, h) = (g.cols as f32 * g.cell_mm, g.rows as f32 * g.cell_mm);
    let mut s = gpu_support::random_stops(rng, n, w, h, 60.0);
    for x in &mut s {
        x.x_mm += g.origin_mm[0];
        x.y_mm += g.origin_mm[1];
    }
    s
}

#[test]
fn parallel_maps_equal_the_reference_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let net = gpu_support::random_network(&mut rng);
    for (cols, rows, cell, origin) in [
        (300usize, 260usize, 1.0f32, [0.0f32, 0.0f32]),
        (203, 157, 2.5, [-120.0, 37.5]),
        (17, 33, 1.0, [0.0, 0.0]),
        (1, 1, 0.7, [3.0, 3.0]),
    ] {
        let g = GlobalMap::new(cols, rows, cell, origin);
        let stops = stops_on(&mut rng, &g, 150);
        for clamp in [false, true] {
            let params = all_params(clamp);
            for p in &params {
                let mut a = g.clone();
                fuse_stops(&mut a, &net, p, &stops);
                let mut b = g.clone();
                fuse_stops_par(&mut b, &net, p, &stops);
                assert!(a.sum == b.sum, "{cols}x{rows} {} clamp {clamp}", p.rule);
            }
            let mut multi_ref = vec![g.clone(); params.len()];
            fuse_stops_multi(&mut multi_ref, &net, &params, &stops);
            let mut multi_par = vec![g.clone(); params.len()];
            fuse_stops_multi_par(&mut multi_par, &net, &params, &stops);
            assert!(multi_ref == multi_par, "{cols}x{rows} multi clamp {clamp}");
        }
    }
}

#[test]
fn thread_count_does_not_change_a_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let net = gpu_support::random_network(&mut rng);
    let g = GlobalMap::new(257, 190, 1.0, [0.0, 0.0]);
    let stops = stops_on(&mut rng, &g, 200);
    let params = all_params(true);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut m = vec![g.clone(); params.len()];
            fuse_stops_multi_par(&mut m, &net, &params, &stops);
            m
        })
    };
    let one = run(1);
    for t in [2, 3, 7] {
        assert!(run(t) == one, "{t} threads");
    }
}

#[test]
fn many_groups_equal_the_reference_and_the_analytic_model_too() {
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let net = gpu_support::random_network(&mut rng);
    let analytic = AnalyticIsm::default_model();
    let grids = [
        GlobalMap::new(200, 180, 1.0, [0.0, 0.0]),
        GlobalMap::new(90, 60, 3.0, [10.0, -5.0]),
        GlobalMap::new(200, 180, 1.0, [0.0, 0.0]),
    ];
    let stops: Vec<Vec<MapStop>> = grids
        .iter()
        .enumerate()
        .map(|(i, g)| stops_on(&mut rng, g, [120, 0, 80][i]))
        .collect();
    let params = all_params(false);
    let make = || -> Vec<Vec<GlobalMap>> {
        grids
            .iter()
            .map(|g| vec![g.clone(); params.len()])
            .collect()
    };
    let groups = |maps: &mut Vec<Vec<GlobalMap>>| -> Vec<Vec<GlobalMap>> {
        let mut refs: Vec<FuseGroup> = maps
            .iter_mut()
            .zip(&stops)
            .map(|(m, s)| FuseGroup {
                maps: m,
                params: &params,
                stops: s,
            })
            .collect();
        fuse_groups(&net, &mut refs);
        maps.clone()
    };
    let par = groups(&mut make());
    let mut reference = make();
    {
        let mut refs: Vec<FuseGroup> = reference
            .iter_mut()
            .zip(&stops)
            .map(|(m, s)| FuseGroup {
                maps: m,
                params: &params,
                stops: s,
            })
            .collect();
        fuse_groups_ref(&net, &mut refs);
    }
    assert!(par == reference);
    // Each map alone, one after another.
    for ((ms, s), g) in par.iter().zip(&stops).zip(&grids) {
        for (m, p) in ms.iter().zip(&params) {
            let mut alone = g.clone();
            fuse_stops(&mut alone, &net, p, s);
            assert!(alone.sum == m.sum);
        }
    }
    // The analytic model through the backends: cpu equals cpu-ref.
    let model = SensorModel::Analytic(analytic);
    let p: Vec<FusionParams> = [FusionRule::Bayes, FusionRule::PimTan]
        .into_iter()
        .map(|r| {
            FusionParams::new(
                r,
                PriorMode::Model,
                model.prior(),
                FUSION_EPS,
                None,
                model.radius_mm(),
            )
        })
        .collect();
    let mut out = Vec::new();
    for choice in [BackendChoice::Cpu, BackendChoice::CpuRef] {
        let mut b = Backend::open(choice, false).unwrap();
        let mut maps = vec![grids[0].clone(); 2];
        b.fuse_many(&mut maps, &model, &p, &stops[0]).unwrap();
        out.push(maps);
    }
    assert!(out[0] == out[1]);
    assert!(out[0][0].sum.iter().any(|&s| s != 0.0));
    // And the learned model through the backends.
    let learned = SensorModel::Learned(Model::default_model());
    let mut out = Vec::new();
    for choice in [BackendChoice::Cpu, BackendChoice::CpuRef] {
        let mut b = Backend::open(choice, false).unwrap();
        let mut maps = vec![grids[0].clone(); 2];
        b.fuse_many(&mut maps, &learned, &p, &stops[0]).unwrap();
        out.push(maps);
    }
    assert!(out[0] == out[1]);
}
