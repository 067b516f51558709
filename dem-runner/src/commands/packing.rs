//! `dem-runner packing`: a case's packing as a CSV file that `packing.kind = "file"` reads back.
use anyhow::{Context, Result};
use bemdem_model::case::Case;
use std::path::PathBuf;

/// Arguments of `dem-runner packing`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// The case file (TOML).
    pub(crate) case: PathBuf,
    /// The CSV file to write (x,y,r,lining).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Override a case key, e.g. --set packing.seed=3 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
}

/// Generates (or reads) the case's packing and writes it.
pub(crate) fn run(args: Args) -> Result<()> {
    let case = Case::load(&args.case, &args.set)?;
    let packing =
        dem_runner::run::packing_of(&case).with_context(|| format!("packing {}", args.case.display()))?;
    let csv = packing.to_csv();
    dem_runner::output::write_atomic(&args.out, csv.as_bytes())?;
    eprintln!(
        "{} particles ({} lining the boundaries) written; read them back with packing.kind = \"file\", packing.file = \"{}\"",
        packing.len(),
        packing.lining.len(),
        args.out.display()
    );
    println!("{}", args.out.display());
    Ok(())
}
