//! `dem-runner`: runs DEM, BEM-only and coupled cases against cached operators (DESIGN §7).
//! Each subcommand lives in `commands/` with its arguments.

mod commands;

use anyhow::Result;
use clap::{Parser, Subcommand};
#[cfg(feature = "server")]
use commands::remote;
use commands::{bench, calibrate, demo, packing, run, sweep};

#[derive(Parser)]
#[command(version, about = "Run 2D BEM-DEM cases against cached CQ-BEM operators")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case and write probes.csv, summary.json, results.h5 and ParaView frames to DIR.
    Run(run::Args),
    /// Write a case's packing as CSV (x,y,r,lining), for packing.kind = "file".
    Packing(packing::Args),
    /// Benchmark the DEM on a bonded square lattice: prints particle-steps per second and the
    /// peak resident memory of this process (run one size per process for a clean peak).
    BenchDem(bench::Args),
    /// Size and write time of one ParaView frame (particles and bonds), binary against ASCII.
    BenchFrames(bench::FrameArgs),
    /// History sum per step of a coupled march, direct against fast, over N.
    BenchHistory(bench::HistoryArgs),
    /// Find the value of one parameter (e.g. contact.f_e) in LO..HI that minimises the RMS
    /// error of a probe against the case's analytic solution (golden-section search); the
    /// value is printed last.
    Calibrate(calibrate::Args),
    /// Run a case over seeds and parameter values (--seeds, --grid, --values) against one
    /// operator file, on this machine's cores or as a Slurm job array, and gather the ensemble
    /// (ensemble.csv, ensemble.h5, plots of mean and envelope); `sweep collect | status |
    /// cancel DIR`.
    Sweep(sweep::Args),
    /// Serve the gRPC job service over the operator sets of a store directory.
    #[cfg(feature = "server")]
    Serve(remote::ServeArgs),
    /// Submit a case to a server; prints the job id last.
    #[cfg(feature = "server")]
    Submit(remote::SubmitArgs),
    /// List, show or cancel jobs on a server.
    #[cfg(feature = "server")]
    Jobs(remote::JobsArgs),
    /// List the operator sets of a server.
    #[cfg(feature = "server")]
    Operators(remote::OperatorsArgs),
    /// Run one of the paper's examples end to end: assemble (or reuse) the operators, run,
    /// write the outputs and plots/*.png.
    Demo(demo::Args),
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => run::run(args),
        Command::Packing(args) => packing::run(args),
        Command::BenchDem(args) => bench::run(args),
        Command::BenchFrames(args) => bench::frames(args),
        Command::BenchHistory(args) => bench::history(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Sweep(args) => sweep::run(args),
        #[cfg(feature = "server")]
        Command::Serve(args) => remote::serve(args),
        #[cfg(feature = "server")]
        Command::Submit(args) => remote::submit(args),
        #[cfg(feature = "server")]
        Command::Jobs(args) => remote::jobs(args),
        #[cfg(feature = "server")]
        Command::Operators(args) => remote::operators(args),
        Command::Demo(args) => demo::run(args),
    }
}

fn main() -> std::process::ExitCode {
    // Errors are for users: the message chain, not a backtrace.
    let cli = Cli::parse();
    if matches!(
        cli.command,
        Command::BenchDem(_) | Command::BenchFrames(_) | Command::BenchHistory(_) | Command::Packing(_)
    ) {
        bem_assembler::cli::end_quietly_on_broken_pipe();
    }
    match dispatch(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", bem_assembler::cli::user_message(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
