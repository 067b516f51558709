//! The DEM engine of bemdem (paper §2.1, §3.2; DESIGN §3): rigid disks, leapfrog integration
//! and a cohesive-frictional contact law. Data sets ([`Particles`], [`Contacts`]) are kept
//! apart from the pipeline that steps them ([`DemSystem`]), which owns them and hands them out
//! read-only; the coupling moves interface particles through [`DemSystem::move_coupled`].
//!
//! The engine depends on the case model, nalgebra and rayon only: no files, no service.

pub mod contact;
pub mod detect;
pub mod error;
pub mod lattice;
pub mod particles;
pub mod setup;
pub mod system;

pub use contact::BreakMode;
pub use contact::{ContactLaw, ContactProps, ContactState, Contacts};
pub use error::{Error, Result};
pub use particles::{Kinematics, Particles};
pub use system::{BondBreak, DemState, DemSystem};

/// A 2-vector (m, m/s, N).
pub type V2 = nalgebra::Vector2<f64>;
