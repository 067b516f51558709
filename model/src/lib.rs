//! What a bemdem case is: case files, geometry, packings and load histories.
//!
//! Shared by `bem-assembler` (which needs the geometry, and for coupled cases the packing whose
//! interface particles are the BEM nodes) and `dem-runner`. Pure data and geometry: no numerics
//! of either method, no files but the case file itself and a packing file it names.

pub mod case;
pub mod error;
pub mod files;
pub mod front_fill;
pub mod geometry;
pub mod gmsh;
pub mod history;
pub mod limits;
pub mod packing;
pub mod packing_file;
pub mod rng;
pub mod table_file;

pub use error::{Error, Result};
