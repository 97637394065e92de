//! Atomic outputs: a failure midway leaves neither a half file nor a half folder.

use std::fs;
use std::path::Path;

use gridfuse::output::atomic::{write_bytes, write_file, AtomicDir};
use gridfuse::output::manifest::MANIFEST_FILE;

/// Everything in `dir`, sorted (hidden temporaries included).
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn write_file_writes_the_whole_content() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("a.txt");
    write_file(&p, |w| w.write_all(b"hello")).unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"hello");
    assert_eq!(listing(tmp.path()), vec!["a.txt"]);
}

#[test]
fn failing_writer_leaves_no_file_and_no_temporary() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("half.bin");
    let err = write_file(&p, |w| {
        w.write_all(&[7u8; 100_000])?;
        Err(std::io::Error::other("simulated failure midway"))
    })
    .unwrap_err();
    assert!(
        err.to_string().contains("half.bin"),
        "error names the file: {err}"
    );
    assert!(err.to_string().contains("simulated failure midway"));
    assert!(!p.exists());
    assert!(listing(tmp.path()).is_empty(), "{:?}", listing(tmp.path()));
}

#[test]
fn failing_writer_keeps_the_old_content() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("keep.txt");
    write_bytes(&p, b"old").unwrap();
    let _ = write_file(&p, |w| {
        w.write_all(b"new but partial")?;
        Err(std::io::Error::other("boom"))
    });
    assert_eq!(fs::read(&p).unwrap(), b"old");
    write_bytes(&p, b"new").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"new");
    assert_eq!(listing(tmp.path()), vec!["keep.txt"]);
}

#[test]
fn write_file_creates_missing_parents() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("x/y/z.txt");
    write_bytes(&p, b"z").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"z");
}

#[test]
fn committed_folder_appears_with_its_files() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let dir = AtomicDir::create(&out).unwrap();
    assert!(!out.exists(), "nothing at the final name before commit");
    write_bytes(dir.join("map.png"), b"png").unwrap();
    fs::write(dir.join("metrics.json"), b"{}").unwrap();
    assert_eq!(dir.commit().unwrap(), out);
    assert_eq!(
        listing(&out),
        vec![MANIFEST_FILE, "map.png", "metrics.json"]
    );
    assert_eq!(
        listing(tmp.path()),
        vec!["run"],
        "no temporary siblings left"
    );
}

#[test]
fn folder_dropped_midway_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let result: gridfuse::Result<()> = (|| {
        let dir = AtomicDir::create(&out)?;
        write_bytes(dir.join("map.png"), b"png")?;
        // A later step fails before commit (e.g. a bad log line).
        Err(gridfuse::Error::Usage("bad line".into()))
    })();
    assert!(result.is_err());
    assert!(!out.exists());
    assert!(listing(tmp.path()).is_empty(), "{:?}", listing(tmp.path()));
}

#[test]
fn existing_folder_is_replaced_only_at_commit() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let dir = AtomicDir::create(&out).unwrap();
    write_bytes(dir.join("old.txt"), b"old").unwrap();
    dir.commit().unwrap();

    // A failed rewrite leaves the old folder untouched.
    {
        let dir = AtomicDir::create(&out).unwrap();
        write_bytes(dir.join("new.txt"), b"new").unwrap();
        assert_eq!(listing(&out), vec![MANIFEST_FILE, "old.txt"]);
    }
    assert_eq!(listing(&out), vec![MANIFEST_FILE, "old.txt"]);
    assert_eq!(listing(tmp.path()), vec!["run"]);

    // A committed rewrite replaces it whole.
    let dir = AtomicDir::create(&out).unwrap();
    write_bytes(dir.join("new.txt"), b"new").unwrap();
    dir.commit().unwrap();
    assert_eq!(listing(&out), vec![MANIFEST_FILE, "new.txt"]);
    assert_eq!(
        listing(tmp.path()),
        vec!["run"],
        "the old folder was deleted"
    );
}

#[test]
fn a_file_in_the_way_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    fs::write(&out, b"i am a file").unwrap();
    let err = AtomicDir::create(&out).unwrap_err();
    assert!(err.to_string().contains("not a folder"), "{err}");
    assert_eq!(fs::read(&out).unwrap(), b"i am a file");
}
