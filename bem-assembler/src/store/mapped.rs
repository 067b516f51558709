//! Contiguous f64 (and a single-precision history's f32) datasets, written unfiltered and
//! read back through a memory map.
//!
//! Large operator stacks (N+1 matrices of 2m x 2m) are streamed by the runner: it maps the file
//! and views the dataset's bytes in place at the address HDF5 reports (`H5Dget_offset`), so
//! the pages are read on demand and shared between runs, never copied into the heap.

use super::DATA_ALIGNMENT;
use crate::{Error, Result};
use hdf5::Location;
use hdf5::dataset::Layout;
use memmap2::Mmap;
use std::path::{Path, PathBuf};

/// The attribute of every dataset that holds the XXH3-64 checksum of its values' bytes.
pub const CHECKSUM_ATTR: &str = "xxh3";

/// The bytes of a slice of plain numbers.
fn bytes_of<T: Copy>(data: &[T]) -> &[u8] {
    // SAFETY: f64 and u64 have no padding and every byte of them is initialised.
    unsafe { std::slice::from_raw_parts(data.as_ptr().cast::<u8>(), std::mem::size_of_val(data)) }
}

/// XXH3-64 of the values' native bytes (what the file holds).
pub fn checksum<T: Copy>(data: &[T]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes_of(data))
}

fn write_checksum(ds: &hdf5::Dataset, path: &Path, name: &str, sum: u64) -> Result<()> {
    ds.new_attr::<u64>().create(CHECKSUM_ATTR).and_then(|a| a.write_scalar(&sum)).map_err(|source| {
        Error::Hdf5 { path: path.to_path_buf(), what: format!("writing the checksum of {name}"), source }
    })
}

/// Writes `data` (row-major, of `shape`) as a contiguous dataset `name` under `parent`, with
/// the checksum of its bytes.
fn write_checked<T: hdf5::H5Type + Copy>(
    parent: &Location,
    path: &Path,
    name: &str,
    shape: &[usize],
    data: &[T],
) -> Result<()> {
    let expected: usize = shape.iter().product();
    if expected != data.len() {
        return Err(Error::Dataset {
            path: path.to_path_buf(),
            dataset: name.to_owned(),
            problem: format!("shape {shape:?} holds {expected} values, data has {}", data.len()),
        });
    }
    let h5 = |what: &str| {
        let what = format!("{what} dataset {name}");
        move |source| Error::Hdf5 { path: path.to_path_buf(), what, source }
    };
    let ds = parent
        .as_group()
        .map_err(h5("opening parent of"))?
        .new_dataset::<T>()
        .shape(shape)
        .create(name)
        .map_err(h5("creating"))?;
    ds.write_raw(data).map_err(h5("writing"))?;
    write_checksum(&ds, path, name, checksum(data))
}

/// Writes indices as a contiguous u64 dataset `name` under `parent`, with its checksum.
pub fn write_u64(parent: &Location, path: &Path, name: &str, data: &[u64]) -> Result<()> {
    write_checked(parent, path, name, &[data.len()], data)
}

/// Writes `data` (row-major, of `shape`) as a contiguous, unfiltered f64 dataset `name` under
/// `parent`, with its checksum. The file must have been created with [`DATA_ALIGNMENT`] so
/// that it maps aligned.
pub fn write_contiguous_f64(
    parent: &Location,
    path: &Path,
    name: &str,
    shape: &[usize],
    data: &[f64],
) -> Result<()> {
    write_checked(parent, path, name, shape, data)
}

/// Writes `data` (row-major, of `shape`) as a contiguous, unfiltered f32 dataset, as
/// [`write_contiguous_f64`] does f64.
pub fn write_contiguous_f32(
    parent: &Location,
    path: &Path,
    name: &str,
    shape: &[usize],
    data: &[f32],
) -> Result<()> {
    write_checked(parent, path, name, shape, data)
}

/// A float type the store maps: f64, or f32 for a single-precision history.
pub trait MappedValue: hdf5::H5Type + Copy {
    /// Its name in messages.
    const NAME: &'static str;
}

impl MappedValue for f64 {
    const NAME: &'static str = "f64";
}

impl MappedValue for f32 {
    const NAME: &'static str = "f32";
}

/// A dataset viewed in place through a read-only memory map of its file.
#[derive(Debug)]
pub struct Mapped<T: MappedValue> {
    // Before `map`: unregistered before the mapping goes.
    guard: super::sigbus::Guard,
    map: Mmap,
    /// Byte offset of the first value in the file.
    offset: usize,
    len: usize,
    shape: Vec<usize>,
    value: std::marker::PhantomData<T>,
}

/// An f64 dataset viewed in place.
pub type MappedF64 = Mapped<f64>;

/// An f32 dataset viewed in place.
pub type MappedF32 = Mapped<f32>;

impl<T: MappedValue> Mapped<T> {
    /// Maps dataset `name` (e.g. `"/cq/H"`) of the HDF5 file at `path`.
    ///
    /// Fails with a message naming the file and dataset when the dataset is chunked, filtered,
    /// not native `T`, misaligned, or extends past the end of a (truncated) file.
    pub fn open(path: &Path, name: &str) -> Result<Self> {
        let bad =
            |problem: String| Error::Dataset { path: path.to_path_buf(), dataset: name.to_owned(), problem };
        let (offset, shape) = {
            let file = open_read_only(path).map_err(|source| Error::Hdf5 {
                path: path.to_path_buf(),
                what: "opening file".into(),
                source,
            })?;
            let ds = file.dataset(name).map_err(|source| Error::Hdf5 {
                path: path.to_path_buf(),
                what: format!("opening dataset {name}"),
                source,
            })?;
            let empty = ds.shape().iter().product::<usize>() == 0;
            // An empty dataset has no storage to map (HDF5 makes zero extents chunked).
            if !empty && ds.layout() != Layout::Contiguous {
                return Err(bad(format!("layout is {:?}, the store needs contiguous", ds.layout())));
            }
            if !ds.filters().is_empty() {
                return Err(bad("is filtered (compressed); the store needs raw values".into()));
            }
            let is_t = ds.dtype().map(|t| t.is::<T>()).unwrap_or(false);
            if !is_t {
                return Err(bad(format!("is not native-endian {}", T::NAME)));
            }
            let shape = ds.shape();
            let offset = if shape.iter().product::<usize>() == 0 {
                0
            } else {
                ds.offset().ok_or_else(|| bad("has no storage address (never written?)".into()))?
            };
            (offset, shape)
        };
        let len: usize = shape.iter().product();
        let io = |what: &str| {
            let what = what.to_owned();
            move |source| Error::Io { path: path.to_path_buf(), what, source }
        };
        let file = std::fs::File::open(path).map_err(io("opening for mapping"))?;
        // SAFETY: the map is read-only; the store writes files under a temporary name and renames
        // them when complete, so a mapped file is never modified in place by bemdem.
        let map = unsafe { Mmap::map(&file) }.map_err(io("memory-mapping"))?;
        let offset = usize::try_from(offset).map_err(|_| bad(format!("offset {offset} overflows")))?;
        let size = std::mem::size_of::<T>();
        let end = len.checked_mul(size).and_then(|b| b.checked_add(offset));
        if end.is_none_or(|end| end > map.len()) {
            return Err(bad(format!(
                "{len} values at byte {offset} run past the end of the file ({} bytes): truncated file",
                map.len()
            )));
        }
        if len > 0 && !(map.as_ptr() as usize + offset).is_multiple_of(std::mem::align_of::<T>()) {
            return Err(bad(format!(
                "data at byte {offset} is not {}-byte aligned (write with alignment {DATA_ALIGNMENT})",
                std::mem::align_of::<T>()
            )));
        }
        let guard = super::sigbus::Guard::watch(map.as_ptr(), map.len());
        Ok(Self { guard, map, offset, len, shape, value: std::marker::PhantomData })
    }

    /// Whether a read of the mapping faulted because the file shrank under it (the values read
    /// since are zeros, not the file's).
    pub fn damaged(&self) -> bool {
        self.guard.hit()
    }

    /// The values' bytes, as the file holds them.
    pub fn bytes(&self) -> &[u8] {
        &self.map[self.offset..self.offset + std::mem::size_of::<T>() * self.len]
    }

    /// Shape of the dataset, row-major.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The values, row-major, straight from the mapped pages.
    pub fn as_slice(&self) -> &[T] {
        if self.len == 0 {
            return &[];
        }
        let bytes = self.bytes();
        // SAFETY: `open` checked bounds and T's alignment; any bit pattern is a valid f64 or
        // f32 (the only `MappedValue`s).
        unsafe { std::slice::from_raw_parts(bytes.as_ptr().cast::<T>(), self.len) }
    }
}

/// Opens an HDF5 file read-only without HDF5's file lock.
///
/// HDF5 opens files without close-on-exec and locks them with `flock`, so a child process
/// spawned by any thread while a file is open inherits the descriptor and keeps the lock for
/// its whole life: readers then failed with EAGAIN, and so did the store's own in-use lock
/// (seen in CI, a job-service test whose server started while another thread wrote an
/// operator file). The project never needs HDF5's lock: every file it writes is written under
/// a temporary name and renamed into place complete, and never changes afterwards; the store's
/// in-use lock is its own (`catalog::lock_shared`), on a descriptor Rust opens close-on-exec.
pub fn open_read_only(path: &Path) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options().with_fapl(|p| p.file_locking(false)).open(path)
}

/// Creates (truncates) an HDF5 file for writing, without HDF5's file lock (see
/// [`open_read_only`] for why). Callers write it under a temporary name and rename it.
pub fn create_unlocked(path: &Path) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options().with_fapl(|p| p.file_locking(false)).create(path)
}

/// Creates a new HDF5 file whose datasets are aligned to [`DATA_ALIGNMENT`] bytes (without
/// HDF5's file lock, as [`create_unlocked`]).
pub fn create_aligned(path: &Path) -> Result<hdf5::File> {
    hdf5::File::with_options()
        .with_fapl(|fapl| fapl.alignment(0, DATA_ALIGNMENT).file_locking(false))
        .create(path)
        .map_err(|source| Error::Hdf5 { path: PathBuf::from(path), what: "creating file".into(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contiguous_dataset_reads_back_bitwise_through_the_memory_map() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ops.h5");
        let shape = [3, 4, 5];
        let data: Vec<f64> = (0..60).map(|i| (i as f64).sin() * 1e-3 + f64::from(i) * 1e10).collect();
        {
            let file = create_aligned(&path).unwrap();
            file.create_group("cq").unwrap();
            write_contiguous_f64(&file.group("cq").unwrap(), &path, "H", &shape, &data).unwrap();
        }
        let mapped = MappedF64::open(&path, "/cq/H").unwrap();
        assert_eq!(mapped.shape(), &shape);
        let back = mapped.as_slice();
        assert_eq!(back.len(), data.len());
        assert!(back.iter().zip(&data).all(|(a, b)| a.to_bits() == b.to_bits()));
        // The same values through HDF5's own reader: the offset is where HDF5 put them.
        let via_hdf5: Vec<f64> =
            hdf5::File::open(&path).unwrap().dataset("/cq/H").unwrap().read_raw().unwrap();
        assert_eq!(via_hdf5, data);
    }

    #[test]
    fn truncated_file_is_refused_with_the_dataset_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ops.h5");
        let data = vec![1.0; 100_000];
        {
            let file = create_aligned(&path).unwrap();
            write_contiguous_f64(&file, &path, "big", &[data.len()], &data).unwrap();
        }
        // Cut the file in the middle of the data block; the superblock stays readable.
        let full = std::fs::metadata(&path).unwrap().len();
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(full / 2).unwrap();
        let err = MappedF64::open(&path, "big").unwrap_err().to_string();
        assert!(err.contains("ops.h5"), "{err}");
        // HDF5 itself notices at open that the file ends before its stored end of file.
        assert!(err.contains("truncated file"), "{err}");
    }

    #[test]
    fn mismatched_shape_and_data_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ops.h5");
        let file = create_aligned(&path).unwrap();
        let err = write_contiguous_f64(&file, &path, "x", &[2, 2], &[1.0; 3]).unwrap_err().to_string();
        assert!(err.contains("holds 4 values, data has 3"), "{err}");
    }

    #[test]
    fn a_child_spawned_while_a_file_is_written_does_not_lock_it() {
        let dir = tempfile::tempdir().unwrap();
        let (aligned, plain) = (dir.path().join("ops.h5"), dir.path().join("results.h5"));
        let file = create_aligned(&aligned).unwrap();
        let other = create_unlocked(&plain).unwrap();
        // The child inherits HDF5's descriptors (opened without close-on-exec) and outlives
        // the writer's close.
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        drop((file, other));
        for path in [&aligned, &plain] {
            let fd = std::fs::File::open(path).unwrap();
            let shared = crate::store::catalog::lock_shared(&fd, path);
            let read = open_read_only(path).map(drop);
            assert!(shared.is_ok() && read.is_ok(), "{}: {shared:?} {read:?}", path.display());
        }
        child.kill().unwrap();
        child.wait().unwrap();
    }
}
