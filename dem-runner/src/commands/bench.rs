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

/// Arguments of `dem-runner bench-history`.
#[derive(clap::Args)]
pub(crate) struct HistoryArgs {
    /// Interface DOFs (the 20 cm cavity's: 126).
    #[arg(long, default_value_t = 126)]
    pub(crate) dofs: usize,
    /// Step counts N to march, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "600,1200,2400,4800")]
    pub(crate) steps: Vec<usize>,
    /// The fast history's near window J.
    #[arg(long, default_value_t = 700)]
    pub(crate) window: usize,
    /// The fast history's poles.
    #[arg(long, default_value_t = 16)]
    pub(crate) poles: usize,
    /// The decimated history's near window J (its grid starts p d lags before J + 1).
    #[arg(long, default_value_t = 215)]
    pub(crate) decimated_window: usize,
    /// The decimated history's stride d.
    #[arg(long, default_value_t = 4)]
    pub(crate) stride: usize,
    /// Direct histories only up to this N (their weights take N (2m)^2 doubles of memory).
    #[arg(long, default_value_t = 4800)]
    pub(crate) direct_up_to: usize,
    /// Marches of each kind per N (the median is printed).
    #[arg(long, default_value_t = 3)]
    pub(crate) repeats: usize,
    /// Only these kinds (direct, fast, decimated, single), comma-separated: for a profile of
    /// one; the others print "-".
    #[arg(long, value_delimiter = ',', value_parser = ["direct", "fast", "decimated", "single"])]
    pub(crate) only: Vec<String>,
}

/// Time per step of the history sum of a coupled march (docs/fast-history.md), direct against
/// fast and decimated (f64 and f32), side by side for each N and interleaved: synthetic weights of the
/// interface's size, the march's own [`History`] type, one sum and one push per step, from the
/// history's making on (a history with a tail makes its FFT's spectra then). The
/// defaults are the 20 cm cavity's histories (J = 700 and 16 poles; J = 215 and d = 4).
pub(crate) fn history(args: HistoryArgs) -> Result<()> {
    use bem_assembler::history::{Decimation, History, StackRef, StackView, Term};
    use bem_assembler::history_tail::{DECIMATION_BETA, DECIMATION_HALF_WIDTH, TailView};
    let HistoryArgs { dofs, steps, window, poles, decimated_window, stride, direct_up_to, repeats, only } =
        args;
    let wanted = |kind: &str| only.is_empty() || only.iter().any(|k| k == kind);
    let size = dofs * dofs;
    let weight = |k: usize, q: usize| ((k * 31 + q) as f64 * 0.37).sin() / (1.0 + k as f64);
    let rows: Vec<usize> = (0..dofs).collect();
    let march = |terms: Vec<Term<'_>>, n: usize| {
        // From the history's making on: a history with a tail makes its weights' spectra then.
        let t0 = std::time::Instant::now();
        let mut h = History::new(terms, n + 1);
        let spectra = h.spectra_bytes() as f64 / 1048576.0;
        for level in 0..n {
            std::hint::black_box(h.sum(&rows));
            h.push(vec![(0..dofs).map(|i| ((level + i) as f64 * 0.1).sin() * 1e-9).collect()]);
        }
        (t0.elapsed().as_secs_f64() / n as f64, spectra)
    };
    let near: Vec<f64> = (0..(window + 1) * size).map(|x| weight(x / size, x % size)).collect();
    let b: Vec<f64> = (0..poles * size).map(|x| weight(window + x / size, x % size)).collect();
    let lam = bem_assembler::history_tail::log_spaced_poles(poles, 10 * window);
    let stride = stride.max(1);
    let grid = Decimation {
        first_lag: (decimated_window + 1).saturating_sub(DECIMATION_HALF_WIDTH * stride),
        stride,
        half_width: DECIMATION_HALF_WIDTH,
        beta: DECIMATION_BETA,
    };
    let dec_near: Vec<f64> = near.iter().copied().take((decimated_window + 1) * size).collect();
    let dec_near32: Vec<f32> = dec_near.iter().map(|&x| x as f32).collect();
    // Median ms per step, "-" for a kind not marched.
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).map_or("-".to_string(), |t| format!("{:.3}", 1e3 * t))
    };
    for &n in &steps {
        let full: Vec<f64> = if n <= direct_up_to && wanted("direct") {
            (0..(n + 1) * size).map(|x| weight(x / size, x % size)).collect()
        } else {
            vec![]
        };
        let coarse = (n + grid.reach()).saturating_sub(grid.first_lag) / grid.stride + 1;
        let samples: Vec<f64> =
            (0..coarse * size).map(|x| weight(grid.first_lag + grid.stride * (x / size), x % size)).collect();
        let samples32: Vec<f32> = samples.iter().map(|&x| x as f32).collect();
        let (mut direct, mut fast, mut decimated, mut single) = (vec![], vec![], vec![], vec![]);
        // The spectra the FFT keeps, MiB: fast, decimated, decimated in f32.
        let mut spectra = [0.0; 3];
        let mut timed = |times: &mut Vec<f64>, (t, mib): (f64, f64), kind: usize| {
            times.push(t);
            spectra[kind] = mib;
        };
        for _ in 0..repeats.max(1) {
            if !full.is_empty() {
                let s = StackView { rows: dofs, cols: dofs, data: &full };
                direct.push(march(vec![Term::direct(s, 1.0)], n).0);
            }
            let s = StackView { rows: dofs, cols: dofs, data: &near };
            let tail = TailView {
                poles: &lam,
                coefficients: StackView { rows: dofs, cols: dofs, data: &b }.into(),
                decimation: None,
                fft: true,
            };
            if wanted("fast") {
                timed(&mut fast, march(vec![Term { weights: s.into(), sign: 1.0, tail: Some(tail) }], n), 0);
            }
            let s = StackView { rows: dofs, cols: dofs, data: &dec_near };
            let tail = TailView {
                poles: &[],
                coefficients: StackView { rows: dofs, cols: dofs, data: &samples }.into(),
                decimation: Some(grid),
                fft: true,
            };
            if wanted("decimated") {
                let term = Term { weights: s.into(), sign: 1.0, tail: Some(tail) };
                timed(&mut decimated, march(vec![term], n), 1);
            }
            let lags = StackView { rows: dofs, cols: dofs, data: &dec_near32 };
            let tail = TailView {
                poles: &[],
                coefficients: StackRef::F32 {
                    lags: StackView { rows: dofs, cols: dofs, data: &samples32 },
                    lag0: &[],
                },
                decimation: Some(grid),
                fft: true,
            };
            let weights = StackRef::F32 { lags, lag0: &dec_near[..size] };
            if wanted("single") {
                timed(&mut single, march(vec![Term { weights, sign: 1.0, tail: Some(tail) }], n), 2);
            }
        }
        println!(
            "BENCH history dofs={dofs} N={n} window={window} poles={poles} decimated_window={decimated_window} stride={stride} direct_ms_per_step={} fast_ms_per_step={} decimated_ms_per_step={} decimated_f32_ms_per_step={} direct_weights_mib={:.1} fast_weights_mib={:.1} decimated_weights_mib={:.1} decimated_f32_weights_mib={:.1} fast_spectra_mib={:.1} decimated_spectra_mib={:.1} decimated_f32_spectra_mib={:.1}",
            median(direct),
            median(fast),
            median(decimated),
            median(single),
            (full.len() * 8) as f64 / 1048576.0,
            ((near.len() + b.len()) * 8) as f64 / 1048576.0,
            ((dec_near.len() + samples.len()) * 8) as f64 / 1048576.0,
            (size * 8 + (dec_near32.len() + samples32.len()) * 4) as f64 / 1048576.0,
            spectra[0],
            spectra[1],
            spectra[2],
        );
    }
    println!("peak_rss_mib={:.1}", peak_rss_mib());
    Ok(())
}
