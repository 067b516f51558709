//! The bemdem runner: a 2D DEM near field stepped against cached CQ-BEM operators.
//!
//! Data flows one way: a case file and an operator store (written by `bem-assembler`) go in;
//! probe histories, HDF5 results, ParaView frames and plots come out (DESIGN §2, §7).

pub mod analytic;
pub mod calibrate;
pub mod demo;
pub mod error;
#[cfg(feature = "server")]
pub mod job;
#[cfg(feature = "server")]
pub mod job_on_slurm;
pub mod output;
pub mod output_set;
pub mod plot;
pub mod probe;
pub mod reference;
pub mod run;
pub mod sweep;

pub use error::{Error, Result};
