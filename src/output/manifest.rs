//! The manifest of an output folder: the files gridfuse wrote there, with their sizes
//! and content hashes, so that a later run replaces the folder only when it holds
//! nothing else (no file a person added or changed is ever deleted).
//!
//! The manifest is `.gridfuse-manifest.json` at the folder's top:
//! `{"format": "gridfuse-outputs/1", "files": [{"path": "bayes/map.png", "bytes": 1234,
//! "fnv1a64": "…"}, …]}` (paths relative, `/`-separated, sorted).

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The manifest's file name inside an output folder.
pub const MANIFEST_FILE: &str = ".gridfuse-manifest.json";
/// Its `format` value.
pub const MANIFEST_FORMAT: &str = "gridfuse-outputs/1";

/// One file gridfuse wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// Relative path, `/`-separated.
    pub path: String,
    /// Size, bytes.
    pub bytes: u64,
    /// FNV-1a 64-bit hash of the content, 16 hex digits.
    pub fnv1a64: String,
}

/// The files of an output folder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// The manifest format string.
    pub format: String,
    /// Every file written, with its size and hash.
    pub files: Vec<ManifestEntry>,
}

/// FNV-1a, 64 bits, of a file's content.
fn hash_file(path: &Path) -> Result<(u64, String)> {
    let mut f = fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut n = 0u64;
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let k = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if k == 0 {
            break;
        }
        n += k as u64;
        for &b in &buf[..k] {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    Ok((n, format!("{h:016x}")))
}

/// What a folder holds, walked without following links: (relative path, kind).
enum Found {
    File,
    Dir,
    Other(&'static str),
}

fn walk(root: &Path, rel: &str, out: &mut Vec<(String, Found)>) -> Result<()> {
    let dir = if rel.is_empty() {
        root.to_path_buf()
    } else {
        root.join(rel)
    };
    let mut entries: Vec<_> = fs::read_dir(&dir)
        .map_err(|e| Error::io(&dir, e))?
        .collect::<std::io::Result<_>>()
        .map_err(|e| Error::io(&dir, e))?;
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let name = e.file_name().to_string_lossy().into_owned();
        let r = if rel.is_empty() {
            name
        } else {
            format!("{rel}/{name}")
        };
        let ft = e.file_type().map_err(|err| Error::io(e.path(), err))?;
        if ft.is_dir() {
            out.push((r.clone(), Found::Dir));
            walk(root, &r, out)?;
        } else if ft.is_file() {
            out.push((r, Found::File));
        } else {
            out.push((r, Found::Other(kind_name(&ft))));
        }
    }
    Ok(())
}

/// A file type in words, for messages.
pub fn kind_name(ft: &fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_char_device() {
            return "a device (character device)";
        }
        if ft.is_block_device() {
            return "a device (block device)";
        }
        if ft.is_fifo() {
            return "a pipe (FIFO)";
        }
        if ft.is_socket() {
            return "a socket";
        }
    }
    if ft.is_symlink() {
        "a symbolic link"
    } else if ft.is_dir() {
        "a folder"
    } else if ft.is_file() {
        "a file"
    } else {
        "not a regular file"
    }
}

impl Manifest {
    /// The manifest of every file under `dir` (the manifest file itself excepted).
    pub fn of_dir(dir: &Path) -> Result<Manifest> {
        let mut found = Vec::new();
        walk(dir, "", &mut found)?;
        let mut files = Vec::new();
        for (rel, kind) in found {
            match kind {
                Found::File if rel == MANIFEST_FILE => {}
                Found::File => {
                    let (bytes, fnv1a64) = hash_file(&dir.join(&rel))?;
                    files.push(ManifestEntry {
                        path: rel,
                        bytes,
                        fnv1a64,
                    });
                }
                Found::Dir => {}
                Found::Other(what) => {
                    return Err(Error::invalid(
                        dir.join(&rel),
                        format!("is {what}; an output folder holds only files"),
                    ))
                }
            }
        }
        Ok(Manifest {
            format: MANIFEST_FORMAT.into(),
            files,
        })
    }

    /// Writes the manifest of `dir` into it (plain write: `dir` is a temporary folder).
    pub fn write_into(dir: &Path) -> Result<()> {
        let m = Manifest::of_dir(dir)?;
        let text = serde_json::to_string_pretty(&m).expect("JSON of plain values");
        let p = dir.join(MANIFEST_FILE);
        fs::write(&p, format!("{text}\n")).map_err(|e| Error::io(&p, e))?;
        if let Ok(f) = fs::File::open(&p) {
            let _ = f.sync_all();
        }
        Ok(())
    }

    /// The manifest in `dir`, if it has a readable one.
    pub fn load(dir: &Path) -> Option<Manifest> {
        let text = fs::read_to_string(dir.join(MANIFEST_FILE)).ok()?;
        serde_json::from_str::<Manifest>(&text)
            .ok()
            .filter(|m| m.format == MANIFEST_FORMAT)
    }
}

fn refuse(dir: &Path, what: String) -> Error {
    Error::Usage(format!(
        "refusing to replace {}: {what}; gridfuse only replaces output folders it wrote \
         (move that away or choose another output)",
        dir.display()
    ))
}

/// May gridfuse replace the existing folder `dir`? Yes when it is empty, or holds only
/// files its manifest lists with unchanged sizes and contents. A folder without a
/// manifest is never taken for an output (whatever its files are named). Otherwise an
/// error naming the first file in the way.
pub fn check_replaceable(dir: &Path) -> Result<()> {
    let mut found = Vec::new();
    walk(dir, "", &mut found)?;
    if found.is_empty() {
        return Ok(());
    }
    let manifest = Manifest::load(dir);
    for (rel, kind) in &found {
        if let Found::Other(what) = kind {
            return Err(refuse(dir, format!("{rel} is {what}")));
        }
    }
    match manifest {
        Some(m) => {
            for (rel, kind) in &found {
                match kind {
                    Found::File if rel == MANIFEST_FILE => {}
                    Found::File => {
                        let Some(entry) = m.files.iter().find(|e| &e.path == rel) else {
                            return Err(refuse(
                                dir,
                                format!("it holds {rel}, which gridfuse did not write"),
                            ));
                        };
                        let (bytes, hash) = hash_file(&dir.join(rel))?;
                        if bytes != entry.bytes || hash != entry.fnv1a64 {
                            return Err(refuse(
                                dir,
                                format!("{rel} was changed after gridfuse wrote it"),
                            ));
                        }
                    }
                    Found::Dir => {
                        let prefix = format!("{rel}/");
                        if !m.files.iter().any(|e| e.path.starts_with(&prefix)) {
                            return Err(refuse(
                                dir,
                                format!("it holds the folder {rel}, which gridfuse did not write"),
                            ));
                        }
                    }
                    Found::Other(_) => unreachable!("refused above"),
                }
            }
            Ok(())
        }
        None => Err(refuse(
            dir,
            format!(
                "it holds {} and no gridfuse manifest (.gridfuse-manifest.json): it is not a gridfuse output folder",
                found[0].0
            ),
        )),
    }
}

/// The path of a manifest inside `dir`.
pub fn manifest_path(dir: &Path) -> PathBuf {
    dir.join(MANIFEST_FILE)
}
