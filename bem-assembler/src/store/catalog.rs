//! A store directory as users manage it (issue 19): `DIR/ID.h5` operator files (ID their
//! fingerprint), the marker `DIR/.bemdem-store`, and the last use of each file as the
//! modification time of `DIR/.used/ID` (touched whenever a run opens the file; the file's own
//! times are left alone, since its identity guards against changes underneath).
//!
//! A file is in use while a process has it open as an [`OperatorFile`](super::operator_file::OperatorFile):
//! that holds a shared `flock` on it. Removal takes the lock exclusively first, so a file in use
//! is never removed, and a run cannot open a file while it is being removed.

use super::operator_file::{FORMAT, Summary, read_summary};
use crate::{Error, Result};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// The file that marks a directory as a store.
pub const STORE_MARKER: &str = ".bemdem-store";

/// One operator file of a store.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Store id (file name without `.h5`).
    pub id: String,
    /// The file.
    pub path: PathBuf,
    /// Its metadata; None when the file cannot be read as an operator file.
    pub summary: Option<Summary>,
    /// Size, bytes.
    pub size: u64,
    /// When it was written.
    pub created: SystemTime,
    /// When a run last opened it (its creation when never).
    pub last_used: SystemTime,
    /// A process has it open now.
    pub in_use: bool,
}

fn io(path: &Path, what: &str) -> impl FnOnce(std::io::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Io { path, what, source }
}

/// Marks `dir` as a store (idempotent).
pub fn mark_store(dir: &Path) -> Result<()> {
    let marker = dir.join(STORE_MARKER);
    if !marker.exists() {
        std::fs::write(&marker, format!("{FORMAT} store\n")).map_err(io(&marker, "writing"))?;
    }
    Ok(())
}

/// Records that the operator file at `path` is being used now, if it lies in a store.
pub fn mark_used(path: &Path) {
    let (Some(dir), Some(stem)) = (path.parent(), path.file_stem()) else { return };
    if !dir.join(STORE_MARKER).is_file() {
        return;
    }
    let used = dir.join(".used");
    let _ = std::fs::create_dir_all(&used).and_then(|()| std::fs::File::create(used.join(stem)).map(drop));
}

/// Takes a shared lock on an open operator file (held while the file is in use); fails
/// at once when the file is being removed.
pub(crate) fn lock_shared(file: &std::fs::File, path: &Path) -> Result<()> {
    // SAFETY: flock on a descriptor we own.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) };
    if r == 0 {
        Ok(())
    } else {
        Err(Error::Dataset {
            path: path.to_path_buf(),
            dataset: "/".into(),
            problem: "is being removed from its store".into(),
        })
    }
}

/// The exclusive lock of a file nobody uses, or None when it is in use.
fn lock_unused(path: &Path) -> Result<Option<std::fs::File>> {
    let file = std::fs::File::open(path).map_err(io(path, "opening"))?;
    // SAFETY: flock on a descriptor we own.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    Ok((r == 0).then_some(file))
}

/// The ids of the operator files of `dir`, sorted.
fn ids(dir: &Path) -> Result<Vec<String>> {
    let mut ids: Vec<String> = std::fs::read_dir(dir)
        .map_err(io(dir, "reading the store"))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".h5")).map(str::to_owned))
        .filter(|id| !id.starts_with('.'))
        .collect();
    ids.sort();
    Ok(ids)
}

/// Every operator file of the store `dir` (unreadable ones without a summary).
pub fn list(dir: &Path) -> Result<Vec<Entry>> {
    let mut out = vec![];
    for id in ids(dir)? {
        if let Some(e) = entry(&dir.join(format!("{id}.h5")))? {
            out.push(e);
        }
    }
    Ok(out)
}

/// The listing of one operator file (None if it vanished meanwhile).
pub fn entry(path: &Path) -> Result<Option<Entry>> {
    let Ok(meta) = std::fs::metadata(path) else { return Ok(None) };
    let id = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = path.parent().unwrap_or(Path::new("."));
    let created = meta.modified().unwrap_or(SystemTime::UNIX_EPOCH);
    let last_used = std::fs::metadata(dir.join(".used").join(&id))
        .and_then(|m| m.modified())
        .map_or(created, |t| t.max(created));
    let in_use = lock_unused(path)?.is_none();
    let summary = read_summary(path).ok();
    Ok(Some(Entry { id, path: path.to_path_buf(), summary, size: meta.len(), created, last_used, in_use }))
}

/// Removes operator file `id` of the store `dir`, unless a process has it open.
pub fn remove(dir: &Path, id: &str) -> Result<()> {
    remove_file(&dir.join(format!("{id}.h5")))
}

/// Removes the operator file at `path` (and its last-use record), unless a process has it open.
pub fn remove_file(path: &Path) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let id = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    if !path.is_file() {
        return Err(Error::Case {
            key: "id".into(),
            problem: format!("no operator file {id} in {}", dir.display()),
        });
    }
    let Some(_lock) = lock_unused(path)? else {
        return Err(Error::Case {
            key: "id".into(),
            problem: format!("{} is in use by a run; not removed", path.display()),
        });
    };
    std::fs::remove_file(path).map_err(io(path, "removing"))?;
    let _ = std::fs::remove_file(dir.join(".used").join(&id));
    Ok(())
}

/// Removes the least recently used files of `dir` until the store holds at most `max_bytes`;
/// files in use are kept (and counted). Returns what was removed.
pub fn gc(dir: &Path, max_bytes: u64) -> Result<Vec<Entry>> {
    let mut entries = list(dir)?;
    let mut total: u64 = entries.iter().map(|e| e.size).sum();
    entries.sort_by(|a, b| a.last_used.cmp(&b.last_used).then_with(|| a.id.cmp(&b.id)));
    let mut removed = vec![];
    for e in entries {
        if total <= max_bytes {
            break;
        }
        if e.in_use || remove(dir, &e.id).is_err() {
            continue;
        }
        total -= e.size;
        removed.push(e);
    }
    Ok(removed)
}
