//! Nothing lost: `gridfuse serve` killed with SIGKILL during a job, then started again
//! on the same data folder, still serves the finished maps and completes the
//! interrupted and queued jobs; SIGTERM stops it cleanly, queued jobs kept.

use crate::service_support;

use std::time::{Duration, Instant};

use service_support::*;

#[test]
fn kill9_during_a_job_then_restart() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let small = std::fs::read(simulate(dir.path(), "small.jsonl", 60, 5)).unwrap();
    let big = std::fs::read(simulate(dir.path(), "big.jsonl", 1500, 6)).unwrap();
    let a = agent();

    let mut s = Server::start(&data, &["--batch", "1"]);
    let run = upload(&a, &s, &small);
    let (st, v) = request_map(&a, &s, &run, r#"{"cell_mm": 20}"#);
    assert_eq!(st, 202, "{v}");
    let first = v["id"].as_str().unwrap().to_string();
    assert_eq!(
        wait_map(&a, &s, &first, Duration::from_secs(30))["state"],
        "done"
    );
    let (_, first_npy) = get(&a, &s.at(&format!("/v1/maps/{first}/map.npy")));

    // Slow jobs (every rule at 4 mm cells), then SIGKILL while one is running.
    let big_run = upload(&a, &s, &big);
    let ids: Vec<String> = (0..4)
        .map(|i| {
            let (st, v) = request_map(
                &a,
                &s,
                &big_run,
                &format!(
                    r#"{{"fusion": "all", "cell_mm": {}}}"#,
                    4.0 + i as f64 * 0.5
                ),
            );
            assert_eq!(st, 202, "{v}");
            v["id"].as_str().unwrap().to_string()
        })
        .collect();
    let t0 = Instant::now();
    loop {
        let (_, b) = get(&a, &s.at(&format!("/v1/maps/{}", ids[0])));
        if json(&b)["state"] == "running" {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "never running: {}",
            json(&b)
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    s.kill9();
    let states: Vec<String> = {
        // The data folder as the crash left it: no job after the first finished.
        ids.iter()
            .map(|id| data.join("maps").join(id).join("out").exists().to_string())
            .collect()
    };
    assert_eq!(
        states[0], "false",
        "the job seen running had finished before the kill"
    );

    let s = Server::start(&data, &["--batch", "1"]);
    // The finished map is served as it was.
    let (st, b) = get(&a, &s.at(&format!("/v1/maps/{first}")));
    assert_eq!((st, json(&b)["state"].as_str()), (200, Some("done")));
    let (st, npy) = get(&a, &s.at(&format!("/v1/maps/{first}/map.npy")));
    assert_eq!((st, npy == first_npy), (200, true));
    // The interrupted and the queued jobs complete.
    for id in &ids {
        let v = wait_map(&a, &s, id, Duration::from_secs(60));
        assert_eq!(v["state"], "done", "{v}");
        assert_eq!(
            get(&a, &s.at(&format!("/v1/maps/{id}/bayes/map.npy"))).0,
            200
        );
    }
    drop(s);

    // SIGTERM: exits 0 (finishing the batch under way); what was queued runs after a
    // restart.
    let mut s = Server::start(&data, &["--batch", "1"]);
    let more: Vec<String> = (0..3)
        .map(|i| {
            let (st, v) = request_map(
                &a,
                &s,
                &big_run,
                &format!(
                    r#"{{"fusion": "all", "cell_mm": {}}}"#,
                    6.0 + i as f64 * 0.5
                ),
            );
            assert_eq!(st, 202, "{v}");
            v["id"].as_str().unwrap().to_string()
        })
        .collect();
    let status = s
        .term(Duration::from_secs(30))
        .expect("exits after SIGTERM");
    assert!(status.success(), "{status:?}: {}", s.stderr.lock().unwrap());
    let s = Server::start(&data, &["--batch", "1"]);
    for id in &more {
        assert_eq!(
            wait_map(&a, &s, id, Duration::from_secs(60))["state"],
            "done"
        );
    }
}

#[test]
fn planted_links_and_special_files_in_the_data_folder_are_not_served() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let log = std::fs::read(simulate(dir.path(), "run.jsonl", 5, 2)).unwrap();
    let secret = dir.path().join("secret.txt");
    std::fs::write(&secret, "the operator's secret\n").unwrap();
    let a = agent();
    let mut s = Server::start(&data, &[]);
    let run = upload(&a, &s, &log);
    s.term(Duration::from_secs(20));
    // The run's log replaced by a link to another file; a summary that is a link; a
    // summary that is a FIFO.
    let runs = data.join("runs");
    let log_file = runs.join(format!("{run}.jsonl"));
    std::fs::remove_file(&log_file).unwrap();
    std::os::unix::fs::symlink(&secret, &log_file).unwrap();
    let fake = "0123456789abcdef0123456789abcdef";
    std::os::unix::fs::symlink(
        runs.join(format!("{run}.json")),
        runs.join(format!("{fake}.json")),
    )
    .unwrap();
    let fifo = "fedcba9876543210fedcba9876543210";
    let fifo_path = runs.join(format!("{fifo}.json"));
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo_path)
        .status()
        .unwrap();
    assert!(made.success());
    let s = Server::start(&data, &[]);
    let (st, body) = get(&a, &s.at(&format!("/v1/runs/{run}/run.jsonl")));
    assert_ne!(st, 200);
    assert!(!String::from_utf8_lossy(&body).contains("secret"));
    // The listing answers (the FIFO does not block it) and leaves the planted ones out.
    let (st, body) = get(&a, &s.at("/v1/runs"));
    assert_eq!(st, 200);
    let text = String::from_utf8_lossy(&body);
    assert!(
        text.contains(&run) && !text.contains(fake) && !text.contains(fifo),
        "{text}"
    );
    assert_eq!(get(&a, &s.at(&format!("/v1/runs/{fake}"))).0, 404);
}
