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
