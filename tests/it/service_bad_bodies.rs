//! Bad requests to `gridfuse serve` get the right 4xx with a clear message, never a
//! 5xx or a crash: truncated logs, wrong headers, huge numbers, a 1 GB body (streamed
//! by the client, never held by the server), unknown options, bad ids.

use crate::service_support;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use service_support::*;

/// Sends `head` then streams up to `total` bytes of body from another thread while
/// this one reads the answer; returns the status line's code and the answer.
fn raw_stream(url: &str, head: &str, total: u64) -> (u16, String) {
    let addr = url.strip_prefix("http://").unwrap();
    let mut w = TcpStream::connect(addr).unwrap();
    w.set_write_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut r = w.try_clone().unwrap();
    r.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    w.write_all(head.as_bytes()).unwrap();
    let chunked = head.contains("chunked");
    let writer = std::thread::spawn(move || {
        let chunk = vec![b'{'; 1 << 16];
        let mut sent = 0u64;
        while sent < total {
            let res = if chunked {
                w.write_all(format!("{:x}\r\n", chunk.len()).as_bytes())
                    .and_then(|_| w.write_all(&chunk))
                    .and_then(|_| w.write_all(b"\r\n"))
            } else {
                w.write_all(&chunk)
            };
            if res.is_err() {
                break; // the server answered and closed
            }
            sent += chunk.len() as u64;
        }
        sent
    });
    let mut answer = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                answer.extend_from_slice(&buf[..n]);
                if answer.windows(4).any(|w| w == b"\r\n\r\n") && answer.ends_with(b"}") {
                    break;
                }
            }
        }
    }
    let _ = r.shutdown(std::net::Shutdown::Both);
    let sent = writer.join().unwrap();
    assert!(sent < total, "the server read the whole {total}-byte body");
    let text = String::from_utf8_lossy(&answer).into_owned();
    let code = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {text:?}"));
    (code, text)
}

#[test]
fn bad_bodies_get_clear_4xx() {
    let dir = tempfile::tempdir().unwrap();
    let log = std::fs::read(simulate(dir.path(), "run.jsonl", 30, 3)).unwrap();
    let text = String::from_utf8(log.clone()).unwrap();
    let s = Server::start(
        &dir.path().join("data"),
        &["--max-upload", "1MiB", "--max-cells", "1000000"],
    );
    let a = agent();
    let up = |body: &[u8]| post(&a, &s.at("/v1/runs"), "application/x-ndjson", body);
    let expect = |(st, v): (u16, serde_json::Value), code: u16, needle: &str| {
        let msg = v["error"]
            .as_str()
            .unwrap_or_else(|| panic!("no error in {v}"))
            .to_string();
        assert_eq!(st, code, "{msg}");
        assert!(msg.contains(needle), "{needle:?} not in {msg:?}");
    };

    // Truncated: the second line cut in the middle.
    let cut = text.find('\n').unwrap() + 40;
    expect(up(&log[..cut]), 400, "run.jsonl:2: (line): not valid JSON");
    // Wrong header.
    let wrong = text.replacen("gridfuse-log/1", "gridfuse-log/9", 1);
    expect(
        up(wrong.as_bytes()),
        400,
        "run.jsonl:1: format: expected \"gridfuse-log/1\"",
    );
    expect(up(b""), 400, "run.jsonl:1: format: empty log");
    expect(up(b"\xff\xfe\n"), 400, "not UTF-8");
    // Huge numbers in a stop.
    let lines: Vec<&str> = text.lines().collect();
    let mut stop: serde_json::Value = serde_json::from_str(lines[1]).unwrap();
    let key = if stop.get("odom_pose").is_some() {
        "odom_pose"
    } else {
        "pose"
    };
    stop[key][0] = serde_json::json!(1e300);
    let huge = format!("{}\n{}\n", lines[0], stop);
    let (st, v) = up(huge.as_bytes());
    assert_eq!(st, 400, "{v}");
    assert!(
        v["error"].as_str().unwrap().starts_with("run.jsonl:2: "),
        "{v}"
    );

    // A 1 GB body, declared: refused from its header, before it is read.
    let gb = 1u64 << 30;
    let head = format!(
        "POST /v1/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/x-ndjson\r\nContent-Length: {gb}\r\n\r\n"
    );
    let (code, answer) = raw_stream(&s.url, &head, gb);
    assert_eq!(code, 413, "{answer}");
    assert!(
        answer.contains("larger than this server's limit of 1.0 MiB (--max-upload)"),
        "{answer}"
    );
    // A 1 GB body, chunked (no length): refused once past the limit.
    let head = "POST /v1/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n";
    let (code, answer) = raw_stream(&s.url, head, gb);
    assert_eq!(code, 413, "{answer}");

    // Map requests.
    let run = upload(&a, &s, &log);
    let map = |body: &str| request_map(&a, &s, &run, body);
    expect(
        map(r#"{"cel_mm": 20}"#),
        400,
        "options: unknown key \"cel_mm\"",
    );
    expect(
        map(r#"{"fusion": "nope"}"#),
        400,
        "unknown fusion rule \"nope\"",
    );
    expect(map(r#"{"cell_mm": -3}"#), 400, "`cell_mm` must be positive");
    expect(map(r#"{"cell_mm": 1e308}"#), 400, "cell_mm");
    expect(map(r#"{"size": [1e12, 1e12]}"#), 400, "`size`");
    expect(map(r#"{"size": "5000x5000"}"#), 400, "--max-cells");
    expect(map(r#"{"cell_mm": 0.1}"#), 400, "cells");
    expect(
        map(r#"{"origin_mm": [1e30, 0], "size": "10x10"}"#),
        400,
        "`origin_mm`",
    );
    expect(
        map(r#"{"model": "/etc/passwd"}"#),
        400,
        "built-in model name",
    );
    expect(map(r#"{"clamp_belief": "0.9,0.1"}"#), 400, "`clamp_belief`");
    expect(
        map(r#"{"pim_k": "NaN", "fusion": "pim-power"}"#),
        400,
        "`pim_k`",
    );
    expect(map(r#"{"fusion": {"a": 1}}"#), 400, "fusion");
    expect(map("[1, 2]"), 400, "options");
    expect(map(r#"{"fusion": "bayes""#), 400, "options: not valid JSON");
    expect(
        map(r#"{"size": "10x10", "origin_mm": [50000, 50000]}"#),
        400,
        "no fused stop lies on the map",
    );

    // Ids and routes.
    expect(
        request_map(&a, &s, "0123456789abcdef0123456789abcdef", "{}"),
        404,
        "no run \"0123456789abcdef0123456789abcdef\"",
    );
    expect(
        request_map(&a, &s, "..%2F..%2Fetc", "{}"),
        400,
        "expected 32 hexadecimal digits",
    );
    let (st, b) = get(&a, &s.at("/v1/maps/0123456789abcdef0123456789abcdef"));
    assert_eq!(st, 404, "{}", String::from_utf8_lossy(&b));
    let (st, _) = get(
        &a,
        &s.at("/v1/maps/0123456789abcdef0123456789abcdef/secret.txt"),
    );
    assert_eq!(st, 404);
    let (st, _) = get(&a, &s.at("/v2/nothing"));
    assert_eq!(st, 404);

    // Still serving: a good request after all of them.
    let (st, v) = map(r#"{"cell_mm": 40}"#);
    assert_eq!(st, 202, "{v}");
    let v = wait_map(&a, &s, v["id"].as_str().unwrap(), Duration::from_secs(30));
    assert_eq!(v["state"], "done", "{v}");
}
