//! Atomic outputs: a file or a whole folder appears complete or not at all.
//!
//! [`write_file`] writes into a hidden temporary file in the destination's folder,
//! flushes and fsyncs it, then renames it over the destination; if the writer fails
//! the temporary file is removed and the destination is left as it was.
//!
//! [`AtomicDir`] does the same for an output folder: files go into a hidden temporary
//! sibling folder, and [`AtomicDir::commit`] renames it into place (replacing an
//! existing folder only at that moment). Dropped without `commit`, it is removed.
//!
//! Nothing that gridfuse did not write is replaced: a file output must be absent or a
//! regular file (never a device, pipe, socket, symbolic link or folder); an output
//! folder must be absent, empty, or hold only the files its manifest lists
//! ([`crate::output::manifest`]). A folder is swapped in with one atomic exchange
//! (Linux `renameat2(RENAME_EXCHANGE)`), so a crash at any moment leaves the old or
//! the new folder under the final name. Where the exchange is not available it takes
//! two renames, and a crash between them leaves the old folder at `.NAME.old*`: the
//! next run for that name puts it back first. Every run also removes the temporaries
//! (`.NAME.part*`, `.NAME.old*`, `.NAME.tmp*`) that killed runs left behind; those of
//! a run still in progress are locked (`flock`) and left alone. docs/outputs.md
//! describes this for users.

use std::ffi::OsString;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The folder a path lives in (`.` for a bare name), and its file name.
fn split(path: &Path) -> Result<(PathBuf, OsString)> {
    let name = path.file_name().ok_or_else(|| {
        Error::invalid(
            path,
            "not a file or folder name (ends in `..` or is a root)",
        )
    })?;
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((parent, name.to_os_string()))
}

/// A hidden prefix for temporary siblings of `name`: `.name.` + `tag`.
fn hidden_prefix(name: &OsString, tag: &str) -> OsString {
    let mut p = OsString::from(".");
    p.push(name);
    p.push(".");
    p.push(tag);
    p
}

/// Fsyncs a folder so that a rename inside it is durable (best effort: not every
/// platform can open a folder for syncing).
fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

#[cfg(unix)]
fn file_permissions() -> Option<fs::Permissions> {
    use std::os::unix::fs::PermissionsExt;
    // Subject to the umask, as for any file the program creates.
    Some(fs::Permissions::from_mode(0o666))
}
#[cfg(not(unix))]
fn file_permissions() -> Option<fs::Permissions> {
    None
}

#[cfg(unix)]
fn dir_permissions() -> Option<fs::Permissions> {
    use std::os::unix::fs::PermissionsExt;
    Some(fs::Permissions::from_mode(0o777))
}
#[cfg(not(unix))]
fn dir_permissions() -> Option<fs::Permissions> {
    None
}

/// Random characters tempfile appends to a temporary's prefix.
const RAND_CHARS: usize = 6;

/// Refuses `-` and anything at `path` that is not a regular file (a device, pipe,
/// socket, symbolic link or folder): replacing it would destroy what it is.
pub fn check_file_target(path: &Path) -> Result<()> {
    if path.as_os_str() == "-" {
        return Err(Error::invalid(
            path,
            "`-` (standard output) is not supported for this output; give a file name",
        ));
    }
    match fs::symlink_metadata(path) {
        Ok(m) if !m.file_type().is_file() => Err(Error::invalid(
            path,
            format!(
                "is {}; refusing to replace it with a file",
                crate::output::manifest::kind_name(&m.file_type())
            ),
        )),
        _ => Ok(()),
    }
}

/// Takes an exclusive `flock` on an open file or folder without waiting: `Ok(true)`
/// when taken, `Ok(false)` when another process holds it.
#[cfg(unix)]
fn try_lock(f: &fs::File) -> io::Result<bool> {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a descriptor this `File` owns.
    let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}
#[cfg(not(unix))]
fn try_lock(_: &fs::File) -> io::Result<bool> {
    Ok(true)
}

/// Is the temporary at `path` left by a run that is gone (nobody holds its lock)?
fn is_stale(path: &Path) -> bool {
    match fs::File::open(path) {
        Ok(f) => matches!(try_lock(&f), Ok(true)),
        Err(_) => false,
    }
}

/// The hidden temporaries of `name` in `parent` with one of `tags`
/// (`.NAME.TAG` + six random characters).
fn temporaries(parent: &Path, name: &OsString, tags: &[&str]) -> Vec<PathBuf> {
    let Ok(rd) = fs::read_dir(parent) else {
        return Vec::new();
    };
    let prefixes: Vec<String> = tags
        .iter()
        .map(|t| hidden_prefix(name, t).to_string_lossy().into_owned())
        .collect();
    let mut out: Vec<PathBuf> = rd
        .filter_map(|e| e.ok())
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            prefixes.iter().any(|p| {
                n.len() == p.len() + RAND_CHARS
                    && n.starts_with(p.as_str())
                    && n[p.len()..].chars().all(|c| c.is_ascii_alphanumeric())
            })
        })
        .map(|e| e.path())
        .collect();
    out.sort();
    out
}

/// Removes the stale temporaries of `name` in `parent` that killed runs left.
fn clean_stale(parent: &Path, name: &OsString, tags: &[&str]) {
    for p in temporaries(parent, name, tags) {
        if !is_stale(&p) {
            continue;
        }
        match fs::symlink_metadata(&p) {
            Ok(m) if m.is_dir() => {
                let _ = fs::remove_dir_all(&p);
            }
            Ok(m) if m.is_file() => {
                let _ = fs::remove_file(&p);
            }
            _ => {}
        }
    }
}

/// Writes `path` atomically: `write` fills a buffered writer on a hidden temporary file
/// in the same folder (`.NAME.tmpXXXXXX`), which is then flushed, fsynced and renamed
/// over `path`. Missing parent folders are created.
///
/// If `write` (or any step) fails, the temporary file is removed and `path` is left as
/// it was (absent, or its old content). Errors name `path`. To abort with an error
/// that is not an I/O error, return it wrapped with `std::io::Error::other`.
/// `path` must be absent or a regular file ([`check_file_target`]); temporaries of
/// killed earlier writes of `path` are removed.
pub fn write_file<F>(path: impl AsRef<Path>, write: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> io::Result<()>,
{
    let path = path.as_ref();
    check_file_target(path)?;
    let (dir, name) = split(path)?;
    fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    clean_stale(&dir, &name, &["tmp"]);
    let mut builder = tempfile::Builder::new();
    let prefix = hidden_prefix(&name, "tmp");
    builder.prefix(&prefix).rand_bytes(RAND_CHARS);
    if let Some(perm) = file_permissions() {
        builder.permissions(perm);
    }
    // Dropping `tmp` on any early return removes the temporary file.
    let tmp = builder.tempfile_in(&dir).map_err(|e| Error::io(path, e))?;
    let _ = try_lock(tmp.as_file());
    {
        let mut w = BufWriter::new(tmp.as_file());
        write(&mut w).map_err(|e| Error::io(path, e))?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
    // Checked again: something may have appeared at `path` meanwhile.
    check_file_target(path)?;
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    sync_dir(&dir);
    Ok(())
}

/// Writes `bytes` to `path` atomically (see [`write_file`]).
pub fn write_bytes(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    write_file(path, |w| w.write_all(bytes))
}

/// Swaps two paths atomically (Linux `renameat2(RENAME_EXCHANGE)`); `Ok(false)` where
/// the system or file system cannot.
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> io::Result<bool> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let ca = CString::new(a.as_os_str().as_bytes()).map_err(io::Error::other)?;
    let cb = CString::new(b.as_os_str().as_bytes()).map_err(io::Error::other)?;
    const RENAME_EXCHANGE: libc::c_uint = 1 << 1;
    // SAFETY: two NUL-terminated paths that live across the call.
    let rc = unsafe {
        libc::syscall(
            libc::SYS_renameat2,
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            RENAME_EXCHANGE,
        )
    };
    if rc == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::EINVAL) | Some(libc::ENOSYS) | Some(libc::EOPNOTSUPP) => Ok(false),
        _ => Err(e),
    }
}
#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> io::Result<bool> {
    Ok(false)
}

/// An output folder that appears complete or not at all.
///
/// Write the folder's files under [`AtomicDir::path`] (a hidden temporary sibling of the
/// final folder, `.NAME.partXXXXXX`); [`AtomicDir::commit`] writes the folder's
/// manifest and moves it to the final name. An existing folder of that name is
/// replaced only at commit, and only when gridfuse wrote it (see the module docs).
/// Dropping an `AtomicDir` without committing removes the temporary folder and
/// everything in it, so an error midway leaves no half-written folder behind.
#[derive(Debug)]
pub struct AtomicDir {
    final_dir: PathBuf,
    parent: PathBuf,
    name: OsString,
    temp: Option<tempfile::TempDir>,
    /// Holds the temporary folder's lock while this run writes it.
    _lock: Option<fs::File>,
}

/// Refuses a non-folder at `final_dir` and a folder gridfuse may not replace.
fn check_dir_target(final_dir: &Path) -> Result<()> {
    match fs::symlink_metadata(final_dir) {
        Ok(meta) if !meta.is_dir() => Err(Error::invalid(
            final_dir,
            format!(
                "exists and is not a folder ({}); refusing to replace it with an output folder",
                crate::output::manifest::kind_name(&meta.file_type())
            ),
        )),
        Ok(_) => crate::output::manifest::check_replaceable(final_dir),
        Err(_) => Ok(()),
    }
}

impl AtomicDir {
    /// Checks, without writing anything, that an output folder could go to
    /// `final_dir` (what [`AtomicDir::create`] checks), so that a long job can fail
    /// at once instead of at the end.
    pub fn check_target(final_dir: &Path) -> Result<()> {
        let (parent, name) = split(final_dir)?;
        if final_dir.as_os_str() == "-" {
            return Err(Error::invalid(
                final_dir,
                "`-` (standard output) cannot take an output folder; give a folder name",
            ));
        }
        AtomicDir::recover(final_dir, &parent, &name);
        check_dir_target(final_dir)
    }

    /// Starts an output folder that will become `final_dir` at commit. Missing parent
    /// folders are created. Fails if `final_dir` exists and is not a folder, or is a
    /// folder gridfuse may not replace. First puts back a folder that a crash midway
    /// through an earlier commit left at `.NAME.old*`, and removes stale temporaries.
    pub fn create(final_dir: impl AsRef<Path>) -> Result<Self> {
        let final_dir = final_dir.as_ref().to_path_buf();
        let (parent, name) = split(&final_dir)?;
        if final_dir.as_os_str() == "-" {
            return Err(Error::invalid(
                &final_dir,
                "`-` (standard output) cannot take an output folder; give a folder name",
            ));
        }
        AtomicDir::recover(&final_dir, &parent, &name);
        check_dir_target(&final_dir)?;
        fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        let mut builder = tempfile::Builder::new();
        let prefix = hidden_prefix(&name, "part");
        builder.prefix(&prefix).rand_bytes(RAND_CHARS);
        if let Some(perm) = dir_permissions() {
            builder.permissions(perm);
        }
        let temp = builder
            .tempdir_in(&parent)
            .map_err(|e| Error::io(&final_dir, e))?;
        let lock = fs::File::open(temp.path()).ok();
        if let Some(f) = &lock {
            let _ = try_lock(f);
        }
        Ok(AtomicDir {
            final_dir,
            parent,
            name,
            temp: Some(temp),
            _lock: lock,
        })
    }

    /// The recovery the module docs promise: with no folder at the final name, a
    /// stale `.NAME.old*` (a commit interrupted between its two renames) is renamed
    /// back; then stale `.NAME.part*`, `.NAME.old*` and `.NAME.tmp*` are removed.
    fn recover(final_dir: &Path, parent: &Path, name: &OsString) {
        if fs::symlink_metadata(final_dir).is_err() {
            if let Some(old) = temporaries(parent, name, &["old"])
                .into_iter()
                .find(|p| p.is_dir() && is_stale(p))
            {
                if fs::rename(&old, final_dir).is_ok() {
                    eprintln!(
                        "gridfuse: notice: put back {} from {} (an earlier run stopped while replacing it)",
                        final_dir.display(),
                        old.display()
                    );
                    sync_dir(parent);
                }
            }
        }
        clean_stale(parent, name, &["part", "old", "tmp"]);
    }

    /// The temporary folder to write into (valid until commit or drop).
    pub fn path(&self) -> &Path {
        // `temp` is only taken by `commit`, which consumes `self`.
        self.temp
            .as_ref()
            .map(|t| t.path())
            .unwrap_or(&self.final_dir)
    }

    /// A path inside the temporary folder: `self.path().join(name)`.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.path().join(name)
    }

    /// The folder's name once committed.
    pub fn final_path(&self) -> &Path {
        &self.final_dir
    }

    /// An error about a file inside the temporary folder, renamed to name the file's
    /// place in the final folder (users never see the hidden temporary).
    pub fn rename_error(&self, e: Error) -> Error {
        let fix = |p: PathBuf| match p.strip_prefix(self.path()) {
            Ok(rel) => self.final_dir.join(rel),
            Err(_) => p,
        };
        match e {
            Error::Io { path, source } => Error::Io {
                path: fix(path),
                source,
            },
            Error::Invalid { path, message } => Error::Invalid {
                path: fix(path),
                message,
            },
            Error::Parse {
                path,
                line,
                field,
                message,
            } => Error::Parse {
                path: fix(path),
                line,
                field,
                message,
            },
            other => other,
        }
    }

    /// Writes the manifest, then moves the temporary folder to the final name and
    /// returns it. An existing folder there is replaced only if gridfuse may replace
    /// it (checked again now), by an atomic exchange where the system has one. On
    /// failure the old folder, if any, stays (or is put back) and the temporary
    /// folder is removed.
    pub fn commit(mut self) -> Result<PathBuf> {
        let temp = self
            .temp
            .take()
            .expect("AtomicDir::commit: temporary folder already taken");
        crate::output::manifest::Manifest::write_into(temp.path())
            .map_err(|e| self.rename_error(e))?;
        sync_dir(temp.path());
        check_dir_target(&self.final_dir)?;
        if fs::symlink_metadata(&self.final_dir).is_ok() {
            // The old folder goes to the temporary's name, the new one to the final.
            if exchange(temp.path(), &self.final_dir).map_err(|e| Error::io(&self.final_dir, e))? {
                sync_dir(&self.parent);
                // `temp` now names the old folder: dropping the guard deletes it (a
                // crash before that leaves a stale `.NAME.part*` for the next run).
                drop(temp);
                return Ok(self.final_dir.clone());
            }
            return self.commit_by_two_renames(temp);
        }
        if let Err(e) = fs::rename(temp.path(), &self.final_dir) {
            return Err(Error::io(&self.final_dir, e));
        }
        // The temporary folder now lives at the final name; don't let its guard delete it.
        let _ = temp.keep();
        sync_dir(&self.parent);
        Ok(self.final_dir.clone())
    }

    /// The fallback without an atomic exchange: old folder to `.NAME.old*` (locked),
    /// new folder to the final name, old folder deleted.
    fn commit_by_two_renames(&self, temp: tempfile::TempDir) -> Result<PathBuf> {
        let reserved = tempfile::Builder::new()
            .prefix(&hidden_prefix(&self.name, "old"))
            .rand_bytes(RAND_CHARS)
            .tempdir_in(&self.parent)
            .map_err(|e| Error::io(&self.final_dir, e))?;
        let old_path = reserved.keep();
        // Hold the old folder's lock across the renames, so that a concurrent run does
        // not take it for a stale one.
        let old_lock = fs::File::open(&self.final_dir).ok();
        if let Some(f) = &old_lock {
            let _ = try_lock(f);
        }
        // On Unix a rename onto an empty folder replaces it; elsewhere remove it first.
        if cfg!(not(unix)) {
            let _ = fs::remove_dir(&old_path);
        }
        if let Err(e) = fs::rename(&self.final_dir, &old_path) {
            let _ = fs::remove_dir(&old_path);
            return Err(Error::io(&self.final_dir, e));
        }
        if let Err(e) = fs::rename(temp.path(), &self.final_dir) {
            let _ = fs::rename(&old_path, &self.final_dir);
            return Err(Error::io(&self.final_dir, e));
        }
        let _ = temp.keep();
        sync_dir(&self.parent);
        fs::remove_dir_all(&old_path).map_err(|e| Error::io(&old_path, e))?;
        drop(old_lock);
        Ok(self.final_dir.clone())
    }
}

/// The absolute, link-free form of `p`, for paths that may not exist yet: the
/// nearest existing ancestor is canonicalised and the rest appended.
fn resolve(p: &Path) -> Option<PathBuf> {
    if let Ok(c) = fs::canonicalize(p) {
        return Some(c);
    }
    let mut tail = Vec::new();
    let mut cur = p;
    loop {
        let name = cur.file_name()?;
        tail.push(name.to_os_string());
        cur = match cur.parent() {
            Some(q) if !q.as_os_str().is_empty() => q,
            _ => Path::new("."),
        };
        if let Ok(c) = fs::canonicalize(cur) {
            let mut out = c;
            for n in tail.iter().rev() {
                out.push(n);
            }
            return Some(out);
        }
    }
}

/// Refuses an output `out` (`option` names it, e.g. `--out`) that is one of the
/// `inputs` or a folder holding one: writing it would replace what the command reads
/// (`fuse --log D/run.jsonl --out D`). `-` and `builtin:` inputs are not files.
pub fn check_not_input(option: &str, out: &Path, inputs: &[&Path]) -> Result<()> {
    let Some(o) = resolve(out) else {
        return Ok(());
    };
    for input in inputs {
        let s = input.to_string_lossy();
        if s == "-" || s.starts_with("builtin:") {
            continue;
        }
        let Some(i) = resolve(input) else {
            continue;
        };
        if i == o || i.starts_with(&o) {
            return Err(Error::Usage(format!(
                "{option} {} {} the input {}: writing it would replace what is being read; choose another {option}",
                out.display(),
                if i == o { "is" } else { "contains" },
                input.display()
            )));
        }
    }
    Ok(())
}
