//! `dem-runner bench-dem`: DEM throughput on the lattice of YADE's peer benchmark.
use anyhow::Result;

/// Arguments of `dem-runner bench-dem`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Number of particles (rounded to a square lattice).
    #[arg(long, default_value_t = 10_000)]
    pub(crate) particles: usize,
    /// Timed steps.
    #[arg(long, default_value_t = 200)]
    pub(crate) steps: usize,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub(crate) threads: usize,
}

/// The lattice of YADE's peer benchmark (shared/peers/yade): unit-thickness disks, D = 1 cm,
/// rho = 2500 kg/m^3, kn = 1e7 N/m, eta = 1, Δt = 0.1 sqrt(m / kn), no damping.
pub(crate) fn run(args: Args) -> Result<()> {
    let Args { particles, steps, threads } = args;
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

/// Arguments of `dem-runner bench-frames`.
#[derive(clap::Args)]
pub(crate) struct FrameArgs {
    /// Number of particles (rounded to a square lattice).
    #[arg(long, default_value_t = 1_000_000)]
    pub(crate) particles: usize,
    /// Writes of each encoding (the median is printed).
    #[arg(long, default_value_t = 5)]
    pub(crate) repeats: usize,
    /// Directory for the files (default: a temporary one).
    #[arg(long)]
    pub(crate) dir: Option<std::path::PathBuf>,
}

/// Size and write time of one frame (particles and bonds) of a bonded lattice, binary against
/// ASCII, interleaved so that both see the same machine.
pub(crate) fn frames(args: FrameArgs) -> Result<()> {
    use bemdem_model::case::VtkEncoding;
    let FrameArgs { particles, repeats, dir } = args;
    let side = (particles as f64).sqrt().round().max(2.0) as usize;
    let (d, rho, kn) = (0.01, 2500.0, 1.0e7);
    let mass = rho * std::f64::consts::PI * d * d / 4.0;
    let mut sys =
        bemdem_dem::lattice::bonded_square_lattice(side, side, d, mass, kn, 1.0, 0.1 * (mass / kn).sqrt());
    sys.set_initial_velocity(|x| nalgebra::Vector2::new((x.y * 37.0).sin(), (x.x * 53.0).cos()) * 1e-3);
    sys.step();
    let frame = dem_runner::run::snapshot(&sys, 1.0);
    let tmp = tempfile_dir(dir)?;
    let radius = sys.particles().radius.clone();
    let mut times = [vec![], vec![]];
    let mut sizes = [0u64; 2];
    for _ in 0..repeats.max(1) {
        for (k, enc) in [VtkEncoding::Binary, VtkEncoding::Ascii].into_iter().enumerate() {
            let t0 = std::time::Instant::now();
            let (p, b) = dem_runner::output::frame_files(&frame, &radius, &[], sys.dt(), enc);
            dem_runner::output::write_atomic(&tmp.join("frame.vtp"), &p)?;
            dem_runner::output::write_atomic(&tmp.join("bonds.vtp"), &b)?;
            times[k].push(t0.elapsed().as_secs_f64());
            sizes[k] = (p.len() + b.len()) as u64;
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (tb, ta) = (median(&mut times[0]), median(&mut times[1]));
    println!(
        "BENCH frames particles={} contacts={} binary: {:.1} MiB in {:.3} s; ascii: {:.1} MiB in {:.3} s; ascii/binary size {:.2}, time {:.2}",
        radius.len(),
        frame.contacts.len(),
        sizes[0] as f64 / 1048576.0,
        tb,
        sizes[1] as f64 / 1048576.0,
        ta,
        sizes[1] as f64 / sizes[0] as f64,
        ta / tb
    );
    Ok(())
}

/// `dir`, or a fresh directory under the system's temporary one.
fn tempfile_dir(dir: Option<std::path::PathBuf>) -> Result<std::path::PathBuf> {
    let d = dir
        .unwrap_or_else(|| std::env::temp_dir().join(format!("bemdem-bench-frames-{}", std::process::id())));
    std::fs::create_dir_all(&d)?;
    Ok(d)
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
