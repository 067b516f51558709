//! Calibration of one micro parameter (usually contact.f_e) against the analytic solution,
//! as the paper did with GrainLearning (§4.1-4.2), or against a reference probe history
//! ([`crate::reference`]) where the case has none: the value in [lo, hi] that minimises the
//! RMS error of one probe, by golden-section search. The packing is generated once and the
//! operators are read once per evaluation from the operator file, so each evaluation costs
//! one run.

use crate::reference::Reference;
use crate::run::{RunOptions, packing_of, run_on_packing};
use crate::{Error, Result};
use bemdem_model::case::Case;
use bemdem_model::packing::Packing;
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
    /// A reference history to match instead of the analytic solution.
    pub reference: Option<&'a Reference>,
}

/// One evaluation of the objective.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Evaluation {
    /// Parameter value.
    pub value: f64,
    /// RMS error of the probe over the run, divided by the static displacement (or by the
    /// reference's largest value).
    pub rms: f64,
    /// Max error, likewise.
    pub max: f64,
}

/// The checks of `c` and its case at `lo`, before any run.
fn checked_case(c: &Calibration<'_>, set: &[String]) -> Result<Case> {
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
    let first = load(c, set, lo)?;
    if !first.probes.iter().any(|p| p.name == c.probe) {
        let names: Vec<&str> = first.probes.iter().map(|p| p.name.as_str()).collect();
        return Err(Error::case(
            "--probe",
            format!("no probe \"{}\"; the case has {}", c.probe, names.join(", ")),
        ));
    }
    Ok(first)
}

/// The case of `c` with the overrides `set` and the parameter at `v`.
fn load(c: &Calibration<'_>, set: &[String], v: f64) -> Result<Case> {
    let mut o = set.to_vec();
    o.push(format!("{}={v}", c.param));
    Case::load(c.case, &o).map_err(|e| Error::case(c.param, e.to_string()))
}

/// The probe's RMS and max errors of one run at `v` on `packing`; infinite when the run
/// diverges (as bad as can be: the search moves away).
fn evaluate(
    c: &Calibration<'_>,
    set: &[String],
    packing: &Packing,
    opts: &RunOptions,
    v: f64,
) -> Result<Evaluation> {
    let case = load(c, set, v)?;
    let r = match run_on_packing(&case, packing, opts, Instant::now()) {
        Ok(r) => r,
        Err(Error::Diverged { .. }) => {
            return Ok(Evaluation { value: v, rms: f64::INFINITY, max: f64::INFINITY });
        }
        Err(e) => return Err(e),
    };
    if let Some(reference) = c.reference {
        let (rms, max) = reference.errors(c.probe, &r.columns, &r.times, &r.rows)?;
        return Ok(Evaluation { value: v, rms, max });
    }
    let prefix = format!("{}.", c.probe);
    let errs: Vec<_> = r.errors.iter().filter(|e| e.column.starts_with(&prefix)).collect();
    if errs.is_empty() {
        return Err(Error::case(
            "--probe",
            format!(
                "probe \"{}\" has no analytic solution in this case: give a reference history (--reference probes.csv)",
                c.probe
            ),
        ));
    }
    let rms = (errs.iter().map(|e| e.rms * e.rms).sum::<f64>() / errs.len() as f64).sqrt();
    let max = errs.iter().map(|e| e.max).fold(0.0, f64::max);
    Ok(Evaluation { value: v, rms, max })
}

/// Golden-section minimisation of `f` over [lo, hi] to a bracket of relative width `tol`.
fn golden_section(lo: f64, hi: f64, tol: f64, mut f: impl FnMut(f64) -> Result<f64>) -> Result<()> {
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo, hi);
    let mut x1 = b - ratio * (b - a);
    let mut x2 = a + ratio * (b - a);
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    while (b - a) > tol * a.abs().max(b.abs()) {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - ratio * (b - a);
            f1 = f(x1)?;
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + ratio * (b - a);
            f2 = f(x2)?;
        }
    }
    Ok(())
}

/// Golden-section minimisation of the probe's RMS error. `report` sees each evaluation.
/// Returns the evaluations in order; the best is the one with the least `rms`.
pub fn calibrate(
    c: &Calibration<'_>,
    opts: &RunOptions,
    report: &mut dyn FnMut(&Evaluation),
) -> Result<Vec<Evaluation>> {
    let first = checked_case(c, c.overrides)?;
    search(c, c.overrides, &packing_of(&first)?, opts, report)
}

/// The golden-section search of `c` on `packing` with the overrides `set`: its evaluations
/// in order, each given to `report`.
fn search(
    c: &Calibration<'_>,
    set: &[String],
    packing: &Packing,
    opts: &RunOptions,
    report: &mut dyn FnMut(&Evaluation),
) -> Result<Vec<Evaluation>> {
    let mut evals = vec![];
    golden_section(c.range.0, c.range.1, c.tolerance, |v| {
        let e = evaluate(c, set, packing, opts, v)?;
        report(&e);
        evals.push(e);
        Ok(e.rms)
    })?;
    Ok(evals)
}

/// The evaluation of least RMS error (the first of equals).
pub fn best_of(evals: &[Evaluation]) -> Option<&Evaluation> {
    evals.iter().min_by(|a, b| a.rms.total_cmp(&b.rms))
}

/// One seed of an ensemble calibration.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct SeedOptimum {
    /// The packing seed.
    pub seed: u64,
    /// The value that is best for this seed alone.
    pub best: Evaluation,
    /// This seed's errors at the ensemble's value.
    pub at_ensemble: Evaluation,
}

/// What [`calibrate_ensemble`] found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EnsembleCalibration {
    /// The value that minimises the mean RMS error over the seeds.
    pub value: f64,
    /// That mean RMS error.
    pub mean_rms: f64,
    /// The largest max error over the seeds at that value.
    pub worst_max: f64,
    /// Per seed: its own optimum and its errors at the ensemble's value.
    pub seeds: Vec<SeedOptimum>,
    /// Mean and standard deviation (n - 1) of the per-seed optima.
    pub optimum_mean: f64,
    /// Standard deviation of the per-seed optima (0 for one seed).
    pub optimum_spread: f64,
    /// (value, mean RMS) of every ensemble evaluation, in order.
    pub evaluations: Vec<(f64, f64)>,
}

/// Progress of an ensemble calibration, for the terminal.
#[derive(Debug, Clone, Copy)]
pub enum EnsembleEvent {
    /// The mean RMS error over the seeds at `value`.
    Ensemble {
        /// Parameter value.
        value: f64,
        /// Mean RMS over the seeds.
        mean_rms: f64,
    },
    /// One seed's own optimum, found.
    Seed(SeedOptimum),
}

/// Ensemble calibration (issue 18): the value in [lo, hi] that minimises the mean of the
/// probe's RMS error over the packings of `seeds` (golden section, the seeds' runs of one value
/// in parallel), then each seed's own optimum, so that the spread of the optima says how far
/// a value calibrated on one pack carries over to another. Errors are relative to the static
/// displacement, as for [`calibrate`].
pub fn calibrate_ensemble(
    c: &Calibration<'_>,
    seeds: &[u64],
    opts: &RunOptions,
    report: &mut dyn FnMut(&EnsembleEvent),
) -> Result<EnsembleCalibration> {
    use rayon::prelude::*;
    if seeds.is_empty() {
        return Err(Error::case("--seeds", "no seeds"));
    }
    let sets: Vec<Vec<String>> = seeds
        .iter()
        .map(|s| {
            let mut o = c.overrides.to_vec();
            o.push(format!("packing.seed={s}"));
            o
        })
        .collect();
    let packings: Vec<Packing> = sets
        .iter()
        .map(|set| checked_case(c, set).and_then(|case| packing_of(&case)))
        .collect::<Result<_>>()?;
    let at = |v: f64| -> Result<Vec<Evaluation>> {
        sets.par_iter().zip(&packings).map(|(set, p)| evaluate(c, set, p, opts, v)).collect()
    };
    let mean = |e: &[Evaluation]| e.iter().map(|x| x.rms).sum::<f64>() / e.len() as f64;
    let mut evaluations = vec![];
    golden_section(c.range.0, c.range.1, c.tolerance, |v| {
        let m = mean(&at(v)?);
        report(&EnsembleEvent::Ensemble { value: v, mean_rms: m });
        evaluations.push((v, m));
        Ok(m)
    })?;
    let &(value, mean_rms) =
        evaluations.iter().min_by(|a, b| a.1.total_cmp(&b.1)).expect("two evaluations at least");
    let at_best = at(value)?;
    let per_seed: Vec<SeedOptimum> = (0..seeds.len())
        .into_par_iter()
        .map(|k| {
            let evals = search(c, &sets[k], &packings[k], opts, &mut |_| {})?;
            let best = *best_of(&evals).expect("two evaluations at least");
            Ok(SeedOptimum { seed: seeds[k], best, at_ensemble: at_best[k] })
        })
        .collect::<Result<_>>()?;
    for s in &per_seed {
        report(&EnsembleEvent::Seed(*s));
    }
    let n = per_seed.len() as f64;
    let optimum_mean = per_seed.iter().map(|s| s.best.value).sum::<f64>() / n;
    let optimum_spread = if per_seed.len() > 1 {
        (per_seed.iter().map(|s| (s.best.value - optimum_mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    let worst_max = at_best.iter().map(|e| e.max).fold(0.0, f64::max);
    Ok(EnsembleCalibration {
        value,
        mean_rms,
        worst_max,
        seeds: per_seed,
        optimum_mean,
        optimum_spread,
        evaluations,
    })
}
