//! Particle storage: one array per quantity (struct of arrays), indexed by particle.

use crate::V2;

/// How a particle's translation is advanced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kinematics {
    /// Leapfrog, eqs. (7)-(9).
    Free,
    /// Held at its initial position.
    Fixed,
    /// Advanced by someone else: the coupled interface solve (DESIGN §5) sets u^(n+1).
    Coupled,
}

/// The particles of a DEM model.
#[derive(Debug, Clone, Default)]
pub struct Particles {
    /// Initial centre x_p(0).
    pub x0: Vec<V2>,
    /// Current centre x_p^(n).
    pub x: Vec<V2>,
    /// Velocity at the half step, u'^(n-1/2) before a step, u'^(n+1/2) after it.
    pub v: Vec<V2>,
    /// Angular velocity at the half step.
    pub omega: Vec<f64>,
    /// Rotation angle θ^(n) from the start, rad (counter-clockwise).
    pub theta: Vec<f64>,
    /// Radius r_p.
    pub radius: Vec<f64>,
    /// Mass m_p = rho_bar alpha_p V_p.
    pub mass: Vec<f64>,
    /// Moment of inertia J_p = m_p r_p^2 / 2.
    pub inertia: Vec<f64>,
    /// Area fraction inside the domain, alpha_p.
    pub alpha: Vec<f64>,
    /// Translation mode.
    pub kinematics: Vec<Kinematics>,
    /// Whether the rotation is held at zero (interface and fixed particles).
    pub rotation_fixed: Vec<bool>,
    /// Resultant force f_p^(n) of the last force evaluation (contacts + external).
    pub force: Vec<V2>,
    /// Resultant moment M_p^(n).
    pub moment: Vec<f64>,
    /// Bonds made at t = 0 (for damage).
    pub initial_bonds: Vec<u32>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Adds a particle at rest.
    pub fn push(&mut self, centre: V2, radius: f64, mass: f64, alpha: f64) {
        self.x0.push(centre);
        self.x.push(centre);
        self.v.push(V2::zeros());
        self.omega.push(0.0);
        self.theta.push(0.0);
        self.radius.push(radius);
        self.mass.push(mass);
        self.inertia.push(0.5 * mass * radius * radius);
        self.alpha.push(alpha);
        self.kinematics.push(Kinematics::Free);
        self.rotation_fixed.push(false);
        self.force.push(V2::zeros());
        self.moment.push(0.0);
        self.initial_bonds.push(0);
    }

    /// Displacement u_p = x_p - x_p(0).
    pub fn displacement(&self, p: usize) -> V2 {
        self.x[p] - self.x0[p]
    }
}
