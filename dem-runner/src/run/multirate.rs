//! Coupled runs whose BEM steps k DEM steps at a time, Δt_B = k Δt_D, with any CQ scheme
//! (issue 13; docs/multirate.md). The paper's step (k = 1, BDF)
//! stays in [`super::coupled`]; everything else is marched here:
//!
//! - the BEM works at its levels: the stage values U_N (st blocks of the interface DOFs, at
//!   t_N + c_j Δt_B; BDF has one stage, c = 1) give the stage forces F_N = W_0 U_N + H_N,
//!   H_N = sum_{j<N} W_(N-j) U_j its history;
//! - the DEM sub-steps in between: the interface particles follow the paper's update
//!   m (u_(i+1) - 2 u_i + u_(i-1)) / Δt_D^2 = f_D^(i) - f_B(t_(i+1)), with f_B piecewise
//!   linear in time through F^N at t_N (the end of the last step) and the stage forces at the
//!   stage times; the stage values U are the DEM's positions at the stage times (linear
//!   between sub-steps when a stage time is not on one);
//! - monolithic at BEM levels: the k sub-steps are run with predicted stage forces, giving
//!   U_p; the DEM's sensitivity C = dU/dF (computed once, from rest) turns the BEM relation
//!   into (I - C W_0) U = U_p + C (H - F_pred); the sub-steps are run again from the saved
//!   state with F = W_0 U + H and accepted when F agrees with the positions they produced
//!   (for a bonded, linear DEM after one correction; nonlinear contacts may take more).

use super::checkpoint::{MarchState, Snapshot, read_checkpoint, write_checkpoint};
use super::checks::{FrameSchedule, FrameTaker, LoadWork, check_finite, checkpoint, checkpoint_due_after};
use super::coupled::bem_work;
use super::types::{BemStepStats, RunOptions};
use crate::{Error, Result};
use bem_assembler::coupled_march::LoadForcing;
use bem_assembler::history::{History, Levels, StackRef, Term};
use bem_assembler::history_tail::TailView;
use bem_assembler::linalg::DenseLu;
use bem_assembler::mortar::InterfaceTransfer;
use bemdem_dem::{DemSystem, V2};
use bemdem_model::case::InterfaceForce;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use std::time::Instant;

/// Corrections allowed per BEM step before the run goes on with the last one (and says so).
pub(crate) const MAX_CORRECTIONS: usize = 6;
/// Relative agreement of the stage forces with the positions they produced that ends the
/// corrections (the finite-difference sensitivity holds about 10 digits; rounding in the sums leaves less).
const FORCE_TOL: f64 = 1e-6;

/// How the sub-steps see the BEM: the interpolation of the stage forces onto the sub-steps
/// and of the sub-step positions onto the stage times.
#[derive(Debug, Clone)]
pub(crate) struct Substeps {
    /// k.
    pub(crate) k: usize,
    /// Stage times c_j in (0, 1], the last 1.
    pub(crate) nodes: Vec<f64>,
    /// Which force the update of a sub-step sees (`bem.interface_force`).
    pub(crate) force: InterfaceForce,
}

/// The weights of one sub-step's force on the previous step's f(t_N - Δt_D) (`lag`), on F^N
/// (`end`) and on the stage forces F_j (`stages`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SubForce {
    pub(crate) lag: f64,
    pub(crate) end: f64,
    pub(crate) stages: Vec<f64>,
}

impl Substeps {
    /// Stages.
    pub(crate) fn stages(&self) -> usize {
        self.nodes.len()
    }

    /// f(t_N + th Δt_B) = a F^N + sum_j b_j F_j for th in [0, 1]: (a, b) of the
    /// piecewise-linear interpolant through (0, F^N) and (c_j, F_j).
    fn weights_at(&self, th: f64) -> (f64, Vec<f64>) {
        let st = self.stages();
        let mut b = vec![0.0; st];
        let j = self.nodes.iter().position(|&c| th <= c + 1e-12).unwrap_or(st - 1);
        let (lo, hi) = (if j == 0 { 0.0 } else { self.nodes[j - 1] }, self.nodes[j]);
        let w = ((th - lo) / (hi - lo)).clamp(0.0, 1.0);
        b[j] = w;
        let a = if j == 0 { 1.0 - w } else { 0.0 };
        if j > 0 {
            b[j - 1] = 1.0 - w;
        }
        (a, b)
    }

    /// Weights of the force of sub-step i = 1..=k (the update from level i - 1 to i):
    /// "end" f(t_i), the paper's f_B^(n+1); "average" (f(t_i) + f(t_(i-2))) / 2, t_j =
    /// t_N + j Δt_D, where f(t_(-1)) is the previous step's value there (`lag`).
    pub(crate) fn force_weights(&self) -> Vec<SubForce> {
        let at = |i: usize| self.weights_at(i as f64 / self.k as f64);
        (1..=self.k)
            .map(|i| {
                let (a, b) = at(i);
                match self.force {
                    InterfaceForce::End => SubForce { lag: 0.0, end: a, stages: b },
                    InterfaceForce::Average => {
                        let (lag, (a0, b0)) =
                            if i == 1 { (0.5, (0.0, vec![0.0; b.len()])) } else { (0.0, at(i - 2)) };
                        let stages = b.iter().zip(&b0).map(|(x, y)| 0.5 * (x + y)).collect();
                        SubForce { lag, end: 0.5 * (a + a0), stages }
                    }
                }
            })
            .collect()
    }

    /// The forces of the k sub-steps (`m` DOFs each) from f(t_N - Δt_D) `f_lag`, F^N `f_end`
    /// and the stage forces `f` (stages x m).
    fn sub_forces(&self, f_lag: &[f64], f_end: &[f64], f: &[f64]) -> Vec<Vec<f64>> {
        self.force_weights()
            .into_iter()
            .map(|SubForce { lag, end, stages }| {
                let mut v = combine(end, &stages, f_end, f);
                if lag != 0.0 {
                    v.iter_mut().zip(f_lag).for_each(|(x, l)| *x += lag * l);
                }
                v
            })
            .collect()
    }

    /// f(t_N + (k - 1) Δt_D) of a step with F^N `f_end` and stage forces `f`: the next step's
    /// `f_lag`.
    fn lag_after(&self, f_end: &[f64], f: &[f64]) -> Vec<f64> {
        let (a, b) = self.weights_at((self.k - 1) as f64 / self.k as f64);
        combine(a, &b, f_end, f)
    }

    /// The stage values (stages x m) from the sub-step positions u_0..=u_k.
    fn stage_values(&self, u: &[Vec<f64>]) -> Vec<f64> {
        let m = u[0].len();
        let mut out = Vec::with_capacity(self.stages() * m);
        for [(i0, w0), (i1, w1)] in self.stage_weights() {
            out.extend((0..m).map(|d| w0 * u[i0][d] + w1 * u[i1][d]));
        }
        out
    }

    /// Weights of the stage values on the sub-step positions u_0..=u_k: U_j = sum (i, w) w u_i.
    pub(crate) fn stage_weights(&self) -> Vec<[(usize, f64); 2]> {
        self.nodes
            .iter()
            .map(|&c| {
                let x = c * self.k as f64;
                let i = (x.floor() as usize).min(self.k - 1);
                let w = x - i as f64;
                if w.abs() < 1e-9 { [(i, 1.0), (i, 0.0)] } else { [(i, 1.0 - w), (i + 1, w)] }
            })
            .collect()
    }
}

/// a F^N + sum_j b_j F_j per DOF, for F^N `f_end` (m DOFs) and the stage forces `f` (stages x m).
fn combine(a: f64, b: &[f64], f_end: &[f64], f: &[f64]) -> Vec<f64> {
    let m = f_end.len();
    (0..m).map(|d| a * f_end[d] + b.iter().enumerate().map(|(j, w)| w * f[j * m + d]).sum::<f64>()).collect()
}

/// The interface displacements of the DEM before and at the current step, u_(i-1) and u_i.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct InterfaceMotion {
    pub(crate) prev: Vec<f64>,
    pub(crate) cur: Vec<f64>,
}

/// What sees the sub-steps of a BEM step.
pub(crate) trait Observer {
    /// After a sub-step (every particle moved), with the interface's (u_(i-1), u_i, u_(i+1)).
    fn substep(&mut self, sys: &DemSystem, u: (&[f64], &[f64], &[f64]));
    /// The sub-steps seen since the BEM step began are run again: forget them.
    fn restart(&mut self);
}

/// Sees nothing.
struct Blind;

impl Observer for Blind {
    fn substep(&mut self, _: &DemSystem, _: (&[f64], &[f64], &[f64])) {}
    fn restart(&mut self) {}
}

/// Runs k sub-steps with the interface forces `forces[i]` (the BEM's force f_B at the end of
/// sub-step i + 1, per interface DOF); `each` sees every sub-step once all its particles
/// moved. Returns u_0..=u_k.
pub(crate) fn run_substeps(
    sys: &mut DemSystem,
    iface: &[usize],
    kd: &[f64],
    motion: &mut InterfaceMotion,
    forces: &[Vec<f64>],
    each: &mut dyn Observer,
) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(forces.len() + 1);
    out.push(motion.cur.clone());
    for f_b in forces {
        sys.step();
        let mut next = vec![0.0; kd.len()];
        for (a, &p) in iface.iter().enumerate() {
            let f = sys.particles().force[p];
            for (d, f_d) in [(2 * a, f.x), (2 * a + 1, f.y)] {
                // m (u+ - 2u + u-) / Δt^2 = f_D - f_B (eq. 43 with f_B given).
                next[d] = 2.0 * motion.cur[d] - motion.prev[d] + (f_d - f_b[d]) / kd[d];
            }
        }
        for (a, &p) in iface.iter().enumerate() {
            sys.move_coupled(p, V2::new(next[2 * a], next[2 * a + 1]));
        }
        each.substep(sys, (&motion.prev, &motion.cur, &next));
        motion.prev = std::mem::replace(&mut motion.cur, next.clone());
        out.push(next);
    }
    out
}

/// The BEM side of a sub-stepped coupled march. Its unknowns are on the BEM's interface DOFs
/// (the particles' when conforming): a non-conforming interface solves its small system in the
/// BEM's space, the stage values being P U of the particles' and the particles' forces P^T F.
pub(crate) struct MultirateCoupling<'a> {
    sub: Substeps,
    /// BEM interface DOFs per stage, 2m_B.
    m: usize,
    link: InterfaceTransfer<'a>,
    w0: Mat<f64>,
    sens: Mat<f64>,
    system: DenseLu<f64>,
    history: History<'a>,
    rows: Vec<usize>,
    /// F^N and F^(N-1): the BEM's force at the last two step ends.
    f_end: Vec<f64>,
    f_before: Vec<f64>,
    /// f(t_N - Δt_D) of the last step ("average").
    f_lag: Vec<f64>,
    /// Largest |F| so far: the scale of the agreement test.
    scale: f64,
    /// What the run reports.
    pub(crate) stats: BemStepStats,
    /// Seconds in BEM steps, and of them in the DEM's sub-steps.
    pub(crate) total_seconds: f64,
    pub(crate) dem_seconds: f64,
    /// The loads on the BEM side.
    forcing: LoadForcing,
}

fn mat_vec(a: MatRef<'_, f64>, x: &[f64]) -> Vec<f64> {
    let xm = MatRef::from_column_major_slice(x, x.len(), 1);
    let mut y = Mat::<f64>::zeros(a.nrows(), 1);
    matmul(y.as_mut(), Accum::Replace, a, xm, 1.0, Par::Seq);
    (0..a.nrows()).map(|i| y[(i, 0)]).collect()
}

impl<'a> MultirateCoupling<'a> {
    /// The march of the stage sequence `s` (stage blocks W_j, st 2m_B square), with the DEM's
    /// sensitivity `sens` = d(P U)/dF (st 2m_B square, [`sensitivity`] through the same `link`).
    pub(crate) fn new(
        s: StackRef<'a>,
        tail: Option<TailView<'a>>,
        sub: Substeps,
        sens: Mat<f64>,
        stats: BemStepStats,
        link: InterfaceTransfer<'a>,
    ) -> Result<Self> {
        let n = s.rows();
        if sens.nrows() != n {
            return Err(crate::Error::case(
                "bem",
                format!("the interface sequence has {n} DOFs; the DEM's sensitivity {}", sens.nrows()),
            ));
        }
        let m = n / sub.stages();
        let w0 = MatRef::from_row_major_slice(s.lag0(), n, n).to_owned();
        let mut a = Mat::<f64>::identity(n, n);
        matmul(a.as_mut(), Accum::Add, sens.as_ref(), w0.as_ref(), -1.0, Par::Seq);
        let system = DenseLu::factor(a.as_ref())?;
        let end = if tail.is_some() { usize::MAX } else { s.len() };
        let history = History::new(vec![Term { weights: s, sign: 1.0, tail }], end);
        Ok(Self {
            sub,
            m,
            link,
            w0,
            sens,
            system,
            history,
            rows: (0..n).collect(),
            f_end: vec![0.0; m],
            f_before: vec![0.0; m],
            f_lag: vec![0.0; m],
            scale: 0.0,
            stats,
            total_seconds: 0.0,
            dem_seconds: 0.0,
            forcing: LoadForcing::default(),
        })
    }

    /// With the loads on the BEM side.
    pub(crate) fn with_loads(self, forcing: LoadForcing) -> Self {
        Self { forcing, ..self }
    }

    /// Bytes of the weights' spectra its history's FFT keeps.
    pub(crate) fn history_spectra_bytes(&self) -> usize {
        self.history.spectra_bytes()
    }

    /// Wall seconds its history's sums took so far.
    pub(crate) fn history_seconds(&self) -> f64 {
        self.history.summing_seconds()
    }

    /// One BEM step: the k sub-steps of `sys` from its current state, repeated until the
    /// stage forces agree with the positions; `each` is told to forget a pass that is run
    /// again, so what it keeps is the accepted pass.
    pub(crate) fn step(
        &mut self,
        sys: &mut DemSystem,
        iface: &[usize],
        kd: &[f64],
        motion: &mut InterfaceMotion,
        each: &mut dyn Observer,
    ) -> Result<()> {
        let t = Instant::now();
        let mut h = self.history.sum(&self.rows);
        self.forcing.add_to(self.history.levels(), &mut h);
        let (st, m) = (self.sub.stages(), self.m);
        // Predicted stage forces: F extrapolated linearly from the last two step ends.
        let mut f: Vec<f64> = (0..st * m)
            .map(|r| {
                let (j, d) = (r / m, r % m);
                self.f_end[d] + self.sub.nodes[j] * (self.f_end[d] - self.f_before[d])
            })
            .collect();
        let (saved, start) = (sys.state(), motion.clone());
        let mut passes = 0;
        let u_stage = loop {
            if passes > 0 {
                sys.restore(saved.clone())?;
                *motion = start.clone();
                each.restart();
            }
            passes += 1;
            let t_dem = Instant::now();
            let forces: Vec<Vec<f64>> = self
                .sub
                .sub_forces(&self.f_lag, &self.f_end, &f)
                .into_iter()
                .map(|v| self.link.to_particles(v))
                .collect();
            let u = run_substeps(sys, iface, kd, motion, &forces, each);
            self.dem_seconds += t_dem.elapsed().as_secs_f64();
            let u_act = self.link.to_bem(self.sub.stage_values(&u));
            // What the BEM says the stage forces are for these positions.
            let implied: Vec<f64> =
                mat_vec(self.w0.as_ref(), &u_act).iter().zip(&h).map(|(a, b)| a + b).collect();
            let gap = implied.iter().zip(&f).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            self.scale = implied.iter().fold(self.scale, |s, x| s.max(x.abs()));
            let agreed = gap <= FORCE_TOL * self.scale;
            if agreed || passes > MAX_CORRECTIONS {
                if !agreed {
                    self.stats.unconverged_steps += 1;
                }
                self.stats.largest_gap = self.stats.largest_gap.max(gap / self.scale.max(f64::MIN_POSITIVE));
                break u_act;
            }
            // (I - C W0) U = U_act + C (H - F): the positions that the corrected forces give.
            let dh: Vec<f64> = h.iter().zip(&f).map(|(a, b)| a - b).collect();
            let mut rhs = mat_vec(self.sens.as_ref(), &dh);
            for (r, x) in rhs.iter_mut().zip(&u_act) {
                *r += x;
            }
            let u_new = self.system.solve_vec(&rhs);
            f = mat_vec(self.w0.as_ref(), &u_new).iter().zip(&h).map(|(a, b)| a + b).collect();
        };
        self.stats.passes += passes;
        self.total_seconds += t.elapsed().as_secs_f64();
        if self.sub.force == InterfaceForce::Average {
            self.f_lag = self.sub.lag_after(&self.f_end, &f);
        }
        self.f_before = std::mem::replace(&mut self.f_end, f[(st - 1) * m..].to_vec());
        self.history.push(vec![u_stage]);
        Ok(())
    }

    /// The stage levels U_0..U_(N-1) so far, on the BEM's interface nodes.
    pub(crate) fn stage_levels(&self) -> &Levels {
        self.history.input(0)
    }

    /// What a checkpoint keeps: the history, and as the stepper's extra levels F^N, F^(N-1)
    /// (each followed by the largest force so far) and the interface's u_i (followed by 0: it
    /// is not x - x0 of the particles to the last bit); as its forces f(t_N - Δt_D)
    /// ("average").
    /// A checkpoint's levels are rows of one width: max(2m_B, 2m_D) + 1, zeros after the values
    /// (the forces are on the BEM's DOFs, the motion on the particles').
    pub(crate) fn saved(&self, motion: &InterfaceMotion) -> bem_assembler::coupled_march::SavedStepper {
        let width = self.m.max(motion.cur.len()) + 1;
        let level = |f: &[f64], last: f64| {
            let mut row: Vec<f64> = f.iter().copied().chain([last]).collect();
            row.resize(width, 0.0);
            row
        };
        let average = self.sub.force == InterfaceForce::Average;
        bem_assembler::coupled_march::SavedStepper {
            history: self.history.saved(),
            interface: vec![
                level(&self.f_end, self.scale),
                level(&self.f_before, self.scale),
                level(&motion.cur, 0.0),
            ],
            forces: if average { vec![self.f_lag.clone()] } else { vec![] },
        }
    }

    /// Continues from `saved`; returns the interface's u_i (`particle_dofs` of them).
    pub(crate) fn resume(
        &mut self,
        saved: bem_assembler::coupled_march::SavedStepper,
        particle_dofs: usize,
    ) -> Result<Vec<f64>> {
        let m = self.m;
        let width = m.max(particle_dofs) + 1;
        let cur = match saved.interface.as_slice() {
            [f_end, f_before, cur] if [f_end, f_before, cur].iter().all(|l| l.len() == width) => {
                (self.f_end, self.f_before) = (f_end[..m].to_vec(), f_before[..m].to_vec());
                self.scale = f_end[m];
                cur[..particle_dofs].to_vec()
            }
            _ => {
                return Err(crate::Error::case(
                    "--resume",
                    "the checkpoint's BEM march is not a sub-stepped one of this case",
                ));
            }
        };
        let average = self.sub.force == InterfaceForce::Average;
        match (average, saved.forces.as_slice()) {
            (true, [lag]) if lag.len() == m => self.f_lag = lag.clone(),
            (false, []) => {}
            _ => {
                return Err(crate::Error::case(
                    "--resume",
                    "the checkpoint's interface forces are not of this case's bem.interface_force",
                ));
            }
        }
        self.history.resume(saved.history).map_err(|problem| crate::Error::case("--resume", problem))?;
        Ok(cur)
    }
}

/// The DEM's sensitivity C = d(P U)/dF of the stage values to the stage forces over one BEM
/// step from `sys` at rest, on the BEM's interface DOFs (`bem_dofs` per stage; the particles'
/// forces are P^T F, `link`): one run of k sub-steps per stage force (a small force on one
/// DOF, the others zero), minus the unforced run. Leaves `sys` as it found it.
pub(crate) fn sensitivity(
    sys: &mut DemSystem,
    iface: &[usize],
    kd: &[f64],
    sub: &Substeps,
    (link, bem_dofs): (InterfaceTransfer<'_>, usize),
) -> Result<Mat<f64>> {
    let m = bem_dofs;
    let n = sub.stages() * m;
    let saved = sys.state();
    let rest = vec![0.0; kd.len()];
    let (rest_b, lag_b) = (vec![0.0; m], vec![0.0; m]);
    let run = |sys: &mut DemSystem, col: Option<(usize, f64)>| -> Result<Vec<f64>> {
        sys.restore(saved.clone())?;
        let mut f = vec![0.0; n];
        if let Some((c, eps)) = col {
            f[c] = eps;
        }
        let mut motion = InterfaceMotion { prev: rest.clone(), cur: rest.clone() };
        let forces: Vec<Vec<f64>> =
            sub.sub_forces(&lag_b, &rest_b, &f).into_iter().map(|v| link.to_particles(v)).collect();
        Ok(link.to_bem(sub.stage_values(&run_substeps(sys, iface, kd, &mut motion, &forces, &mut Blind))))
    };
    let base = run(sys, None)?;
    let mut c = Mat::<f64>::zeros(n, n);
    for col in 0..n {
        // A force that moves its particle by about 1e-5 of its radius over the step: small
        // enough to leave every bond intact, large enough for 10 digits against the positions.
        let a = link.main_particle((col % m) / 2);
        let eps = kd[2 * a + col % 2] * 1e-5 * sys.particles().radius[iface[a]] / (sub.k * sub.k) as f64;
        let u = run(sys, Some((col, eps)))?;
        for r in 0..n {
            c[(r, col)] = (u[r] - base[r]) / eps;
        }
    }
    sys.restore(saved)?;
    Ok(c)
}

/// What a sub-stepped run keeps of its sub-steps: the work of the loads, the energy into the
/// BEM and the frames, with where they stood when the BEM step began.
struct Tally<'a> {
    march: &'a March<'a>,
    work: LoadWork,
    into_bem: f64,
    frames: Vec<super::types::Frame>,
    begin: (super::checkpoint::LoadWorkState, f64, usize),
}

impl Tally<'_> {
    fn begin_step(&mut self) {
        self.begin = (self.work.state(), self.into_bem, self.frames.len());
    }
}

impl Observer for Tally<'_> {
    fn substep(&mut self, sys: &DemSystem, u: (&[f64], &[f64], &[f64])) {
        self.work.after_step(sys);
        self.into_bem += bem_work(sys, self.march.iface, self.march.kd, u);
        if self.march.schedule.after_step(sys.steps_taken() - 1) {
            self.frames.push(self.march.frame.take(sys, self.work.work, self.into_bem));
        }
    }

    fn restart(&mut self) {
        let (work, into_bem, frames) = self.begin.clone();
        self.work.restore(work);
        self.into_bem = into_bem;
        self.frames.truncate(frames);
    }
}

/// What the march of a sub-stepped coupled run needs from its setup.
pub(crate) struct March<'a> {
    pub(crate) opts: &'a RunOptions,
    pub(crate) iface: &'a [usize],
    /// K_D = diag(m / Δt_D^2).
    pub(crate) kd: &'a [f64],
    pub(crate) schedule: &'a FrameSchedule,
    pub(crate) frame: &'a FrameTaker,
    /// DEM steps of the run, N_B k.
    pub(crate) steps: usize,
    pub(crate) dt_ratio: f64,
    pub(crate) fingerprint: &'a str,
}

/// What a sub-stepped march recorded.
pub(crate) struct Marched {
    pub(crate) times: Vec<f64>,
    pub(crate) rows: Vec<Vec<f64>>,
    pub(crate) frames: Vec<super::types::Frame>,
    pub(crate) start: usize,
}

impl March<'_> {
    /// Marches `sys` with `bem` to the end, sampling the probe rows at the BEM levels with
    /// `sample` and the frames at the DEM steps of the schedule.
    pub(crate) fn run(
        &self,
        sys: &mut DemSystem,
        bem: &mut MultirateCoupling<'_>,
        sample: &dyn Fn(&DemSystem, &mut Vec<Vec<f64>>),
    ) -> Result<Marched> {
        let k = bem.sub.k;
        let (mut times, mut rows, mut frames) = (vec![0.0], vec![], vec![]);
        let (start, work, into_bem, mut motion) = match &self.opts.resume {
            Some(path) => {
                let ck = read_checkpoint(path, self.fingerprint)?;
                let march =
                    ck.march.ok_or_else(|| Error::case("--resume", "the checkpoint is of a DEM-only run"))?;
                if !ck.step.is_multiple_of(k) {
                    return Err(Error::case(
                        "--resume",
                        "the checkpoint is not at a BEM level of this case's bem.dt",
                    ));
                }
                sys.restore(ck.dem)?;
                let cur = bem.resume(march.stepper, self.kd.len())?;
                (times, rows, frames) = (ck.times, ck.rows, ck.frames);
                let motion = InterfaceMotion { prev: march.u_prev, cur };
                (ck.step, LoadWork::resumed(sys, ck.work)?, march.into_bem, motion)
            }
            None => {
                if self.schedule.at_start() {
                    frames.push(self.frame.take(sys, 0.0, 0.0));
                }
                sample(sys, &mut rows);
                let rest = vec![0.0; self.kd.len()];
                (0, LoadWork::new(sys), 0.0, InterfaceMotion { prev: rest.clone(), cur: rest })
            }
        };
        let begin = (work.state(), into_bem, frames.len());
        let mut tally = Tally { march: self, work, into_bem, frames, begin };
        for level in start / k..self.steps / k {
            checkpoint(self.opts, level * k, self.steps)?;
            check_finite(sys, level * k, self.dt_ratio, true)?;
            tally.begin_step();
            bem.step(sys, self.iface, self.kd, &mut motion, &mut tally)?;
            times.push(sys.time());
            sample(sys, &mut rows);
            if let Some(plan) = checkpoint_due_after(self.opts, (level + 1) * k, k, self.steps) {
                let march = Some(MarchState {
                    stepper: bem.saved(&motion),
                    u_prev: motion.prev.clone(),
                    into_bem: tally.into_bem,
                });
                let ck = Snapshot {
                    case_fingerprint: self.fingerprint,
                    dem: sys,
                    times: &times,
                    rows: &rows,
                    frames: &tally.frames,
                    work: tally.work.state(),
                    march,
                };
                write_checkpoint(&plan.path, &ck)?;
            }
        }
        Ok(Marched { times, rows, frames: tally.frames, start })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn end(k: usize, nodes: Vec<f64>) -> Substeps {
        Substeps { k, nodes, force: InterfaceForce::End }
    }

    #[test]
    fn with_k_1_and_bdf_the_sub_step_is_the_papers_step() {
        let s = end(1, vec![1.0]);
        assert_eq!(s.force_weights(), vec![SubForce { lag: 0.0, end: 0.0, stages: vec![1.0] }]);
        assert_eq!(s.stage_weights(), vec![[(0, 0.0), (1, 1.0)]]);
        // "average": (F^(N+1) + F^(N-1)) / 2, F^(N-1) being the last step's lag at k = 1.
        let a = Substeps { force: InterfaceForce::Average, ..s };
        assert_eq!(a.force_weights(), vec![SubForce { lag: 0.5, end: 0.0, stages: vec![0.5] }]);
        assert_eq!(a.lag_after(&[3.0], &[7.0]), vec![3.0]);
    }

    #[test]
    fn radau2_stage_times_fall_on_sub_steps_when_k_is_a_multiple_of_3() {
        let s = end(3, vec![1.0 / 3.0, 1.0]);
        let f: Vec<(f64, Vec<f64>)> = s.force_weights().into_iter().map(|w| (w.end, w.stages)).collect();
        assert_eq!(f[0], (0.0, vec![1.0, 0.0]));
        assert!((f[1].1[0] - 0.5).abs() < 1e-15 && (f[1].1[1] - 0.5).abs() < 1e-15 && f[1].0 == 0.0);
        assert_eq!(f[2], (0.0, vec![0.0, 1.0]));
        let u = s.stage_weights();
        assert_eq!((u[0][0].0, u[0][0].1, u[0][1].1), (1, 1.0, 0.0));
        assert_eq!((u[1][1].0, u[1][1].1), (3, 1.0));
    }

    #[test]
    fn both_interpolations_reproduce_linear_functions_of_time() {
        let r6 = 6f64.sqrt();
        for nodes in [vec![1.0], vec![1.0 / 3.0, 1.0], vec![(4.0 - r6) / 10.0, (4.0 + r6) / 10.0, 1.0]] {
            for (k, force) in [1, 2, 3, 5, 8]
                .into_iter()
                .flat_map(|k| [(k, InterfaceForce::End), (k, InterfaceForce::Average)])
            {
                let s = Substeps { k, nodes: nodes.clone(), force };
                let (a0, b0) = (0.7, -1.9);
                let lin = |th: f64| a0 + b0 * th;
                for (i, w) in s.force_weights().into_iter().enumerate() {
                    let v = w.lag * lin(-1.0 / k as f64)
                        + w.end * lin(0.0)
                        + w.stages.iter().zip(&nodes).map(|(w, &c)| w * lin(c)).sum::<f64>();
                    // "end" sees the force at the new level i + 1, "average" at the level i it updates.
                    let level = if force == InterfaceForce::End { i + 1 } else { i };
                    let th = level as f64 / k as f64;
                    assert!(
                        (v - lin(th)).abs() < 1e-13,
                        "force, k = {k}, {force:?}, nodes {nodes:?}, sub-step {i}"
                    );
                }
                let f: Vec<f64> = nodes.iter().map(|&c| lin(c)).collect();
                let lag = s.lag_after(&[lin(0.0)], &f)[0];
                assert!(
                    (lag - lin((k - 1) as f64 / k as f64)).abs() < 1e-13,
                    "lag, k = {k}, nodes {nodes:?}"
                );
                for (j, [(i0, w0), (i1, w1)]) in s.stage_weights().into_iter().enumerate() {
                    let v = w0 * lin(i0 as f64 / k as f64) + w1 * lin(i1 as f64 / k as f64);
                    assert!((v - lin(nodes[j])).abs() < 1e-13, "stage, k = {k}, nodes {nodes:?}, stage {j}");
                }
            }
        }
    }
}
