//! The HDF5 operator store (DESIGN §6): writer and memory-mapped reader.

pub mod build;
pub mod catalog;
mod mapped;
pub mod operator_file;
pub mod parts;
pub mod parts_on_slurm;
mod sigbus;
pub mod verify;

pub use mapped::{
    CHECKSUM_ATTR, Mapped, MappedF32, MappedF64, MappedValue, checksum, create_aligned, create_unlocked,
    open_read_only, write_contiguous_f32, write_contiguous_f64, write_u64,
};

/// Byte alignment of every dataset written by bemdem, so that a memory map can view the
/// data as `&[f64]` in place (HDF5's default is no alignment at all).
pub const DATA_ALIGNMENT: u64 = 64;

/// Schema version of the operator store; bumped whenever the layout of a file changes.
pub const SCHEMA_VERSION: u32 = 4;
