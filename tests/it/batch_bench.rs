//! `gridfuse bench --batch`: the JSON line holds the figures the batch mode promises,
//! for one rule and for `--fusion all`, and the parallel CPU equals the reference.

use crate::common;

fn bench(extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "bench", "--batch", "3", "--stops", "40", "--size", "200x150", "--json",
    ];
    args.extend_from_slice(extra);
    let (code, out, err) = common::gridfuse(&args);
    assert_eq!(code, 0, "{out}\n{err}");
    let last = out.lines().last().expect("output");
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}"))
}

#[test]
fn batch_bench_reports_gpu_and_cpu_paths_in_one_json_object() {
    let gpu_required = std::env::var("GRIDFUSE_REQUIRE_GPU").is_ok_and(|v| v == "1");
    for (extra, maps) in [(&[][..], 3u64), (&["--fusion", "all"][..], 15)] {
        let j = bench(extra);
        for k in [
            "gpu_maps_per_s",
            "gpu_cell_updates_per_s",
            "cpu_maps_per_s",
            "cpu_cell_updates_per_s",
            "single_map_gpu_cell_updates_per_s",
            "adapter",
        ] {
            assert!(j.get(k).is_some(), "{k} missing: {j}");
        }
        assert_eq!(j["maps"], maps, "{j}");
        assert_eq!(j["cpu_equals_ref"], true, "{j}");
        assert!(j["cpu_cell_updates_per_s"].as_f64().unwrap() > 0.0);
        if gpu_required || !j["adapter"].is_null() {
            assert!(j["gpu_cell_updates_per_s"].as_f64().unwrap() > 0.0, "{j}");
            assert!(
                j["single_map_gpu_cell_updates_per_s"].as_f64().unwrap() > 0.0,
                "{j}"
            );
            assert!(j["max_abs_dp"].as_f64().unwrap() <= 1e-3, "{j}");
        }
    }
}
