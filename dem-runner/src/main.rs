//! `dem-runner`: runs DEM, BEM-only and coupled cases against cached operators (DESIGN §7).

use anyhow::{Context, Result};
use bemdem_model::case::Case;
#[cfg(feature = "server")]
use bemdem_service::Client;
use clap::{Parser, Subcommand};
use dem_runner::calibrate::{Calibration, calibrate};
use dem_runner::demo::{Example, run_demo};
use dem_runner::output::write_outputs;
use dem_runner::run::{CouplingPath, Monitor, RunMonitor, RunOptions, run_case};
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
        /// Coupled algorithm: fast (condensed S^(k)) or paper (G^(k), H^(k), eqs. 36-39).
        #[arg(long, default_value = "fast")]
        coupling: CouplingPath,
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
    /// Find the value of one parameter (e.g. contact.f_e) in LO..HI that minimises the RMS
    /// error of a probe against the case's analytic solution (golden-section search); the
    /// value is printed last.
    Calibrate {
        /// The case file (TOML).
        case: PathBuf,
        /// Operator file of the case (assembled in memory when absent).
        #[arg(long)]
        operators: Option<PathBuf>,
        /// Dotted key of the parameter.
        #[arg(long, default_value = "contact.f_e")]
        param: String,
        /// Bracket LO,HI.
        #[arg(long, value_name = "LO,HI", value_parser = parse_range)]
        range: (f64, f64),
        /// Probe whose error is minimised.
        #[arg(long)]
        probe: String,
        /// Relative width of the final bracket.
        #[arg(long, default_value_t = 1e-3)]
        tolerance: f64,
        /// Override a case key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Serve the gRPC job service over the operator sets of a store directory.
    #[cfg(feature = "server")]
    Serve {
        /// Store directory (operator files DIR/ID.h5 from `bem-assembler build --store`).
        #[arg(long)]
        store: PathBuf,
        /// Address to listen on (port 0: any free port; the address is printed).
        #[arg(long, default_value = "127.0.0.1:50051")]
        listen: String,
        /// Jobs run at once.
        #[arg(long, default_value_t = 1)]
        workers: usize,
        /// Jobs that may wait in the queue.
        #[arg(long, default_value_t = 64)]
        queue: usize,
        /// File holding a bearer token that every call must carry.
        #[arg(long)]
        token_file: Option<PathBuf>,
    },
    /// Submit a case to a server; prints the job id last.
    #[cfg(feature = "server")]
    Submit {
        /// Server URL, e.g. http://127.0.0.1:50051.
        #[arg(long)]
        server: String,
        /// The case file (TOML).
        case: PathBuf,
        /// Operator set id on the server (see `dem-runner operators`).
        #[arg(long)]
        operators: String,
        /// Override a case key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Follow the job and, when it is done, write its outputs to --out.
        #[arg(long)]
        wait: bool,
        /// Output directory for --wait.
        #[arg(long)]
        out: Option<PathBuf>,
        /// File holding the server's bearer token.
        #[arg(long)]
        token_file: Option<PathBuf>,
    },
    /// List, show or cancel jobs on a server.
    #[cfg(feature = "server")]
    Jobs {
        /// Server URL.
        #[arg(long)]
        server: String,
        /// File holding the server's bearer token.
        #[arg(long)]
        token_file: Option<PathBuf>,
        /// list | show ID | cancel ID
        #[arg(num_args = 1..=2, value_names = ["ACTION", "ID"])]
        action: Vec<String>,
    },
    /// List the operator sets of a server.
    #[cfg(feature = "server")]
    Operators {
        /// Server URL.
        #[arg(long)]
        server: String,
        /// File holding the server's bearer token.
        #[arg(long)]
        token_file: Option<PathBuf>,
    },
    /// Run one of the paper's examples end to end: assemble (or reuse) the operators, run,
    /// write the outputs and plots/*.png.
    Demo {
        /// Which example: cavity (§4.2), rod (§4.1) or fracture (§4.3).
        example: Example,
        /// Output directory (default out/demo-EXAMPLE).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Operator cache directory.
        #[arg(long, default_value = "out/operator-cache")]
        cache: PathBuf,
    },
}

/// Connects to a server and runs one client call.
#[cfg(feature = "server")]
fn client_call(
    server: &str,
    token_file: Option<&std::path::Path>,
    f: impl AsyncFnOnce(&mut Client) -> bemdem_service::client::Result<()>,
) -> Result<()> {
    let token = token_file.map(bemdem_service::client::read_token).transpose()?;
    Ok(bemdem_service::client::call(server, token, f)?)
}

/// A progress bar on the terminal, fed by the run's monitor.
struct Bar(indicatif::ProgressBar);

impl RunMonitor for Bar {
    fn progress(&self, step: usize, steps: usize) {
        self.0.set_length(steps as u64);
        self.0.set_position(step as u64);
    }

    fn cancelled(&self) -> bool {
        false
    }
}

/// A progress bar when stderr is a terminal.
fn progress_bar() -> Option<std::sync::Arc<Bar>> {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] step {pos}/{len} ({eta} left)")
    {
        bar.set_style(style);
    }
    Some(std::sync::Arc::new(Bar(bar)))
}

/// Runs `f` with a progress bar's monitor (if stderr is a terminal), clearing the bar after.
fn with_progress<T>(f: impl FnOnce(Option<Monitor>) -> T) -> T {
    let bar = progress_bar();
    let out = f(bar.clone().map(|b| Monitor(b as std::sync::Arc<dyn RunMonitor>)));
    if let Some(b) = bar {
        b.0.finish_and_clear();
    }
    out
}

fn parse_range(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| format!("expected LO,HI, got \"{s}\""))?;
    let num = |x: &str| x.trim().parse::<f64>().map_err(|_| format!("\"{x}\" is not a number"));
    Ok((num(a)?, num(b)?))
}

fn main() -> std::process::ExitCode {
    // Errors are for users: the message chain, not a backtrace.
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", bem_assembler::cli::user_message(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run { case, out, operators, set, allow_unstable, coupling } => {
            let parsed = Case::load(&case, &set)?;
            if let Some(note) = parsed.time.rounding_note() {
                eprintln!("notice: {note}");
            }
            let result = with_progress(|monitor| {
                run_case(&parsed, &RunOptions { allow_unstable, operators, coupling, monitor })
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
        #[cfg(feature = "server")]
        Command::Serve { store, listen, workers, queue, token_file } => {
            // The service reports skipped files and the like through `tracing`.
            tracing_subscriber::fmt().with_writer(std::io::stderr).with_target(false).init();
            let token = token_file.as_deref().map(bemdem_service::client::read_token).transpose()?;
            if !store.is_dir() {
                anyhow::bail!("{}: the store directory does not exist", store.display());
            }
            eprintln!(
                "serving {} with {workers} workers, queue {queue}{}",
                store.display(),
                if token.is_some() { ", token required" } else { "" }
            );
            let store_schema_version = bem_assembler::store::SCHEMA_VERSION;
            let config = bemdem_service::ServeConfig { store, workers, queue, token, store_schema_version };
            let executor = std::sync::Arc::new(dem_runner::job::CaseExecutor);
            bemdem_service::serve_until_signalled(config, executor, &listen, |addr| {
                use std::io::Write;
                println!("listening on {addr}");
                let _ = std::io::stdout().flush();
            })?;
            eprintln!("stopped");
            Ok(())
        }
        #[cfg(feature = "server")]
        Command::Submit { server, case, operators, set, wait, out, token_file } => {
            let text =
                std::fs::read_to_string(&case).with_context(|| format!("reading {}", case.display()))?;
            // Checked here first, so that a typo is reported with the file's name.
            Case::from_toml(&text, &set).map_err(|e| anyhow::anyhow!("{}: {e}", case.display()))?;
            if wait && out.is_none() {
                anyhow::bail!("--wait needs --out DIR for the outputs");
            }
            client_call(&server, token_file.as_deref(), async move |c| {
                let id = c.submit(text, operators, set).await?;
                if wait {
                    eprintln!("job {id} accepted");
                    let last = c.watch(&id, |s| eprintln!("{}", bemdem_service::client::job_line(s))).await?;
                    if last.state != bemdem_proto::v1::JobState::Done as i32 {
                        return Err(bemdem_service::ClientError::Protocol(format!(
                            "job {id} ended {}: {}",
                            bemdem_service::client::state_name(last.state),
                            last.reason
                        )));
                    }
                    let dir = out.expect("checked");
                    c.fetch(&id, &dir).await?;
                    eprintln!("outputs in {}", dir.display());
                }
                println!("{id}");
                Ok(())
            })
        }
        #[cfg(feature = "server")]
        Command::Jobs { server, token_file, action } => {
            let action: Vec<String> = action;
            client_call(&server, token_file.as_deref(), async move |c| {
                match action.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
                    ["list"] => {
                        for j in c.list().await? {
                            println!("{}", bemdem_service::client::job_line(&j));
                        }
                    }
                    ["show", id] => {
                        let j = c.show(id).await?;
                        println!("{}", bemdem_service::client::job_line(&j));
                        println!(
                            "case {}, operators {}, step {} of {}, attempts {}",
                            j.case_name, j.operator_id, j.step, j.steps, j.attempts
                        );
                    }
                    ["cancel", id] => println!("{}", bemdem_service::client::job_line(&c.cancel(id).await?)),
                    other => {
                        return Err(bemdem_service::ClientError::Protocol(format!(
                            "expected list, show ID or cancel ID, got {}",
                            other.join(" ")
                        )));
                    }
                }
                Ok(())
            })
        }
        #[cfg(feature = "server")]
        Command::Operators { server, token_file } => {
            client_call(&server, token_file.as_deref(), async move |c| {
                for o in c.operators().await? {
                    println!(
                        "{} {} {} dt={:e} N={} E={:e} nu={} rho={} {} ({:.1} MiB)",
                        o.id,
                        o.kind,
                        o.case_name,
                        o.dt,
                        o.steps,
                        o.young,
                        o.poisson,
                        o.density,
                        o.geometry,
                        o.size_bytes as f64 / 1048576.0
                    );
                }
                Ok(())
            })
        }
        Command::Calibrate { case, operators, param, range, probe, tolerance, set } => {
            // Each evaluation is assembled in memory without a file: say what it costs.
            if operators.is_none() {
                eprintln!("notice: no --operators: the BEM operators are assembled for every evaluation");
            }
            let c =
                Calibration { case: &case, overrides: &set, param: &param, range, probe: &probe, tolerance };
            let opts = RunOptions { operators, ..Default::default() };
            let evals = calibrate(&c, &opts, &mut |e| {
                eprintln!(
                    "{param} = {:.6}: {probe} RMS {:.3} %, max {:.3} %",
                    e.value,
                    100.0 * e.rms,
                    100.0 * e.max
                )
            })
            .with_context(|| format!("calibrating {}", case.display()))?;
            let best = evals.iter().min_by(|a, b| a.rms.total_cmp(&b.rms)).expect("at least two evaluations");
            eprintln!(
                "best after {} runs: {param} = {:.6} ({probe} RMS {:.3} %, max {:.3} %)",
                evals.len(),
                best.value,
                100.0 * best.rms,
                100.0 * best.max
            );
            println!("{}", best.value);
            Ok(())
        }
        Command::Demo { example, out, cache } => {
            let name = format!("{example:?}").to_lowercase();
            let out = out.unwrap_or_else(|| PathBuf::from(format!("out/demo-{name}")));
            let r = with_progress(|monitor| run_demo(example, &out, &cache, monitor, &|m| eprintln!("{m}")))
                .with_context(|| format!("demo {name}"))?;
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
                for e in &r.errors {
                    eprintln!(
                        "{}: RMS {:.3} %, max {:.3} % of the static displacement",
                        e.column,
                        100.0 * e.rms,
                        100.0 * e.max
                    );
                }
            }
            eprintln!("plots in {}", out.join("plots").display());
            println!("{}", out.display());
            Ok(())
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
        let mut sys = bemdem_dem::lattice::bonded_square_lattice(side, side, d, mass, kn, 1.0, dt);
        // A velocity kick so that every bond does real work.
        sys.set_initial_velocity(|x| nalgebra::Vector2::new((x.y * 37.0).sin(), (x.x * 53.0).cos()) * 1e-3);
        sys.step();
        let (t0, c0) = (std::time::Instant::now(), cpu_seconds());
        for _ in 0..steps {
            sys.step();
        }
        (sys.particles().len(), sys.contacts().len(), t0.elapsed().as_secs_f64(), cpu_seconds() - c0)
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
