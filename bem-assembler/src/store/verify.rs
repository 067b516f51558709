//! Integrity of operator files (issue 12): every dataset carries the XXH3-64 checksum of its
//! bytes (`CHECKSUM_ATTR`), the scalar attributes one over all of them (`META_CHECKSUM_ATTR`).
//! A file is verified before its first use by a process (runs, the server, `--store` reuse,
//! `bem-assembler verify`); the result is kept per file identity (device, inode, size, change
//! time), so a server verifies each file once and again only when it changes.

use super::mapped::{CHECKSUM_ATTR, checksum, open_read_only};
use crate::{Error, Result};
use hdf5::types::VarLenUnicode;
use std::collections::HashSet;
use std::path::Path;
use std::sync::Mutex;

/// The root attribute holding the checksum of every other attribute of the file.
pub const META_CHECKSUM_ATTR: &str = "meta_xxh3";

/// What a verification read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verified {
    /// Datasets checked.
    pub datasets: usize,
    /// Bytes hashed.
    pub bytes: u64,
}

fn damaged(path: &Path, dataset: &str, problem: String) -> Error {
    Error::Dataset { path: path.to_path_buf(), dataset: dataset.to_owned(), problem }
}

fn h5(path: &Path, what: String) -> impl FnOnce(hdf5::Error) -> Error {
    let path = path.to_path_buf();
    move |source| Error::Hdf5 { path, what, source }
}

/// The canonical digest of the attributes of the root and of its groups (not the checksums
/// themselves): names sorted, numbers by their bits, text as is.
pub fn meta_digest(file: &hdf5::File, path: &Path) -> Result<u64> {
    let mut text = String::new();
    let mut locations: Vec<(String, hdf5::Location)> = vec![("/".into(), (***file).clone())];
    let mut groups = file.member_names().map_err(h5(path, "listing /".into()))?;
    groups.sort();
    for g in groups {
        if let Ok(group) = file.group(&g) {
            locations.push((format!("/{g}"), (*group).clone()));
        }
    }
    for (loc_name, loc) in locations {
        let mut names =
            loc.attr_names().map_err(h5(path, format!("listing the attributes of {loc_name}")))?;
        names.sort();
        for name in names.into_iter().filter(|n| n != META_CHECKSUM_ATTR && n != CHECKSUM_ATTR) {
            let attr = loc.attr(&name).map_err(h5(path, format!("reading attribute {name}")))?;
            let value = if let Ok(v) = attr.read_scalar::<f64>() {
                format!("{:016x}", v.to_bits())
            } else if let Ok(v) = attr.read_scalar::<u64>() {
                format!("u{v}")
            } else {
                attr.read_scalar::<VarLenUnicode>()
                    .map(|s| s.as_str().to_owned())
                    .map_err(h5(path, format!("reading attribute {name}")))?
            };
            text.push_str(&format!("{loc_name}:{name}={value}\n"));
        }
    }
    Ok(xxhash_rust::xxh3::xxh3_64(text.as_bytes()))
}

/// Every dataset path of the file, sorted.
fn datasets(file: &hdf5::File, path: &Path) -> Result<Vec<String>> {
    let mut out = vec![];
    let mut stack = vec![String::new()];
    while let Some(prefix) = stack.pop() {
        let group = if prefix.is_empty() {
            file.as_group().map_err(h5(path, "opening /".into()))?
        } else {
            file.group(&prefix).map_err(h5(path, format!("opening {prefix}")))?
        };
        for name in group.member_names().map_err(h5(path, format!("listing {prefix}/")))? {
            let full = format!("{prefix}/{name}");
            if group.group(&name).is_ok() {
                stack.push(full);
            } else {
                out.push(full);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Checks every checksum of the operator file at `path`. The large stacks are hashed through a
/// read-only map of the file (no copy); the rest is read.
pub fn verify_file(path: &Path) -> Result<Verified> {
    let file = open_read_only(path).map_err(h5(path, "opening operator file".into()))?;
    let version = file.attr("schema_version").and_then(|a| a.read_scalar::<f64>()).unwrap_or(0.0);
    if version != f64::from(super::SCHEMA_VERSION) {
        return Err(damaged(
            path,
            "/",
            format!(
                "schema version {version}; this build reads version {}: rebuild the operators",
                super::SCHEMA_VERSION
            ),
        ));
    }
    let stored_meta = file.attr(META_CHECKSUM_ATTR).and_then(|a| a.read_scalar::<u64>()).map_err(|_| {
        damaged(
            path,
            "/",
            format!(
                "no {META_CHECKSUM_ATTR} attribute: not a complete operator file of this schema; rebuild it"
            ),
        )
    })?;
    let meta = meta_digest(&file, path)?;
    if meta != stored_meta {
        return Err(damaged(
            path,
            "/",
            "the attributes do not match their checksum: the file is damaged; rebuild it".into(),
        ));
    }
    let mut report = Verified { datasets: 0, bytes: 0 };
    let map = std::fs::File::open(path)
        .and_then(|f| {
            // SAFETY: read-only map, dropped at the end of this function; see MappedF64::open.
            unsafe { memmap2::Mmap::map(&f) }
        })
        .map_err(|source| Error::Io { path: path.to_path_buf(), what: "memory-mapping".into(), source })?;
    let guard = super::sigbus::Guard::watch(map.as_ptr(), map.len());
    for name in datasets(&file, path)? {
        let ds = file.dataset(&name).map_err(h5(path, format!("opening {name}")))?;
        let stored = ds
            .attr(CHECKSUM_ATTR)
            .and_then(|a| a.read_scalar::<u64>())
            .map_err(|_| damaged(path, &name, "has no checksum: rebuild the file".into()))?;
        let count: usize = ds.shape().iter().product();
        let is_f64 = ds.dtype().map(|t| t.is::<f64>()).unwrap_or(false);
        let is_f32 = ds.dtype().map(|t| t.is::<f32>()).unwrap_or(false);
        let is_u64 = ds.dtype().map(|t| t.is::<u64>()).unwrap_or(false);
        let size = if is_f32 { 4 } else { 8 };
        let (sum, bytes) = match (is_f64 || is_f32, is_u64, ds.offset()) {
            (true, _, Some(off)) if count > 0 => {
                let start = usize::try_from(off).unwrap_or(usize::MAX);
                let end = count.checked_mul(size).and_then(|b| b.checked_add(start));
                let Some(data) = end.and_then(|end| map.get(start..end)) else {
                    return Err(damaged(path, &name, "runs past the end of the file: truncated".into()));
                };
                (xxhash_rust::xxh3::xxh3_64(data), data.len())
            }
            (true, ..) if is_f32 => {
                let v = ds.read_raw::<f32>().map_err(h5(path, format!("reading {name}")))?;
                (checksum(&v), 4 * v.len())
            }
            (true, ..) => {
                let v = ds.read_raw::<f64>().map_err(h5(path, format!("reading {name}")))?;
                (checksum(&v), 8 * v.len())
            }
            (_, true, _) => {
                let v = ds.read_raw::<u64>().map_err(h5(path, format!("reading {name}")))?;
                (checksum(&v), 8 * v.len())
            }
            _ => return Err(damaged(path, &name, "is neither f64, f32 nor u64".into())),
        };
        if sum != stored {
            return Err(damaged(
                path,
                &name,
                format!(
                    "checksum mismatch (stored {stored:016x}, data {sum:016x}): the file is damaged; rebuild it"
                ),
            ));
        }
        report.datasets += 1;
        report.bytes += bytes as u64;
    }
    if guard.hit() {
        return Err(damaged(path, "/", "the file shrank while it was being verified".into()));
    }
    Ok(report)
}

/// A file as the operating system identifies it: a change of content or a replacement changes
/// it (the change time moves on every write, rename onto it gives another inode).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct FileIdentity {
    dev: u64,
    ino: u64,
    len: u64,
    ctime_ns: i128,
    mtime_ns: i128,
}

impl FileIdentity {
    /// The identity of the file at `path` now.
    pub fn of(path: &Path) -> Result<Self> {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            what: "reading its metadata".into(),
            source,
        })?;
        let ns = |s: i64, n: i64| i128::from(s) * 1_000_000_000 + i128::from(n);
        Ok(Self {
            dev: m.dev(),
            ino: m.ino(),
            len: m.len(),
            ctime_ns: ns(m.ctime(), m.ctime_nsec()),
            mtime_ns: ns(m.mtime(), m.mtime_nsec()),
        })
    }
}

static VERIFIED: Mutex<Option<HashSet<FileIdentity>>> = Mutex::new(None);

/// [`verify_file`] once per file identity in this process; returns the identity it verified.
pub fn verify_cached(path: &Path) -> Result<FileIdentity> {
    let id = FileIdentity::of(path)?;
    if VERIFIED.lock().expect("verified lock").as_ref().is_some_and(|s| s.contains(&id)) {
        return Ok(id);
    }
    verify_file(path)?;
    // Changed while it was being read: verify the new content next time.
    if FileIdentity::of(path)? == id {
        VERIFIED.lock().expect("verified lock").get_or_insert_with(HashSet::new).insert(id.clone());
    }
    Ok(id)
}
