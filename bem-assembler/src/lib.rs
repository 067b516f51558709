//! CQ-BEM operators for 2D plane-strain elastodynamics, assembled once per geometry.
//!
//! The crate holds the far-field half of bemdem (paper §2.2, DESIGN §4-6): Laplace-domain
//! kernels, boundary meshes, quadrature, convolution-quadrature weights, the coupled interface
//! condensation and the HDF5 operator store. Everything numerical is pure: functions take
//! slices or matrices and return `Result`; files are touched only in [`store`].

pub mod assembly;
pub mod bessel_k;
pub mod boundary_load;
pub mod cli;
pub mod coupled_march;
pub mod coupled_problem;
pub mod cq;
pub mod error;
pub mod fast_history;
pub mod half_plane;
pub mod history;
mod history_fft;
pub mod history_tail;
pub mod kernels;
pub mod linalg;
pub mod march;
pub mod mesh;
pub mod mortar;
pub mod operators;
pub mod problem;
pub mod quadrature;
pub mod slurm;
pub mod store;
pub mod traction_space;

pub use error::{Error, Result};
