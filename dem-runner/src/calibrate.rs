//! Calibration of one micro parameter (usually contact.f_e) against the analytic solution,
//! as the paper did with GrainLearning (§4.1-4.2): the value in [lo, hi] that minimises the
//! RMS error of one probe, by golden-section search. The packing is generated once and the
//! operators are read once per evaluation from the operator file, so each evaluation costs
//! one run.

use crate::run::{RunOptions, packing_of, run_on_packing};
use crate::{Error, Result};
use bemdem_model::case::Case;
use std::path::Path;
use std::time::Instant;

/// What to calibrate.
#[derive(Debug, Clone)]
pub struct Calibration<'a> {
    /// The case file.
    pub case: &'a Path,
    /// Overrides applied before the parameter.
    pub overrides: &'a [String],
    /// Dotted key of the parameter, e.g. "contact.f_e".
    pub param: &'a str,
    /// Bracket [lo, hi].
    pub range: (f64, f64),
    /// Probe name (all its columns count).
    pub probe: &'a str,
    /// Relative width of the final bracket (default 1e-3).
    pub tolerance: f64,
}

/// One evaluation of the objective.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Evaluation {
    /// Parameter value.
    pub value: f64,
    /// RMS error of the probe over the run, divided by the static displacement.
    pub rms: f64,
    /// Max error, likewise.
    pub max: f64,
}

/// Golden-section minimisation of the probe's RMS error. `report` sees each evaluation.
/// Returns the evaluations in order; the best is the one with the least `rms`.
pub fn calibrate(
    c: &Calibration<'_>,
    opts: &RunOptions,
    report: &mut dyn FnMut(&Evaluation),
) -> Result<Vec<Evaluation>> {
    let (lo, hi) = c.range;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(Error::case("--range", format!("needs LO < HI, got {lo}, {hi}")));
    }
    if c.param.starts_with("packing.") || c.param.starts_with("geometry.") {
        return Err(Error::case(
            "--param",
            "calibrate a contact or material parameter; the packing stays fixed",
        ));
    }
    let load = |v: f64| -> Result<Case> {
        let mut o = c.overrides.to_vec();
        o.push(format!("{}={v}", c.param));
        Case::load(c.case, &o).map_err(|e| Error::case(c.param, e.to_string()))
    };
    let first = load(lo)?;
    if !first.probes.iter().any(|p| p.name == c.probe) {
        let names: Vec<&str> = first.probes.iter().map(|p| p.name.as_str()).collect();
        return Err(Error::case(
            "--probe",
            format!("no probe \"{}\"; the case has {}", c.probe, names.join(", ")),
        ));
    }
    let packing = packing_of(&first)?;
    let mut evals = vec![];
    let mut eval = |v: f64| -> Result<f64> {
        let case = load(v)?;
        let r = match run_on_packing(&case, &packing, opts, Instant::now()) {
            Ok(r) => r,
            // A value that makes the run diverge is as bad as can be: the search moves away.
            Err(Error::Diverged { .. }) => {
                let e = Evaluation { value: v, rms: f64::INFINITY, max: f64::INFINITY };
                report(&e);
                evals.push(e);
                return Ok(f64::INFINITY);
            }
            Err(e) => return Err(e),
        };
        let prefix = format!("{}.", c.probe);
        let errs: Vec<_> = r.errors.iter().filter(|e| e.column.starts_with(&prefix)).collect();
        if errs.is_empty() {
            return Err(Error::case(
                "--probe",
                format!("probe \"{}\" has no analytic solution in this case", c.probe),
            ));
        }
        let rms = (errs.iter().map(|e| e.rms * e.rms).sum::<f64>() / errs.len() as f64).sqrt();
        let max = errs.iter().map(|e| e.max).fold(0.0, f64::max);
        let e = Evaluation { value: v, rms, max };
        report(&e);
        evals.push(e);
        Ok(rms)
    };
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo, hi);
    let mut x1 = b - ratio * (b - a);
    let mut x2 = a + ratio * (b - a);
    let (mut f1, mut f2) = (eval(x1)?, eval(x2)?);
    while (b - a) > c.tolerance * a.abs().max(b.abs()) {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - ratio * (b - a);
            f1 = eval(x1)?;
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + ratio * (b - a);
            f2 = eval(x2)?;
        }
    }
    Ok(evals)
}
