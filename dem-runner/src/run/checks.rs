//! Checks a run loop makes as it steps: progress and cancellation, divergence, and the
//! records it keeps (frames, errors against the analytic solution).

use super::types::{
    ContactLine, Energy, Frame, ProbeError, RunOptions, RunResult, RunStats, love_weber_stress,
};
use crate::analytic::normalised_errors;
use crate::probe::Probe;
use crate::{Error, Result};
use bemdem_dem::DemSystem;
use bemdem_model::case::Case;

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
         region at a frequency its mesh does not resolve; give the BEM a larger step than the DEM's \
         (bem.dt = \"auto\", or a whole multiple of time.dt: BDF2 damps such modes more at a larger \
         step, a smaller one makes it worse; bem.cq = \"radau2\" damps them more still) or refine \
         the BEM mesh (geometry.element_length)"
    } else {
        "lower time.dt"
    }
}

/// The plan, when it asks for a checkpoint after `done` of `steps` steps (none after the
/// last: the outputs are then complete).
pub(crate) fn checkpoint_due(
    opts: &RunOptions,
    done: usize,
    steps: usize,
) -> Option<&super::checkpoint::CheckpointPlan> {
    checkpoint_due_after(opts, done, 1, steps)
}

/// The plan, when a multiple of its interval lies in the last `span` steps before `done` (a
/// sub-stepped run checkpoints at the BEM level that passed one).
pub(crate) fn checkpoint_due_after(
    opts: &RunOptions,
    done: usize,
    span: usize,
    steps: usize,
) -> Option<&super::checkpoint::CheckpointPlan> {
    opts.checkpoint
        .as_ref()
        .filter(|p| p.every > 0 && done < steps && (done - span) / p.every != done / p.every)
}

/// Reports to the monitor, if any, every 16 steps and at the end.
pub(crate) fn checkpoint(opts: &RunOptions, step: usize, steps: usize) -> Result<()> {
    match &opts.monitor {
        Some(m) if step.is_multiple_of(16) || step == steps => m.check(step, steps),
        _ => Ok(()),
    }
}

/// The analytic series of a particle run's probes and the errors against them, where the case
/// has an analytic solution.
fn analytic_errors(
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

/// When a run records frames: `output.frames` of them evenly over the run, plus the first and
/// the last; none at all when `output.frames = 0`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FrameSchedule {
    every: usize,
    steps: usize,
}

impl FrameSchedule {
    /// The schedule of `frames` frames over `steps` steps.
    pub(crate) fn new(frames: usize, steps: usize) -> Self {
        Self { every: if frames == 0 { 0 } else { steps.div_ceil(frames).max(1) }, steps }
    }

    /// Whether the state before the first step is recorded.
    pub(crate) fn at_start(&self) -> bool {
        self.every > 0
    }

    /// Whether the state after step `n` (0-based) is recorded.
    pub(crate) fn after_step(&self, n: usize) -> bool {
        self.every > 0 && ((n + 1).is_multiple_of(self.every) || n + 1 == self.steps)
    }
}

/// Takes the frames of a particle run: the particles, their contacts, their Love-Weber
/// stresses and the mean stress over each particle probe.
pub(crate) struct FrameTaker {
    pub(crate) thickness: f64,
    /// Names and particles of the particle probes.
    pub(crate) probes: Vec<(String, Vec<usize>)>,
}

impl FrameTaker {
    /// For a case (its thickness) with these particle probes.
    pub(crate) fn new<'a>(case: &Case, probes: impl IntoIterator<Item = &'a Probe>) -> Self {
        let probes = probes.into_iter().map(|p| (p.name.clone(), p.particles().to_vec())).collect();
        Self { thickness: case.model.thickness, probes }
    }

    /// The names of the probes whose mean stress each frame records.
    pub(crate) fn probe_names(&self) -> Vec<String> {
        self.probes.iter().map(|(n, _)| n.clone()).collect()
    }

    /// A snapshot of the particles now, with the work of the loads and the energy into the
    /// BEM so far.
    pub(crate) fn take(&self, sys: &DemSystem, work_of_loads: f64, into_bem: f64) -> Frame {
        let p = sys.particles();
        let contacts = sys.contacts();
        let mut intact = vec![0u32; p.len()];
        let mut lines = Vec::with_capacity(contacts.len());
        for (c, s) in contacts.props.iter().zip(&contacts.state) {
            if !s.alive {
                continue;
            }
            if s.bonded {
                intact[c.i as usize] += 1;
                intact[c.j as usize] += 1;
            }
            lines.push(ContactLine { i: c.i, j: c.j, bonded: s.bonded, f_n: s.f_n, f_s: s.f_s });
        }
        let damage = p
            .initial_bonds
            .iter()
            .zip(&intact)
            .map(|(&b0, &b)| if b0 == 0 { 0.0 } else { f64::from(b0.saturating_sub(b)) / f64::from(b0) })
            .collect();
        let stress = love_weber_stress(sys, self.thickness);
        // Volume-weighted: the mean stress in the solid of the probe's particles.
        let volume = |q: usize| p.alpha[q] * p.radius[q] * p.radius[q];
        let probe_stress = self
            .probes
            .iter()
            .map(|(_, ids)| {
                let total: f64 = ids.iter().map(|&q| volume(q)).sum();
                let mut mean = [0.0; 4];
                for &q in ids {
                    for (m, s) in mean.iter_mut().zip(&stress[q]) {
                        *m += s * volume(q) / total;
                    }
                }
                mean
            })
            .collect();
        Frame {
            step: sys.steps_taken(),
            time: sys.time(),
            position: p.x.clone(),
            displacement: (0..p.len()).map(|q| p.displacement(q)).collect(),
            velocity: p.v.clone(),
            rotation: p.theta.clone(),
            angular_velocity: p.omega.clone(),
            force: p.force.clone(),
            stress,
            damage,
            contacts: lines,
            broken: sys.breaks().len(),
            probe_stress,
            energy: Energy::of(sys, work_of_loads, into_bem),
        }
    }
}

/// The work of the external loads, step by step: W += F^k . (x^(k+1) - x^(k-1)) / 2 over the
/// loaded particles, F^k the load at t_k (as [`DemSystem::step`] applies it).
pub(crate) struct LoadWork {
    loaded: Vec<usize>,
    previous: Vec<bemdem_dem::V2>,
    current: Vec<bemdem_dem::V2>,
    /// The work so far, J.
    pub(crate) work: f64,
}

impl LoadWork {
    /// For `sys` at rest before its first step (x^(-1) = x^(0)).
    pub(crate) fn new(sys: &DemSystem) -> Self {
        let loaded = sys.load().loaded();
        let x: Vec<_> = loaded.iter().map(|&q| sys.particles().x[q]).collect();
        Self { loaded, previous: x.clone(), current: x, work: 0.0 }
    }

    /// The tracker as a checkpoint keeps it.
    pub(crate) fn state(&self) -> super::checkpoint::LoadWorkState {
        super::checkpoint::LoadWorkState {
            previous: self.previous.clone(),
            current: self.current.clone(),
            work: self.work,
        }
    }

    /// The tracker of `sys` continued from `state`.
    pub(crate) fn resumed(sys: &DemSystem, state: super::checkpoint::LoadWorkState) -> Result<Self> {
        let mut w = Self::new(sys);
        if state.previous.len() != w.loaded.len() || state.current.len() != w.loaded.len() {
            return Err(Error::case("--resume", "the checkpoint's loaded particles are not this case's"));
        }
        (w.previous, w.current, w.work) = (state.previous, state.current, state.work);
        Ok(w)
    }

    /// Puts back what [`Self::state`] took (of this tracker).
    pub(crate) fn restore(&mut self, state: super::checkpoint::LoadWorkState) {
        (self.previous, self.current, self.work) = (state.previous, state.current, state.work);
    }

    /// Adds the work of the step `sys` has just taken.
    pub(crate) fn after_step(&mut self, sys: &DemSystem) {
        let load = sys.load();
        let t_k = (sys.steps_taken() - 1) as f64 * sys.dt();
        let g = load.factors(t_k);
        for (a, &q) in self.loaded.iter().enumerate() {
            let next = sys.particles().x[q];
            self.work += load.force_on(q, &g).dot(&(next - self.previous[a])) * 0.5;
            self.previous[a] = self.current[a];
            self.current[a] = next;
        }
    }
}

/// What a run loop recorded, before the comparison with the analytic solution.
pub(crate) struct Recorded {
    /// Probe column names.
    pub columns: Vec<String>,
    /// Times t_n.
    pub times: Vec<f64>,
    /// Probe values, one row per time.
    pub rows: Vec<Vec<f64>>,
    /// Frames for ParaView.
    pub frames: Vec<Frame>,
    /// Particle radii (empty for BEM-only runs).
    pub radius: Vec<f64>,
    /// Bonds broken over the run.
    pub breaks: Vec<bemdem_dem::BondBreak>,
    /// Probes whose mean stress the frames hold.
    pub stress_probes: Vec<String>,
}

impl Recorded {
    /// The run's result: errors against the case's analytic solution where it has one.
    /// Every probe value must be finite (in every kind of run, so that damaged operators or a
    /// BEM region that diverged never reach probes.csv).
    pub(crate) fn finish(self, case: &Case, stats: RunStats, notices: Vec<String>) -> Result<RunResult> {
        for (step, row) in self.rows.iter().enumerate() {
            if let Some(k) = row.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite { column: self.columns[k].clone(), step, value: row[k] });
            }
        }
        let (analytic, errors) = analytic_errors(case, &self.columns, &self.rows, &self.times);
        let Self { columns, times, rows, frames, radius, breaks, stress_probes } = self;
        Ok(RunResult {
            columns,
            times,
            rows,
            analytic,
            errors,
            frames,
            radius,
            breaks,
            stress_probes,
            stats,
            notices,
        })
    }
}
