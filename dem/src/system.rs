//! The DEM pipeline: one explicit step n -> n+1 (eqs. 5-11, 17-22).
//!
//! A step evaluates every contact from x^(n) and the velocities at n - 1/2 (in parallel, each
//! contact writing only its own slot), then gathers the forces per particle in a fixed order
//! (no atomics: bitwise identical results for any thread count) and advances the free
//! particles by leapfrog in the same pass. Coupled particles get their forces f_D^(n) only:
//! the interface solve advances them (DESIGN §5).

use crate::V2;
use crate::contact::{
    Break, BreakMode, ContactLaw, ContactOut, ContactProps, ContactState, Contacts, PairKinematics, break_of,
    contact_disc_disc,
};
use crate::detect::VerletList;
use crate::particles::{Kinematics, Particles};
use crate::{Error, Result};
use bemdem_model::history::History;
use rayon::prelude::{
    IndexedParallelIterator, IntoParallelRefIterator, IntoParallelRefMutIterator, ParallelIterator,
};

/// Items per rayon task: below this, splitting costs more than it saves.
const MIN_CHUNK: usize = 2048;

/// How the stiffness of a contact formed during the run is computed (bonds at t = 0 use the
/// same rule, see `setup`).
#[derive(Debug, Clone)]
pub struct StiffnessRule {
    /// Prefactor c of eq. (23).
    pub prefactor: f64,
    /// Micro Young's modulus of each particle E_p, Pa.
    pub e_micro: Vec<f64>,
    /// eta = k_s / k_n.
    pub eta: f64,
    /// Scale each pair's stiffness by max(alpha_i, alpha_j) (per-bond boundary scaling).
    pub scale_by_alpha: bool,
    /// Thickness t_h: eq. (23) gives a stiffness per unit thickness times t_h.
    pub thickness: f64,
}

impl StiffnessRule {
    /// (k_n, k_s) of the pair (i, j).
    pub fn pair(&self, p: &Particles, i: usize, j: usize) -> (f64, f64) {
        use crate::contact::pair_stiffness;
        let (ei, ej) = (self.e_micro[i], self.e_micro[j]);
        let (ri, rj) = (p.radius[i], p.radius[j]);
        let scale = if self.scale_by_alpha { p.alpha[i].max(p.alpha[j]) } else { 1.0 } * self.thickness;
        let kn = pair_stiffness(self.prefactor, ei, ri, ej, rj) * scale;
        let ks = pair_stiffness(self.prefactor, ei * self.eta, ri, ej * self.eta, rj) * scale;
        (kn, ks)
    }
}

/// One load: per particle, the force vector for a unit magnitude, times
/// `magnitude * history.factor(t)`.
#[derive(Debug, Clone)]
pub struct LoadTerm {
    /// Force per unit magnitude on each particle (zero for most).
    pub unit_force: Vec<V2>,
    /// Magnitude (Pa or N, as the case says).
    pub magnitude: f64,
    /// Time factor.
    pub history: History,
}

/// The external loads of a case (`[load]` or `[[load]]`), summed: at least one term.
#[derive(Debug, Clone)]
pub struct ExternalLoad {
    /// The loads.
    pub terms: Vec<LoadTerm>,
}

impl ExternalLoad {
    /// One load.
    pub fn single(unit_force: Vec<V2>, magnitude: f64, history: History) -> Self {
        Self { terms: vec![LoadTerm { unit_force, magnitude, history }] }
    }

    /// magnitude * history.factor(t) of each term.
    pub fn factors(&self, t: f64) -> Vec<f64> {
        self.terms.iter().map(|l| l.magnitude * l.history.factor(t)).collect()
    }

    /// The force on particle `q` for the term factors `g` ([`Self::factors`]); one term gives
    /// exactly its unit force times its factor.
    pub fn force_on(&self, q: usize, g: &[f64]) -> V2 {
        let mut f = self.terms[0].unit_force[q] * g[0];
        for (l, g) in self.terms.iter().zip(g).skip(1) {
            f += l.unit_force[q] * *g;
        }
        f
    }

    /// The particles some load acts on.
    pub fn loaded(&self) -> Vec<usize> {
        let n = self.terms[0].unit_force.len();
        (0..n).filter(|&q| self.terms.iter().any(|l| l.unit_force[q] != V2::zeros())).collect()
    }

    /// (per-particle vector, factor) whose product is the load at `t`: a single term's own
    /// unit forces (so that one load costs what it always did), else their sum at t (factor 1).
    fn at(&self, t: f64) -> (std::borrow::Cow<'_, [V2]>, f64) {
        match self.terms.as_slice() {
            [one] => (std::borrow::Cow::Borrowed(&one.unit_force), one.magnitude * one.history.factor(t)),
            _ => {
                let g = self.factors(t);
                let n = self.terms[0].unit_force.len();
                (std::borrow::Cow::Owned((0..n).map(|q| self.force_on(q, &g)).collect()), 1.0)
            }
        }
    }
}

/// Contacts of each particle, as (contact index << 1 | role), role 0 = i, 1 = j.
#[derive(Debug, Clone, Default)]
struct Adjacency {
    start: Vec<u32>,
    entries: Vec<u32>,
}

impl Adjacency {
    fn build(n: usize, props: &[ContactProps]) -> Self {
        let mut start = vec![0u32; n + 1];
        for c in props {
            start[c.i as usize + 1] += 1;
            start[c.j as usize + 1] += 1;
        }
        for p in 0..n {
            start[p + 1] += start[p];
        }
        let mut fill = start.clone();
        let mut entries = vec![0u32; start[n] as usize];
        // Contacts are sorted by (i, j), so each particle's list comes out in contact order.
        for (k, c) in props.iter().enumerate() {
            let k = k as u32;
            entries[fill[c.i as usize] as usize] = k << 1;
            fill[c.i as usize] += 1;
            entries[fill[c.j as usize] as usize] = (k << 1) | 1;
            fill[c.j as usize] += 1;
        }
        Self { start, entries }
    }
}

/// A DEM model and its stepping. It owns its data and hands it out read-only, so that the
/// neighbour lists it keeps always match the positions: particles move only through
/// [`DemSystem::step`] and [`DemSystem::move_coupled`].
#[derive(Debug, Clone)]
pub struct DemSystem {
    pub(crate) particles: Particles,
    pub(crate) contacts: Contacts,
    /// Strengths and friction.
    pub(crate) law: ContactLaw,
    /// Stiffness of contacts formed during the run.
    pub(crate) stiffness: StiffnessRule,
    pub(crate) load: ExternalLoad,
    /// Time step, s.
    pub(crate) dt: f64,
    /// Steps taken.
    pub(crate) step: usize,
    verlet: VerletList,
    /// Verlet pairs not in contact at the last build: where new contacts can appear.
    candidates: Vec<(u32, u32)>,
    adjacency: Adjacency,
    rebuild: bool,
    /// Some particle moved more than skin/2 since the Verlet build (found in the last step or
    /// by a coupled move).
    stale: bool,
    /// Every bond broken so far, in the order they broke (by step, then (i, j)).
    breaks: Vec<BondBreak>,
}

/// Everything of a [`DemSystem`] that stepping changes: with the case it was built from,
/// [`DemSystem::restore`] makes a system that continues bit for bit (a checkpoint).
#[derive(Debug, Clone, PartialEq)]
pub struct DemState {
    /// Steps taken.
    pub step: usize,
    /// Centres, velocities, angular velocities, rotations, forces and moments.
    pub x: Vec<V2>,
    /// Velocities at the half step.
    pub v: Vec<V2>,
    /// Angular velocities at the half step.
    pub omega: Vec<f64>,
    /// Rotations.
    pub theta: Vec<f64>,
    /// Forces of the last evaluation.
    pub force: Vec<V2>,
    /// Moments of the last evaluation.
    pub moment: Vec<f64>,
    /// The contacts with their state and last outputs.
    pub contacts: Contacts,
    /// Positions at the last Verlet build (the near pairs are rebuilt from them).
    pub anchor: Vec<V2>,
    /// Near pairs not yet in contact.
    pub candidates: Vec<(u32, u32)>,
    /// A neighbour rebuild is due.
    pub rebuild: bool,
    /// Some particle moved more than skin/2 since the Verlet build.
    pub stale: bool,
    /// The bonds broken so far.
    pub breaks: Vec<BondBreak>,
}

/// The rare path of the contact loop: how a bond broke, kept out of the loop's code.
#[cold]
#[inline(never)]
fn record_break(
    broken: &std::sync::Mutex<Vec<(u32, u32, Break, f64)>>,
    law: &ContactLaw,
    props: &ContactProps,
    (before, after): (&ContactState, &ContactState),
    k: &PairKinematics,
    dt: f64,
) {
    if let Some(b) = break_of(law, props, before, k, dt) {
        let spring = |f_n: f64, f_s: f64| f_n * f_n / (2.0 * props.kn) + f_s * f_s / (2.0 * props.ks);
        let slid = f64::from(after.dissipated) - f64::from(before.dissipated);
        // The spring energy the bond held before the step: the trial forces' extra energy was
        // never applied to the particles, so it was never drawn from them.
        let lost = spring(before.f_n, before.f_s) - spring(after.f_n, after.f_s) - slid;
        broken.lock().unwrap_or_else(|e| e.into_inner()).push((props.i, props.j, b, lost));
    }
}

/// A bond that broke: when, where, how, and the force that broke it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondBreak {
    /// The step n whose contact evaluation (at t_n) broke it.
    pub step: usize,
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Tension or shear.
    pub mode: BreakMode,
    /// Trial normal force that exceeded the strength, N (tension positive).
    pub f_n: f64,
    /// Trial shear force, N.
    pub f_s: f64,
    /// The contact point at t_n, m.
    pub point: V2,
    /// Elastic energy the break released and the contact did not keep, J: the bond's spring
    /// energy before the step minus what the contact holds after it (and minus what its
    /// sliding dissipated in that step).
    pub energy_lost: f64,
}

impl DemSystem {
    /// A system at rest at t = 0 with `contacts` (bonds) in place. `skin` is the Verlet skin.
    pub fn new(
        particles: Particles,
        mut contacts: Contacts,
        law: ContactLaw,
        stiffness: StiffnessRule,
        load: ExternalLoad,
        dt: f64,
        skin: f64,
    ) -> Self {
        contacts.compact_and_sort();
        let adjacency = Adjacency::build(particles.len(), &contacts.props);
        let verlet = VerletList::empty(skin);
        let mut sys = Self {
            particles,
            contacts,
            law,
            stiffness,
            load,
            dt,
            step: 0,
            verlet,
            candidates: vec![],
            adjacency,
            rebuild: true,
            stale: false,
            breaks: vec![],
        };
        sys.refresh_neighbours();
        sys
    }

    /// Current time t_n.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// The particles.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// The contacts (bonds and frictional contacts; ended ones are dropped at the next
    /// neighbour update).
    pub fn contacts(&self) -> &Contacts {
        &self.contacts
    }

    /// The external load.
    pub fn load(&self) -> &ExternalLoad {
        &self.load
    }

    /// Time step Δt, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Steps taken, n.
    pub fn steps_taken(&self) -> usize {
        self.step
    }

    /// Bonds at t = 0.
    pub fn initial_bond_count(&self) -> usize {
        self.particles.initial_bonds.iter().map(|&b| b as usize).sum::<usize>() / 2
    }

    /// What stepping has changed (a checkpoint's content).
    pub fn state(&self) -> DemState {
        let p = &self.particles;
        DemState {
            step: self.step,
            x: p.x.clone(),
            v: p.v.clone(),
            omega: p.omega.clone(),
            theta: p.theta.clone(),
            force: p.force.clone(),
            moment: p.moment.clone(),
            contacts: self.contacts.clone(),
            anchor: self.verlet.anchor().to_vec(),
            candidates: self.candidates.clone(),
            rebuild: self.rebuild,
            stale: self.stale,
            breaks: self.breaks.clone(),
        }
    }

    /// Puts `state` (taken from a system built from the same case and packing) into this one,
    /// which then continues as that one would have.
    pub fn restore(&mut self, state: DemState) -> Result<()> {
        let n = self.particles.len();
        let lengths = [state.x.len(), state.v.len(), state.omega.len(), state.theta.len(), state.force.len()];
        if lengths.iter().any(|&l| l != n) || state.moment.len() != n || state.anchor.len() != n {
            return Err(Error::case(
                "(checkpoint)",
                format!("the state holds other particles than this model's {n}: another case or packing"),
            ));
        }
        if state.contacts.props.iter().any(|c| c.i as usize >= n || c.j as usize >= n) {
            return Err(Error::case("(checkpoint)", "a contact names a particle this model does not have"));
        }
        let p = &mut self.particles;
        (p.x, p.v, p.omega, p.theta, p.force, p.moment) =
            (state.x, state.v, state.omega, state.theta, state.force, state.moment);
        self.step = state.step;
        self.adjacency = Adjacency::build(n, &state.contacts.props);
        self.contacts = state.contacts;
        self.verlet = VerletList::build(&state.anchor, &self.particles.radius, self.verlet.skin);
        self.candidates = state.candidates;
        self.rebuild = state.rebuild;
        self.stale = state.stale;
        self.breaks = state.breaks;
        Ok(())
    }

    /// Every bond broken so far, in the order they broke (by step, then (i, j)); its length is
    /// [`initial_bond_count`](Self::initial_bond_count) minus
    /// [`intact_bond_count`](Self::intact_bond_count).
    pub fn breaks(&self) -> &[BondBreak] {
        &self.breaks
    }

    /// Bonds still intact.
    pub fn intact_bond_count(&self) -> usize {
        self.contacts.state.iter().filter(|s| s.alive && s.bonded).count()
    }

    /// Moves coupled particle `p` to displacement `u` = x - x(0), with the velocity of eq. (5)
    /// over one step, (u - u_old) / Δt: the interface solve's u^(n+1) (DESIGN §5). A particle
    /// that moves more than half the Verlet skin marks the neighbour lists for a rebuild
    /// before the next contact update.
    ///
    /// # Panics
    /// If `p` is not a coupled particle: free and fixed ones move by the DEM's own rules.
    pub fn move_coupled(&mut self, p: usize, u: V2) {
        assert_eq!(self.particles.kinematics[p], Kinematics::Coupled, "particle {p} is not coupled");
        let q = &mut self.particles;
        let old = q.displacement(p);
        q.x[p] = q.x0[p] + u;
        q.v[p] = (u - old) / self.dt;
        let anchor = self.verlet.anchor();
        if anchor.get(p).is_none_or(|&a| self.verlet.moved_too_far(q.x[p], a)) {
            self.stale = true;
        }
    }

    /// Sets the velocities of every free particle from `v(x0)` (an initial condition, before
    /// the first step).
    pub fn set_initial_velocity(&mut self, v: impl Fn(V2) -> V2) {
        let q = &mut self.particles;
        for p in 0..q.len() {
            if q.kinematics[p] == Kinematics::Free {
                q.v[p] = v(q.x0[p]);
            }
        }
    }

    fn refresh_neighbours(&mut self) {
        let p = &self.particles;
        self.verlet = VerletList::build(&p.x, &p.radius, self.verlet.skin);
        let mut live = self.contacts.props.iter().map(|c| (c.i, c.j)).peekable();
        let mut cand = Vec::new();
        for &pair in &self.verlet.pairs {
            while live.peek().is_some_and(|&l| l < pair) {
                live.next();
            }
            if live.peek() != Some(&pair) {
                cand.push(pair);
            }
        }
        self.candidates = cand;
        self.rebuild = false;
    }

    /// New frictional contacts where near pairs now touch; drops ended contacts.
    fn update_contacts(&mut self) {
        // Coupled particles move between steps; `move_coupled` sets `stale` for them.
        if self.rebuild || self.stale {
            self.contacts.compact_and_sort();
            self.refresh_neighbours();
            self.adjacency = Adjacency::build(self.particles.len(), &self.contacts.props);
        }
        let p = &self.particles;
        let mut added = false;
        let mut keep = Vec::with_capacity(self.candidates.len());
        for &(i, j) in &self.candidates {
            let (a, b) = (i as usize, j as usize);
            if (p.x[a] - p.x[b]).norm() < p.radius[a] + p.radius[b] {
                let (kn, ks) = self.stiffness.pair(p, a, b);
                self.contacts
                    .push(ContactProps { i, j, kn, ks }, ContactState { alive: true, ..Default::default() });
                added = true;
            } else {
                keep.push((i, j));
            }
        }
        if added {
            self.candidates = keep;
            self.contacts.compact_and_sort();
            self.adjacency = Adjacency::build(self.particles.len(), &self.contacts.props);
        }
    }

    /// Evaluates every contact at step n (positions x^(n), velocities at n - 1/2); records the
    /// bonds that break. Bonds that cannot break (infinite cohesions) skip the watch for
    /// breaks, which costs about 7 % of the DEM's time (measured with the watch on for the
    /// bonded lattice of 1e5 disks, one thread).
    fn evaluate_contacts(&mut self) {
        let breakable = self.law.phi_n.is_finite() || self.law.phi_s.is_finite();
        let broken = if breakable { self.evaluate_pairs::<true>() } else { self.evaluate_pairs::<false>() };
        let c = &self.contacts;
        if !broken.is_empty() {
            let p = &self.particles;
            let step = self.step;
            self.breaks.extend(broken.into_iter().map(|(i, j, b, energy_lost)| BondBreak {
                step,
                i,
                j,
                mode: b.mode,
                f_n: b.f_n,
                f_s: b.f_s,
                point: p.x[i as usize] + b.arm_i,
                energy_lost,
            }));
        }
        if c.state.par_iter().with_min_len(MIN_CHUNK).any(|s| !s.alive) {
            self.rebuild = true;
        }
    }

    /// The contact law over every contact; with `WATCH`, the bonds that broke, sorted by (i, j).
    fn evaluate_pairs<const WATCH: bool>(&mut self) -> Vec<(u32, u32, Break, f64)> {
        let (law, dt) = (self.law, self.dt);
        let p = &self.particles;
        let c = &mut self.contacts;
        // Breaks are rare: a lock per break costs nothing in the loop.
        let broken = std::sync::Mutex::new(Vec::<(u32, u32, Break, f64)>::new());
        c.state
            .par_iter_mut()
            .zip(c.out.par_iter_mut())
            .zip(c.props.par_iter())
            .with_min_len(MIN_CHUNK)
            .for_each(|((state, out), props)| {
                let (i, j) = (props.i as usize, props.j as usize);
                let k = PairKinematics {
                    branch: p.x[j] - p.x[i],
                    rel_velocity: p.v[i] - p.v[j],
                    omega: (p.omega[i], p.omega[j]),
                    radius: (p.radius[i], p.radius[j]),
                };
                if WATCH {
                    let before = *state;
                    *out = contact_disc_disc(&law, props, state, &k, dt);
                    if before.bonded && !state.bonded {
                        record_break(&broken, &law, props, (&before, state), &k, dt);
                    }
                } else {
                    *out = contact_disc_disc(&law, props, state, &k, dt);
                }
            });
        let mut broken = broken.into_inner().unwrap_or_else(|e| e.into_inner());
        // The parallel order varies; (i, j) does not.
        broken.sort_by_key(|&(i, j, _, _)| (i, j));
        broken
    }

    /// One step n -> n+1 for every non-coupled particle. After it, `particles.force` holds
    /// f^(n) (contacts + external at t_n), which the coupled solve needs.
    pub fn step(&mut self) {
        self.update_contacts();
        self.evaluate_contacts();
        let dt = self.dt;
        let (unit, g) = self.load.at(self.time());
        let unit: &[V2] = &unit;
        let out: &[ContactOut] = &self.contacts.out;
        let adj = &self.adjacency;
        let p = &mut self.particles;
        let (mass, inertia, kin, rot_fixed) = (&p.mass, &p.inertia, &p.kinematics, &p.rotation_fixed);
        let verlet = &self.verlet;
        let anchor = verlet.anchor();
        self.stale =
            p.x.par_iter_mut()
                .zip(p.v.par_iter_mut())
                .zip(p.omega.par_iter_mut().zip(p.theta.par_iter_mut()))
                .zip(p.force.par_iter_mut())
                .zip(p.moment.par_iter_mut())
                .enumerate()
                .with_min_len(MIN_CHUNK)
                .map(|(q, ((((x, v), (omega, theta)), force), moment))| {
                    let mut f = unit[q] * g;
                    let mut m = 0.0;
                    for &e in &adj.entries[adj.start[q] as usize..adj.start[q + 1] as usize] {
                        let o = &out[(e >> 1) as usize];
                        if e & 1 == 0 {
                            f += o.force_i;
                            m += o.moment_i;
                        } else {
                            f -= o.force_i;
                            m += o.moment_j;
                        }
                    }
                    *force = f;
                    *moment = m;
                    match kin[q] {
                        Kinematics::Free => {
                            *v += f * (dt / mass[q]); // eqs. (7)-(8)
                            *x += *v * dt; // eq. (9)
                        }
                        Kinematics::Fixed => *v = V2::zeros(),
                        Kinematics::Coupled => {}
                    }
                    if !rot_fixed[q] && kin[q] != Kinematics::Coupled {
                        *omega += m * dt / inertia[q]; // eqs. (10)-(11)
                        *theta += *omega * dt;
                    }
                    anchor.get(q).is_some_and(|&a| verlet.moved_too_far(*x, a))
                })
                .reduce(|| false, |a, b| a || b);
        self.step += 1;
    }

    /// Kinetic energy (translational, rotational) at the half step: sum of m v^2 / 2 and
    /// J omega^2 / 2 over every particle, J.
    pub fn kinetic_energy(&self) -> (f64, f64) {
        let p = &self.particles;
        let t = p.v.iter().zip(&p.mass).map(|(v, m)| 0.5 * m * v.norm_squared()).sum();
        let r = p.omega.iter().zip(&p.inertia).map(|(w, j)| 0.5 * j * w * w).sum();
        (t, r)
    }

    /// Energy dissipated by sliding so far, in live and ended contacts, J.
    pub fn friction_dissipation(&self) -> f64 {
        let c = &self.contacts;
        c.dropped_dissipation + c.state.iter().map(|s| f64::from(s.dissipated)).sum::<f64>()
    }

    /// Energy lost in broken bonds so far ([`BondBreak::energy_lost`]), J.
    pub fn broken_bond_loss(&self) -> f64 {
        self.breaks.iter().fold(0.0, |a, b| a + b.energy_lost)
    }

    /// Elastic energy stored in the contacts, sum of f_n^2 / 2 k_n + f_s^2 / 2 k_s.
    pub fn elastic_energy(&self) -> f64 {
        let c = &self.contacts;
        c.props
            .iter()
            .zip(&c.state)
            .filter(|(_, s)| s.alive)
            .map(|(k, s)| s.f_n * s.f_n / (2.0 * k.kn) + s.f_s * s.f_s / (2.0 * k.ks))
            .sum()
    }

    /// The first particle whose position or velocity is not finite: the run has diverged.
    pub fn first_non_finite(&self) -> Option<usize> {
        let p = &self.particles;
        (0..p.len()).find(|&q| {
            !(p.x[q].x.is_finite() && p.x[q].y.is_finite() && p.v[q].x.is_finite() && p.v[q].y.is_finite())
        })
    }

    /// Critical time step of eq. (13), with the equivalent stiffness of each degree of
    /// freedom bounded by Gershgorin's theorem on M^-1/2 K M^-1/2 (translations and rotations,
    /// held degrees of freedom removed): Δt_cr = 2 / sqrt(lambda_max bound). It is a lower
    /// bound of the true limit (exact for the translational modes of a square lattice).
    pub fn critical_time_step(&self) -> f64 {
        let p = &self.particles;
        let n = p.len();
        let free_t = |q: usize| p.kinematics[q] == Kinematics::Free;
        let free_r = |q: usize| free_t(q) && !p.rotation_fixed[q];
        let mut row = vec![[0.0f64; 3]; n];
        for (c, s) in self.contacts.props.iter().zip(&self.contacts.state) {
            if !s.alive {
                continue;
            }
            let (i, j) = (c.i as usize, c.j as usize);
            let branch = p.x[j] - p.x[i];
            let d = branch.norm();
            let nrm = branch / d;
            let sv = V2::new(-nrm.y, nrm.x);
            let (li, lj) = (
                d * p.radius[i] / (p.radius[i] + p.radius[j]),
                d * p.radius[j] / (p.radius[i] + p.radius[j]),
            );
            let st = |q: usize| if free_t(q) { 1.0 / p.mass[q].sqrt() } else { 0.0 };
            let sr = |q: usize| if free_r(q) { 1.0 / p.inertia[q].sqrt() } else { 0.0 };
            // Scaled gradients of delta_n and delta_s over (ux_i, uy_i, th_i, ux_j, uy_j, th_j).
            let gn = [nrm.x * st(i), nrm.y * st(i), 0.0, -nrm.x * st(j), -nrm.y * st(j), 0.0];
            let gs = [sv.x * st(i), sv.y * st(i), li * sr(i), -sv.x * st(j), -sv.y * st(j), lj * sr(j)];
            let l1 = |g: &[f64; 6]| g.iter().map(|x| x.abs()).sum::<f64>();
            let (nn, ns) = (l1(&gn), l1(&gs));
            for a in 0..3 {
                row[i][a] += c.kn * gn[a].abs() * nn + c.ks * gs[a].abs() * ns;
                row[j][a] += c.kn * gn[3 + a].abs() * nn + c.ks * gs[3 + a].abs() * ns;
            }
        }
        let lambda = row.iter().flat_map(|r| r.iter().copied()).fold(0.0, f64::max);
        if lambda > 0.0 { 2.0 / lambda.sqrt() } else { f64::INFINITY }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::bonded_square_lattice;

    /// A coupled particle moved past half the Verlet skin must be in the rebuilt neighbour
    /// lists at the next step; a small move must not trigger a rebuild.
    #[test]
    fn a_coupled_move_keeps_the_neighbour_lists_valid() {
        let d = 0.01;
        let mut sys = bonded_square_lattice(3, 3, d, 1.0, 1e6, 1.0, 1e-5);
        sys.particles.kinematics[4] = Kinematics::Coupled;
        let skin = sys.verlet.skin;
        sys.move_coupled(4, V2::new(0.3 * skin, 0.0));
        sys.step();
        assert_eq!(sys.verlet.anchor()[4], sys.particles.x0[4], "a small move keeps the lists");
        sys.move_coupled(4, V2::new(0.6 * skin, 0.0));
        assert!((sys.particles.v[4].x - 0.3 * skin / sys.dt).abs() < 1e-9, "eq. (5) velocity");
        sys.step();
        assert_eq!(sys.verlet.anchor()[4], sys.particles.x[4], "a large move rebuilds them");
    }

    #[test]
    #[should_panic(expected = "not coupled")]
    fn only_coupled_particles_are_moved_from_outside() {
        let mut sys = bonded_square_lattice(2, 2, 0.01, 1.0, 1e6, 1.0, 1e-5);
        sys.move_coupled(0, V2::new(1e-4, 0.0));
    }
}
