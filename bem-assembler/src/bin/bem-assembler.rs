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

fn main() -> std::process::ExitCode {
    // Errors are for users: the message chain, not a backtrace.
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Our error types already show their source; print each cause once.
            let mut msg = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg = format!("{msg}: {c}");
                }
            }
            eprintln!("error: {msg}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Build { .. } | Command::Info { .. } => {
            bail!("not implemented yet: operator assembly lands with the CQ-BEM work (issue 4)")
        }
    }
}
