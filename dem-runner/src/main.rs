//! `dem-runner`: runs DEM, BEM-only and coupled cases against cached operators (DESIGN §7).

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(version, about = "Run 2D BEM-DEM cases against cached CQ-BEM operators")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one of the paper's examples end to end.
    Demo {
        /// Which example: cavity, rod or fracture.
        example: String,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo { example } => {
            bail!("demo {example}: not implemented yet; the coupled examples land with issue 5")
        }
    }
}
