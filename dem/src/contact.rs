//! Cohesive-frictional contact between two disks, eqs. (14)-(24).
//!
//! Conventions (tension positive, as DESIGN §3): for a contact (i, j), `n` points from i to
//! j and `s = z x n`. The force on i is `f_n n + f_s s`, on j its opposite. Increments use the
//! velocities at n - 1/2 (eqs. 21-22). The contact point divides the centre line in the ratio
//! of the radii, with arms l_i = d r_i / (r_i + r_j) and l_j = d r_j / (r_i + r_j): the same
//! arms enter the slip rate and the moments, so the law is energy-consistent and conserves
//! angular momentum exactly (with eq. (22)'s plain radii the net moment of a contact would be
//! (r_i + r_j - d) f_s, nonzero whenever the disks overlap or a bond spans a gap).

use crate::V2;

/// Strength and friction of the contacts of a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Normal (tensile) cohesion phi_n, N (infinite: unbreakable in tension).
    pub phi_n: f64,
    /// Shear cohesion phi_s, N.
    pub phi_s: f64,
    /// tan(theta_s), theta_s the friction angle.
    pub tan_friction: f64,
}

/// Constant data of a contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactProps {
    /// First particle (i < j).
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Normal stiffness k_n, N/m.
    pub kn: f64,
    /// Shear stiffness k_s, N/m.
    pub ks: f64,
}

/// Evolving state of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Normal force f_n, N, tension positive.
    pub f_n: f64,
    /// Shear force f_s, N, along s = z x n.
    pub f_s: f64,
    /// Cohesive bond intact.
    pub bonded: bool,
    /// Contact exists (an ended contact is dropped at the next rebuild).
    pub alive: bool,
    /// Energy dissipated by sliding since the contact formed, J. An f32 fits the padding of
    /// the state, which stays 24 bytes (the contact loop is bound by memory traffic).
    pub dissipated: f32,
}

/// What a contact does to its two particles this step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactOut {
    /// Force on i (the force on j is its negative).
    pub force_i: V2,
    /// Moment on i.
    pub moment_i: f64,
    /// Moment on j.
    pub moment_j: f64,
}

/// Relative kinematics of the pair, at step n (positions) and n - 1/2 (velocities).
#[derive(Debug, Clone, Copy)]
pub struct PairKinematics {
    /// x_j - x_i.
    pub branch: V2,
    /// v_i - v_j.
    pub rel_velocity: V2,
    /// omega_i, omega_j.
    pub omega: (f64, f64),
    /// r_i, r_j.
    pub radius: (f64, f64),
}

/// How a bond broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BreakMode {
    /// The normal force reached the tensile strength phi_n (eq. 15).
    Tension,
    /// The shear force reached the Mohr-Coulomb line phi_s - f_n tan(theta_s) (eq. 16).
    Shear,
}

impl BreakMode {
    /// "tension" or "shear".
    pub fn name(self) -> &'static str {
        match self {
            Self::Tension => "tension",
            Self::Shear => "shear",
        }
    }
}

/// A bond that broke in this evaluation: the trial forces that exceeded its strength and the
/// contact point relative to particle i's centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Break {
    /// Tension or shear.
    pub mode: BreakMode,
    /// Trial normal force, N (tension positive).
    pub f_n: f64,
    /// Trial shear force, N.
    pub f_s: f64,
    /// Contact point minus the centre of i, m.
    pub arm_i: V2,
}

/// The geometry of the pair and the trial forces of one step (eqs. 17-22), before the limits.
struct Trial {
    d: f64,
    n: V2,
    s: V2,
    li: f64,
    lj: f64,
    f_n: f64,
    f_s: f64,
}

#[inline(always)]
fn trial(props: &ContactProps, state: &ContactState, k: &PairKinematics, dt: f64) -> Trial {
    let d = k.branch.norm();
    let n = k.branch / d;
    let s = V2::new(-n.y, n.x);
    let (ri, rj) = k.radius;
    let (li, lj) = (d * ri / (ri + rj), d * rj / (ri + rj));
    let d_n = k.rel_velocity.dot(&n) * dt; // eq. (21): approach positive
    let d_s = (k.rel_velocity.dot(&s) + k.omega.0 * li + k.omega.1 * lj) * dt; // eq. (22)
    let f_n = state.f_n - props.kn * d_n; // eqs. (17), (19); tension positive
    let f_s = state.f_s - props.ks * d_s; // eqs. (18), (20)
    Trial { d, n, s, li, lj, f_n, f_s }
}

/// How trial forces break a bond: in tension at phi_n (eq. 15), else in shear on the
/// Mohr-Coulomb line (eq. 16); `None` while it holds.
#[inline(always)]
fn breaking(law: &ContactLaw, f_n: f64, f_s: f64) -> Option<BreakMode> {
    if f_n >= law.phi_n {
        Some(BreakMode::Tension)
    } else if f_s.abs() >= law.phi_s - f_n * law.tan_friction {
        Some(BreakMode::Shear)
    } else {
        None
    }
}

/// One step of the contact law for a disk pair: updates `state` incrementally (eqs. 17-22),
/// applies the bond limits (eqs. 15-16) and, once broken, the frictional limit; returns the
/// forces and moments on the pair. Pure: no particle arrays, no allocation.
pub fn contact_disc_disc(
    law: &ContactLaw,
    props: &ContactProps,
    state: &mut ContactState,
    k: &PairKinematics,
    dt: f64,
) -> ContactOut {
    if !state.alive {
        return ContactOut::default();
    }
    let Trial { d, n, s, li, lj, mut f_n, mut f_s } = trial(props, state, k, dt);
    if state.bonded && breaking(law, f_n, f_s).is_some() {
        state.bonded = false;
    }
    if !state.bonded {
        if d >= k.radius.0 + k.radius.1 {
            *state = ContactState { alive: false, dissipated: state.dissipated, ..ContactState::default() };
            return ContactOut::default();
        }
        f_n = f_n.min(0.0);
        let limit = -f_n * law.tan_friction;
        if f_s.abs() > limit {
            // Sliding: the plastic slip (|f_s| - limit) / k_s at the limit force.
            state.dissipated += (limit * (f_s.abs() - limit) / props.ks) as f32;
            f_s = limit.copysign(f_s);
        }
    }
    state.f_n = f_n;
    state.f_s = f_s;
    ContactOut { force_i: n * f_n + s * f_s, moment_i: li * f_s, moment_j: lj * f_s }
}

/// How the bond of a contact broke in a step of [`contact_disc_disc`], from its state `before`
/// that step and the same kinematics: the mode, the trial forces and the contact point. `None`
/// when the step does not break it. Kept out of the step itself, which stays lean: a caller
/// asks only when `bonded` went from true to false.
pub fn break_of(
    law: &ContactLaw,
    props: &ContactProps,
    before: &ContactState,
    k: &PairKinematics,
    dt: f64,
) -> Option<Break> {
    if !(before.alive && before.bonded) {
        return None;
    }
    let t = trial(props, before, k, dt);
    breaking(law, t.f_n, t.f_s).map(|mode| Break { mode, f_n: t.f_n, f_s: t.f_s, arm_i: t.n * t.li })
}

/// Normal stiffness of eq. (23) with prefactor c (2: YADE, 4: the paper as printed), from the
/// particles' micro moduli E and radii r; the shear stiffness (eq. 24) is the same with E r eta.
pub fn pair_stiffness(c: f64, e_i: f64, r_i: f64, e_j: f64, r_j: f64) -> f64 {
    let (a, b) = (e_i * r_i, e_j * r_j);
    c * a * b / (a + b)
}

/// The contacts of a model, sorted by (i, j), with their outputs of the last evaluation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Contacts {
    /// Constant data.
    pub props: Vec<ContactProps>,
    /// Evolving state.
    pub state: Vec<ContactState>,
    /// Forces and moments of the last evaluation.
    pub out: Vec<ContactOut>,
    /// Energy dissipated by sliding in contacts that have ended and been dropped, J.
    pub dropped_dissipation: f64,
}

impl Contacts {
    /// Number of contacts (alive or ended since the last rebuild).
    pub fn len(&self) -> usize {
        self.props.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.props.is_empty()
    }

    /// Appends a contact.
    pub fn push(&mut self, props: ContactProps, state: ContactState) {
        self.props.push(props);
        self.state.push(state);
        self.out.push(ContactOut::default());
    }

    /// Drops ended contacts and restores the (i, j) order. Returns whether anything changed.
    pub fn compact_and_sort(&mut self) -> bool {
        let before = self.len();
        let sorted = self.props.windows(2).all(|w| (w[0].i, w[0].j) < (w[1].i, w[1].j));
        if sorted && self.state.iter().all(|s| s.alive) {
            return false;
        }
        // In index order: the same sum for any thread count.
        self.dropped_dissipation +=
            self.state.iter().filter(|s| !s.alive).map(|s| f64::from(s.dissipated)).sum::<f64>();
        let mut idx: Vec<usize> = (0..before).filter(|&c| self.state[c].alive).collect();
        idx.sort_by_key(|&c| (self.props[c].i, self.props[c].j));
        self.props = idx.iter().map(|&c| self.props[c]).collect();
        self.state = idx.iter().map(|&c| self.state[c]).collect();
        self.out = idx.iter().map(|&c| self.out[c]).collect();
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LAW: ContactLaw = ContactLaw { phi_n: 100.0, phi_s: 50.0, tan_friction: 0.5 };
    const PROPS: ContactProps = ContactProps { i: 0, j: 1, kn: 1e4, ks: 5e3 };

    fn bonded() -> ContactState {
        ContactState { bonded: true, alive: true, ..Default::default() }
    }

    fn pull(state: &mut ContactState, gap_rate: f64, dt: f64) -> ContactOut {
        // Disks of radius 0.5 touching along x, separating at gap_rate.
        let k = PairKinematics {
            branch: V2::new(1.0, 0.0),
            rel_velocity: V2::new(-gap_rate, 0.0),
            omega: (0.0, 0.0),
            radius: (0.5, 0.5),
        };
        contact_disc_disc(&LAW, &PROPS, state, &k, dt)
    }

    #[test]
    fn the_state_stays_24_bytes() {
        assert_eq!(std::mem::size_of::<ContactState>(), 24);
    }

    #[test]
    fn sliding_dissipates_the_limit_force_times_the_plastic_slip() {
        let mut s = ContactState { f_n: -20.0, alive: true, ..Default::default() };
        let k = PairKinematics {
            branch: V2::new(0.99, 0.0),
            rel_velocity: V2::new(0.0, 1.0),
            omega: (0.0, 0.0),
            radius: (0.5, 0.5),
        };
        let limit = 20.0 * LAW.tan_friction;
        let dt = 1e-3;
        let mut slip = 0.0;
        for _ in 0..10 {
            let before = s.f_s;
            contact_disc_disc(&LAW, &PROPS, &mut s, &k, dt);
            // Tangential displacement this step minus its elastic part.
            slip += dt - (before - s.f_s).abs() / PROPS.ks;
        }
        let expected = limit * slip;
        assert!(
            (f64::from(s.dissipated) - expected).abs() < 1e-6 * expected,
            "{} vs {expected}",
            s.dissipated
        );
    }

    #[test]
    fn bond_breaks_exactly_when_tension_reaches_phi_n() {
        let mut s = bonded();
        // 1e-3 m per step at kn = 1e4: 10 N per step; breaks on the step that reaches 100 N.
        for step in 1..=9 {
            let out = pull(&mut s, 1e-3, 1.0);
            assert!(s.bonded, "broke early at step {step}");
            assert!((out.force_i.x - 10.0 * step as f64).abs() < 1e-9);
        }
        let k = PairKinematics {
            branch: V2::new(1.0, 0.0),
            rel_velocity: V2::new(-1e-3, 0.0),
            omega: (0.0, 0.0),
            radius: (0.5, 0.5),
        };
        let before = s;
        let out = contact_disc_disc(&LAW, &PROPS, &mut s, &k, 1.0);
        assert!(!s.bonded);
        let broke = break_of(&LAW, &PROPS, &before, &k, 1.0);
        // Reported once, as a tension break at the trial force, at the contact point.
        let b = broke.expect("the break is reported");
        assert_eq!(b.mode, BreakMode::Tension);
        assert!((b.f_n - 100.0).abs() < 1e-9 && b.f_s == 0.0, "{b:?}");
        assert_eq!(b.arm_i, V2::new(0.5, 0.0));
        let before = s;
        contact_disc_disc(&LAW, &PROPS, &mut s, &k, 1.0);
        assert!(break_of(&LAW, &PROPS, &before, &k, 1.0).is_none());
        // The bond is gone: no tension is carried any more.
        assert_eq!(out.force_i.x, 0.0);
    }

    #[test]
    fn bond_breaks_on_the_mohr_coulomb_line_in_shear() {
        for f_n in [-40.0, 0.0, 30.0] {
            let mut s = ContactState { f_n, ..bonded() };
            let limit = LAW.phi_s - f_n * LAW.tan_friction;
            let k = PairKinematics {
                branch: V2::new(1.0, 0.0),
                rel_velocity: V2::new(0.0, 1e-4),
                omega: (0.0, 0.0),
                radius: (0.5, 0.5),
            };
            let mut last = 0.0;
            let mut broke = None;
            while s.bonded {
                last = s.f_s;
                let before = s;
                contact_disc_disc(&LAW, &PROPS, &mut s, &k, 1.0);
                broke = break_of(&LAW, &PROPS, &before, &k, 1.0);
            }
            let b = broke.expect("the break is reported");
            assert_eq!(b.mode, BreakMode::Shear, "f_n {f_n}");
            assert!(b.f_s.abs() >= limit - 1e-9, "{b:?}");
            // The last bonded shear force is within one increment (0.5 N) below the line.
            assert!(last.abs() < limit && last.abs() > limit - 0.5 - 1e-9, "f_n {f_n}: {last} vs {limit}");
        }
    }

    #[test]
    fn broken_contact_slides_at_the_friction_limit() {
        let mut s = ContactState { f_n: -20.0, alive: true, ..Default::default() };
        // Overlapping disks (d < r_i + r_j), sliding tangentially, no normal motion.
        let k = PairKinematics {
            branch: V2::new(0.99, 0.0),
            rel_velocity: V2::new(0.0, 1.0),
            omega: (0.0, 0.0),
            radius: (0.5, 0.5),
        };
        for _ in 0..10 {
            contact_disc_disc(&LAW, &PROPS, &mut s, &k, 1e-3);
        }
        assert!((s.f_s.abs() - 20.0 * LAW.tan_friction).abs() < 1e-12, "{}", s.f_s);
        // The friction opposes the slip of i relative to j.
        assert!(s.f_s < 0.0);
        // Separation ends it.
        let apart = PairKinematics { branch: V2::new(1.01, 0.0), ..k };
        let out = contact_disc_disc(&LAW, &PROPS, &mut s, &apart, 1e-3);
        assert!(!s.alive && out == ContactOut::default());
    }

    #[test]
    fn normal_oscillation_of_two_disks_has_the_spring_period() {
        // Two bonded disks, masses m1, m2, one pulled apart: period 2 pi sqrt(m_eff / kn).
        let (m1, m2) = (2.0, 3.0);
        let m_eff = m1 * m2 / (m1 + m2);
        let law = ContactLaw { phi_n: f64::INFINITY, phi_s: f64::INFINITY, tan_friction: 0.5 };
        let period = 2.0 * std::f64::consts::PI * (m_eff / PROPS.kn).sqrt();
        let dt = period / 2000.0;
        let (mut x1, mut x2) = (0.0, 1.0);
        let (mut v1, mut v2) = (-0.01, 0.01); // half-step velocities
        let mut s = bonded();
        let mut crossings = vec![];
        let mut prev = 0.0;
        for n in 0..5000 {
            let k = PairKinematics {
                branch: V2::new(x2 - x1, 0.0),
                rel_velocity: V2::new(v1 - v2, 0.0),
                omega: (0.0, 0.0),
                radius: (0.5, 0.5),
            };
            let out = contact_disc_disc(&law, &PROPS, &mut s, &k, dt);
            v1 += out.force_i.x / m1 * dt;
            v2 -= out.force_i.x / m2 * dt;
            x1 += v1 * dt;
            x2 += v2 * dt;
            let gap = x2 - x1 - 1.0;
            if n > 0 && prev < 0.0 && gap >= 0.0 {
                crossings.push(n as f64 * dt);
            }
            prev = gap;
        }
        let measured = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        assert!((measured / period - 1.0).abs() < 1e-3, "period {measured} vs {period}");
    }

    proptest! {
        #[test]
        fn every_contact_obeys_newtons_third_law_and_has_zero_net_moment(
            xi in -1.0..1.0f64, yi in -1.0..1.0f64, ang in 0.0..std::f64::consts::TAU, gap in -0.05..0.03f64,
            ri in 0.2..0.6f64, rj in 0.2..0.6f64, vx in -1.0..1.0f64, vy in -1.0..1.0f64,
            wi in -3.0..3.0f64, wj in -3.0..3.0f64, f_n in -50.0..50.0f64, f_s in -30.0..30.0f64, bond in any::<bool>(),
        ) {
            let pi = V2::new(xi, yi);
            let d = ri + rj + gap;
            let pj = pi + V2::new(ang.cos(), ang.sin()) * d;
            let mut s = ContactState { f_n, f_s, bonded: bond, alive: true, dissipated: 0.0 };
            let k = PairKinematics { branch: pj - pi, rel_velocity: V2::new(vx, vy), omega: (wi, wj), radius: (ri, rj) };
            let out = contact_disc_disc(&LAW, &PROPS, &mut s, &k, 1e-3);
            // Force on j is -force_i by construction; the net moment about the origin of both
            // forces plus both contact moments must vanish.
            let cross = |a: V2, b: V2| a.x * b.y - a.y * b.x;
            let net = cross(pi, out.force_i) + cross(pj, -out.force_i) + out.moment_i + out.moment_j;
            let scale = 1.0 + out.force_i.norm() * (pi.norm() + pj.norm());
            prop_assert!(net.abs() <= 1e-12 * scale, "net moment {}", net);
        }
    }
}
