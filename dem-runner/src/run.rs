//! A DEM-only run of a case: set up, step, record probes and frames, compare with the
//! analytic solution where the case has one.

use crate::analytic::normalised_errors;
use crate::dem::setup::{INTERFACE, build_system};
use crate::dem::{DemSystem, V2};
use crate::probe::{Probe, particle_probes};
use crate::{Error, Result};
use bemdem_model::case::Case;
use bemdem_model::packing::{Packing, generate};
use std::time::Instant;

/// Which of the two equivalent coupled algorithms of DESIGN §5 steps the BEM region.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum CouplingPath {
    /// Interface-condensed S^(k) (default).
    #[default]
    Fast,
    /// The paper's G^(k), H^(k) of the whole boundary (eqs. 34, 36-39).
    Paper,
}

/// What a caller (the job service) watches in a run: progress, and whether to stop.
pub trait RunMonitor: Send + Sync {
    /// Called every few steps with the steps done and the steps in all.
    fn progress(&self, step: usize, steps: usize);
    /// Whether the run should stop now (checked with each progress call).
    fn cancelled(&self) -> bool;
}

/// A shared [`RunMonitor`].
#[derive(Clone)]
pub struct Monitor(pub std::sync::Arc<dyn RunMonitor>);

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Monitor")
    }
}

impl Monitor {
    /// Reports progress and fails with [`Error::Cancelled`] when the run should stop.
    pub(crate) fn check(&self, step: usize, steps: usize) -> Result<()> {
        self.0.progress(step, steps);
        if self.0.cancelled() { Err(Error::Cancelled) } else { Ok(()) }
    }
}

/// Stops a run whose particles are no longer finite (checked every 16 steps).
pub(crate) fn check_finite(sys: &DemSystem, step: usize, dt_ratio: f64, coupled: bool) -> Result<()> {
    if !step.is_multiple_of(16) {
        return Ok(());
    }
    match sys.first_non_finite() {
        Some(particle) => {
            Err(Error::Diverged { step, particle, dt_ratio, hint: divergence_hint(dt_ratio, coupled) })
        }
        None => Ok(()),
    }
}

/// What to change when a run diverges. Inside the DEM's stable step a coupled run's growth
/// comes from the BEM region: a collocation CQ-BEM can have spurious growing modes at the
/// frequencies its mesh does not resolve, and BDF2 damps them less as Δt falls, so lowering Δt
/// makes it worse. Measured on the 1.25 cm irregular rod (issue 5): a mode near 5.15e5 rad/s
/// diverged at Δt = 2.5e-7 s (Δt / Δt_cr = 0.52), grew slowly at 4e-7 s and is damped at 5e-7 s;
/// at 4e-7 s, side elements of 0.0125 m instead of 0.025 m remove it.
fn divergence_hint(dt_ratio: f64, coupled: bool) -> &'static str {
    if coupled && dt_ratio < 0.9 {
        "the DEM is inside its stable step, so the growth is most likely a spurious mode of the BEM \
         region at a frequency its mesh does not resolve; raise time.dt towards the DEM's limit \
         (BDF2 damps such modes more at a larger step; a smaller one makes it worse) or refine the \
         BEM mesh (geometry.element_length)"
    } else {
        "lower time.dt"
    }
}

/// Reports to the monitor, if any, every 16 steps and at the end.
pub(crate) fn checkpoint(opts: &RunOptions, step: usize, steps: usize) -> Result<()> {
    match &opts.monitor {
        Some(m) if step.is_multiple_of(16) || step == steps => m.check(step, steps),
        _ => Ok(()),
    }
}

/// Runs any case: DEM-only or coupled when it has `[packing]`, BEM-only otherwise (on
/// `opts.operators` when given, else on operators assembled in memory).
pub fn run_case(case: &Case, opts: &RunOptions) -> Result<RunResult> {
    match (case.has_dem(), &opts.operators) {
        (true, _) => run_dem(case, opts),
        (false, Some(ops)) => crate::bem_run::run_bem_from_file(case, ops),
        (false, None) => crate::bem_run::run_bem(case),
    }
}

/// Options of a run that are not part of the case.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Run even when Δt exceeds the critical step.
    pub allow_unstable: bool,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Operator file of a coupled case (assembled in memory when absent).
    pub operators: Option<std::path::PathBuf>,
    /// Coupled algorithm.
    pub coupling: CouplingPath,
    /// Progress and cancellation hooks.
    pub monitor: Option<Monitor>,
}

/// A snapshot of the particles for ParaView.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Step number.
    pub step: usize,
    /// Time, s.
    pub time: f64,
    /// Current centres.
    pub position: Vec<V2>,
    /// Displacements.
    pub displacement: Vec<V2>,
    /// Velocities (half step).
    pub velocity: Vec<V2>,
    /// Broken / initial bonds per particle (0 where it had none).
    pub damage: Vec<f64>,
}

/// Error of one probe column against the analytic solution.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProbeError {
    /// Column name.
    pub column: String,
    /// RMS error over the run, divided by `scale`.
    pub rms: f64,
    /// Max error over the run, divided by `scale`.
    pub max: f64,
    /// The static displacement used to normalise, m.
    pub scale: f64,
}

/// What a run produces.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Probe column names (without `t`).
    pub columns: Vec<String>,
    /// Times t_n, n = 0..=N.
    pub times: Vec<f64>,
    /// Probe values, one row per time.
    pub rows: Vec<Vec<f64>>,
    /// Analytic solution at the same times and columns, where the case has one.
    pub analytic: Option<Vec<Vec<f64>>>,
    /// Errors against it.
    pub errors: Vec<ProbeError>,
    /// Frames for ParaView.
    pub frames: Vec<Frame>,
    /// Radii of the particles (constant).
    pub radius: Vec<f64>,
    /// Facts for summary.json.
    pub stats: RunStats,
}

/// Numbers about a run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunStats {
    /// Particles.
    pub particles: usize,
    /// Bonds at t = 0.
    pub bonds: usize,
    /// Bonds broken by the end.
    pub broken_bonds: usize,
    /// Steps.
    pub steps: usize,
    /// Δt, s.
    pub dt: f64,
    /// Critical step, eq. (13), s.
    pub dt_critical: f64,
    /// Δt / Δt_cr.
    pub dt_ratio: f64,
    /// Seconds to build the packing and the model.
    pub setup_seconds: f64,
    /// Seconds of stepping.
    pub step_seconds: f64,
    /// Particle-steps per second of the stepping.
    pub particle_steps_per_second: f64,
    /// Split of a coupled run's time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coupled: Option<crate::coupled::CoupledTimings>,
}

impl RunStats {
    /// The figures of a particle run that stepped `sys` `steps` times; `dem_seconds` of the
    /// `step_seconds` went to the DEM.
    pub(crate) fn of(
        sys: &DemSystem,
        steps: usize,
        dt_critical: f64,
        setup_seconds: f64,
        step_seconds: f64,
        dem_seconds: f64,
        coupled: Option<crate::coupled::CoupledTimings>,
    ) -> Self {
        let n = sys.particles.len();
        let bonds = sys.particles.initial_bonds.iter().map(|&b| b as usize).sum::<usize>() / 2;
        let intact = sys.contacts.state.iter().filter(|s| s.alive && s.bonded).count();
        Self {
            particles: n,
            bonds,
            broken_bonds: bonds - intact,
            steps,
            dt: sys.dt,
            dt_critical,
            dt_ratio: sys.dt / dt_critical,
            setup_seconds,
            step_seconds,
            particle_steps_per_second: (n * steps) as f64 / dem_seconds.max(1e-12),
            coupled,
        }
    }
}

/// Runs a DEM-only case.
pub fn run_dem(case: &Case, opts: &RunOptions) -> Result<RunResult> {
    let t0 = Instant::now();
    let packing = packing_of(case)?;
    run_on_packing(case, &packing, opts, t0)
}

/// The packing of a case's DEM region.
pub fn packing_of(case: &Case) -> Result<Packing> {
    let region = case.region()?.ok_or_else(|| Error::case("geometry", "a DEM run needs a DEM region"))?;
    let spec = case.packing_spec().ok_or_else(|| Error::case("packing", "a DEM run needs [packing]"))?;
    Ok(generate(&region, &spec)?)
}

/// Runs a case with a DEM region on `packing` (which must be the case's own, or one with the
/// same geometry and packing keys); coupled when the packing has interface particles.
/// `t0` is when the set-up began (for the timings).
pub fn run_on_packing(case: &Case, packing: &Packing, opts: &RunOptions, t0: Instant) -> Result<RunResult> {
    if packing.lining.iter().any(|n| n.on(INTERFACE)) {
        return crate::coupled::run_coupled(case, packing, opts, t0);
    }
    let mut sys = build_system(case, packing)?;
    let dt_cr = sys.critical_time_step();
    let ratio = case.time.dt / dt_cr;
    if ratio > 1.0 && !opts.allow_unstable {
        return Err(Error::Unstable { dt: case.time.dt, dt_cr, ratio });
    }
    let probes = particle_probes(case, &sys.particles, &[])?;
    let columns: Vec<String> = probes.iter().flat_map(Probe::columns).collect();
    let steps = case.time.steps();
    let frame_every =
        if case.output.frames == 0 { usize::MAX } else { steps.div_ceil(case.output.frames).max(1) };
    let setup_seconds = t0.elapsed().as_secs_f64();
    let bar = progress_bar(steps, opts.progress);
    let (mut times, mut rows, mut frames) =
        (Vec::with_capacity(steps + 1), Vec::with_capacity(steps + 1), Vec::new());
    let record = |sys: &DemSystem, times: &mut Vec<f64>, rows: &mut Vec<Vec<f64>>| {
        let mut row = Vec::with_capacity(columns.len());
        for p in &probes {
            p.sample(&sys.particles, &mut row);
        }
        times.push(sys.time());
        rows.push(row);
    };
    record(&sys, &mut times, &mut rows);
    frames.push(frame(&sys));
    let t1 = Instant::now();
    for n in 0..steps {
        checkpoint(opts, n, steps)?;
        check_finite(&sys, n, ratio, false)?;
        sys.step();
        record(&sys, &mut times, &mut rows);
        if (n + 1) % frame_every == 0 || n + 1 == steps {
            frames.push(frame(&sys));
        }
        if n % 64 == 0 {
            bar.set_position(n as u64);
        }
    }
    bar.finish_and_clear();
    let step_seconds = t1.elapsed().as_secs_f64();
    let (analytic, errors) = analytic_errors(case, &columns, &rows, &times);
    let stats = RunStats::of(&sys, steps, dt_cr, setup_seconds, step_seconds, step_seconds, None);
    Ok(RunResult {
        columns,
        times,
        rows,
        analytic,
        errors,
        frames,
        radius: sys.particles.radius.clone(),
        stats,
    })
}

/// The analytic series of a particle run's probes and the errors against them, where the case
/// has an analytic solution.
pub(crate) fn analytic_errors(
    case: &Case,
    columns: &[String],
    rows: &[Vec<f64>],
    times: &[f64],
) -> (Option<Vec<Vec<f64>>>, Vec<ProbeError>) {
    match crate::analytic::case_solution(case, times) {
        Some((exact, scale)) => {
            let errors = errors_against(columns, rows, &exact, scale);
            (Some(exact), errors)
        }
        None => (None, vec![]),
    }
}

/// Errors of each probe column against the analytic rows, normalised by `scale`.
pub fn errors_against(
    columns: &[String],
    rows: &[Vec<f64>],
    exact: &[Vec<f64>],
    scale: f64,
) -> Vec<ProbeError> {
    columns
        .iter()
        .enumerate()
        .map(|(k, col)| {
            let num: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            let ex: Vec<f64> = exact.iter().map(|r| r[k]).collect();
            let (rms, max) = normalised_errors(&num, &ex, scale);
            ProbeError { column: col.clone(), rms, max, scale }
        })
        .collect()
}

pub(crate) fn progress_bar(steps: usize, show: bool) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !show || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(steps as u64);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] step {pos}/{len} ({eta} left)")
    {
        bar.set_style(style);
    }
    bar
}

pub(crate) fn frame(sys: &DemSystem) -> Frame {
    let p = &sys.particles;
    let mut intact = vec![0u32; p.len()];
    for (c, s) in sys.contacts.props.iter().zip(&sys.contacts.state) {
        if s.alive && s.bonded {
            intact[c.i as usize] += 1;
            intact[c.j as usize] += 1;
        }
    }
    let damage = p
        .initial_bonds
        .iter()
        .zip(&intact)
        .map(|(&b0, &b)| if b0 == 0 { 0.0 } else { f64::from(b0.saturating_sub(b)) / f64::from(b0) })
        .collect();
    Frame {
        step: sys.step,
        time: sys.time(),
        position: p.x.clone(),
        displacement: (0..p.len()).map(|q| p.displacement(q)).collect(),
        velocity: p.v.clone(),
        damage,
    }
}
