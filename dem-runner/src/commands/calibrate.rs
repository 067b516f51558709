//! `dem-runner calibrate`: golden-section search of one case parameter against the analytic solution.
use anyhow::{Context, Result};
use dem_runner::calibrate::{Calibration, calibrate};
use dem_runner::run::RunOptions;
use std::path::PathBuf;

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
}

/// Runs the search and prints the best value last.
pub(crate) fn run(args: Args) -> Result<()> {
    let Args { case, operators, param, range, probe, tolerance, set, threads } = args;
    bem_assembler::cli::set_threads(threads)?;
    // Each evaluation is assembled in memory without a file: say what it costs.
    if operators.is_none() {
        eprintln!("notice: no --operators: the BEM operators are assembled for every evaluation");
    }
    let c = Calibration { case: &case, overrides: &set, param: &param, range, probe: &probe, tolerance };
    let opts = RunOptions { operators, ..Default::default() };
    let evals = calibrate(&c, &opts, &mut |e| {
        eprintln!("{param} = {:.6}: {probe} RMS {:.3} %, max {:.3} %", e.value, 100.0 * e.rms, 100.0 * e.max)
    })
    .with_context(|| format!("calibrating {}", case.display()))?;
    let best = evals.iter().min_by(|a, b| a.rms.total_cmp(&b.rms)).expect("at least two evaluations");
    eprintln!(
        "best after {} runs: {param} = {:.6} ({probe} RMS {:.3} %, max {:.3} %)",
        evals.len(),
        best.value,
        100.0 * best.rms,
        100.0 * best.max
    );
    println!("{}", best.value);
    Ok(())
}

/// `LO,HI` as two numbers.
fn parse_range(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| format!("expected LO,HI, got \"{s}\""))?;
    let num = |x: &str| x.trim().parse::<f64>().map_err(|_| format!("\"{x}\" is not a number"));
    Ok((num(a)?, num(b)?))
}
