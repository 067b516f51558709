//! `dem-runner demo`: one of the paper's examples end to end.
use super::{print_errors, with_progress};
use anyhow::{Context, Result};
use dem_runner::demo::{Example, run_demo};
use std::path::PathBuf;

/// Arguments of `dem-runner demo`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Which example: cavity (§4.2), rod (§4.1) or fracture (§4.3).
    pub(crate) example: Example,
    /// Output directory (default out/demo-EXAMPLE).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Operator cache directory.
    #[arg(long, default_value = "out/operator-cache")]
    pub(crate) cache: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(crate) threads: Option<usize>,
}

/// Runs the example and says where its outputs are.
pub(crate) fn run(args: Args) -> Result<()> {
    let Args { example, out, cache, threads } = args;
    bem_assembler::cli::set_threads(threads)?;
    let name = format!("{example:?}").to_lowercase();
    let out = out.unwrap_or_else(|| PathBuf::from(format!("out/demo-{name}")));
    let assembly = bem_assembler::cli::Progress::new("frequency");
    let r = with_progress(|monitor| {
        run_demo(example, &out, &cache, monitor, &|m| eprintln!("{m}"), &|done, total| {
            assembly.report(done, total)
        })
    })
    .with_context(|| format!("demo {name}"))?;
    assembly.finish();
    for note in &r.notices {
        eprintln!("notice: {note}");
    }
    let s = &r.stats;
    if let Some(t) = &s.coupled {
        eprintln!(
            "{} particles, {} steps: DEM {:.2} s, BEM history and solve {:.2} s; {} of {} bonds broken",
            s.particles, s.steps, t.dem, t.bem, s.broken_bonds, s.bonds
        );
    }
    if example == Example::Fracture {
        eprintln!("(summary.json compares with the elastic solution, which fracture leaves)");
    } else {
        print_errors(&r.errors);
    }
    eprintln!("plots in {}", out.join("plots").display());
    println!("{}", out.display());
    Ok(())
}
