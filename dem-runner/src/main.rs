//! `dem-runner`: runs DEM, BEM-only and coupled cases against cached operators (DESIGN §7).

use anyhow::{Context, Result, bail};
use bemdem_model::case::Case;
use clap::{Parser, Subcommand};
use dem_runner::output::write_outputs;
use dem_runner::run::{RunOptions, run_dem};
use std::path::PathBuf;

#[derive(Parser)]
#[command(version, about = "Run 2D BEM-DEM cases against cached CQ-BEM operators")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case and write probes.csv, summary.json, results.h5 and ParaView frames to DIR.
    Run {
        /// The case file (TOML).
        case: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Operator store written by `bem-assembler build` (BEM-only and coupled cases).
        #[arg(long)]
        operators: Option<PathBuf>,
        /// Override a case key, e.g. --set contact.f_e=75 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Run even when Δt exceeds the critical time step of eq. (13).
        #[arg(long)]
        allow_unstable: bool,
    },
    /// Run one of the paper's examples end to end.
    Demo {
        /// Which example: cavity, rod or fracture.
        example: String,
        /// Output directory.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { case, out, operators, set, allow_unstable } => {
            let parsed = Case::load(&case, &set)?;
            if operators.is_some() || !parsed.has_dem() {
                bail!(
                    "{}: BEM-only and coupled runs are not implemented yet (issues 4 and 5)",
                    case.display()
                );
            }
            let result = run_dem(&parsed, RunOptions { allow_unstable, progress: true })
                .with_context(|| format!("running {}", case.display()))?;
            write_outputs(&out, &parsed, &result)?;
            let s = &result.stats;
            eprintln!(
                "Δt / Δt_cr = {:.3} (Δt = {:e} s, Δt_cr = {:e} s, eq. 13)",
                s.dt_ratio, s.dt, s.dt_critical
            );
            eprintln!(
                "{} particles, {} bonds ({} broken), {} steps in {:.2} s ({:.3e} particle-steps/s)",
                s.particles, s.bonds, s.broken_bonds, s.steps, s.step_seconds, s.particle_steps_per_second
            );
            for e in &result.errors {
                eprintln!(
                    "{}: RMS {:.3} %, max {:.3} % of the static displacement",
                    e.column,
                    100.0 * e.rms,
                    100.0 * e.max
                );
            }
            println!("{}", out.display());
            Ok(())
        }
        Command::Demo { example, .. } => {
            bail!("demo {example}: not implemented yet; the coupled examples land with issue 5")
        }
    }
}
