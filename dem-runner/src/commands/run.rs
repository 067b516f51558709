//! `dem-runner run`: one case, its outputs, and what it measured on the terminal.
use super::{print_errors, with_progress};
use anyhow::{Context, Result};
use bemdem_model::case::Case;
use dem_runner::output::write_outputs;
use dem_runner::run::checkpoint::CheckpointPlan;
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
    /// Write a checkpoint every N steps (DEM-only and coupled runs), to --checkpoint.
    #[arg(long, value_name = "N")]
    pub(crate) checkpoint_every: Option<usize>,
    /// The checkpoint file (default: OUT.checkpoint.h5 beside --out); removed when the run
    /// completes.
    #[arg(long, value_name = "FILE")]
    pub(crate) checkpoint: Option<PathBuf>,
    /// Continue from a checkpoint of the same case (and --set values): the outputs are bit for
    /// bit those of the uninterrupted run.
    #[arg(long, value_name = "FILE")]
    pub(crate) resume: Option<PathBuf>,
}

/// Runs the case and writes its outputs.
pub(crate) fn run(args: Args) -> Result<()> {
    let Args {
        case,
        out,
        operators,
        set,
        allow_unstable,
        coupling,
        max_memory,
        threads,
        checkpoint_every,
        checkpoint,
        resume,
    } = args;
    bem_assembler::cli::set_threads(threads)?;
    let limits = super::limits(max_memory);
    let parsed = Case::load(&case, &set)?;
    if let Some(note) = parsed.time.rounding_note() {
        eprintln!("notice: {note}");
    }
    let file = checkpoint.unwrap_or_else(|| {
        let mut name = out.file_name().unwrap_or_default().to_os_string();
        name.push(".checkpoint.h5");
        out.with_file_name(name)
    });
    if checkpoint_every == Some(0) {
        anyhow::bail!("--checkpoint-every takes a number of steps above 0");
    }
    let plan = checkpoint_every.map(|every| CheckpointPlan { every, path: file.clone() });
    let result = with_progress(|monitor| {
        let opts = RunOptions {
            allow_unstable,
            operators,
            coupling,
            monitor,
            limits,
            checkpoint: plan.clone(),
            resume: resume.clone(),
        };
        run_case(&parsed, &opts)
    })
    .with_context(|| format!("running {}", case.display()))?;
    for note in &result.notices {
        eprintln!("notice: {note}");
    }
    write_outputs(&out, &parsed, &result)?;
    // The outputs are complete: the checkpoint has served.
    if plan.is_some() && file.exists() {
        let _ = std::fs::remove_file(&file);
    }
    let s = &result.stats;
    if parsed.has_dem() {
        eprintln!(
            "Δt / Δt_cr = {:.3} (Δt = {:e} s, Δt_cr = {:e} s, eq. 13)",
            s.dt_ratio, s.dt, s.dt_critical
        );
        if let Some(b) = &s.bem_step {
            eprintln!(
                "BEM step Δt_B = {:e} s = {} DEM steps ({}), β = c_p Δt_B / interface element = {:.3}, CQ {}{}",
                b.dt,
                b.substeps,
                if b.auto { "bem.dt = \"auto\"" } else { "bem.dt" },
                b.beta,
                b.cq,
                if b.passes > 0 { format!(", {} passes of sub-steps", b.passes) } else { String::new() }
            );
        }
        if let Some(h) = &s.history {
            let far = match (h.kind, h.summed_by) {
                ("direct", _) => String::new(),
                (_, "fft") => format!(
                    ", far lags by FFT (spectra {:.1} MiB, made in {:.3} s)",
                    h.spectra_mib, h.made_seconds
                ),
                (_, by) => format!(", far lags by {by}"),
            };
            eprintln!("BEM history {} ({}){far}", h.kind, h.precision);
        }
        eprintln!(
            "{} particles, {} bonds ({} broken), {} steps in {:.2} s ({:.3e} particle-steps/s)",
            s.particles, s.bonds, s.broken_bonds, s.steps, s.step_seconds, s.particle_steps_per_second
        );
        if let (Some(h), Some(t)) = (&s.history, &s.coupled) {
            eprintln!(
                "BEM {:.3} s, of it the history {:.3} s (made {:.3}, sums {:.3}, internal points {:.3})",
                t.bem, h.seconds, h.made_seconds, h.sums_seconds, h.internal_seconds
            );
        }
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
