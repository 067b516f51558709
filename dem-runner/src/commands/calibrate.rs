//! `dem-runner calibrate`: golden-section search of one case parameter against the analytic
//! solution or a reference probe history.
use anyhow::{Context, Result};
use dem_runner::calibrate::{Calibration, EnsembleEvent, best_of, calibrate, calibrate_ensemble};
use dem_runner::run::RunOptions;
use std::path::{Path, PathBuf};

/// Arguments of `dem-runner calibrate`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// The case file (TOML).
    pub(crate) case: PathBuf,
    /// Operator file of the case (assembled in memory when absent).
    #[arg(long)]
    pub(crate) operators: Option<PathBuf>,
    /// Dotted key of the parameter.
    #[arg(long, default_value = "contact.f_e")]
    pub(crate) param: String,
    /// Bracket LO,HI.
    #[arg(long, value_name = "LO,HI", value_parser = parse_range)]
    pub(crate) range: (f64, f64),
    /// Probe whose error is minimised.
    #[arg(long)]
    pub(crate) probe: String,
    /// Relative width of the final bracket.
    #[arg(long, default_value_t = 1e-3)]
    pub(crate) tolerance: f64,
    /// Override a case key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Calibrate over the packings of these seeds (FIRST..LAST inclusive, FIRST-LAST or
    /// A,B,C): minimise the mean RMS error, and report each seed's own optimum and their spread.
    #[arg(long, value_parser = |s: &str| dem_runner::sweep::parse_seeds(s).map(Seeds))]
    pub(crate) seeds: Option<Seeds>,
    /// Match this probe history instead of the analytic solution: a probes.csv (t, then
    /// NAME.col columns) of another run or of measurements.
    #[arg(long, value_name = "FILE")]
    pub(crate) reference: Option<PathBuf>,
    /// Write what the calibration found (JSON) to this file.
    #[arg(long, value_name = "FILE")]
    pub(crate) report: Option<PathBuf>,
}

/// The seeds of `--seeds` (one argument, a list).
#[derive(Debug, Clone)]
pub(crate) struct Seeds(Vec<u64>);

/// Runs the search and prints the best value last.
pub(crate) fn run(args: Args) -> Result<()> {
    let Args { case, operators, param, range, probe, tolerance, set, threads, seeds, reference, report } =
        args;
    bem_assembler::cli::set_threads(threads)?;
    // Each evaluation is assembled in memory without a file: say what it costs.
    if operators.is_none() {
        eprintln!("notice: no --operators: the BEM operators are assembled for every evaluation");
    }
    let reference = reference.as_deref().map(dem_runner::reference::Reference::read).transpose()?;
    let c = Calibration {
        case: &case,
        overrides: &set,
        param: &param,
        range,
        probe: &probe,
        tolerance,
        reference: reference.as_ref(),
    };
    let opts = RunOptions { operators, ..Default::default() };
    if let Some(Seeds(seeds)) = seeds {
        return ensemble(&c, &seeds, &opts, report.as_deref());
    }
    let evals = calibrate(&c, &opts, &mut |e| {
        eprintln!("{param} = {:.6}: {probe} RMS {:.3} %, max {:.3} %", e.value, 100.0 * e.rms, 100.0 * e.max)
    })
    .with_context(|| format!("calibrating {}", case.display()))?;
    let best = best_of(&evals).expect("at least two evaluations");
    eprintln!(
        "best after {} runs: {param} = {:.6} ({probe} RMS {:.3} %, max {:.3} %)",
        evals.len(),
        best.value,
        100.0 * best.rms,
        100.0 * best.max
    );
    if let Some(path) = report {
        write_report(&path, &serde_json::json!({ "evaluations": evals, "best": best }))?;
    }
    println!("{}", best.value);
    Ok(())
}

fn write_report(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value).expect("a report serialises");
    bemdem_model::files::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// `calibrate --seeds`: the ensemble's value, each seed's own optimum and their spread.
fn ensemble(c: &Calibration<'_>, seeds: &[u64], opts: &RunOptions, report: Option<&Path>) -> Result<()> {
    let (param, probe) = (c.param, c.probe);
    let found = calibrate_ensemble(c, seeds, opts, &mut |e| match e {
        EnsembleEvent::Ensemble { value, mean_rms } => {
            eprintln!("{param} = {value:.6}: {probe} mean RMS over {} seeds {:.3} %", seeds.len(), 100.0 * mean_rms)
        }
        EnsembleEvent::Seed(s) => eprintln!(
            "seed {}: best {param} = {:.6} ({probe} RMS {:.3} %, max {:.3} %); at the ensemble's value RMS {:.3} %, max {:.3} %",
            s.seed,
            s.best.value,
            100.0 * s.best.rms,
            100.0 * s.best.max,
            100.0 * s.at_ensemble.rms,
            100.0 * s.at_ensemble.max
        ),
    })
    .with_context(|| format!("calibrating {} over seeds", c.case.display()))?;
    eprintln!(
        "ensemble of {} seeds: {param} = {:.6} ({probe} mean RMS {:.3} %, worst max {:.3} %); the seeds' own optima {:.4} ± {:.4} (mean ± standard deviation)",
        seeds.len(),
        found.value,
        100.0 * found.mean_rms,
        100.0 * found.worst_max,
        found.optimum_mean,
        found.optimum_spread
    );
    if let Some(path) = report {
        write_report(path, &serde_json::to_value(&found).expect("a report serialises"))?;
    }
    println!("{}", found.value);
    Ok(())
}

/// `LO,HI` as two numbers.
fn parse_range(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| format!("expected LO,HI, got \"{s}\""))?;
    let num = |x: &str| x.trim().parse::<f64>().map_err(|_| format!("\"{x}\" is not a number"));
    Ok((num(a)?, num(b)?))
}
