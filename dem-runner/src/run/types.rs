//! What every run loop shares: the options a caller gives, the monitor it watches with, and
//! what a run returns. This module imports none of the loops.

use crate::{Error, Result};
use bem_assembler::history::{StackRef, TailView};
use bemdem_dem::{DemSystem, V2};

/// Which of the two equivalent coupled algorithms of DESIGN §5 steps the BEM region.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum CouplingPath {
    /// Interface-condensed S^(k) (default).
    #[default]
    Fast,
    /// The paper's G^(k), H^(k) of the whole boundary (eqs. 34, 36-39).
    Paper,
}

impl std::str::FromStr for CouplingPath {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fast" => Ok(Self::Fast),
            "paper" => Ok(Self::Paper),
            _ => Err(format!("\"{s}\" is not fast or paper")),
        }
    }
}

/// What a caller (the command line's progress bar, the job service) watches in a run:
/// progress, and whether to stop.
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
    pub fn check(&self, step: usize, steps: usize) -> Result<()> {
        self.0.progress(step, steps);
        if self.0.cancelled() { Err(Error::Cancelled) } else { Ok(()) }
    }
}

/// Options of a run that are not part of the case.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Run even when Δt exceeds the critical step.
    pub allow_unstable: bool,
    /// Operator file of a coupled case (assembled in memory when absent).
    pub operators: Option<std::path::PathBuf>,
    /// Coupled algorithm.
    pub coupling: CouplingPath,
    /// Progress and cancellation hooks.
    pub monitor: Option<Monitor>,
    /// Sizes the run may reach; `None`: [`Limits::for_this_machine`](bemdem_model::limits::Limits::for_this_machine).
    pub limits: Option<bemdem_model::limits::Limits>,
    /// Write checkpoints of a particle run (DEM-only or coupled).
    pub checkpoint: Option<super::checkpoint::CheckpointPlan>,
    /// Continue a particle run from this checkpoint.
    pub resume: Option<std::path::PathBuf>,
}

/// A snapshot of the particles, their contacts and their stresses (ParaView frames,
/// results.h5).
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
    /// Rotation angles from the start, rad.
    pub rotation: Vec<f64>,
    /// Angular velocities (half step), rad/s.
    pub angular_velocity: Vec<f64>,
    /// Resultant force on each particle (contacts and loads) of the last evaluation, N.
    pub force: Vec<V2>,
    /// Love-Weber stress of each particle, `[σxx, σxy, σyx, σyy]`, Pa, tension positive
    /// ([`love_weber_stress`]).
    pub stress: Vec<[f64; 4]>,
    /// Broken / initial bonds per particle (0 where it had none).
    pub damage: Vec<f64>,
    /// The contacts alive now: bonds and frictional contacts.
    pub contacts: Vec<ContactLine>,
    /// Bonds broken up to this frame: the first `broken` of [`RunResult::breaks`].
    pub broken: usize,
    /// Mean stress of the particles of each particle probe ([`RunResult::stress_probes`]).
    pub probe_stress: Vec<[f64; 4]>,
    /// The energy account at this frame.
    pub energy: Energy,
}

/// The energy account of a particle run, J (thickness included). With leapfrog velocities at
/// half steps, the kinetic energy and the work of the loads obey the discrete identity
/// K^(n+1/2) - K^(-1/2) = sum_k F^k . (x^(k+1) - x^(k-1)) / 2 exactly; the elastic energy
/// of the contacts balances their work to O(Δt²), which is what [`Energy::residual`] shows.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Energy {
    /// Translational kinetic energy at the half step.
    pub kinetic: f64,
    /// Rotational kinetic energy at the half step.
    pub rotational: f64,
    /// Elastic energy in the bonds and contacts.
    pub elastic: f64,
    /// Dissipated by sliding contacts so far.
    pub friction: f64,
    /// Lost in broken bonds so far.
    pub broken_bonds: f64,
    /// Work of the loads so far.
    pub work_of_loads: f64,
    /// Energy transmitted into the BEM region across the interface so far (coupled runs).
    pub into_bem: f64,
}

/// One column of the energy account: name, value, description.
pub type EnergyField = (&'static str, fn(&Energy) -> f64, &'static str);

/// The columns of the energy account, in the order of energy.csv and results.h5's /energy.
pub const ENERGY_FIELDS: [EnergyField; 8] = [
    ("kinetic", |e| e.kinetic, "translational kinetic energy at the half step"),
    ("rotational", |e| e.rotational, "rotational kinetic energy at the half step"),
    ("elastic", |e| e.elastic, "elastic energy in the bonds and contacts"),
    ("friction", |e| e.friction, "energy dissipated by sliding contacts so far"),
    ("broken_bonds", |e| e.broken_bonds, "energy lost in broken bonds so far"),
    ("work_of_loads", |e| e.work_of_loads, "work of the loads so far"),
    ("into_bem", |e| e.into_bem, "energy transmitted into the BEM region so far"),
    ("residual", |e| e.residual(), "stored + dissipated + transmitted - work"),
];

impl Energy {
    /// The account of `sys` now, with the work of the loads and the energy into the BEM.
    pub fn of(sys: &DemSystem, work_of_loads: f64, into_bem: f64) -> Self {
        let (kinetic, rotational) = sys.kinetic_energy();
        Self {
            kinetic,
            rotational,
            elastic: sys.elastic_energy(),
            friction: sys.friction_dissipation(),
            broken_bonds: sys.broken_bond_loss(),
            work_of_loads,
            into_bem,
        }
    }

    /// What the account does not explain: stored + dissipated + transmitted - work.
    pub fn residual(&self) -> f64 {
        self.kinetic + self.rotational + self.elastic + self.friction + self.broken_bonds + self.into_bem
            - self.work_of_loads
    }
}

/// A contact in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLine {
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// An intact bond (else a frictional contact).
    pub bonded: bool,
    /// Normal force, N (tension positive).
    pub f_n: f64,
    /// Shear force, N.
    pub f_s: f64,
}

/// The Love-Weber stress of every particle p, σ_p = (1 / V_p) Σ_c a_c ⊗ f_c over its contacts
/// c, with a_c the arm from the centre to the contact point, f_c the contact's force on p and
/// V_p = α_p π r_p² t (the particle's share of the domain times the thickness t), as
/// `[σxx, σxy, σyx, σyy]` in Pa, tension positive. Loads applied to boundary particles are not
/// contacts and do not count.
pub fn love_weber_stress(sys: &DemSystem, thickness: f64) -> Vec<[f64; 4]> {
    let p = sys.particles();
    let c = sys.contacts();
    let mut sigma = vec![[0.0; 4]; p.len()];
    let mut add = |q: usize, arm: V2, f: V2| {
        let s = &mut sigma[q];
        s[0] += arm.x * f.x;
        s[1] += arm.x * f.y;
        s[2] += arm.y * f.x;
        s[3] += arm.y * f.y;
    };
    for ((props, state), out) in c.props.iter().zip(&c.state).zip(&c.out) {
        if !state.alive {
            continue;
        }
        let (i, j) = (props.i as usize, props.j as usize);
        let branch = p.x[j] - p.x[i];
        let d = branch.norm();
        let (ri, rj) = (p.radius[i], p.radius[j]);
        let n = branch / d;
        add(i, n * (d * ri / (ri + rj)), out.force_i);
        add(j, -n * (d * rj / (ri + rj)), -out.force_i);
    }
    for (q, s) in sigma.iter_mut().enumerate() {
        let v = p.alpha[q] * std::f64::consts::PI * p.radius[q] * p.radius[q] * thickness;
        for x in s.iter_mut() {
            *x /= v;
        }
    }
    sigma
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
    /// Every bond broken over the run, in the order they broke.
    pub breaks: Vec<bemdem_dem::BondBreak>,
    /// The particle probes whose mean stress the frames record ([`Frame::probe_stress`]).
    pub stress_probes: Vec<String>,
    /// Facts for summary.json.
    pub stats: RunStats,
    /// What the caller should tell the user (e.g. a refactorised K), one line each.
    pub notices: Vec<String>,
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
    pub coupled: Option<CoupledTimings>,
    /// The operator file the run read, and how many of its steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub operator_file: Option<OperatorFileUse>,
    /// The step a resumed run continued from (its checkpoint's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed_from: Option<usize>,
    /// Where the packing came from: "generated", or "operator file" (the assembler's, kept in
    /// the file for the same geometry and packing keys).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub packing: Option<String>,
    /// The BEM's step of a coupled run, and how its sub-stepping went.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bem_step: Option<BemStepStats>,
    /// Which interface history a coupled run marched, and the memory its sums kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub history: Option<HistoryUse>,
}

/// The interface history of a coupled run (docs/fast-history.md), as its operators gave it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HistoryUse {
    /// "direct", "fast" or "decimated".
    pub kind: &'static str,
    /// The weights' type, "f64" or "f32".
    pub precision: &'static str,
    /// How the lags of at least one block are summed: "fft" or "products".
    pub summed_by: &'static str,
    /// MiB of the interface weights' spectra the FFT keeps beside the operators (0 for
    /// products; the internal points' history, made after the march, makes its own).
    pub spectra_mib: f64,
    /// Seconds the history took to make before the march (an FFT history's spectra), part
    /// of the run's BEM seconds.
    pub made_seconds: f64,
    /// Seconds of the history's sums during the march, part of the run's BEM seconds.
    pub sums_seconds: f64,
    /// Seconds of the internal points' convolutions after the march (eq. 35; 0 without point
    /// probes), part of the run's BEM seconds.
    pub internal_seconds: f64,
    /// The history's time, `made_seconds + sums_seconds + internal_seconds`. The rest of the
    /// run's BEM seconds is the solves of eq. (49), the loads' terms and the interface's
    /// bookkeeping, which do not depend on the history's kind.
    pub seconds: f64,
}

/// The seconds a run's history took, by part ([`HistoryUse`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HistoryTimes {
    /// Its making, before the march (a sub-stepped march's: the whole BEM stepper's).
    pub made: f64,
    /// Its sums, during the march.
    pub sums: f64,
    /// The internal points' convolutions, after the march.
    pub internal: f64,
}

impl HistoryUse {
    /// The history of the interface sequence `s` with `tail`, whose sums keep `spectra_bytes`
    /// and which took `times`.
    pub fn of(
        s: StackRef<'_>,
        tail: Option<&TailView<'_>>,
        spectra_bytes: usize,
        times: HistoryTimes,
    ) -> Self {
        let kind = match tail {
            None => "direct",
            Some(t) if t.decimation.is_some() => "decimated",
            Some(_) => "fast",
        };
        Self {
            kind,
            precision: if s.is_single() { "f32" } else { "f64" },
            summed_by: if tail.is_some_and(|t| t.fft) { "fft" } else { "products" },
            spectra_mib: spectra_bytes as f64 / 1048576.0,
            made_seconds: times.made,
            sums_seconds: times.sums,
            internal_seconds: times.internal,
            seconds: times.made + times.sums + times.internal,
        }
    }
}

/// The BEM step of a coupled run (`bem.dt`) and, when the DEM sub-steps, the corrections.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct BemStepStats {
    /// k = Δt_B / Δt_D.
    pub substeps: usize,
    /// Δt_B, s.
    pub dt: f64,
    /// β = c_p Δt_B / smallest element length.
    pub beta: f64,
    /// Whether `bem.dt = "auto"` chose k.
    pub auto: bool,
    /// CQ scheme.
    pub cq: String,
    /// Passes of k sub-steps run (a BEM step takes one, plus one per correction).
    pub passes: usize,
    /// BEM steps whose forces still disagreed with the positions after the last correction.
    pub unconverged_steps: usize,
    /// Largest disagreement accepted, relative to the largest force.
    pub largest_gap: f64,
    /// Seconds to compute the DEM's sensitivity.
    pub sensitivity_seconds: f64,
}

/// Which operator file a run used, and how much of it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OperatorFileUse {
    /// The file.
    pub path: std::path::PathBuf,
    /// Its fingerprint (the store id).
    pub fingerprint: String,
    /// Steps of the file the run used (the case's N).
    pub steps_used: usize,
    /// Steps the file holds.
    pub steps_in_file: usize,
}

impl OperatorFileUse {
    /// The use of `file` as its views are limited now.
    pub fn of(file: &bem_assembler::store::operator_file::OperatorFile) -> Self {
        Self {
            path: file.path.clone(),
            fingerprint: file.meta.fingerprint.clone(),
            steps_used: file.steps_used,
            steps_in_file: file.meta.steps,
        }
    }
}

impl RunStats {
    /// The figures of a particle run that stepped `sys` `steps` times; `dem_seconds` of the
    /// `step_seconds` went to the DEM.
    pub fn of(
        sys: &DemSystem,
        steps: usize,
        dt_critical: f64,
        setup_seconds: f64,
        step_seconds: f64,
        dem_seconds: f64,
        coupled: Option<CoupledTimings>,
    ) -> Self {
        let n = sys.particles().len();
        let bonds = sys.initial_bond_count();
        let intact = sys.intact_bond_count();
        Self {
            particles: n,
            bonds,
            broken_bonds: bonds - intact,
            steps,
            dt: sys.dt(),
            dt_critical,
            dt_ratio: sys.dt() / dt_critical,
            setup_seconds,
            step_seconds,
            particle_steps_per_second: (n * steps) as f64 / dem_seconds.max(1e-12),
            coupled,
            operator_file: None,
            resumed_from: None,
            packing: None,
            bem_step: None,
            history: None,
        }
    }

    /// The figures of a BEM-only run of `steps` steps of `dt`.
    pub fn bem_only(steps: usize, dt: f64, setup_seconds: f64, step_seconds: f64) -> Self {
        Self {
            particles: 0,
            bonds: 0,
            broken_bonds: 0,
            steps,
            dt,
            dt_critical: f64::INFINITY,
            dt_ratio: 0.0,
            setup_seconds,
            step_seconds,
            particle_steps_per_second: 0.0,
            coupled: None,
            operator_file: None,
            resumed_from: None,
            packing: None,
            bem_step: None,
            history: None,
        }
    }
}

/// Timings of a coupled run, s.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct CoupledTimings {
    /// Reading or assembling the operators (and refactorising K when needed).
    pub operators: f64,
    /// DEM steps (contacts, leapfrog) of all particles.
    pub dem: f64,
    /// The BEM: its history (made, with an FFT history's spectra, then summed each step), the
    /// eq. (49) solves and the internal points.
    pub bem: f64,
}
