//! `bem-assembler`: builds CQ-BEM operator stores from case files (DESIGN §7).

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(version, about = "Assemble 2D CQ-BEM operators once per geometry and store them in HDF5")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Assemble the operators of CASE and write them to an HDF5 store.
    Build {
        /// The case file (TOML).
        case: PathBuf,
        /// Output operator file.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Print what an operator file holds.
    Info {
        /// The operator file (HDF5).
        operators: PathBuf,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Build { .. } | Command::Info { .. } => {
            bail!("not implemented yet: operator assembly lands with the CQ-BEM work (issue 4)")
        }
    }
}
