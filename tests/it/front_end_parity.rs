//! One request, three front ends: the same log and options give byte-identical
//! `map.npy`, `map.yaml` and `metrics.json` through `gridfuse fuse`, a `batch` log job
//! and `gridfuse serve` — with a log whose header names an existing world file (which
//! sizes the map and gives the metrics), the analytic model, `max_memory`, a belief
//! clamp and `fusion: all`. All on `--backend cpu` (bit for bit the reference).

use crate::service_support::{self, Server};

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

fn run_in(dir: &Path, args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_gridfuse"))
        .current_dir(dir)
        .args(args)
        .env("NODEVICE_SELECT", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "gridfuse {args:?}: {err}");
    err
}

/// A request as JSON keys and as the flags `fuse` takes.
struct Case {
    label: &'static str,
    json: &'static str,
    flags: &'static [&'static str],
    /// The files to compare, relative to the output folder.
    files: &'static [&'static str],
}

const ONE: &[&str] = &[
    "map.npy",
    "map.yaml",
    "map.pgm",
    "metrics.json",
    "run.jsonl",
];

const CASES: [Case; 4] = [
    Case {
        label: "defaults",
        json: "{}",
        flags: &[],
        files: ONE,
    },
    Case {
        label: "analytic",
        json: r#"{"ism": "analytic", "fusion": "pim-tan", "cell_mm": 4}"#,
        flags: &["--ism", "analytic", "--fusion", "pim-tan", "--cell-mm", "4"],
        files: ONE,
    },
    Case {
        label: "bounded",
        json: r#"{"max_memory": "256MiB", "clamp_belief": [0.12, 0.97], "eps": 0.01, "cell_mm": 2, "poses": "truth"}"#,
        flags: &[
            "--max-memory",
            "256MiB",
            "--clamp-belief",
            "0.12,0.97",
            "--eps",
            "0.01",
            "--cell-mm",
            "2",
            "--poses",
            "truth",
        ],
        files: ONE,
    },
    Case {
        label: "all",
        json: r#"{"fusion": "all", "cell_mm": 5, "saturation": "keep"}"#,
        flags: &["--fusion", "all", "--cell-mm", "5", "--saturation", "keep"],
        files: &[
            "metrics.json",
            "bayes/map.npy",
            "bayes/metrics.json",
            "pim-power/map.npy",
            "pim-power/map.yaml",
            "bayes-plain-prior/metrics.json",
            "run.jsonl",
        ],
    },
];

#[test]
fn fuse_batch_and_serve_write_the_same_files() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::create_dir(d.join("worlds")).unwrap();
    run_in(
        d,
        &["world-gen", "--seed", "11", "--out", "worlds/arena.toml"],
    );
    run_in(
        d,
        &[
            "simulate",
            "--world",
            "worlds/arena.toml",
            "--stops",
            "120",
            "--seed",
            "4",
            "--out",
            "run.jsonl",
        ],
    );
    let log = std::fs::read(d.join("run.jsonl")).unwrap();
    let header: Value =
        serde_json::from_str(std::str::from_utf8(&log).unwrap().lines().next().unwrap()).unwrap();
    assert_eq!(header["world_path"], "worlds/arena.toml", "{header}");

    // fuse: the header's world file is found from the working folder.
    for c in &CASES {
        let out = format!("fuse-{}", c.label);
        let mut args = vec!["fuse", "--log", "run.jsonl", "--backend", "cpu", "--quiet"];
        args.extend(c.flags);
        args.extend(["--out", &out]);
        let err = run_in(d, &args);
        assert!(err.contains("worlds/arena.toml"), "{err}");
    }
    // batch: one log job, a variant per case.
    let variants: Vec<String> = CASES
        .iter()
        .map(|c| {
            let mut v: serde_json::Map<String, Value> = serde_json::from_str(c.json).unwrap();
            v.insert("label".into(), c.label.into());
            Value::Object(v).to_string()
        })
        .collect();
    std::fs::write(
        d.join("m.jsonl"),
        format!(
            "{{\"id\": \"job\", \"log\": \"run.jsonl\", \"variants\": [{}]}}\n",
            variants.join(", ")
        ),
    )
    .unwrap();
    run_in(
        d,
        &[
            "batch",
            "--manifest",
            "m.jsonl",
            "--out",
            "batch",
            "--backend",
            "cpu",
            "--quiet",
        ],
    );
    // serve: the header's world file read from --world-dir.
    let s = Server::start_on(
        &d.join("data"),
        "cpu",
        &["--world-dir", d.to_str().unwrap()],
    );
    let a = service_support::agent();
    let run = service_support::upload(&a, &s, &log);
    let mut ids = Vec::new();
    for c in &CASES {
        let (st, v) = service_support::request_map(&a, &s, &run, c.json);
        assert_eq!(st, 202, "{}: {v}", c.label);
        ids.push(v["id"].as_str().unwrap().to_string());
    }
    for (c, id) in CASES.iter().zip(&ids) {
        let done = service_support::wait_map(&a, &s, id, Duration::from_secs(120));
        assert_eq!(done["state"], "done", "{}: {done}", c.label);
        for f in c.files {
            let fused = std::fs::read(d.join(format!("fuse-{}", c.label)).join(f))
                .unwrap_or_else(|e| panic!("fuse-{}/{f}: {e}", c.label));
            let batch = std::fs::read(d.join("batch/job").join(c.label).join(f)).unwrap();
            let (st, served) = service_support::get(&a, &s.at(&format!("/v1/maps/{id}/{f}")));
            assert_eq!(st, 200, "{}/{f}", c.label);
            assert!(fused == batch, "{}/{f}: batch differs from fuse", c.label);
            assert!(fused == served, "{}/{f}: serve differs from fuse", c.label);
        }
        // The world file gave the metrics in all three.
        let m: Value = serde_json::from_slice(
            &std::fs::read(d.join(format!("fuse-{}", c.label)).join("metrics.json")).unwrap(),
        )
        .unwrap();
        let first = m.get("maps").map_or(&m, |maps| &maps[0]);
        assert!(first["iou_occupied"].is_number(), "{}: {m}", c.label);
    }
    // Without --world-dir the service reads no file a client's header names: the map
    // follows the run instead (and has no metrics).
    drop(s);
    let s = Server::start_on(&d.join("data2"), "cpu", &[]);
    let run = service_support::upload(&a, &s, &log);
    let (st, v) = service_support::request_map(&a, &s, &run, "{}");
    assert_eq!(st, 202, "{v}");
    let done =
        service_support::wait_map(&a, &s, v["id"].as_str().unwrap(), Duration::from_secs(60));
    assert_eq!(done["state"], "done", "{done}");
    assert!(done["metrics"]["iou_occupied"].is_null(), "{done}");
}

/// Twenty requests that differ in `fusion`, `eps` and `clamp_belief`, asked one after
/// another (so each is its own map group: requests queued together on one run and
/// grid share a group, up to 8 maps per pipeline): the service compiles one fusion
/// pipeline per kernel shape (rule × belief clamp on or off), not one per request
/// (ε and the clamp bounds are data), and its maps equal `fuse`'s.
#[test]
fn varied_requests_compile_each_kernel_shape_once() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let log_path = service_support::simulate(d, "run.jsonl", 60, 3);
    let log = std::fs::read(&log_path).unwrap();
    let backend = service_support::backend();
    let s = Server::start_on(&d.join("data"), backend, &[]);
    let a = service_support::agent();
    let run = service_support::upload(&a, &s, &log);
    let rules = ["bayes", "pim-tan", "pim-odds", "pim-power"];
    let mut requests = Vec::new();
    for i in 0..20 {
        let eps = format!("{}", 0.001 + i as f32 * 0.0005);
        let mut flags = vec![
            "--fusion".to_string(),
            rules[i % 4].to_string(),
            "--eps".into(),
            eps.clone(),
            "--cell-mm".into(),
            "4".into(),
        ];
        let mut json = format!(
            r#"{{"fusion": "{}", "eps": {eps}, "cell_mm": 4"#,
            rules[i % 4]
        );
        if (i / 4) % 2 == 0 {
            let clamp = format!("{},{}", 0.05 + i as f32 * 0.003, 0.95 - i as f32 * 0.002);
            json.push_str(&format!(r#", "clamp_belief": "{clamp}""#));
            flags.extend(["--clamp-belief".into(), clamp]);
        }
        json.push('}');
        let (st, v) = service_support::request_map(&a, &s, &run, &json);
        assert_eq!(st, 202, "{json}: {v}");
        let id = v["id"].as_str().unwrap().to_string();
        let done = service_support::wait_map(&a, &s, &id, Duration::from_secs(120));
        assert_eq!(done["state"], "done", "{done}");
        requests.push((id, flags));
    }
    let (_, m) = service_support::get(&a, &s.at("/metrics"));
    let m = String::from_utf8(m).unwrap();
    let compiled: u64 = m
        .lines()
        .find_map(|l| l.strip_prefix("gridfuse_fusion_pipelines_compiled_total "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no pipeline counter in /metrics:\n{m}"));
    if backend == "gpu" {
        // 4 rules × clamp on/off.
        assert_eq!(compiled, 8, "20 requests, 8 kernel shapes:\n{m}");
    }
    for (id, flags) in requests.iter().step_by(7) {
        let out = d.join(format!("fuse-{id}"));
        let mut args = vec!["fuse", "--log", log_path.to_str().unwrap(), "--quiet"];
        args.extend(["--backend", backend]);
        args.extend(flags.iter().map(String::as_str));
        args.extend(["--out", out.to_str().unwrap()]);
        let (code, err) = service_support::gridfuse(&args);
        assert_eq!(code, 0, "{err}");
        let (st, served) = service_support::get(&a, &s.at(&format!("/v1/maps/{id}/map.npy")));
        assert_eq!(st, 200);
        assert!(
            served == std::fs::read(out.join("map.npy")).unwrap(),
            "{flags:?}: the service's map differs from fuse's"
        );
    }
}

/// `--ism analytic` has no GPU kernel: asking for the GPU with it is refused at once,
/// in each front end's words, instead of running on the CPU unsaid.
#[test]
fn the_analytic_model_on_the_gpu_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let (code, _, err) = crate::common::gridfuse(&[
        "map",
        "--ism",
        "analytic",
        "--backend",
        "gpu",
        "--stops",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--ism analytic runs on the CPU only") && err.contains("--backend gpu"),
        "{err}"
    );
    assert!(!out.exists());
}

/// An e-puck run without a `model`: `fuse`, a batch log job and the service all map it
/// with the e-puck's built-in model and write the same files.
#[test]
fn an_epuck_run_maps_alike_in_fuse_batch_and_serve() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    run_in(
        d,
        &[
            "simulate",
            "--robot",
            "builtin:epuck",
            "--stops",
            "120",
            "--seed",
            "6",
            "--out",
            "run.jsonl",
        ],
    );
    let log = std::fs::read(d.join("run.jsonl")).unwrap();
    run_in(
        d,
        &[
            "fuse",
            "--log",
            "run.jsonl",
            "--backend",
            "cpu",
            "--quiet",
            "--cell-mm",
            "2",
            "--out",
            "fuse",
        ],
    );
    std::fs::write(
        d.join("m.jsonl"),
        "{\"id\": \"job\", \"log\": \"run.jsonl\", \"variants\": [{\"label\": \"v\", \"cell_mm\": 2}]}\n",
    )
    .unwrap();
    run_in(
        d,
        &[
            "batch",
            "--manifest",
            "m.jsonl",
            "--out",
            "batch",
            "--backend",
            "cpu",
            "--quiet",
        ],
    );
    let s = Server::start_on(&d.join("data"), "cpu", &[]);
    let a = service_support::agent();
    let run = service_support::upload(&a, &s, &log);
    let (st, v) = service_support::request_map(&a, &s, &run, r#"{"cell_mm": 2}"#);
    assert_eq!(st, 202, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    let done = service_support::wait_map(&a, &s, &id, Duration::from_secs(120));
    assert_eq!(done["state"], "done", "{done}");
    for f in ONE {
        let fused = std::fs::read(d.join("fuse").join(f)).unwrap();
        let batch = std::fs::read(d.join("batch/job/v").join(f)).unwrap();
        let (st, served) = service_support::get(&a, &s.at(&format!("/v1/maps/{id}/{f}")));
        assert_eq!(st, 200, "{f}");
        assert!(fused == batch, "{f}: batch differs from fuse");
        assert!(fused == served, "{f}: serve differs from fuse");
    }
    let m = std::fs::read_to_string(d.join("fuse/metrics.json")).unwrap();
    assert!(m.contains("builtin:epuck"), "{m}");
}
