//! The BEM half of one coupled step (paper §3.3, DESIGN §5): given the DEM's
//! h_D^(n+1) = f_D^(n) + K_D (2 u^(n) - u^(n-1)) on the interface DOFs (eq. 44), solve
//! K u^(n+1) = h_B^(n+1) + h_D^(n+1) (eq. 49) and advance the BEM history.
//!
//! The BEM force in the DEM's update is `bem.interface_force` ([`ForceRule`]): the paper's
//! f_B^(n+1) (K = S^(0) + K_D, eq. 49), or by default (f_B^(n+1) + f_B^(n-1)) / 2
//! (K = S^(0) / 2 + K_D; docs/multirate.md).
//!
//! Two steppers that are the same method in exact arithmetic:
//! - [`FastCoupling`]: h_B^(n+1) = -sum_{k<=n} S^(n+1-k) u^(k) with the interface-condensed
//!   sequence S^(k) and K = S^(0) + K_D;
//! - [`PaperCoupling`]: the stored G^(k), H^(k) of the whole boundary (eqs. 34, 36-39), the
//!   free boundary DOFs eliminated from K_B = N G0^-1 H0 by a Schur complement each step,
//!   tractions and boundary displacements kept as history.
//!
//! Both sum their history with [`History`] (blocked, in a fixed order: results do not
//! depend on the thread count).

use crate::coupled_problem::InterfaceSolver;
use crate::coupled_problem::dem_inertia_diagonal;
use crate::history::{History, Levels, SavedHistory, StackRef, StackView, Term};
use crate::history_tail::TailView;
use crate::linalg::DenseLu;
use crate::mortar::{InterfaceTransfer, MortarProjection};
use crate::operators::Condensation;
use crate::{Error, Result};
use bemdem_model::case::InterfaceForce;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// One coupled BEM step at a time.
pub trait InterfaceStepper {
    /// Solves eq. (49) for the next level u_I^(n+1) given h_D^(n+1), records it, returns it.
    fn step(&mut self, h_d: &[f64]) -> Vec<f64>;
    /// The interface particles' displacements u_I^(0..=n) so far.
    fn interface_levels(&self) -> &Levels;
    /// The BEM interface nodes' displacements so far: [`Self::interface_levels`] when the
    /// interface is conforming, P u_I when not (what the internal points' P^(k) act on).
    fn bem_levels(&self) -> &Levels {
        self.interface_levels()
    }
    /// What a checkpoint keeps of the stepper.
    fn saved(&self) -> SavedStepper;
    /// Continues from `saved` (of a stepper of the same operators), bit for bit.
    fn resume(&mut self, saved: SavedStepper) -> Result<()>;
    /// Bytes of the weights' spectra its history's FFT keeps beside the weights (none without a
    /// tail, or with `bem.history_sum = "products"`).
    fn history_spectra_bytes(&self) -> usize {
        0
    }
    /// Wall seconds its history's sums took so far ([`History::summing_seconds`]).
    fn history_seconds(&self) -> f64;
}

/// An [`InterfaceStepper`] as a checkpoint keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct SavedStepper {
    /// The BEM history.
    pub history: SavedHistory,
    /// The interface levels u_I^(0..=n) (the paper path keeps them beside its history).
    pub interface: Levels,
    /// The [`ForceRule`]'s last forces f_B^(n), f_B^(n-1) (none for "end").
    pub forces: Levels,
}

/// The BEM force that the DEM's update of level n sees, m (u^(n+1) - 2 u^(n) + u^(n-1)) /
/// Δt^2 = f_D^(n) - f_B, for f_B^(n+1) = K_c u^(n+1) + r (K_c = S^(0), r the history):
/// "end" f_B = f_B^(n+1) (eq. 43), so K = K_c + K_D and the right-hand side h_D - r;
/// "average" f_B = (f_B^(n+1) + f_B^(n-1)) / 2, so K = K_c / 2 + K_D and
/// h_D - r / 2 - f_B^(n-1) / 2. The rule keeps f_B^(n) and f_B^(n-1) for it.
#[derive(Debug, Clone)]
pub struct ForceRule {
    force: InterfaceForce,
    /// f_B^(n), f_B^(n-1) ("average" only).
    last: Vec<f64>,
    before: Vec<f64>,
}

impl ForceRule {
    /// At rest, for `dofs` interface DOFs.
    pub fn new(force: InterfaceForce, dofs: usize) -> Self {
        let zeros = || if force == InterfaceForce::End { vec![] } else { vec![0.0; dofs] };
        Self { force, last: zeros(), before: zeros() }
    }

    /// The right-hand side of K u^(n+1) = h_D - w r - (1 - w) f_B^(n-1).
    pub fn rhs(&self, h_d: &[f64], r: &[f64]) -> Vec<f64> {
        match self.force {
            InterfaceForce::End => h_d.iter().zip(r).map(|(d, b)| d - b).collect(),
            InterfaceForce::Average => {
                h_d.iter().zip(r).zip(&self.before).map(|((d, b), f)| d - 0.5 * b - 0.5 * f).collect()
            }
        }
    }

    /// Whether [`Self::record`] wants f_B^(n+1).
    pub fn wants_forces(&self) -> bool {
        self.force != InterfaceForce::End
    }

    /// Records f_B^(n+1) (only when [`Self::wants_forces`]).
    pub fn record(&mut self, next: Vec<f64>) {
        self.before = std::mem::replace(&mut self.last, next);
    }

    /// What a checkpoint keeps: f_B^(n), f_B^(n-1).
    pub fn saved(&self) -> Levels {
        if self.wants_forces() { vec![self.last.clone(), self.before.clone()] } else { vec![] }
    }

    /// Continues from [`Self::saved`].
    pub fn resume(&mut self, saved: Levels) -> Result<()> {
        match (self.wants_forces(), <[Vec<f64>; 2]>::try_from(saved)) {
            (false, Err(rest)) if rest.is_empty() => Ok(()),
            (true, Ok([last, before]))
                if last.len() == self.last.len() && before.len() == self.last.len() =>
            {
                (self.last, self.before) = (last, before);
                Ok(())
            }
            _ => Err(Error::Case {
                key: "(checkpoint)".into(),
                problem: "its interface forces are not of this case's bem.interface_force".into(),
            }),
        }
    }
}

/// K_c x for a row-major square `k` (2m square): f_B^(n+1) = K_c u^(n+1) + r.
fn force_of(k: MatRef<'_, f64>, u: &[f64], r: &[f64]) -> Vec<f64> {
    (0..k.nrows()).map(|i| r[i] + (0..k.ncols()).map(|j| k[(i, j)] * u[j]).sum::<f64>()).collect()
}

fn resumed(history: &mut History<'_>, saved: SavedHistory) -> Result<()> {
    history.resume(saved).map_err(|problem| Error::Case { key: "(checkpoint)".into(), problem })
}

/// What the loads on the BEM side of a coupled case add to the interface's history sums:
/// q^(n) = sum_{j<=n} L^(n-j) p^(j) ([`crate::operators::LoadResponse`], p^(j) the loads at
/// history level j, [`crate::boundary_load::load_levels`]), known before the march. A stepper
/// whose history holds `levels` inputs adds q at `levels + offset`: 0 when its level 0 is t = 0
/// (the paper's step, Runge-Kutta stages), 1 when its level 0 is already t_1 (a sub-stepped
/// multistep march, whose levels are the step ends).
#[derive(Debug, Clone, Default)]
pub struct LoadForcing {
    levels: Levels,
    offset: usize,
}

impl LoadForcing {
    /// q^(n) for the response `l` (rows: the interface DOFs, per stage) and the loads `p`.
    pub fn new(l: StackView<'_>, p: &[Vec<f64>], offset: usize) -> Self {
        Self { levels: crate::history::full_convolution(l, None, p), offset }
    }

    /// Adds q at the level after `levels` history inputs to the history sum `h` (nothing
    /// without loads, or past the last level).
    pub fn add_to(&self, levels: usize, h: &mut [f64]) {
        if let Some(q) = self.levels.get(levels + self.offset) {
            h.iter_mut().zip(q).for_each(|(a, b)| *a += b);
        }
    }
}

/// The fast path: interface-sized S^(k). On a non-conforming interface the history is summed
/// on the BEM nodes (S^(k) P u^(k)) and its force reaches the particles through P^T.
pub struct FastCoupling<'a> {
    solver: InterfaceSolver,
    /// S^(0), for f_B^(n+1) under "average".
    s0: MatRef<'a, f64>,
    rule: ForceRule,
    /// sum_{k<=n} S^(n+1-k) u_B^(k), with the BEM levels u_B^(k) as its input.
    history: History<'a>,
    /// 0..rows of S, the rows every history sum covers.
    rows: Vec<usize>,
    link: InterfaceTransfer<'a>,
    /// The particles' levels u^(k) of a non-conforming interface.
    levels: Levels,
    /// The loads on the BEM side.
    forcing: LoadForcing,
}

impl<'a> FastCoupling<'a> {
    /// Starts at rest (u^(0) = 0) with the condensed sequence `s`, the projection of a
    /// non-conforming interface, and the solver of K
    /// ([`crate::coupled_problem::CoupledProblem::solver`] for the same `force`).
    pub fn new(
        s: StackRef<'a>,
        tail: Option<TailView<'a>>,
        solver: InterfaceSolver,
        force: InterfaceForce,
        mortar: Option<&'a MortarProjection>,
    ) -> Result<Self> {
        let particle_dofs = mortar.map_or(s.rows(), |m| 2 * m.particles);
        let fits = match (&solver, mortar) {
            (InterfaceSolver::Dense(k), None) => k.dim() == s.rows(),
            (InterfaceSolver::Projected(p), Some(m)) => {
                p.factors().dim() == s.rows() && 2 * m.bem_nodes == s.rows()
            }
            _ => false,
        };
        if s.rows() != s.cols() || !fits {
            return Err(Error::Shape {
                what: "condensed interface sequence",
                expected: format!(
                    "square matrices of the BEM's interface DOFs and a solver of that interface, got {}x{}",
                    s.rows(),
                    s.cols()
                ),
            });
        }
        // A tail serves any number of levels; direct weights end at the stack's.
        let end = if tail.is_some() { usize::MAX } else { s.len() };
        let mut history = History::new(vec![Term { weights: s, sign: 1.0, tail }], end);
        history.push(vec![vec![0.0; s.rows()]]);
        let s0 = MatRef::from_row_major_slice(s.lag0(), s.rows(), s.cols());
        let levels = if mortar.is_some() { vec![vec![0.0; particle_dofs]] } else { vec![] };
        Ok(Self {
            solver,
            s0,
            rule: ForceRule::new(force, particle_dofs),
            history,
            rows: (0..s.rows()).collect(),
            link: InterfaceTransfer(mortar),
            levels,
            forcing: LoadForcing::default(),
        })
    }

    /// With the loads on the BEM side.
    pub fn with_loads(self, forcing: LoadForcing) -> Self {
        Self { forcing, ..self }
    }
}

impl InterfaceStepper for FastCoupling<'_> {
    fn step(&mut self, h_d: &[f64]) -> Vec<f64> {
        let mut hist_b = self.history.sum(&self.rows);
        self.forcing.add_to(self.history.levels(), &mut hist_b);
        let hist_d = self.link.0.map(|m| m.to_particles(&hist_b));
        let hist = hist_d.as_deref().unwrap_or(&hist_b);
        let next = self.solver.solve(self.link.0, &self.rule.rhs(h_d, hist));
        let next_b = self.link.to_bem(next.clone());
        if self.rule.wants_forces() {
            self.rule.record(self.link.to_particles(force_of(self.s0, &next_b, &hist_b)));
        }
        self.history.push(vec![next_b]);
        if self.link.0.is_some() {
            self.levels.push(next.clone());
        }
        next
    }

    fn interface_levels(&self) -> &Levels {
        if self.link.0.is_some() { &self.levels } else { self.history.input(0) }
    }

    fn bem_levels(&self) -> &Levels {
        self.history.input(0)
    }

    fn saved(&self) -> SavedStepper {
        SavedStepper {
            history: self.history.saved(),
            interface: self.levels.clone(),
            forces: self.rule.saved(),
        }
    }

    fn history_spectra_bytes(&self) -> usize {
        self.history.spectra_bytes()
    }

    fn history_seconds(&self) -> f64 {
        self.history.summing_seconds()
    }

    fn resume(&mut self, saved: SavedStepper) -> Result<()> {
        let levels_fit = match self.link.0 {
            Some(_) => saved.interface.len() == saved.history.inputs.first().map_or(0, Vec::len),
            None => saved.interface.is_empty(),
        };
        if !levels_fit {
            return Err(Error::Case {
                key: "(checkpoint)".into(),
                problem: "its interface levels are not of this case's interface (conforming or not)".into(),
            });
        }
        self.rule.resume(saved.forces)?;
        resumed(&mut self.history, saved.history)?;
        self.levels = saved.interface;
        Ok(())
    }
}

/// The paper's path: the whole boundary's G^(k), H^(k), N.
pub struct PaperCoupling<'a> {
    n_mat: Mat<f64>,
    g0: DenseLu<f64>,
    /// G0^-1 H0.
    a: Mat<f64>,
    /// K_B = N G0^-1 H0 (eq. 38).
    kb: Mat<f64>,
    idof: Vec<usize>,
    fdof: Vec<usize>,
    kff: Option<DenseLu<f64>>,
    /// w K_c + K_D, K_c = K_II - K_IF K_FF^-1 K_FI ([`ForceRule`]).
    k: DenseLu<f64>,
    /// K_c, for f_B^(n+1) under "average".
    kc: Mat<f64>,
    rule: ForceRule,
    /// sum_{k<n} (H^(n-k) u^(k) - G^(n-k) t^(k)): inputs u (term 0) and t (term 1).
    history: History<'a>,
    ui: Levels,
    /// 0..rows of G and H.
    rows: Vec<usize>,
}

fn dofs(nodes: &[usize]) -> Vec<usize> {
    nodes.iter().flat_map(|&k| [2 * k, 2 * k + 1]).collect()
}

impl<'a> PaperCoupling<'a> {
    /// Starts at rest. `n_mat` is N (2n x 2nt, row-major); `masses` one per interface node.
    pub fn new(
        g: StackView<'a>,
        h: StackView<'a>,
        n_mat: &[f64],
        cond: &Condensation,
        masses: &[f64],
        dt: f64,
        force: InterfaceForce,
    ) -> Result<Self> {
        let (mt, m) = (g.rows, h.cols);
        if g.cols != mt || h.rows != mt || n_mat.len() != m * mt || masses.len() != cond.interface.len() {
            return Err(Error::Shape {
                what: "G, H, N of the paper path",
                expected: format!("G {mt}x{mt}, H {mt}x{m}, N {m}x{mt}, one mass per interface node"),
            });
        }
        let g0 = DenseLu::factor(MatRef::from_row_major_slice(g.matrix(0), mt, mt))?;
        let n_ref = MatRef::from_row_major_slice(n_mat, m, mt);
        let a = g0.solve(MatRef::from_row_major_slice(h.matrix(0), mt, m));
        let mut kb = Mat::<f64>::zeros(m, m);
        matmul(kb.as_mut(), Accum::Replace, n_ref, a.as_ref(), 1.0, Par::Seq);
        let idof = dofs(&cond.interface);
        let mut held = vec![false; m / 2];
        for &k in cond.interface.iter().chain(&cond.fixed) {
            held[k] = true;
        }
        let fdof = dofs(&(0..m / 2).filter(|&k| !held[k]).collect::<Vec<_>>());
        let pick = |rows: &[usize], cols: &[usize]| {
            Mat::<f64>::from_fn(rows.len(), cols.len(), |i, j| kb[(rows[i], cols[j])])
        };
        let mut kc = pick(&idof, &idof);
        let kff = if fdof.is_empty() {
            None
        } else {
            let lu = DenseLu::factor(pick(&fdof, &fdof).as_ref())?;
            let x = lu.solve(pick(&fdof, &idof).as_ref());
            kc = &kc - pick(&idof, &fdof) * &x;
            Some(lu)
        };
        let mut k = kc.clone();
        k *= faer::Scale(force.weight_of_next()); // exact for "end" (w = 1)
        for (i, kd) in dem_inertia_diagonal(masses, dt).into_iter().enumerate() {
            k[(i, i)] += kd;
        }
        let k = DenseLu::factor(k.as_ref())?;
        let rule = ForceRule::new(force, idof.len());
        let n_mat = n_ref.to_owned();
        let mut history = History::new(vec![Term::direct(h, 1.0), Term::direct(g, -1.0)], g.len());
        history.push(vec![vec![0.0; m], vec![0.0; mt]]);
        Ok(Self {
            n_mat,
            g0,
            a,
            kb,
            idof: idof.clone(),
            fdof,
            kff,
            k,
            kc,
            rule,
            history,
            ui: vec![vec![0.0; idof.len()]],
            rows: (0..mt).collect(),
        })
    }
}

impl InterfaceStepper for PaperCoupling<'_> {
    fn step(&mut self, h_d: &[f64]) -> Vec<f64> {
        let (mt, m) = (self.rows.len(), self.n_mat.nrows());
        // b = G0^-1 hist; r = N b, so that the boundary forces are f = N t = K_B u + r
        // (eqs. 37-39).
        let hist = self.history.sum(&self.rows);
        let mut b = Mat::<f64>::from_fn(mt, 1, |r, _| hist[r]);
        self.g0.solve_in_place(b.as_mut());
        let r = &self.n_mat * &b;
        // Free DOFs carry no force: u_F = -K_FF^-1 (K_FI u_I + r_F); the interface sees
        // r_c = r_I - K_IF K_FF^-1 r_F.
        let (idof, fdof) = (&self.idof, &self.fdof);
        let r_f: Vec<f64> = fdof.iter().map(|&f| r[(f, 0)]).collect();
        let y_f = match &self.kff {
            Some(lu) => lu.solve_vec(&r_f),
            None => vec![],
        };
        let rc: Vec<f64> = idof
            .iter()
            .map(|&i| r[(i, 0)] - fdof.iter().zip(&y_f).map(|(&f, y)| self.kb[(i, f)] * y).sum::<f64>())
            .collect();
        let ui = self.k.solve_vec(&self.rule.rhs(h_d, &rc));
        if self.rule.wants_forces() {
            self.rule.record(force_of(self.kc.as_ref(), &ui, &rc));
        }
        let mut un = vec![0.0; m];
        for (&i, &v) in idof.iter().zip(&ui) {
            un[i] = v;
        }
        if let Some(lu) = &self.kff {
            let z: Vec<f64> = fdof
                .iter()
                .enumerate()
                .map(|(a, &f)| idof.iter().zip(&ui).map(|(&i, v)| self.kb[(f, i)] * v).sum::<f64>() + r_f[a])
                .collect();
            for (&f, v) in fdof.iter().zip(lu.solve_vec(&z)) {
                un[f] = -v;
            }
        }
        let uvec = Mat::<f64>::from_fn(m, 1, |i, _| un[i]);
        let tn = &self.a * &uvec + &b;
        self.history.push(vec![un, (0..mt).map(|i| tn[(i, 0)]).collect()]);
        self.ui.push(ui.clone());
        ui
    }

    fn interface_levels(&self) -> &Levels {
        &self.ui
    }

    fn history_seconds(&self) -> f64 {
        self.history.summing_seconds()
    }

    fn saved(&self) -> SavedStepper {
        SavedStepper { history: self.history.saved(), interface: self.ui.clone(), forces: self.rule.saved() }
    }

    fn resume(&mut self, saved: SavedStepper) -> Result<()> {
        if saved.interface.len() != saved.history.inputs.first().map_or(0, Vec::len) {
            return Err(Error::Case {
                key: "(checkpoint)".into(),
                problem: "interface levels and history disagree".into(),
            });
        }
        self.rule.resume(saved.forces)?;
        resumed(&mut self.history, saved.history)?;
        self.ui = saved.interface;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupled_problem::coupled_matrix;

    /// A free particle of mass m held by a BEM that is a spring, S^(0) = κ I, S^(k>0) = 0,
    /// kicked once: under "average", m (u+ - 2u + u-) / Δt^2 = -κ (u+ + u-) / 2 conserves
    /// E = m ((u+ - u) / Δt)^2 + κ (u+^2 + u^2) / 2 exactly; under "end" (-κ u+) it loses it.
    fn energies(force: InterfaceForce) -> Vec<f64> {
        let (m, kappa, dt, steps) = (2.0, 5.0e3, 1e-3, 2000);
        let mut data = vec![0.0; 4 * (steps + 1)];
        (data[0], data[3]) = (kappa, kappa);
        let s = StackView { rows: 2, cols: 2, data: &data };
        let k = coupled_matrix(s.matrix(0), &[m], dt, force).unwrap();
        let mut stepper = FastCoupling::new(s.into(), None, InterfaceSolver::Dense(k), force, None).unwrap();
        let kd = m / (dt * dt);
        let (mut prev, mut cur) = ([0.0; 2], [0.0; 2]);
        let mut out = vec![];
        for n in 0..steps {
            let kick = if n == 0 { 1.0 } else { 0.0 };
            let h_d: Vec<f64> =
                (0..2).map(|d| kick * (d + 1) as f64 + kd * (2.0 * cur[d] - prev[d])).collect();
            let next = stepper.step(&h_d);
            if n > 0 {
                let e = (0..2)
                    .map(|d| {
                        m * ((next[d] - cur[d]) / dt).powi(2)
                            + kappa * (next[d].powi(2) + cur[d].powi(2)) / 2.0
                    })
                    .sum::<f64>();
                out.push(e);
            }
            (prev, cur) = (cur, [next[0], next[1]]);
        }
        out
    }

    #[test]
    fn the_average_force_conserves_the_energy_of_a_mass_on_a_bem_spring_and_end_loses_it() {
        let avg = energies(InterfaceForce::Average);
        let drift = avg.iter().map(|e| (e - avg[0]).abs()).fold(0.0, f64::max) / avg[0];
        assert!(drift < 1e-12, "average: relative energy drift {drift:e}");
        let end = energies(InterfaceForce::End);
        // ω Δt = 0.05: "end" damps like backward Euler on the spring's force, about
        // exp(-ω^2 Δt t) = exp(-5) of the energy over 2 s.
        let lost = 1.0 - end[end.len() - 1] / end[0];
        assert!(lost > 0.5, "end: lost only {lost} of the energy");
    }
}
