//! `bem-assembler`: builds CQ-BEM operator stores from case files (DESIGN §7).

use anyhow::{Context, Result, bail};
use bem_assembler::operators::Wanted;
use bem_assembler::store::build::{Destination, build_operators};
use bem_assembler::store::operator_file::OperatorFile;
use bem_assembler::store::parts::{Part, build_part};
use bemdem_model::case::Case;
use bemdem_model::limits::Limits;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(version, about = "Assemble 2D CQ-BEM operators once per geometry and store them in HDF5")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Assemble the operators of CASE and write them to an HDF5 operator file.
    Build(BuildArgs),
    /// Merge the part files of `build --part` into the operator file (the same bits as a
    /// one-process build).
    Merge(MergeArgs),
    /// Print what an operator file holds.
    Info(InfoArgs),
    /// Check every checksum of operator files; exit code 1 when one is damaged.
    Verify(VerifyArgs),
    /// Manage a store directory: list, rm, gc, verify.
    #[command(subcommand)]
    Store(StoreCommand),
    /// Time the kernels' K0/K1 (`bessel_k::RayBessel`) against the Amos routine, side by side.
    BenchKernels(BenchKernelsArgs),
}

/// `bem-assembler store ...`.
#[derive(Subcommand)]
enum StoreCommand {
    /// Id, case, geometry, Δt, N, method, size, created, last used (and "in use") per file.
    List {
        /// The store directory.
        dir: PathBuf,
    },
    /// Remove operator files (refused for a file a run has open).
    Rm {
        /// The store directory.
        dir: PathBuf,
        /// Ids to remove.
        #[arg(required = true)]
        ids: Vec<String>,
    },
    /// Remove the least recently used files until the store is at most --max-size (files in
    /// use are kept).
    Gc {
        /// The store directory.
        dir: PathBuf,
        /// Size to keep the store under, e.g. 20G.
        #[arg(long, value_parser = bemdem_model::limits::parse_bytes)]
        max_size: f64,
    },
    /// Verify every file of the store; exit code 1 when one is damaged.
    Verify {
        /// The store directory.
        dir: PathBuf,
    },
}

/// Arguments of `bem-assembler verify`.
#[derive(clap::Args)]
struct VerifyArgs {
    /// The operator files (HDF5).
    #[arg(required = true)]
    operators: Vec<PathBuf>,
}

/// Arguments of `bem-assembler build`.
#[derive(clap::Args)]
struct BuildArgs {
    /// The case file (TOML).
    case: PathBuf,
    /// Output operator file.
    #[arg(short, long, required_unless_present = "store", conflicts_with = "store")]
    output: Option<PathBuf>,
    /// Operator store directory: the file is DIR/ID.h5, ID the fingerprint, printed last.
    #[arg(long)]
    store: Option<PathBuf>,
    /// Rebuild even when the store already holds this ID.
    #[arg(long)]
    force: bool,
    /// Override a case key, e.g. --set time.dt=5e-4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Skip the G^(k), H^(k) stacks (the paper path); S^(k) and P^(k) are always written.
    #[arg(long)]
    no_g_h: bool,
    /// Memory the assembly may use (e.g. 8GiB); the case is refused before it starts when its
    /// estimate is above. Default: the memory available now.
    #[arg(long, value_name = "SIZE", value_parser = bemdem_model::limits::parse_bytes)]
    max_memory: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Sample only part I of N of the CQ contour into the file of -o (a part file, for
    /// `bem-assembler merge`); parts can run on different machines.
    #[arg(long, value_name = "I/N", conflicts_with_all = ["store", "force", "parts"], requires = "output")]
    part: Option<Part>,
    /// Where the assembly runs: here, or on Slurm as --parts parts and a merge.
    #[arg(long, value_enum, default_value = "local")]
    backend: Backend,
    /// Slurm: the number of parts (array tasks) of the assembly.
    #[arg(long, value_name = "N", default_value_t = 4)]
    parts: usize,
    /// Slurm: the folder of the part files, scripts and logs (default: OUTPUT.parts, or
    /// DIR/parts in a store).
    #[arg(long, value_name = "DIR")]
    parts_dir: Option<PathBuf>,
    /// Slurm: wait until the merge has ended.
    #[arg(long)]
    wait: bool,
    /// Slurm: an option for sbatch, e.g. --sbatch-arg=--partition=long (repeatable).
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

/// Where `bem-assembler build` assembles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    /// In this process, on its threads.
    Local,
    /// As a Slurm job array of --parts parts and a dependent merge job.
    Slurm,
}

/// Arguments of `bem-assembler merge`.
#[derive(clap::Args)]
struct MergeArgs {
    /// The part files, every part of one build once (any order).
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Output operator file.
    #[arg(short, long, required_unless_present = "store", conflicts_with = "store")]
    output: Option<PathBuf>,
    /// Operator store directory: the file is DIR/ID.h5, ID printed last.
    #[arg(long)]
    store: Option<PathBuf>,
}

/// Arguments of `bem-assembler info`.
#[derive(clap::Args)]
struct BenchKernelsArgs {
    /// Timed passes of each routine, interleaved (the median is printed).
    #[arg(long, default_value_t = 7)]
    repeats: usize,
}

#[derive(clap::Args)]
struct InfoArgs {
    /// The operator file (HDF5).
    operators: PathBuf,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if matches!(cli.command, Command::Info(_) | Command::BenchKernels(_)) {
        bem_assembler::cli::end_quietly_on_broken_pipe();
    }
    let done = match cli.command {
        Command::Build(args) => build(args),
        Command::Merge(args) => merge(args),
        Command::Info(args) => info(args),
        Command::Verify(args) => verify(args),
        Command::Store(c) => store(c),
        Command::BenchKernels(args) => bench_kernels(args),
    };
    // Errors are for users: the message chain, not a backtrace.
    match done {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", bem_assembler::cli::user_message(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Submits the assembly to Slurm as parts and a merge (`--backend slurm`).
fn build_on_slurm(args: BuildArgs) -> Result<()> {
    use bem_assembler::store::parts_on_slurm::SlurmAssembly;
    // Refuse a bad case here, before anything is queued.
    let parsed = Case::load(&args.case, &args.set)?;
    bem_assembler::store::build::problem_of(&parsed)
        .with_context(|| format!("reading {}", args.case.display()))?;
    let (destination, parts_dir) = match (&args.output, &args.store) {
        (Some(o), _) => {
            let o = std::path::absolute(o)?;
            let mut dir = o.clone().into_os_string();
            dir.push(".parts");
            (vec!["-o".to_owned(), o.display().to_string()], PathBuf::from(dir))
        }
        (None, Some(d)) => {
            let d = std::path::absolute(d)?;
            (vec!["--store".to_owned(), d.display().to_string()], d.join("parts"))
        }
        (None, None) => bail!("give -o FILE or --store DIR"),
    };
    let job = SlurmAssembly {
        exe: std::env::current_exe().context("finding the bem-assembler executable")?,
        case: args.case.clone(),
        set: args.set.clone(),
        no_g_h: args.no_g_h,
        parts: args.parts,
        threads: args.threads.filter(|&t| t > 0).unwrap_or(1),
        parts_dir: args.parts_dir.clone().unwrap_or(parts_dir),
        destination,
        sbatch_args: args.sbatch_args.clone(),
    };
    let t0 = Instant::now();
    let s = job.submit(args.wait).context("submitting the assembly to Slurm")?;
    eprintln!(
        "submitted {} parts as Slurm job array {} and the merge as job {} (logs in {})",
        job.parts,
        s.parts_job,
        s.merge_job,
        job.parts_dir.display()
    );
    if !args.wait {
        return Ok(());
    }
    let merge_log = job.parts_dir.join("merge.log");
    let log = std::fs::read_to_string(&merge_log).unwrap_or_default();
    let written = log.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or_default().to_owned();
    if !log.contains("merged in") {
        let failed: Vec<String> = (1..=job.parts)
            .filter(|&i| !job.part_file(i).exists())
            .map(|i| job.parts_dir.join(format!("part-{i}.log")).display().to_string())
            .collect();
        bail!(
            "the distributed assembly did not complete: {}",
            if failed.is_empty() {
                format!("see {}", merge_log.display())
            } else {
                format!("parts failed, see {}", failed.join(", "))
            }
        );
    }
    eprintln!("parts and merge ended after {:.2} s", t0.elapsed().as_secs_f64());
    println!("{written}");
    Ok(())
}

/// Merges part files into an operator file or the store.
fn merge(args: MergeArgs) -> Result<()> {
    let MergeArgs { parts, output, store } = args;
    let dest = match (&output, &store) {
        (Some(o), _) => Destination::File(o),
        (None, Some(dir)) => Destination::Store(dir),
        (None, None) => bail!("give -o FILE or --store DIR"),
    };
    let built = bem_assembler::store::parts::merge(&parts, dest, &|line| eprintln!("{line}"))
        .context("merging the parts")?;
    eprintln!("merged in {:.2} s; wrote {}", built.seconds, built.path.display());
    println!("{}", if store.is_some() { built.id } else { built.path.display().to_string() });
    Ok(())
}

/// Assembles the case's operators into a file or the store.
fn build(args: BuildArgs) -> Result<()> {
    if args.backend == Backend::Slurm {
        return build_on_slurm(args);
    }
    let BuildArgs { case, output, store, force, set, no_g_h, max_memory, threads, part, .. } = args;
    bem_assembler::cli::set_threads(threads)?;
    let parsed = Case::load(&case, &set)?;
    if let Some(note) = parsed.time.rounding_note() {
        eprintln!("notice: {note}");
    }
    let dest = match (&output, &store) {
        (Some(o), _) => Destination::File(o),
        (None, Some(dir)) => Destination::Store(dir),
        (None, None) => bail!("give -o FILE or --store DIR"),
    };
    let limits = Limits::for_this_machine().with_max_memory(max_memory);
    let bar = bem_assembler::cli::Progress::new("frequency");
    if let (Some(part), Some(out)) = (part, &output) {
        let built = build_part(
            &parsed,
            part,
            out,
            Wanted { g_and_h: !no_g_h },
            &limits,
            &|line| eprintln!("{line}"),
            &|done, total| bar.report(done, total),
        )
        .with_context(|| format!("building part {}/{} of {}", part.index, part.count, case.display()))?;
        bar.finish();
        eprintln!(
            "sampled {} contour points in {:.2} s; wrote {}",
            built.range.len(),
            built.seconds,
            out.display()
        );
        println!("{}", out.display());
        return Ok(());
    }
    let built = build_operators(
        &parsed,
        dest,
        force,
        Wanted { g_and_h: !no_g_h },
        &limits,
        &|line| eprintln!("{line}"),
        &|done, total| bar.report(done, total),
    )
    .with_context(|| format!("building the operators of {}", case.display()))?;
    bar.finish();
    if built.reused.is_none() {
        let size = std::fs::metadata(&built.path).map(|m| m.len()).unwrap_or(0);
        eprintln!(
            "assembled in {:.2} s; wrote {} ({:.1} MiB)",
            built.seconds,
            built.path.display(),
            size as f64 / 1048576.0
        );
    }
    println!("{}", if store.is_some() { built.id } else { built.path.display().to_string() });
    Ok(())
}

fn info(args: InfoArgs) -> Result<()> {
    let InfoArgs { operators } = args;
    let f = OperatorFile::open(&operators)?;
    let m = &f.meta;
    println!("file           {}", operators.display());
    println!("schema         {} (written by bem-assembler {})", m.schema_version, m.crate_version);
    println!("fingerprint    {}", m.fingerprint);
    println!("time           dt = {:e} s, N = {} steps, CQ {}", m.dt, m.steps, m.cq_method.name());
    println!(
        "material       E = {:e} Pa, nu = {}, rho = {} kg/m^3, thickness {} m",
        m.material.young, m.material.poisson, m.material.density, m.thickness
    );
    println!(
        "mesh           {} nodes, {} elements, {} domain",
        f.mesh.node_count(),
        f.mesh.elements.len(),
        f.mesh.region.describe()
    );
    let mut names = f.mesh.element_names.clone();
    names.dedup();
    println!("boundaries     {}", names.join(", "));
    println!(
        "probe points   {}",
        f.points.iter().map(|p| format!("({}, {})", p.x, p.y)).collect::<Vec<_>>().join(" ")
    );
    match &f.single {
        Some([w, c]) => println!(
            "stacks         S {:?} (lag 0, f64), S32 {:?} and S_tail32 {:?} (f32), P {:?}",
            f.stiffness.shape(),
            w.shape(),
            c.shape(),
            f.probes.shape()
        ),
        None => println!("stacks         S {:?}, P {:?}", f.stiffness.shape(), f.probes.shape()),
    }
    let history = match (m.fast_history, m.decimation, f.tail_views()) {
        (Some((j, _)), None, Some((s, _))) => {
            format!("fast: lags 0..={j} direct, {} poles beyond", s.poles.len())
        }
        (Some((j, _)), Some(g), Some((s, _))) => format!(
            "decimated: lags 0..={j} direct, then one lag in {} from lag {} ({} coarse samples), {}",
            g.stride,
            g.first_lag,
            s.coefficients.len(),
            if m.single { "in f32 (lag 0 of S in f64)" } else { "in f64" }
        ),
        _ => "direct: every lag".to_string(),
    };
    println!("history        {history}");
    match f.g_and_h_views() {
        Some((g, h)) => {
            println!("paper path     G {}x{}, H {}x{} per step", g.rows, g.cols, h.rows, h.cols)
        }
        None => println!("paper path     no G, H stacks (built with --no-g-h)"),
    }
    if let Some(c) = &f.coupling {
        let total: f64 = c.masses.iter().sum();
        println!(
            "coupling       {} interface nodes, {} fixed; interface mass {total:.6e} kg; K factorised ({} DOFs)",
            c.interface.len(),
            c.fixed.len(),
            c.k_lu.dim()
        );
        match &c.packing {
            Some(k) => println!(
                "packing        {} particles kept for runs of this geometry and {}",
                k.centre.len(),
                k.key.lines().last().unwrap_or("")
            ),
            None => println!("packing        not kept: a run generates its own"),
        }
        if let Some(m) = &c.mortar {
            println!(
                "interface      non-conforming: {} particles projected onto {} BEM nodes (K by its {}-DOF capacitance matrix)",
                m.particles,
                m.bem_nodes,
                c.k_lu.dim()
            );
        }
    }
    Ok(())
}

/// Verifies each file, one line per file; fails if any is damaged.
fn verify(args: VerifyArgs) -> Result<()> {
    let mut bad = 0;
    for path in &args.operators {
        let t0 = Instant::now();
        match bem_assembler::store::verify::verify_file(path) {
            Ok(v) => println!(
                "ok {}: {} datasets, {:.1} MiB in {:.2} s",
                path.display(),
                v.datasets,
                v.bytes as f64 / 1048576.0,
                t0.elapsed().as_secs_f64()
            ),
            Err(e) => {
                bad += 1;
                println!("damaged {}: {}", path.display(), bem_assembler::cli::error_chain(&e));
            }
        }
    }
    if bad > 0 {
        bail!("{bad} of {} files damaged", args.operators.len());
    }
    Ok(())
}

/// `store list | rm | gc | verify`.
fn store(c: StoreCommand) -> Result<()> {
    use bem_assembler::store::catalog;
    let mib = |b: u64| b as f64 / 1048576.0;
    let when = |t: std::time::SystemTime| {
        t.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()).to_string()
    };
    match c {
        StoreCommand::List { dir } => {
            let entries = catalog::list(&dir)?;
            println!(
                "id               case                      dt        N      method size_MiB  created_unix last_used_unix geometry"
            );
            for e in &entries {
                let (case, dt, steps, method, geometry) = match &e.summary {
                    Some(s) => (
                        s.case_name.as_str(),
                        s.meta.dt,
                        s.meta.steps,
                        s.meta.cq_method.name(),
                        s.geometry.as_str(),
                    ),
                    None => ("", 0.0, 0, "", "unreadable"),
                };
                println!(
                    "{} {:<25} {:<9e} {:<6} {:<6} {:>8.1}  {} {}{} {}",
                    e.id,
                    case,
                    dt,
                    steps,
                    method,
                    mib(e.size),
                    when(e.created),
                    when(e.last_used),
                    if e.in_use { " (in use)" } else { "" },
                    geometry
                );
            }
            eprintln!("{} files, {:.1} MiB", entries.len(), mib(entries.iter().map(|e| e.size).sum()));
            Ok(())
        }
        StoreCommand::Rm { dir, ids } => {
            for id in ids {
                catalog::remove(&dir, &id)?;
                println!("removed {id}");
            }
            Ok(())
        }
        StoreCommand::Gc { dir, max_size } => {
            let removed = catalog::gc(&dir, max_size as u64)?;
            for e in &removed {
                println!("removed {} ({:.1} MiB, last used {})", e.id, mib(e.size), when(e.last_used));
            }
            let left: u64 = catalog::list(&dir)?.iter().map(|e| e.size).sum();
            eprintln!("{} removed; the store holds {:.1} MiB", removed.len(), mib(left));
            Ok(())
        }
        StoreCommand::Verify { dir } => {
            let files: Vec<PathBuf> = catalog::list(&dir)?.into_iter().map(|e| e.path).collect();
            verify(VerifyArgs { operators: files })
        }
    }
}

/// The K0/K1 pairs the coupled cavity's assembly asks for (cavity-coupled-10cm.toml: c_p = 10,
/// c_s = 7.07 m/s; BDF2, Δt = 1 ms, N = 600, eps 1e-10): k = s / c_p and s / c_s at every
/// contour point, r at 2000 distances from 1 mm to 4 m (the assembly asks for 40 000 to
/// 230 000 per contour point there), less the pairs the kernels skip as decayed
/// (Re k1 r > 50). Prints the median time per pair of `RayBessel` (its table built
/// once per contour point, as the assembly does, and counted) and of Amos.
fn bench_kernels(args: BenchKernelsArgs) -> Result<()> {
    use bem_assembler::bessel_k::{RayBessel, amos_k0_k1};
    use num_complex::Complex64 as C64;
    let (cp, cs, dt, steps, eps) = (10.0, 10.0 / 2f64.sqrt(), 1e-3, 600usize, 1e-10f64);
    let points = steps + 1;
    let rho = eps.powf(0.5 / points as f64);
    let mut cases: Vec<(C64, Vec<f64>)> = vec![];
    for l in 0..=points / 2 {
        let zeta = C64::from_polar(rho, 2.0 * std::f64::consts::PI * l as f64 / points as f64);
        let s = (zeta * zeta * 0.5 - zeta * 2.0 + 1.5) / dt;
        let rs = (0..2000).map(|i| 1e-3 * 4000f64.powf(i as f64 / 1999.0)).filter(|r| s.re / cp * r <= 50.0);
        cases.push((s, rs.collect()));
    }
    let pairs: usize = cases.iter().map(|(_, r)| 2 * r.len()).sum();
    let time = |f: &dyn Fn(C64, &[f64]) -> C64| {
        let t0 = Instant::now();
        let mut acc = C64::new(0.0, 0.0);
        for (s, rs) in &cases {
            acc += f(std::hint::black_box(*s), rs);
        }
        std::hint::black_box(acc);
        t0.elapsed().as_secs_f64() * 1e9 / pairs as f64
    };
    let table = |s: C64, rs: &[f64]| {
        let ray = RayBessel::new(s).expect("Re s > 0");
        let mut acc = C64::new(0.0, 0.0);
        for &r in rs {
            for c in [cp, cs] {
                let (k0, k1, _) = ray.k0_k1_f(s.norm() / c * r);
                acc += k0 + k1;
            }
        }
        acc
    };
    let amos = |s: C64, rs: &[f64]| {
        let mut acc = C64::new(0.0, 0.0);
        for &r in rs {
            for c in [cp, cs] {
                let (k0, k1) = amos_k0_k1(s / c * r).expect("Re s > 0");
                acc += k0 + k1;
            }
        }
        acc
    };
    let (mut ours, mut theirs) = (vec![], vec![]);
    for _ in 0..args.repeats.max(1) {
        ours.push(time(&table));
        theirs.push(time(&amos));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (a, b) = (median(&mut ours), median(&mut theirs));
    println!(
        "BENCH kernels pairs={pairs} repeats={} ray_bessel_ns={a:.1} amos_ns={b:.1} speedup={:.2}",
        args.repeats.max(1),
        b / a
    );
    Ok(())
}
