//! The bemdem runner: a 2D DEM near field stepped against cached CQ-BEM operators.
//!
//! Data flows one way: a case file and an operator store (written by `bem-assembler`) go in;
//! probe histories, HDF5 results, ParaView frames and plots come out (DESIGN §2, §7).

pub mod analytic;
pub mod bem_run;
pub mod calibrate;
#[cfg(feature = "server")]
pub mod client;
pub mod coupled;
pub mod dem;
pub mod demo;
pub mod error;
pub mod output;
pub mod plot;
pub mod probe;
pub mod run;
#[cfg(feature = "server")]
pub mod server;

pub use error::{Error, Result};
