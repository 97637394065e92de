//! Robot descriptions end to end: the e-puck simulated, mapped with its own model on
//! the CPU and the GPU, models for another robot refused, description and calibration
//! table errors, `calibrate-ir`'s round trip.

use std::path::Path;

use crate::common::gridfuse;
use crate::gpu_support;

use gridfuse::fusion::cpu_mapper::{fuse_stops, observed_mask};
use gridfuse::fusion::{FusionParams, FusionRule, GlobalMap, MapStop, PriorMode};
use gridfuse::ism::Model;
use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::IrModel;
use gridfuse::robot_description::RobotDescription;
use gridfuse::runlog::RunLog;
use gridfuse::world::World;

fn epuck() -> RobotDescription {
    RobotDescription::builtin("epuck").unwrap()
}

fn epuck_run(stops: usize, seed: u64) -> (World, RunLog) {
    let world = World::builtin("four_boxes").unwrap();
    let robot = epuck();
    let cfg = SimConfig {
        stops,
        seed,
        ..SimConfig::default()
    }
    .with_umbmark_for(&robot)
    .unwrap();
    let (log, _) = simulate(&world, &IrModel::for_robot(&robot), &cfg);
    (world, log)
}

#[test]
fn an_epuck_run_names_its_robot_and_reads_in_its_range() {
    let (_, log) = epuck_run(200, 3);
    assert_eq!(log.header.robot_name().unwrap(), "epuck");
    let max = log
        .stops
        .iter()
        .flat_map(|s| s.readings.iter().flatten())
        .copied()
        .max()
        .unwrap();
    // Surfaces seen (far above the baseline of about 67), within the 12-bit range.
    assert!(max > 300 && max <= 4095, "largest reading {max}");
    let mut all: Vec<u16> = log
        .stops
        .iter()
        .flat_map(|s| s.readings.iter().flatten())
        .copied()
        .collect();
    all.sort_unstable();
    let median = all[all.len() / 2];
    assert!(
        (55..=80).contains(&median),
        "median reading {median}: the baseline"
    );
    // The robot explored: its stops spread over the arena.
    let xs: Vec<f64> = log.stops.iter().map(|s| s.true_pose.unwrap().x).collect();
    let span =
        xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
    assert!(span > 300.0, "x span {span} mm");
    // Written and read back the same.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ep.jsonl");
    log.save(&p).unwrap();
    let back = RunLog::load(&p).unwrap();
    assert_eq!(back.stops.len(), log.stops.len());
    assert_eq!(back.header.robot_name().unwrap(), "epuck");
}

#[test]
fn fuse_maps_an_epuck_log_with_the_epuck_model_and_refuses_the_khepera_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = d.join("ep.jsonl");
    let (c, _, e) = gridfuse(&[
        "simulate",
        "--robot",
        "builtin:epuck",
        "--stops",
        "400",
        "--seed",
        "5",
        "--quiet",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let out = d.join("map");
    let (c, _, e) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--world",
        "builtin:four_boxes",
        "--backend",
        "cpu",
        "--poses",
        "truth",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let text = metrics.to_string();
    assert!(text.contains("builtin:epuck"), "{text}");
    let iou = metrics["maps"][0]["iou_occupied"]
        .as_f64()
        .or_else(|| metrics["iou_occupied"].as_f64())
        .unwrap_or_else(|| panic!("no IoU in {text}"));
    assert!(iou > 0.35, "e-puck map IoU {iou}");
    // A Khepera model for an e-puck log, and the e-puck's for a Khepera log: refused
    // (`builtin:default` names the default model of the log's robot).
    let (c, _, e) = gridfuse(&[
        "fuse",
        "--log",
        log.to_str().unwrap(),
        "--model",
        "builtin:paper",
        "--backend",
        "cpu",
        "--out",
        d.join("no").to_str().unwrap(),
    ]);
    assert_ne!(c, 0);
    assert!(e.contains("\"epuck\"") && e.contains("\"khepera\""), "{e}");
    assert!(!d.join("no").exists());
    let klog = d.join("k.jsonl");
    let (c, _, e) = gridfuse(&[
        "simulate",
        "--stops",
        "30",
        "--quiet",
        "--out",
        klog.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let (c, _, e) = gridfuse(&[
        "fuse",
        "--log",
        klog.to_str().unwrap(),
        "--model",
        "builtin:epuck",
        "--backend",
        "cpu",
        "--out",
        d.join("no2").to_str().unwrap(),
    ]);
    assert_ne!(c, 0);
    assert!(e.contains("trained for \"epuck\""), "{e}");
}

#[test]
fn readings_beyond_the_robots_range_are_refused_with_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.jsonl");
    let stop =
        |r: u32| format!("{{\"stop\":0,\"odom_pose\":[0,0,0],\"sensors\":[{r},0,0,0,0,0,0,0]}}");
    // 2000 is fine for an e-puck, not for a Khepera.
    std::fs::write(
        &p,
        format!(
            "{{\"format\":\"gridfuse-log/1\",\"robot\":\"epuck\"}}\n{}\n",
            stop(2000)
        ),
    )
    .unwrap();
    assert!(RunLog::load(&p).is_ok());
    std::fs::write(
        &p,
        format!("{{\"format\":\"gridfuse-log/1\"}}\n{}\n", stop(2000)),
    )
    .unwrap();
    let e = RunLog::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("x.jsonl") && e.contains(":2") && e.contains("sensors"),
        "{e}"
    );
    std::fs::write(
        &p,
        format!(
            "{{\"format\":\"gridfuse-log/1\",\"robot\":\"epuck\"}}\n{}\n",
            stop(5000)
        ),
    )
    .unwrap();
    let e = RunLog::load(&p).unwrap_err().to_string();
    assert!(e.contains("4095"), "{e}");
    std::fs::write(
        &p,
        "{\"format\":\"gridfuse-log/1\",\"robot\":\"No Such\"}\n",
    )
    .unwrap();
    let e = RunLog::load(&p).unwrap_err().to_string();
    assert!(e.contains("robot"), "{e}");
    // A free-form robot object (as logs always had) stays the Khepera's unless its name
    // is a built-in robot's or it names a described robot.
    for (robot, want) in [
        (r#"{"name":"my-khepera","wheelbase_mm":53}"#, "khepera"),
        (r#"{"name":"epuck"}"#, "epuck"),
        (r#"{"name":"lab bot 3","description":"my_bot"}"#, "my_bot"),
        (r#""builtin:epuck""#, "epuck"),
    ] {
        std::fs::write(
            &p,
            format!("{{\"format\":\"gridfuse-log/1\",\"robot\":{robot}}}\n"),
        )
        .unwrap();
        assert_eq!(
            RunLog::load(&p).unwrap().header.robot_name().unwrap(),
            want,
            "{robot}"
        );
    }
}

#[test]
fn epuck_maps_on_the_gpu_equal_the_cpu_reference() {
    let Some(ctx) = gpu_support::gpu() else {
        return;
    };
    let model = Model::builtin("epuck").unwrap();
    assert_eq!(model.robot.name, "epuck");
    assert_eq!(model.network.reading_max, 4095.0);
    let (_, log) = epuck_run(400, 9);
    let stops: Vec<MapStop> = log
        .stops
        .iter()
        .map(|s| MapStop {
            x_mm: s.odom_pose.x as f32,
            y_mm: s.odom_pose.y as f32,
            theta_rad: s.odom_pose.theta as f32,
            sensors: s.sensors,
        })
        .collect();
    let mut gpu = gridfuse::gpu::GpuMapper::new(ctx).unwrap();
    let template = GlobalMap::new(800, 800, 1.0, [0.0, 0.0]);
    let observed = observed_mask(&template, model.radius_mm, &stops);
    for rule in [FusionRule::Bayes, FusionRule::PimPower { k: 2.0 }] {
        let params = FusionParams::new(
            rule,
            PriorMode::Model,
            model.reference(),
            0.001,
            None,
            model.radius_mm,
        );
        let mut cpu_map = template.clone();
        fuse_stops(&mut cpu_map, &model.network, &params, &stops);
        let mut gpu_map = template.clone();
        gpu.fuse(&mut gpu_map, &model.network, &params, &stops)
            .unwrap();
        let (pc, pg) = (cpu_map.probabilities(rule), gpu_map.probabilities(rule));
        let max = pc
            .iter()
            .zip(&pg)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let n = observed.iter().filter(|&&o| o).count();
        let disagree = (0..pc.len())
            .filter(|&i| observed[i] && (pc[i] > 0.5) != (pg[i] > 0.5))
            .count();
        assert!(max <= 1e-3, "{rule}: max |Δp| {max}");
        assert!(
            (disagree as f64) / (n as f64) <= 1e-4,
            "{rule}: {disagree} of {n} cells disagree"
        );
    }
}

#[test]
fn description_errors_name_the_file_line_and_field() {
    let text = std::fs::read_to_string("fixtures/robots/epuck.toml").unwrap();
    let bad = [
        (text.replace("max = 4095", "max = 4095\nmaxx = 3"), "maxx"),
        (
            text.replace("radius_mm = 35.0", "radius_mm = -1.0"),
            "radius_mm",
        ),
        (
            text.replacen(
                "response = [4095.0, 2133.33",
                "response = [4095.0, 4200.0",
                1,
            ),
            "sensor[0].response",
        ),
        (
            text.replacen("[[sensor]]  # ps7, front left", "[[nosensor]]", 1),
            "nosensor",
        ),
        (
            text.replace("name = \"epuck\"", "name = \"E Puck\""),
            "name",
        ),
        (
            text.replace("local_map_radius_mm = 100.0", "local_map_radius_mm = 20.0"),
            "local_map_radius_mm",
        ),
    ];
    for (t, field) in bad {
        let e = RobotDescription::parse(&t, Path::new("my_robot.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("my_robot.toml") && e.contains(field),
            "{field}: {e}"
        );
        // A line number other than the file's first for fields below the header.
        assert!(
            !e.contains("my_robot.toml:1:") || field == "name",
            "{field}: {e}"
        );
    }
    let seven: String = {
        let i = text.rfind("[[sensor]]").unwrap();
        text[..i].to_string()
    };
    let e = RobotDescription::parse(&seven, Path::new("r.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("exactly 8"), "{e}");
}

#[test]
fn calibrate_ir_fits_the_simulators_own_table() {
    let dir = tempfile::tempdir().unwrap();
    let mut table = String::from("distance_mm,sensor,reading\n");
    for i in 0..8 {
        let (c, out, e) = gridfuse(&[
            "ir-table",
            "--robot",
            "builtin:epuck",
            "--sensor",
            &i.to_string(),
            "--from",
            "5",
            "--to",
            "60",
            "--step",
            "5",
            "--samples",
            "50",
            "--seed",
            &(10 + i).to_string(),
            "--raw",
        ]);
        assert_eq!(c, 0, "{e}");
        table.extend(out.lines().skip(1).map(|l| format!("{l}\n")));
    }
    let t = dir.path().join("readings.csv");
    std::fs::write(&t, table).unwrap();
    let out = dir.path().join("mine.toml");
    let (c, so, e) = gridfuse(&[
        "calibrate-ir",
        "--robot",
        "builtin:epuck",
        "--table",
        t.to_str().unwrap(),
        "--name",
        "my_epuck",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    assert!(so.contains("12 distances"), "{so}");
    let fitted = RobotDescription::load(&out).unwrap();
    assert_eq!(fitted.name, "my_epuck");
    let base = epuck();
    for i in 0..8 {
        for d in [10.0, 20.0, 40.0] {
            let (want, got) = (base.response_curve(i, d), fitted.response_curve(i, d));
            assert!(
                (want - got).abs() <= 0.03 * want + 3.0,
                "sensor {i} at {d} mm: {got} vs {want}"
            );
        }
    }
    // It simulates and trains as any description does.
    let (c, _, e) = gridfuse(&[
        "simulate",
        "--robot",
        out.to_str().unwrap(),
        "--stops",
        "20",
        "--quiet",
        "--out",
        dir.path().join("r.jsonl").to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    // A bad table: one-line error naming file, line and column.
    std::fs::write(&t, "distance_mm,sensor,reading\n10,3,abc\n").unwrap();
    let (c, _, e) = gridfuse(&[
        "calibrate-ir",
        "--robot",
        "builtin:epuck",
        "--table",
        t.to_str().unwrap(),
        "--out",
        dir.path().join("x.toml").to_str().unwrap(),
    ]);
    assert_ne!(c, 0);
    assert!(
        e.contains("readings.csv") && e.contains("2") && e.contains("reading"),
        "{e}"
    );
}

#[test]
fn train_for_the_epuck_records_its_robot() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("ep.json");
    let (c, _, e) = gridfuse(&[
        "train",
        "--robot",
        "builtin:epuck",
        "--gen-worlds",
        "2",
        "--run-stops",
        "20",
        "--random-poses",
        "10",
        "--near-poses",
        "10",
        "--calibrate",
        "0",
        "--min-samples",
        "50000",
        "--max-samples",
        "50000",
        "--quiet",
        "--out",
        m.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let model = Model::load(&m).unwrap();
    assert_eq!(model.robot, epuck());
    assert_eq!(model.radius_mm, 100.0);
    // The paper's one-world setup is the Khepera's.
    let (c, _, e) = gridfuse(&[
        "train",
        "--robot",
        "builtin:epuck",
        "--quiet",
        "--out",
        dir.path().join("p.json").to_str().unwrap(),
    ]);
    assert_ne!(c, 0);
    assert!(e.contains("--gen-worlds"), "{e}");
}
