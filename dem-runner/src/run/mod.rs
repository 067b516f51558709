//! Runs of a case (DESIGN §7): the dispatcher and the three loops, DEM-only ([`dem`]),
//! BEM-only ([`bem`]) and coupled ([`coupled`]). The loops share their types from [`types`],
//! which imports none of them; the dispatcher here is the only module that knows all three.

pub mod bem;
pub mod checkpoint;
mod checks;
pub mod coupled;
pub mod dem;
mod multirate;
pub mod types;

pub use checks::errors_against;
pub use types::{
    ContactLine, CoupledTimings, CouplingPath, ENERGY_FIELDS, Energy, EnergyField, Frame, HistoryUse,
    Monitor, ProbeError, RunMonitor, RunOptions, RunResult, RunStats,
};

use crate::{Error, Result};
use bemdem_model::case::Case;
use bemdem_model::geometry::INTERFACE;
use bemdem_model::geometry::Region;
use bemdem_model::limits::{Estimate, Limits, Use};
use bemdem_model::packing::{Packing, PackingSpec, from_generated, generate, generate_until, packing_key};
use std::time::Instant;

/// A frame of `sys` now (its particles, contacts and stresses), for a model of `thickness`.
pub fn snapshot(sys: &bemdem_dem::DemSystem, thickness: f64) -> Frame {
    checks::FrameTaker { thickness, probes: vec![] }.take(sys, 0.0, 0.0)
}

/// Runs any case: DEM-only or coupled when it has `[packing]`, BEM-only otherwise (on
/// `opts.operators` when given, else on operators assembled in memory).
pub fn run_case(case: &Case, opts: &RunOptions) -> Result<RunResult> {
    if case.has_dem() {
        return run_dem(case, opts); // which checks the limits
    }
    check_limits(case, opts)?;
    if opts.checkpoint.is_some() || opts.resume.is_some() {
        return Err(Error::case(
            "--checkpoint-every",
            "checkpoints are for runs with particles; a BEM-only run is one march over its operators",
        ));
    }
    match &opts.operators {
        Some(ops) => bem::run_bem_from_file(case, ops),
        None => bem::run_bem(case),
    }
}

/// Runs a case with a DEM region: DEM-only, or coupled when it has an interface.
pub fn run_dem(case: &Case, opts: &RunOptions) -> Result<RunResult> {
    check_limits(case, opts)?;
    let t0 = Instant::now();
    let region = case.region()?.ok_or_else(|| Error::case("geometry", "a DEM run needs a DEM region"))?;
    let spec = case.packing_spec().ok_or_else(|| Error::case("packing", "a DEM run needs [packing]"))?;
    let (packing, source) = match opts.operators.as_deref().and_then(|ops| kept_packing(&region, &spec, ops))
    {
        Some(kept) => (kept, "operator file"),
        None => {
            let cancelled = || opts.monitor.as_ref().is_some_and(|m| m.0.cancelled());
            let made = generate_until(&region, &spec, &cancelled).map_err(|e| match e {
                bemdem_model::Error::Stopped => Error::Cancelled,
                e => e.into(),
            })?;
            (made, "generated")
        }
    };
    let mut result = run_on_packing(case, &packing, opts, t0)?;
    result.stats.packing = Some(source.into());
    Ok(result)
}

/// The packing an operator file keeps, when it was generated for the same region and packing
/// keys (`packing_key`): the same bits as generating it, without the relaxation (most of a
/// short run's time). None otherwise, or when the file cannot be read: the run then generates
/// it, and opening the file for the operators reports what is wrong with it.
fn kept_packing(region: &Region, spec: &PackingSpec, ops: &std::path::Path) -> Option<Packing> {
    let key = packing_key(region, spec)?;
    let kept = bem_assembler::store::operator_file::kept_packing(ops).ok()??;
    (kept.key == key).then(|| from_generated(region, spec, kept.centre, kept.radius, kept.alpha).ok())?
}

/// Refuses a case whose estimated sizes (steps, particles, BEM nodes, memory, output) exceed
/// `opts.limits`, before anything is allocated; returns the estimate.
pub fn check_limits(case: &Case, opts: &RunOptions) -> Result<Estimate> {
    let limits = opts.limits.unwrap_or_else(Limits::for_this_machine);
    let use_ = match &opts.operators {
        Some(_) => Use::RunMapped,
        // G^(k), H^(k) are assembled only for the coupled paper path.
        None => Use::RunInMemory { g_and_h: case.has_dem() && opts.coupling == CouplingPath::Paper },
    };
    let estimate = Estimate::of(case);
    limits.check(&estimate, use_)?;
    Ok(estimate)
}

/// The packing of a case's DEM region.
pub fn packing_of(case: &Case) -> Result<Packing> {
    let region = case.region()?.ok_or_else(|| Error::case("geometry", "a DEM run needs a DEM region"))?;
    let spec = case.packing_spec().ok_or_else(|| Error::case("packing", "a DEM run needs [packing]"))?;
    Ok(generate(&region, &spec)?)
}

/// Runs a case with a DEM region on `packing` (which must be the case's own, or one with the
/// same geometry and packing keys); coupled when the packing has interface particles.
/// `t0` is when the set-up began (for the timings).
pub fn run_on_packing(case: &Case, packing: &Packing, opts: &RunOptions, t0: Instant) -> Result<RunResult> {
    if packing.lining.iter().any(|n| n.on(INTERFACE)) {
        coupled::run_coupled(case, packing, opts, t0)
    } else {
        dem::run_dem_only(case, packing, opts, t0)
    }
}
