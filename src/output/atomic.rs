//! Atomic outputs: a file or a whole folder appears complete or not at all.
//!
//! [`write_file`] writes into a hidden temporary file in the destination's folder,
//! flushes and fsyncs it, then renames it over the destination; if the writer fails
//! the temporary file is removed and the destination is left as it was.
//!
//! [`AtomicDir`] does the same for an output folder: files go into a hidden temporary
//! sibling folder, and [`AtomicDir::commit`] renames it into place (replacing an
//! existing folder only at that moment). Dropped without `commit`, it is removed.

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

/// Writes `path` atomically: `write` fills a buffered writer on a hidden temporary file
/// in the same folder (`.NAME.tmpXXXXXX`), which is then flushed, fsynced and renamed
/// over `path`. Missing parent folders are created.
///
/// If `write` (or any step) fails, the temporary file is removed and `path` is left as
/// it was (absent, or its old content). Errors name `path`. To abort with an error
/// that is not an I/O error, return it wrapped with `std::io::Error::other`.
pub fn write_file<F>(path: impl AsRef<Path>, write: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> io::Result<()>,
{
    let path = path.as_ref();
    let (dir, name) = split(path)?;
    fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut builder = tempfile::Builder::new();
    let prefix = hidden_prefix(&name, "tmp");
    builder.prefix(&prefix);
    if let Some(perm) = file_permissions() {
        builder.permissions(perm);
    }
    // Dropping `tmp` on any early return removes the temporary file.
    let tmp = builder.tempfile_in(&dir).map_err(|e| Error::io(path, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        write(&mut w).map_err(|e| Error::io(path, e))?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    sync_dir(&dir);
    Ok(())
}

/// Writes `bytes` to `path` atomically (see [`write_file`]).
pub fn write_bytes(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    write_file(path, |w| w.write_all(bytes))
}

/// An output folder that appears complete or not at all.
///
/// Write the folder's files under [`AtomicDir::path`] (a hidden temporary sibling of the
/// final folder, `.NAME.partXXXXXX`); [`AtomicDir::commit`] renames it to the final name.
/// If the final folder already exists it is replaced only at commit: the old one is
/// renamed away, the new one renamed in, then the old one deleted. Dropping an
/// `AtomicDir` without committing removes the temporary folder and everything in it,
/// so an error midway leaves no half-written folder behind.
#[derive(Debug)]
pub struct AtomicDir {
    final_dir: PathBuf,
    parent: PathBuf,
    name: OsString,
    temp: Option<tempfile::TempDir>,
}

impl AtomicDir {
    /// Starts an output folder that will become `final_dir` at commit. Missing parent
    /// folders are created. Fails if `final_dir` exists and is not a folder.
    pub fn create(final_dir: impl AsRef<Path>) -> Result<Self> {
        let final_dir = final_dir.as_ref().to_path_buf();
        let (parent, name) = split(&final_dir)?;
        if let Ok(meta) = fs::symlink_metadata(&final_dir) {
            if !meta.is_dir() {
                return Err(Error::invalid(
                    &final_dir,
                    "exists and is not a folder; refusing to replace it with an output folder",
                ));
            }
        }
        fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        let mut builder = tempfile::Builder::new();
        let prefix = hidden_prefix(&name, "part");
        builder.prefix(&prefix);
        if let Some(perm) = dir_permissions() {
            builder.permissions(perm);
        }
        let temp = builder
            .tempdir_in(&parent)
            .map_err(|e| Error::io(&final_dir, e))?;
        Ok(AtomicDir {
            final_dir,
            parent,
            name,
            temp: Some(temp),
        })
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

    /// Renames the temporary folder into place and returns the final path. An existing
    /// folder of that name is replaced (renamed away first, deleted after). On failure
    /// the old folder, if any, is put back and the temporary folder removed.
    pub fn commit(mut self) -> Result<PathBuf> {
        let temp = self
            .temp
            .take()
            .expect("AtomicDir::commit: temporary folder already taken");
        sync_dir(temp.path());
        let old = if fs::symlink_metadata(&self.final_dir).is_ok() {
            // Reserve a unique hidden name for the old folder, then move the old folder there.
            let reserved = tempfile::Builder::new()
                .prefix(&hidden_prefix(&self.name, "old"))
                .tempdir_in(&self.parent)
                .map_err(|e| Error::io(&self.final_dir, e))?;
            let old_path = reserved.keep();
            // On Unix a rename onto an empty folder replaces it; elsewhere remove it first.
            if cfg!(not(unix)) {
                let _ = fs::remove_dir(&old_path);
            }
            if let Err(e) = fs::rename(&self.final_dir, &old_path) {
                let _ = fs::remove_dir(&old_path);
                return Err(Error::io(&self.final_dir, e));
            }
            Some(old_path)
        } else {
            None
        };
        if let Err(e) = fs::rename(temp.path(), &self.final_dir) {
            if let Some(old_path) = &old {
                let _ = fs::rename(old_path, &self.final_dir);
            }
            return Err(Error::io(&self.final_dir, e));
        }
        // The temporary folder now lives at the final name; don't let its guard delete it.
        let _ = temp.keep();
        sync_dir(&self.parent);
        if let Some(old_path) = old {
            fs::remove_dir_all(&old_path).map_err(|e| Error::io(&old_path, e))?;
        }
        Ok(self.final_dir.clone())
    }
}
