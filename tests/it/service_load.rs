//! A bounded load test of `gridfuse serve`: 200 requests from 16 clients at once
//! against a small queue and upload limit. Every accepted job completes, every
//! rejected request got 429 (with Retry-After) or 413, and no job is lost.

use crate::service_support;

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use service_support::*;

#[test]
fn two_hundred_requests_sixteen_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(
        &dir.path().join("data"),
        &["--queue", "32", "--batch", "4", "--max-upload", "64KiB"],
    );
    let a = agent();
    let runs: Vec<String> = (0..3)
        .map(|i| {
            let log =
                std::fs::read(simulate(dir.path(), &format!("r{i}.jsonl"), 40, 10 + i)).unwrap();
            assert!(log.len() < 64 << 10);
            upload(&a, &s, &log)
        })
        .collect();
    let oversize = vec![b'x'; 80 << 10];
    let next = Arc::new(Mutex::new(0usize));
    let results = Arc::new(Mutex::new(Vec::new()));
    let t0 = Instant::now();
    let threads: Vec<_> = (0..16)
        .map(|_| {
            let (next, results, runs, oversize) = (
                next.clone(),
                results.clone(),
                runs.clone(),
                oversize.clone(),
            );
            let url = s.url.clone();
            std::thread::spawn(move || {
                let a = agent();
                loop {
                    let i = {
                        let mut n = next.lock().unwrap();
                        if *n >= 200 {
                            break;
                        }
                        *n += 1;
                        *n - 1
                    };
                    let r = if i % 10 == 0 {
                        // Too large: rejected before the body is read or stored.
                        let r = a
                            .post(&format!("{url}/v1/runs"))
                            .set("Content-Type", "application/x-ndjson")
                            .send_bytes(&oversize);
                        match r {
                            // The server may close before the client has sent it all.
                            Err(ureq::Error::Transport(_)) => (413, None, None),
                            r => {
                                let (st, b, retry) = call(r);
                                (st, json(&b)["id"].as_str().map(str::to_string), retry)
                            }
                        }
                    } else {
                        let cell = 30.0 + i as f64 * 0.05;
                        let (st, b, retry) = call(
                            a.post(&format!("{url}/v1/runs/{}/maps", runs[i % 3]))
                                .set("Content-Type", "application/json")
                                .send_string(&format!("{{\"cell_mm\": {cell}}}")),
                        );
                        (st, json(&b)["id"].as_str().map(str::to_string), retry)
                    };
                    results.lock().unwrap().push((i, r));
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    let results = results.lock().unwrap().clone();
    assert_eq!(results.len(), 200);
    let mut accepted = BTreeSet::new();
    let (mut full, mut large) = (0, 0);
    for (i, (st, id, retry)) in &results {
        match st {
            202 => {
                assert!(
                    accepted.insert(id.clone().unwrap()),
                    "request {i}: a repeated id"
                );
            }
            429 => {
                full += 1;
                let secs: u64 = retry
                    .as_deref()
                    .expect("429 has Retry-After")
                    .parse()
                    .unwrap();
                assert!((1..=60).contains(&secs));
            }
            413 => {
                assert_eq!(i % 10, 0, "request {i} got 413");
                large += 1;
            }
            other => panic!("request {i}: unexpected status {other}"),
        }
    }
    assert_eq!(large, 20);
    assert!(!accepted.is_empty());
    assert!(
        full > 0,
        "the queue of 32 never filled: the 429 path did not run"
    );
    eprintln!(
        "{} accepted, {full} got 429, {large} got 413 in {:.2} s",
        accepted.len(),
        t0.elapsed().as_secs_f64()
    );
    for id in &accepted {
        let v = wait_map(&a, &s, id, Duration::from_secs(60));
        assert_eq!(v["state"], "done", "{v}");
    }
    // Nothing lost, nothing extra: the table and the counters agree.
    let (_, list) = get(&a, &s.at("/v1/maps"));
    let listed: BTreeSet<String> = json(&list)["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(listed, accepted);
    let (_, m) = get(&a, &s.at("/metrics"));
    let m = String::from_utf8(m).unwrap();
    let value = |name: &str| -> f64 {
        m.lines()
            .find_map(|l| l.strip_prefix(name))
            .unwrap_or_else(|| panic!("{name} in {m}"))
            .trim()
            .parse()
            .unwrap()
    };
    assert_eq!(value("gridfuse_maps_total ") as usize, accepted.len());
    assert_eq!(
        value("gridfuse_jobs{state=\"done\"} ") as usize,
        accepted.len()
    );
    assert_eq!(
        value("gridfuse_rejected_total{reason=\"queue_full\"} ") as usize,
        full
    );
    assert_eq!(
        value("gridfuse_rejected_total{reason=\"too_large\"} ") as usize,
        large
    );
    eprintln!(
        "all done after {:.2} s; {}",
        t0.elapsed().as_secs_f64(),
        m.lines()
            .filter(|l| l.starts_with("gridfuse_maps_per_second"))
            .collect::<String>()
    );
}
