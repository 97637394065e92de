//! Issue 10, case by case: every input that used to panic, eat the memory, hang, lose a
//! file or write a bad result with exit 0 now gets a clear error (or the right result),
//! leaves every file outside the chosen output as it was, and a refused command stays
//! under 50 MB of memory.

use std::collections::BTreeMap;
use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use gridfuse::output::atomic::AtomicDir;
use gridfuse::output::write_bytes;

/// What a run of the binary did.
#[derive(Debug)]
struct Outcome {
    code: i32,
    stdout: String,
    stderr: String,
    /// Peak resident memory of the process, KiB (its own report: rusage from wait4
    /// would count the test process, which the child's address space starts as).
    max_rss_kib: i64,
}

/// Runs the binary in `cwd` with `stdin`, measuring its peak memory (`wait4`).
fn run_in(cwd: &Path, args: &[&str], stdin: Option<&[u8]>) -> Outcome {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gridfuse"))
        .args(args)
        .current_dir(cwd)
        .env("NODEVICE_SELECT", "1")
        .env(gridfuse::cli::PEAK_MEMORY_ENV, "1")
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let feeder = stdin.map(|b| {
        let mut w = child.stdin.take().unwrap();
        let b = b.to_vec();
        std::thread::spawn(move || {
            let _ = w.write_all(&b);
        })
    });
    let mut out_pipe = child.stdout.take().unwrap();
    let mut err_pipe = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out_pipe.read_to_end(&mut s);
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err_pipe.read_to_end(&mut s);
        s
    });
    let status = child.wait().unwrap();
    if let Some(f) = feeder {
        let _ = f.join();
    }
    let stderr = String::from_utf8_lossy(&t_err.join().unwrap()).into_owned();
    let peak = stderr
        .lines()
        .find_map(|l| l.strip_prefix("gridfuse: peak memory: "))
        .and_then(|v| v.trim_end_matches(" kB").trim().parse().ok())
        .unwrap_or(-1);
    Outcome {
        code: status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&t_out.join().unwrap()).into_owned(),
        stderr,
        max_rss_kib: peak,
    }
}

/// Every entry under `dir` (hidden ones too), without following links or reading
/// anything but regular files: path → what it is and holds.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, String> {
    let mut out = BTreeMap::new();
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<PathBuf, String>) {
        for e in fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            let m = fs::symlink_metadata(&p).unwrap();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            if m.is_dir() {
                out.insert(rel, "dir".into());
                walk(root, &p, out);
            } else if m.is_file() {
                let bytes = fs::read(&p).unwrap();
                out.insert(rel, format!("file {} {:x}", bytes.len(), md5ish(&bytes)));
            } else if m.file_type().is_symlink() {
                out.insert(rel, format!("link {:?}", fs::read_link(&p).unwrap()));
            } else {
                use std::os::unix::fs::MetadataExt;
                out.insert(rel, format!("special {:o} {}", m.mode(), m.rdev()));
            }
        }
    }
    walk(dir, dir, &mut out);
    out
}

fn md5ish(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &x| {
        (h ^ u64::from(x)).wrapping_mul(0x100_0000_01b3)
    })
}

const WORLD_OK: &str = "size_mm = [300.0, 300.0]\nstart = { pose = [150.0, 150.0, 0.0] }\n[[rect]]\ncenter = [60.0, 60.0]\nsize = [40.0, 40.0]\n";
const CALIB_OK: &str = "{\"format\": \"gridfuse-calib/1\", \"ed\": 1.01, \"eb\": 1.02}\n";

/// A 20-stop log of four_boxes, as `simulate` writes it.
fn small_log() -> Vec<u8> {
    let world = gridfuse::world::World::builtin("four_boxes").unwrap();
    let cfg = gridfuse::robot::simulator::SimConfig {
        stops: 20,
        ..Default::default()
    };
    let (log, _) =
        gridfuse::robot::simulator::simulate(&world, &gridfuse::robot::IrModel::default(), &cfg);
    let mut out = Vec::new();
    log.write_to(&mut out).unwrap();
    out
}

/// The log with its second line's JSON edited.
fn log_with_stop(edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let text = String::from_utf8(small_log()).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut v: serde_json::Value = serde_json::from_str(&lines[1]).unwrap();
    edit(&mut v);
    lines[1] = v.to_string();
    (lines.join("\n") + "\n").into_bytes()
}

fn model_with(edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let text = fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/ism_12_10_1.json"
    ))
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut v);
    serde_json::to_vec_pretty(&v).unwrap()
}

/// One refused case: files to lay out first, the command, words its message must
/// hold, and words it must not.
struct Refused {
    name: &'static str,
    files: Vec<(&'static str, Vec<u8>)>,
    args: Vec<&'static str>,
    says: Vec<&'static str>,
    not: Vec<&'static str>,
}

fn case(
    name: &'static str,
    files: Vec<(&'static str, Vec<u8>)>,
    args: &[&'static str],
    says: &[&'static str],
) -> Refused {
    Refused {
        name,
        files,
        args: args.to_vec(),
        says: says.to_vec(),
        not: Vec::new(),
    }
}

fn world_file(size: &str) -> Vec<(&'static str, Vec<u8>)> {
    vec![(
        "w.toml",
        format!("size_mm = {size}\nstart = {{ pose = [400.0, 400.0, 90.0] }}\n").into_bytes(),
    )]
}

fn with_log(mut files: Vec<(&'static str, Vec<u8>)>) -> Vec<(&'static str, Vec<u8>)> {
    files.push(("run.jsonl", small_log()));
    files
}

fn refused_cases() -> Vec<Refused> {
    let long_line = {
        let mut b = small_log();
        let first = b.iter().position(|&c| c == b'\n').unwrap() + 1;
        b.truncate(first);
        b.extend(std::iter::repeat_n(b' ', 2 << 20));
        b.extend_from_slice(b"{}\n");
        b
    };
    vec![
        // A panic: cols * rows overflowed in the truth raster, exit 101.
        case(
            "world 1e30",
            world_file("[1e30, 1e30]"),
            &[
                "simulate", "--world", "w.toml", "--stops", "20", "--out", "r.jsonl",
            ],
            &["w.toml:1: size_mm", "at most 100000 mm"],
        ),
        // A 40 GB allocation.
        case(
            "world 1e7",
            world_file("[1e7, 1e7]"),
            &[
                "simulate", "--world", "w.toml", "--stops", "20", "--out", "r.jsonl",
            ],
            &["size_mm", "100 m"],
        ),
        // 209 s and 1.5 GB for 20 stops.
        case(
            "world 2e6",
            world_file("[2e6, 2e6]"),
            &["map", "--world", "w.toml", "--stops", "20", "--out", "o"],
            &["size_mm", "100 m"],
        ),
        // Memory crashes.
        case(
            "map --stops 1e8",
            vec![],
            &["map", "--stops", "100000000", "--out", "o"],
            &["--stops 100000000", "limit of 10000000"],
        ),
        case(
            "bench --stops 1e9",
            vec![],
            &["bench", "--stops", "1000000000"],
            &["--stops 1000000000", "limit of 10000000"],
        ),
        case(
            "bench --size 100000x100000",
            vec![],
            &["bench", "--size", "100000x100000"],
            &["--size 100000x100000", "400000000 cells"],
        ),
        case(
            "fuse --size 20000x20000 --fusion all",
            with_log(vec![]),
            &[
                "fuse",
                "--log",
                "run.jsonl",
                "--size",
                "20000x20000",
                "--fusion",
                "all",
                "--out",
                "o",
            ],
            &["20000x20000", "5 variants", "--max-memory", "GiB"],
        ),
        case(
            "map over --max-memory",
            vec![],
            &[
                "map",
                "--size",
                "8000x8000",
                "--max-memory",
                "1GiB",
                "--out",
                "o",
            ],
            &[
                "a 8000x8000 map",
                "1.0 GiB (--max-memory)",
                "raise it with --max-memory",
            ],
        ),
        case(
            "simulate over --max-memory",
            vec![],
            &[
                "simulate",
                "--stops",
                "9000000",
                "--steps-per-stop",
                "100",
                "--out",
                "r.jsonl",
            ],
            &["--stops 9000000 --steps-per-stop 100", "--max-memory"],
        ),
        case(
            "compare --text-scale 1000",
            vec![("a/metrics.json", b"{}".to_vec())],
            &["compare", "a", "--text-scale", "1000", "--out", "c.png"],
            &["--text-scale 1000", "limit of 16"],
        ),
        case(
            "fuse --log /dev/zero",
            vec![],
            &["fuse", "--log", "/dev/zero", "--out", "o"],
            &["/dev/zero:1: (line)", "longer than the limit of 1.0 MiB"],
        ),
        case(
            "a 2 MiB log line",
            vec![("big.jsonl", long_line)],
            &["fuse", "--log", "big.jsonl", "--out", "o"],
            &["big.jsonl:2: (line)", "longer than"],
        ),
        // Hangs.
        case(
            "simulate --steps-per-stop 1e9",
            vec![],
            &[
                "simulate",
                "--steps-per-stop",
                "1000000000",
                "--out",
                "r.jsonl",
            ],
            &["--steps-per-stop 1000000000", "limit of 10000"],
        ),
        case(
            "200001 obstacles",
            vec![("w.toml", {
                let mut t = String::from(
                    "size_mm = [800.0, 800.0]\nstart = { pose = [400.0, 400.0, 90.0] }\n",
                );
                for i in 0..200_001 {
                    t.push_str(&format!(
                        "[[circle]]\ncenter = [{}.5, 50.0]\nradius_mm = 0.1\n",
                        i % 700
                    ));
                }
                t.into_bytes()
            })],
            &["world-png", "--world", "w.toml", "--out", "w.png"],
            &["limit of 200000 obstacles"],
        ),
        // Data loss.
        case(
            "fuse --log D/run.jsonl --out D",
            vec![
                ("D/run.jsonl", small_log()),
                ("D/notes.txt", b"mine".to_vec()),
            ],
            &["fuse", "--log", "D/run.jsonl", "--out", "D"],
            &["--out D contains the input D/run.jsonl"],
        ),
        case(
            "--out a folder gridfuse did not write",
            vec![
                ("D/run.jsonl", small_log()),
                ("D/notes.txt", b"mine".to_vec()),
            ],
            &["fuse", "--log", "run.jsonl", "--out", "D"],
            &["refusing to replace D", "notes.txt"],
        ),
        case(
            "--out a folder without run.jsonl",
            vec![
                ("D/thesis.tex", b"mine".to_vec()),
                ("run.jsonl", small_log()),
            ],
            &["fuse", "--log", "run.jsonl", "--out", "D"],
            &["refusing to replace D", "not a gridfuse output folder"],
        ),
        case(
            "--out equal to an input file",
            vec![("c.json", CALIB_OK.as_bytes().to_vec())],
            &[
                "simulate",
                "--calibration",
                "c.json",
                "--stops",
                "3",
                "--out",
                "c.json",
            ],
            &["--out c.json is the input c.json"],
        ),
        case(
            "compare --out onto an input map",
            vec![
                ("a/metrics.json", b"{}".to_vec()),
                ("a/map.png", vec![0u8; 10]),
            ],
            &["compare", "a", "--out", "a/map.png"],
            &["is the input a/map.png"],
        ),
        case(
            "--out -, a folder",
            with_log(vec![]),
            &["fuse", "--log", "run.jsonl", "--out", "-"],
            &["cannot take an output folder"],
        ),
        // Bad output with exit 0.
        case(
            "calibration ed = 1e308",
            vec![(
                "c.json",
                b"{\n\"format\": \"gridfuse-calib/1\",\n\"ed\": 1e308,\n\"eb\": 1.0\n}\n".to_vec(),
            )],
            &[
                "simulate",
                "--calibration",
                "c.json",
                "--stops",
                "3",
                "--out",
                "r.jsonl",
            ],
            &["c.json:3: ed:", "[0.5, 2]"],
        ),
        case(
            "--pim-k 150",
            with_log(vec![]),
            &[
                "fuse",
                "--log",
                "run.jsonl",
                "--fusion",
                "pim-power",
                "--pim-k",
                "150",
                "--out",
                "o",
            ],
            &["--pim-k must be in [0.1, 10]", "150"],
        ),
        case(
            "--eps 1e-30",
            with_log(vec![]),
            &["fuse", "--log", "run.jsonl", "--eps", "1e-30", "--out", "o"],
            &["--eps must be in [1e-6, 0.5), got 1e-30"],
        ),
        case(
            "a pose of 1e300",
            vec![(
                "run.jsonl",
                log_with_stop(|v| v["odom_pose"][0] = 1e300.into()),
            )],
            &["fuse", "--log", "run.jsonl", "--out", "o"],
            &["run.jsonl:2: odom_pose:", "within ±1e6"],
        ),
        case(
            "model radius_mm = 1e30",
            vec![("m.json", model_with(|v| v["radius_mm"] = 1e30.into()))],
            &["map", "--model", "m.json", "--stops", "5", "--out", "o"],
            &[
                "m.json:",
                ": radius_mm: the local-map radius must be positive, in [1, 1000] mm",
            ],
        ),
        case(
            "model weight 3e38",
            vec![("m.json", model_with(|v| v["w1"][0][0] = 3e38.into()))],
            &["map", "--model", "m.json", "--stops", "5", "--out", "o"],
            &["w1[0][0]", "±1e4"],
        ),
        case(
            "--ed 1e308",
            vec![],
            &[
                "simulate", "--ed", "1e308", "--stops", "3", "--out", "r.jsonl",
            ],
            &["wheel parameter ed", "[0.5, 2]"],
        ),
        // Wrong or missing messages.
        Refused {
            not: vec!["--size 800000"],
            ..case(
                "--cell-mm 0.001",
                vec![],
                &["map", "--cell-mm", "0.001", "--stops", "5", "--out", "o"],
                &[
                    "--cell-mm 0.001 over the world's extent 800 x 800 mm",
                    "limit of 400000000 cells",
                ],
            )
        },
        Refused {
            not: vec![".part", ".o."],
            ..case(
                "--origin-mm nan,nan",
                vec![],
                &[
                    "map",
                    "--origin-mm",
                    "nan,nan",
                    "--stops",
                    "5",
                    "--out",
                    "o",
                ],
                &["--origin-mm must be two finite numbers", "nan,nan"],
            )
        },
        case(
            "4 items in start.pose",
            vec![(
                "w.toml",
                WORLD_OK
                    .replace("150.0, 0.0]", "150.0, 0.0, 5.0]")
                    .into_bytes(),
            )],
            &[
                "simulate", "--world", "w.toml", "--stops", "3", "--out", "r.jsonl",
            ],
            &["w.toml:2: start", "invalid length 4, expected 3 numbers"],
        ),
        case(
            "3 items in a wall's end",
            vec![(
                "w.toml",
                format!("{WORLD_OK}[[wall]]\nfrom = [10.0, 10.0, 1.0]\nto = [200.0, 10.0]\n")
                    .into_bytes(),
            )],
            &["world-png", "--world", "w.toml", "--out", "w.png"],
            &["w.toml:7: from", "invalid length 3, expected 2 numbers"],
        ),
        case(
            "4 items in odom_pose",
            vec![(
                "run.jsonl",
                log_with_stop(|v| v["odom_pose"] = serde_json::json!([1.0, 2.0, 3.0, 4.0])),
            )],
            &["fuse", "--log", "run.jsonl", "--out", "o"],
            &["run.jsonl:2: odom_pose"],
        ),
        case(
            "\"bumps\": \"abc\"",
            vec![("run.jsonl", log_with_stop(|v| v["bumps"] = "abc".into()))],
            &["fuse", "--log", "run.jsonl", "--out", "o"],
            &["run.jsonl:2: bumps: must be a whole number", "\"abc\""],
        ),
        case(
            "\"bumps\": 2^32",
            vec![(
                "run.jsonl",
                log_with_stop(|v| v["bumps"] = 4294967296u64.into()),
            )],
            &["fuse", "--log", "run.jsonl", "--out", "o"],
            &["run.jsonl:2: bumps"],
        ),
        case(
            "bench --runs 0",
            vec![],
            &["bench", "--runs", "0"],
            &["--runs 0"],
        ),
    ]
}

fn lay_out(dir: &Path, files: &[(&str, Vec<u8>)]) {
    for (p, bytes) in files {
        let p = dir.join(p);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(p, bytes).unwrap();
    }
}

#[test]
fn every_case_of_the_issue_is_refused_cleanly() {
    let mut failures = Vec::new();
    for c in refused_cases() {
        let tmp = tempfile::tempdir().unwrap();
        lay_out(tmp.path(), &c.files);
        let before = snapshot(tmp.path());
        let o = run_in(tmp.path(), &c.args, None);
        let after = snapshot(tmp.path());
        let mut why = Vec::new();
        if o.code != 1 {
            why.push(format!("exit {} (want 1)", o.code));
        }
        if !o.stderr.starts_with("gridfuse: error: ")
            || o.stderr.contains("panicked")
            || o.stderr.lines().count() != 2
        {
            why.push("not one clean error line".into());
        }
        for w in &c.says {
            if !o.stderr.contains(w) {
                why.push(format!("does not say {w:?}"));
            }
        }
        for w in &c.not {
            if o.stderr.contains(w) {
                why.push(format!("says {w:?}"));
            }
        }
        if before != after {
            why.push(format!("files changed: {before:?} -> {after:?}"));
        }
        if !(0..50 * 1024).contains(&o.max_rss_kib) {
            why.push(format!("peak memory {} KiB", o.max_rss_kib));
        }
        if !why.is_empty() {
            failures.push(format!(
                "{}: {} — stderr: {}",
                c.name,
                why.join("; "),
                o.stderr.trim()
            ));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn clap_rejects_what_it_cannot_parse_without_a_panic() {
    // `bench --stops 1e9` as typed in the issue: not an integer.
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(tmp.path(), &["bench", "--stops", "1e9"], None);
    assert_eq!(o.code, 2, "{o:?}");
    assert!(o.stderr.contains("--stops"), "{o:?}");
    assert!(snapshot(tmp.path()).is_empty());
}

/// Device nodes, pipes and links are never replaced (as root a rename over
/// `/dev/null` would have replaced the device with a regular file).
#[test]
fn special_files_are_never_replaced() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let c = |p: &Path| std::ffi::CString::new(p.to_str().unwrap()).unwrap();
    // SAFETY: plain libc calls on paths in our own temporary folder.
    assert_eq!(
        unsafe { libc::mkfifo(c(&d.join("pipe")).as_ptr(), 0o644) },
        0
    );
    let root = unsafe { libc::geteuid() } == 0;
    if root {
        let dev = libc::makedev(1, 3); // what /dev/null is
        let rc = unsafe { libc::mknod(c(&d.join("null")).as_ptr(), libc::S_IFCHR | 0o666, dev) };
        assert_eq!(rc, 0, "mknod as root");
    }
    fs::write(d.join("target.jsonl"), b"keep me").unwrap();
    std::os::unix::fs::symlink("target.jsonl", d.join("link")).unwrap();
    fs::write(d.join("w.toml"), WORLD_OK).unwrap();
    let before = snapshot(d);
    let mut targets = vec![("pipe", "a pipe"), ("link", "a symbolic link")];
    if root {
        targets.push(("null", "a device"));
    }
    for (t, kind) in targets {
        for args in [
            vec!["simulate", "--stops", "2", "--out", t],
            vec!["world-png", "--world", "w.toml", "--out", t],
            vec!["map", "--stops", "2", "--out", t],
        ] {
            let o = run_in(d, &args, None);
            assert_eq!(o.code, 1, "{args:?}: {o:?}");
            assert!(o.stderr.contains(kind), "{args:?}: {}", o.stderr);
        }
    }
    assert_eq!(snapshot(d), before);
}

#[test]
fn a_log_from_a_pipe_or_stdin_is_read_once_and_copied_exactly() {
    let log = small_log();
    for how in ["-", "/dev/stdin"] {
        let tmp = tempfile::tempdir().unwrap();
        let o = run_in(
            tmp.path(),
            &["fuse", "--log", how, "--backend", "cpu", "--out", "o"],
            Some(&log),
        );
        assert_eq!(o.code, 0, "{how}: {o:?}");
        assert!(o.stdout.contains("fused"), "{how}: {}", o.stdout);
        assert_eq!(
            fs::read(tmp.path().join("o/run.jsonl")).unwrap(),
            log,
            "{how}"
        );
    }
}

#[test]
fn simulate_to_stdout_writes_the_log_there() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(
        tmp.path(),
        &["simulate", "--stops", "4", "--out", "-"],
        None,
    );
    assert_eq!(o.code, 0, "{o:?}");
    let log = gridfuse::runlog::RunLog::read(o.stdout.as_bytes(), Path::new("-")).unwrap();
    assert_eq!(log.stops.len(), 4);
    assert!(
        o.stderr.contains("four_boxes: 4 stops"),
        "summary on stderr: {}",
        o.stderr
    );
    assert!(snapshot(tmp.path()).is_empty());
}

/// `auto` decides before simulating: a map beyond the GPU memory bound (here an
/// 800x800 map, 2.4 MiB, against `--max-gpu-mb 1`, whose half holds the maps: the
/// same on any adapter) is mapped on the CPU with a notice; `gpu` refuses at once,
/// before the simulation.
#[test]
fn auto_falls_back_to_the_cpu_for_a_map_too_large_for_the_gpu() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(
        tmp.path(),
        &[
            "map",
            "--stops",
            "5",
            "--max-gpu-mb",
            "1",
            "--backend",
            "auto",
            "--out",
            "o",
        ],
        None,
    );
    assert_eq!(o.code, 0, "{o:?}");
    assert!(o.stderr.contains("mapping on the CPU"), "{}", o.stderr);
    assert!(o.stdout.contains("on cpu"), "{}", o.stdout);
    let o = run_in(
        tmp.path(),
        &[
            "map",
            "--stops",
            "5",
            "--max-gpu-mb",
            "1",
            "--backend",
            "gpu",
            "--out",
            "g",
        ],
        None,
    );
    assert_eq!(o.code, 1, "{o:?}");
    assert!(
        !o.stdout.contains("5 stops"),
        "refused before simulating: {}",
        o.stdout
    );
    assert!(!tmp.path().join("g").exists());
}

#[test]
fn gpu_limits_are_checked_from_the_adapter() {
    // lavapipe binds storage buffers up to 128 MiB: 36 M cells do not fit.
    let lavapipe: u64 = 128 << 20;
    let e = gridfuse::gpu::mapper::map_fits(6000, 6000, Some(lavapipe)).unwrap_err();
    assert!(e.contains("6000×6000") && e.contains("128.0 MiB"), "{e}");
    assert!(gridfuse::gpu::mapper::map_fits(800, 800, Some(lavapipe)).is_ok());
    assert!(gridfuse::gpu::mapper::map_fits(u32::MAX as usize, 2, None).is_err());
}

#[test]
fn the_gpu_is_never_handed_a_value_it_prints_as_a_struct() {
    let Some(ctx) = common_gpu() else { return };
    let mut m = gridfuse::gpu::GpuMapper::new(ctx).unwrap();
    let model = gridfuse::ism::Model::default_model();
    let params = gridfuse::fusion::FusionParams::new(
        gridfuse::fusion::FusionRule::Bayes,
        gridfuse::fusion::PriorMode::Model,
        model.prior,
        0.001,
        None,
        model.radius_mm,
    );
    let mut map = gridfuse::fusion::GlobalMap::new(100, 100, 1.0, [0.0, 0.0]);
    let stop = gridfuse::fusion::MapStop {
        x_mm: f32::INFINITY,
        y_mm: 1.0,
        theta_rad: 0.0,
        sensors: [0.0; 8],
    };
    let e = m
        .fuse(&mut map, &model.network, &params, &[stop])
        .unwrap_err()
        .to_string();
    assert!(e.contains("stop 0") && !e.contains("MapStop {"), "{e}");
}

fn common_gpu() -> Option<&'static gridfuse::gpu::GpuContext> {
    static CTX: std::sync::OnceLock<Option<gridfuse::gpu::GpuContext>> = std::sync::OnceLock::new();
    CTX.get_or_init(|| gridfuse::gpu::GpuContext::new(false).ok())
        .as_ref()
}

#[test]
fn pim_power_at_the_edge_of_its_range_stays_finite() {
    // The largest k and smallest ε allowed, 10 000 stops all saying "occupied" on
    // one cell: the J-sum stays finite (at k = 150 half the map was NaN).
    let rule = gridfuse::fusion::FusionRule::PimPower { k: 10.0 };
    let p = gridfuse::fusion::FusionParams::new(
        rule,
        gridfuse::fusion::PriorMode::Model,
        0.06,
        1e-6,
        None,
        85.0,
    );
    let mut s = 0.0f32;
    for _ in 0..10_000 {
        s = p.update(s, 1.0);
    }
    assert!(s.is_finite() && rule.j_inv(s) > 0.99, "{s}");
    let mut s = 0.0f32;
    for _ in 0..10_000 {
        s = p.update(s, 0.0);
    }
    assert!(s.is_finite() && rule.j_inv(s) < 0.01, "{s}");
}

/// A commit interrupted between its two renames (where the atomic exchange is not
/// available) leaves the old folder at `.NAME.old*`: the next run puts it back, and
/// then removes the stale temporaries killed runs left.
#[test]
fn the_next_run_recovers_an_interrupted_commit_and_cleans_debris() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("k");
    let d = AtomicDir::create(&out).unwrap();
    write_bytes(d.join("map.png"), b"old map").unwrap();
    d.commit().unwrap();
    // The crash state: final name gone, old at .k.old*, the new one at .k.part*,
    // plus kill -9 debris of other runs (a half folder and a half file).
    fs::rename(&out, tmp.path().join(".k.oldAbC123")).unwrap();
    fs::create_dir(tmp.path().join(".k.partXyZ789")).unwrap();
    fs::write(tmp.path().join(".k.partXyZ789/map.npy"), vec![0u8; 1 << 20]).unwrap();
    fs::create_dir(tmp.path().join(".k.partQQQ111")).unwrap();
    fs::write(tmp.path().join(".k.tmpZZZ999"), b"half").unwrap();
    // Names that only look alike belong to others and stay.
    fs::create_dir(tmp.path().join(".k.part1.partAAAAAA")).unwrap();
    fs::write(tmp.path().join(".kk.tmpBBBBBB"), b"other").unwrap();
    // A temporary that a live run holds (locked) stays too.
    fs::create_dir(tmp.path().join(".k.partLIVE00")).unwrap();
    let live = fs::File::open(tmp.path().join(".k.partLIVE00")).unwrap();
    use std::os::unix::io::AsRawFd;
    assert_eq!(
        unsafe { libc::flock(live.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) },
        0
    );

    let d = AtomicDir::create(&out).unwrap();
    assert_eq!(
        fs::read(out.join("map.png")).unwrap(),
        b"old map",
        "put back before the run"
    );
    write_bytes(d.join("map.png"), b"new map").unwrap();
    d.commit().unwrap();
    assert_eq!(fs::read(out.join("map.png")).unwrap(), b"new map");
    let mut left: Vec<String> = fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(
        left,
        [".k.part1.partAAAAAA", ".k.partLIVE00", ".kk.tmpBBBBBB", "k"]
    );
    drop(live);
    // A single file's stale temporaries go on its next write.
    fs::write(tmp.path().join(".f.txt.tmpOLD123"), b"half").unwrap();
    write_bytes(tmp.path().join("f.txt"), b"x").unwrap();
    assert!(!tmp.path().join(".f.txt.tmpOLD123").exists());
}

/// A folder gridfuse wrote is replaced whole; one whose files a person changed or
/// added to is not, and the refusal names the file.
#[test]
fn only_folders_gridfuse_wrote_are_replaced() {
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("run.jsonl");
    fs::write(&log, small_log()).unwrap();
    let fuse = |out: &str| {
        run_in(
            tmp.path(),
            &[
                "fuse",
                "--log",
                "run.jsonl",
                "--backend",
                "cpu",
                "--size",
                "200x200",
                // Round the run's stops (near the start, 400, 400): a map with no
                // stop on it is an error.
                "--origin-mm",
                "300,300",
                "--out",
                out,
            ],
            None,
        )
    };
    assert_eq!(fuse("o").code, 0);
    assert_eq!(fuse("o").code, 0, "its own output is replaced");
    fs::write(tmp.path().join("o/metrics.json"), b"{\"edited\": true}").unwrap();
    let o = fuse("o");
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.contains("metrics.json was changed"),
        "{}",
        o.stderr
    );
    assert_eq!(
        fs::read(tmp.path().join("o/metrics.json")).unwrap(),
        b"{\"edited\": true}"
    );
    // A folder of the user's without a manifest is never taken for an output, even
    // when its files are named as an output's: nothing in it is touched.
    let user = tmp.path().join("thesis-work");
    fs::create_dir_all(user.join("thesis")).unwrap();
    for f in ["run.jsonl", "map.png", "metrics.json"] {
        fs::write(user.join(f), b"x").unwrap();
    }
    fs::write(user.join("thesis/map.npy"), b"chapter 3").unwrap();
    let o = fuse("thesis-work");
    assert_eq!(o.code, 1);
    assert!(o.stderr.contains("no gridfuse manifest"), "{}", o.stderr);
    assert_eq!(fs::read(user.join("thesis/map.npy")).unwrap(), b"chapter 3");
    assert!(!user.join(".gridfuse-manifest.json").exists());
}

/// Hostile inputs kept as files (tests/fixtures/issue10/): each is refused by
/// its parser with the file, line and field.
#[test]
fn the_fixtures_of_issue_10_are_refused_by_their_parsers() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/issue10");
    let expect: &[(&str, &str)] = &[
        ("size_1e30.toml", ":1: size_mm:"),
        ("size_1e7.toml", ":1: size_mm:"),
        ("size_2e6.toml", ":1: size_mm:"),
        ("start_pose_4_items.toml", ":2: start:"),
        ("wall_from_3_items.toml", ":4: from:"),
        ("pose_1e300.jsonl", ":2: odom_pose:"),
        ("pose_4_items.jsonl", ":2: odom_pose:"),
        ("bumps_abc.jsonl", ":2: bumps:"),
        ("bumps_2_32.jsonl", ":2: bumps:"),
        ("ed_1e308.calib.json", ":3: ed:"),
        ("radius_1e30.model.json", ": radius_mm:"),
        ("weight_3e38.model.json", ": w1[0][0]:"),
    ];
    let mut seen = 0;
    for e in fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let text = fs::read_to_string(&p).unwrap();
        let err = if name.ends_with(".toml") {
            gridfuse::world::World::parse(&text, &p).err()
        } else if name.ends_with(".jsonl") {
            gridfuse::runlog::RunLog::read(text.as_bytes(), &p).err()
        } else if name.ends_with(".calib.json") {
            gridfuse::odometry::CalibrationFile::parse(&text, &p).err()
        } else if name.ends_with(".model.json") {
            gridfuse::ism::Model::parse(&text, &p).err()
        } else {
            panic!("{name}: which parser?")
        };
        let msg = err
            .unwrap_or_else(|| panic!("{name} was accepted"))
            .to_string();
        let (_, want) = expect
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("{name}: no expectation"));
        assert!(msg.starts_with(&p.display().to_string()), "{msg}");
        assert!(msg.contains(want), "{name}: {msg}");
        seen += 1;
    }
    assert_eq!(seen, expect.len());
}
