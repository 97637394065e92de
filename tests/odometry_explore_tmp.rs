use gridfuse::odometry::umbmark::*;
use gridfuse::odometry::Calibration;
use gridfuse::robot::wheels::WheelParams;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
#[ignore]
fn explore() {
    let combos = [(0.99, 0.97), (0.99, 1.03), (1.005, 0.97), (1.005, 1.03), (1.02, 0.97), (1.02, 1.03)];
    let n: u64 = std::env::var("NSEED").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    for (slip, side, runs) in [(0.01, 500.0, 5), (0.01, 500.0, 10), (0.01, 600.0, 10), (0.02, 600.0, 20)] {
        let passes = 2;
        let (mut wed, mut web, mut wr, mut fails) = (0.0f64, 0.0f64, f64::INFINITY, 0);
        let mut ratios = vec![];
        for &(ed, eb) in &combos {
            for seed in 0..n {
                let w = WheelParams { ed, eb, slip };
                let cfg = UmbmarkConfig { runs, passes, side_mm: side, ..Default::default() };
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let r = umbmark(&w, &Calibration::nominal(), &cfg, &mut rng).unwrap();
                let de = (r.calibration.ed - ed).abs(); let db = (r.calibration.eb - eb).abs();
                let ratio = r.emax_before_mm / r.emax_after_mm;
                ratios.push(ratio);
                wed = wed.max(de); web = web.max(db); wr = wr.min(ratio);
                if de > 0.002 || db > 0.01 || ratio < 5.0 { fails += 1; }
            }
        }
        ratios.sort_by(|a,b| a.partial_cmp(b).unwrap());
        println!("slip {slip} L {side} runs {runs}: worst ed {wed:.5} eb {web:.5} ratio {wr:.2} p1% {:.2} median {:.1} fails {fails}/{}", ratios[ratios.len()/100], ratios[ratios.len()/2], 6*n);
    }
}
