//! `dem-runner run`: one case, its outputs, and what it measured on the terminal.
use super::{print_errors, with_progress};
use anyhow::{Context, Result};
use bemdem_model::case::Case;
use dem_runner::output::write_outputs;
use dem_runner::run::{CouplingPath, RunOptions, run_case};
use std::path::PathBuf;

/// Arguments of `dem-runner run`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// The case file (TOML).
    pub(crate) case: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Operator store written by `bem-assembler build` (BEM-only and coupled cases).
    #[arg(long)]
    pub(crate) operators: Option<PathBuf>,
    /// Override a case key, e.g. --set contact.f_e=75 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Run even when Δt exceeds the critical time step of eq. (13).
    #[arg(long)]
    pub(crate) allow_unstable: bool,
    /// Coupled algorithm: fast (condensed S^(k)) or paper (G^(k), H^(k), eqs. 36-39).
    #[arg(long, default_value = "fast")]
    pub(crate) coupling: CouplingPath,
    /// Memory the run may use (e.g. 8GiB); the case is refused before it starts when its
    /// estimate is above. Default: the memory available now.
    #[arg(long, value_name = "SIZE", value_parser = bemdem_model::limits::parse_bytes)]
    pub(crate) max_memory: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(crate) threads: Option<usize>,
}

/// Runs the case and writes its outputs.
pub(crate) fn run(args: Args) -> Result<()> {
    let Args { case, out, operators, set, allow_unstable, coupling, max_memory, threads } = args;
    bem_assembler::cli::set_threads(threads)?;
    let limits = super::limits(max_memory);
    let parsed = Case::load(&case, &set)?;
    if let Some(note) = parsed.time.rounding_note() {
        eprintln!("notice: {note}");
    }
    let result = with_progress(|monitor| {
        run_case(&parsed, &RunOptions { allow_unstable, operators, coupling, monitor, limits })
    })
    .with_context(|| format!("running {}", case.display()))?;
    for note in &result.notices {
        eprintln!("notice: {note}");
    }
    write_outputs(&out, &parsed, &result)?;
    let s = &result.stats;
    if parsed.has_dem() {
        eprintln!(
            "Δt / Δt_cr = {:.3} (Δt = {:e} s, Δt_cr = {:e} s, eq. 13)",
            s.dt_ratio, s.dt, s.dt_critical
        );
        eprintln!(
            "{} particles, {} bonds ({} broken), {} steps in {:.2} s ({:.3e} particle-steps/s)",
            s.particles, s.bonds, s.broken_bonds, s.steps, s.step_seconds, s.particle_steps_per_second
        );
    } else {
        eprintln!(
            "BEM only: operators in {:.2} s, {} steps in {:.2} s",
            s.setup_seconds, s.steps, s.step_seconds
        );
    }
    print_errors(&result.errors);
    println!("{}", out.display());
    Ok(())
}
