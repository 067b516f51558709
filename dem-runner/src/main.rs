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
    /// Benchmark the DEM on a bonded square lattice: prints particle-steps per second and the
    /// peak resident memory of this process (run one size per process for a clean peak).
    BenchDem {
        /// Number of particles (rounded to a square lattice).
        #[arg(long, default_value_t = 10_000)]
        particles: usize,
        /// Timed steps.
        #[arg(long, default_value_t = 200)]
        steps: usize,
        /// Worker threads (0: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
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

fn main() -> std::process::ExitCode {
    // Errors are for users: the message chain, not a backtrace.
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => bem_assembler::cli::report(&e),
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run { case, out, operators, set, allow_unstable } => {
            let parsed = Case::load(&case, &set)?;
            if let Some(note) = parsed.time.rounding_note() {
                eprintln!("notice: {note}");
            }
            let result = match (parsed.has_dem(), &operators) {
                (true, None) => run_dem(&parsed, RunOptions { allow_unstable, progress: true }),
                (true, Some(_)) => {
                    bail!("{}: coupled BEM-DEM runs are not implemented yet (issue 5)", case.display())
                }
                (false, Some(ops)) => dem_runner::bem_run::run_bem_from_file(&parsed, ops),
                (false, None) => dem_runner::bem_run::run_bem(&parsed),
            }
            .with_context(|| format!("running {}", case.display()))?;
            write_outputs(&out, &parsed, &result)?;
            let s = &result.stats;
            if parsed.has_dem() {
                eprintln!(
                    "Δt / Δt_cr = {:.3} (Δt = {:e} s, Δt_cr = {:e} s, eq. 13)",
                    s.dt_ratio, s.dt, s.dt_critical
                );
                eprintln!(
                    "{} particles, {} bonds ({} broken), {} steps in {:.2} s ({:.3e} particle-steps/s)",
                    s.particles,
                    s.bonds,
                    s.broken_bonds,
                    s.steps,
                    s.step_seconds,
                    s.particle_steps_per_second
                );
            } else {
                eprintln!(
                    "BEM only: operators in {:.2} s, {} steps in {:.2} s",
                    s.setup_seconds, s.steps, s.step_seconds
                );
            }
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
        Command::BenchDem { particles, steps, threads } => bench_dem(particles, steps, threads),
        Command::Demo { example, .. } => {
            bail!("demo {example}: not implemented yet; the coupled examples land with issue 5")
        }
    }
}

/// The lattice of YADE's peer benchmark (shared/peers/yade): unit-thickness disks, D = 1 cm,
/// rho = 2500 kg/m^3, kn = 1e7 N/m, eta = 1, Δt = 0.1 sqrt(m / kn), no damping.
fn bench_dem(particles: usize, steps: usize, threads: usize) -> Result<()> {
    let side = (particles as f64).sqrt().round().max(2.0) as usize;
    let (d, rho, kn) = (0.01, 2500.0, 1.0e7);
    let mass = rho * std::f64::consts::PI * d * d / 4.0;
    let dt = 0.1 * (mass / kn).sqrt();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let (n, bonds, secs, cpu) = pool.install(|| {
        let mut sys = dem_runner::dem::lattice::bonded_square_lattice(side, side, d, mass, kn, 1.0, dt);
        // A velocity kick so that every bond does real work.
        for q in 0..sys.particles.len() {
            let x = sys.particles.x0[q];
            sys.particles.v[q] = nalgebra::Vector2::new((x.y * 37.0).sin(), (x.x * 53.0).cos()) * 1e-3;
        }
        sys.step();
        let (t0, c0) = (std::time::Instant::now(), cpu_seconds());
        for _ in 0..steps {
            sys.step();
        }
        (sys.particles.len(), sys.contacts.len(), t0.elapsed().as_secs_f64(), cpu_seconds() - c0)
    });
    let ps = (n * steps) as f64 / secs;
    println!(
        "BENCH dem particles={n} bonds={bonds} threads={} steps={steps} wall={secs:.3}s particle_steps_per_s={ps:.4e} per_cpu_s={:.4e} cpu/wall={:.2} peak_rss_mib={:.1}",
        pool.current_num_threads(),
        (n * steps) as f64 / cpu.max(1e-9),
        cpu / secs,
        peak_rss_mib()
    );
    Ok(())
}

/// CPU seconds used by this process (user + system), from /proc; 0 where unavailable.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the parenthesised command name: utime is the 12th, stime the 13th.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Peak resident set size (VmHWM) of this process, MiB; 0 where unavailable.
fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kib| kib / 1024.0)
}
