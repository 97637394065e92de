//! TEMPORARY perf scratch (to be deleted).
mod gpu_support;
use gridfuse::cli::bench::{random_network, random_stops};
use gridfuse::constants::*;
use gridfuse::fusion::*;
use gridfuse::gpu::binning::bin_stops;
use gridfuse::gpu::GpuMapper;
use std::time::Instant;

#[test]
#[ignore]
fn perf() {
    let ctx = gpu_support::gpu().unwrap();
    let net = random_network(1);
    let stops = random_stops(1, 1000, 800.0, 800.0);
    let p = FusionParams::new(FusionRule::Bayes, PriorMode::Model, 0.05, FUSION_EPS, None, ISM_RADIUS_MM);
    let start = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    let t = Instant::now();
    let b = bin_stops(&start, &net, &p, &stops);
    eprintln!("bin: {:.4}s updates {} pairs {} tiles {} eff {:.3}", t.elapsed().as_secs_f64(), b.cell_updates, b.tile_stops.len(), b.tiles.len(),
        b.cell_updates as f64 / (b.tile_stops.len() as f64 * 256.0));
    let mut m = GpuMapper::new(ctx).unwrap();
    m.fuse(&mut start.clone(), &net, &p, &stops).unwrap();
    for _ in 0..3 {
        let mut map = start.clone();
        let t = Instant::now();
        let s = m.fuse(&mut map, &net, &p, &stops).unwrap();
        let dt = t.elapsed().as_secs_f64();
        eprintln!("gpu: {dt:.4}s {:.3e}/s", s.cell_updates as f64 / dt);
    }
    let t = Instant::now();
    let mut map = start.clone();
    m.fuse(&mut map, &net, &p, &stops[..1]).unwrap();
    eprintln!("1 stop: {:.4}s", t.elapsed().as_secs_f64());
}
