//! The BEM side of a coupled case (paper §3, DESIGN §5): the boundary of the BEM region, whose
//! interface nodes are the centres of the DEM particles lining the interface (conforming) or
//! points between them joined to the particles by an L2 projection ([`crate::mortar`], when
//! `geometry.element_length` is longer than the particle spacing), which nodes are coupled and
//! which are held, the interface masses of K_D (eq. 43) and the internal points
//! of the point probes that lie in the BEM region.
//!
//! The assembler and the runner both derive this from the case and its packing, so an operator
//! file can be checked against a case node by node.

use crate::cq::CqScheme;
use crate::kernels::Elastic;
use crate::linalg::DenseLu;
use crate::mesh::{BoundaryMesh, P2};
use crate::mortar::{MortarProjection, ProjectedSolve};
use crate::operators::{Condensation, Operators, Target, Wanted};
use crate::problem::{BemProblem, contour_of, point_probe_inside, surface_chain, truncation_times};
use crate::{Error, Result};
use bemdem_model::case::{At, Case, Geometry, InterfaceForce, ProbeKind};
use bemdem_model::packing::{Packing, generate, packing_key};
use faer::Mat;

pub use bemdem_model::geometry::INTERFACE;

/// A coupled case's BEM region.
#[derive(Debug, Clone)]
pub struct CoupledProblem {
    /// Mesh, material, contour and the BEM-region probe points.
    pub bem: BemProblem,
    /// Which nodes are coupled (in the order of the condensed DOFs) and which are held.
    pub condensation: Condensation,
    /// The interface particles: one per interface node, in the same order (conforming), or in
    /// the order of the columns of `mortar`'s P.
    pub particles: Vec<usize>,
    /// Mass of each interface particle, kg (the DEM's m_p, eqs. 50-52).
    pub masses: Vec<f64>,
    /// The projection of the particles' displacements onto the interface nodes, when the
    /// interface is non-conforming.
    pub mortar: Option<MortarProjection>,
    /// Indices (in case order) of the probes that are BEM internal points, one per point.
    pub point_probes: Vec<usize>,
    /// The BEM's step: k DEM steps.
    pub step: BemStepChoice,
    /// The loads on the BEM side (the free surface), in case order.
    pub loads: Vec<BemLoad>,
    /// Their unit nodal forces, one vector of 2n per load (what the assembly's target takes).
    pub load_forces: Vec<Vec<f64>>,
    /// The packing [`Self::generate`] made, for the operator file (none for a packing file,
    /// and from [`Self::from_case`], whose caller has the packing).
    pub packing: Option<KeptPacking>,
}

/// A generated packing as an operator file keeps it, so that a run of the same geometry and
/// packing keys need not generate it again (`bemdem_model::packing::from_generated`).
#[derive(Debug, Clone, PartialEq)]
pub struct KeptPacking {
    /// `bemdem_model::packing::packing_key` of the case it was generated for.
    pub key: String,
    /// Centres, m.
    pub centre: Vec<P2>,
    /// Radii, m.
    pub radius: Vec<f64>,
    /// Each disk's area fraction inside the region.
    pub alpha: Vec<f64>,
}

/// A load of a coupled case that acts on the BEM region (on its free surface): the BEM
/// carries it to the interface through [`crate::operators::LoadResponse`].
#[derive(Debug, Clone, PartialEq)]
pub struct BemLoad {
    /// Its key in the case (`load`, `load[i]`), for errors.
    pub key: String,
    /// Index in the case's loads.
    pub index: usize,
    /// The surface edge it acts on.
    pub boundary: String,
}

/// The BEM step of a coupled case (`bem.dt`): Δt_B = k Δt_D.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BemStepChoice {
    /// k, DEM steps per BEM step.
    pub substeps: usize,
    /// β = c_p Δt_B / h_I, h_I the mean length of the interface's elements (the particle
    /// spacing of a conforming interface).
    pub beta: f64,
    /// Whether `bem.dt = "auto"` chose k.
    pub auto: bool,
}

/// Mean length of the elements between two interface nodes (all elements if none is).
pub fn interface_element_length(mesh: &BoundaryMesh, interface: &[usize]) -> f64 {
    let mut on = vec![false; mesh.node_count()];
    for &k in interface {
        on[k] = true;
    }
    let lens: Vec<f64> = (0..mesh.elements.len())
        .filter(|&e| mesh.elements[e].iter().all(|&k| on[k]))
        .map(|e| mesh.length(e))
        .collect();
    if lens.is_empty() {
        (0..mesh.elements.len()).map(|e| mesh.length(e)).sum::<f64>() / mesh.elements.len() as f64
    } else {
        lens.iter().sum::<f64>() / lens.len() as f64
    }
}

/// k for `bem.dt`: as given, or for "auto" the smallest k with β_B = k β_D at least
/// [`bemdem_model::case::CqMethod::beta_floor`] (k = 1 when the DEM's own step reaches it),
/// rounded up to a multiple of 3 for radau2 so that its stage time t_n + Δt_B / 3 falls on a
/// DEM step.
pub fn bem_substeps(case: &Case, mesh: &BoundaryMesh, interface: &[usize], c_p: f64) -> BemStepChoice {
    let beta_d = c_p * case.time.dt / interface_element_length(mesh, interface);
    let method = CqScheme::from(case.bem.cq);
    let (substeps, auto) = match case.bem.dt.given_substeps(case.time.dt) {
        Some(k) => (k, false),
        None => {
            let mut k = ((case.bem.cq.beta_floor() / beta_d) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
            if method == CqScheme::Radau2 && k > 1 {
                k = k.div_ceil(3) * 3;
            }
            (k, true)
        }
    };
    BemStepChoice { substeps, beta: beta_d * substeps as f64, auto }
}

/// How a coupled step solves K u = r on the interface particles' DOFs.
#[derive(Debug, Clone)]
pub enum InterfaceSolver {
    /// K factorised (a conforming interface).
    Dense(DenseLu<f64>),
    /// K = K_D + P^T (w S^(0)) P through its capacitance matrix (a non-conforming interface).
    Projected(ProjectedSolve),
}

impl InterfaceSolver {
    /// u = K^-1 r; `mortar` is the projection of a `Projected` solver.
    pub fn solve(&self, mortar: Option<&MortarProjection>, r: &[f64]) -> Vec<f64> {
        match (self, mortar) {
            (Self::Dense(lu), _) => lu.solve_vec(r),
            (Self::Projected(p), Some(m)) => p.solve(m, r),
            (Self::Projected(_), None) => unreachable!("a projected solver comes with its projection"),
        }
    }

    /// The factors it keeps (what an operator file stores).
    pub fn into_factors(self) -> DenseLu<f64> {
        match self {
            Self::Dense(lu) => lu,
            Self::Projected(p) => p.factors().clone(),
        }
    }
}

/// What a coupled operator file holds beyond a BEM-only one: the interface and its K.
#[derive(Debug, Clone)]
pub struct CouplingData {
    /// Interface nodes, in the order of the condensed DOFs.
    pub interface: Vec<usize>,
    /// Fixed nodes.
    pub fixed: Vec<usize>,
    /// The interface particles ([`CoupledProblem::particles`]).
    pub particles: Vec<usize>,
    /// Interface masses used for K_D, kg, one per particle.
    pub masses: Vec<f64>,
    /// The projection of a non-conforming interface.
    pub mortar: Option<MortarProjection>,
    /// LU factors of K = S^(0) + K_D (eq. 49) on the particles' DOFs, or when non-conforming
    /// of the capacitance matrix of K = P^T S^(0) P + K_D ([`ProjectedSolve`], BEM-sized).
    pub k_lu: DenseLu<f64>,
    /// The unit nodal forces of the loads on the BEM side ([`CoupledProblem::load_forces`]).
    pub load_forces: Vec<Vec<f64>>,
    /// The packing ([`CoupledProblem::packing`]); none in files written before it was kept.
    pub packing: Option<KeptPacking>,
}

/// The DEM's inertia seen by the interface, K_D = diag(m_p / Δt^2) (eq. 43): one entry per
/// interface DOF (x, y of each node), `masses` one per interface node. The one place where
/// K_D is formed: the condensed and the paper couplings and the runner's h_D all use it.
pub fn dem_inertia_diagonal(masses: &[f64], dt: f64) -> Vec<f64> {
    masses.iter().flat_map(|&m| [m / (dt * dt); 2]).collect()
}

/// The LU factors of K = w S^(0) + K_D: eq. (49) for the paper's `InterfaceForce::End`
/// (w = 1), w = 1/2 for `Average` ([`InterfaceForce::weight_of_next`]); `s0` is S^(0),
/// 2m x 2m row-major, `masses` one per interface node.
pub fn coupled_matrix(s0: &[f64], masses: &[f64], dt: f64, force: InterfaceForce) -> Result<DenseLu<f64>> {
    let n = 2 * masses.len();
    let kd = dem_inertia_diagonal(masses, dt);
    // w = 1 multiplies exactly: "end" factorises the paper's K bit for bit.
    let w = force.weight_of_next();
    let k = Mat::<f64>::from_fn(n, n, |i, j| w * s0[i * n + j] + if i == j { kd[i] } else { 0.0 });
    DenseLu::factor(k.as_ref())
}

fn invalid(key: &str, problem: impl Into<String>) -> Error {
    Error::Case { key: key.to_owned(), problem: problem.into() }
}

impl CoupledProblem {
    /// The BEM region of `case`, whose DEM region was packed as `packing`.
    pub fn from_case(case: &Case, packing: &Packing) -> Result<Self> {
        let (mesh, particles, condensation, mortar) = interface_mesh(case, packing)?;
        let region = case
            .region()
            .map_err(|e| invalid("geometry", e.to_string()))?
            .ok_or_else(|| invalid("geometry", "a coupled case needs a DEM region"))?;
        let m = &case.material;
        let all = packing.masses(region.area(), m.density, case.model.thickness);
        let masses = particles.iter().map(|&p| all[p]).collect();
        let mut points = vec![];
        let mut point_probes = vec![];
        for (i, p) in case.probes.iter().enumerate() {
            if let (ProbeKind::Point, Some(At::Point([x, y]))) = (p.kind, p.at) {
                let q = P2::new(x, y);
                if region.contains(q) {
                    continue; // read from the nearest particle
                }
                if mesh.surface_point(q).is_none() {
                    point_probe_inside(&mesh, i, q)?;
                }
                points.push(q);
                point_probes.push(i);
            }
        }
        let material = Elastic::from_young(m.young, m.poisson, m.density);
        let step = bem_substeps(case, &mesh, &condensation.interface, material.c_p());
        let contour = contour_of(case, step.substeps)?;
        let truncation = truncation_times(case, &mesh, material.c_p());
        // The nodes the history couples: the interface's, and under a free surface every node
        // (the condensed S carries the surface's echoes and those of its mesh's ends, which a
        // window over the interface alone leaves to the tail: measured on a shallow tunnel at
        // N = 2400, probes 4 to 17 % off the direct history).
        let nodes: Vec<P2> = if mesh.region == crate::mesh::Region::HalfPlane {
            mesh.nodes.clone()
        } else {
            condensation.interface.iter().map(|&k| mesh.nodes[k]).collect()
        };
        let history = crate::history_tail::plan_of(case, &mesh, &contour, material.c_s(), &nodes, &points)?;
        let (loads, load_forces) = bem_loads(case, &mesh, history)?;
        let bem = BemProblem {
            mesh,
            material,
            thickness: case.model.thickness,
            contour,
            points,
            truncation,
            history,
        };
        Ok(Self {
            bem,
            condensation,
            particles,
            masses,
            mortar,
            point_probes,
            step,
            loads,
            load_forces,
            packing: None,
        })
    }

    /// Packs the case's DEM region and derives its BEM region.
    pub fn generate(case: &Case) -> Result<(Self, Packing)> {
        let region = case
            .region()
            .map_err(|e| invalid("geometry", e.to_string()))?
            .ok_or_else(|| invalid("geometry", "a coupled case needs a DEM region"))?;
        let spec = case.packing_spec().ok_or_else(|| invalid("packing", "a coupled case needs [packing]"))?;
        let packing = generate(&region, &spec).map_err(|e| invalid("packing", e.to_string()))?;
        let mut cp = Self::from_case(case, &packing)?;
        cp.packing = packing_key(&region, &spec).map(|key| KeptPacking {
            key,
            centre: packing.centre.clone(),
            radius: packing.radius.clone(),
            alpha: packing.alpha.clone(),
        });
        Ok((cp, packing))
    }

    /// What the operator file stores for this coupling, with K factorised from S^(0).
    pub fn coupling_data(&self, s0: &[f64]) -> Result<CouplingData> {
        Ok(CouplingData {
            interface: self.condensation.interface.clone(),
            fixed: self.condensation.fixed.clone(),
            particles: self.particles.clone(),
            masses: self.masses.clone(),
            mortar: self.mortar.clone(),
            k_lu: self.k1_matrix(s0)?,
            load_forces: self.load_forces.clone(),
            packing: self.packing.clone(),
        })
    }

    /// K = S^(0) + K_D at Δt_B, the matrix of the paper's step (eq. 49, `interface_force =
    /// "end"`) when the DEM steps with the BEM (k = 1, BDF): its factors, or on a
    /// non-conforming interface those of its capacitance matrix ([`ProjectedSolve`]). A run
    /// with "average" factorises its own (w = 1/2, cheap), so one file serves both. With stages,
    /// K_D repeats over the stage blocks; runs that sub-step or use stages build their own
    /// system, so this is used by k = 1 runs.
    fn k1_matrix(&self, s0: &[f64]) -> Result<DenseLu<f64>> {
        let st = self.method().stages();
        let masses: Vec<f64> = (0..st).flat_map(|_| self.masses.iter().copied()).collect();
        Ok(self.solver_with(s0, &masses, InterfaceForce::End)?.into_factors())
    }

    fn solver_with(&self, s0: &[f64], masses: &[f64], force: InterfaceForce) -> Result<InterfaceSolver> {
        let dt = self.bem.contour.dt;
        match &self.mortar {
            None => Ok(InterfaceSolver::Dense(coupled_matrix(s0, masses, dt, force)?)),
            Some(m) => {
                let w = force.weight_of_next();
                let a: Vec<f64> = s0.iter().map(|x| w * x).collect();
                Ok(InterfaceSolver::Projected(ProjectedSolve::new(m, &a, dem_inertia_diagonal(masses, dt))?))
            }
        }
    }

    /// How a k = 1 step solves K u = r, K = w S^(0) + K_D on the particles' DOFs for `force`
    /// at the BEM's step, `s0` on the interface nodes' DOFs: [`coupled_matrix`], or the
    /// projected structure of a non-conforming interface.
    pub fn solver(&self, s0: &[f64], force: InterfaceForce) -> Result<InterfaceSolver> {
        self.solver_with(s0, &self.masses, force)
    }

    /// [`Self::solver`] for the paper's force from factors an operator file stored
    /// ([`CouplingData::k_lu`]).
    pub fn stored_solver(&self, s0: &[f64], k_lu: DenseLu<f64>) -> Result<InterfaceSolver> {
        match &self.mortar {
            None => Ok(InterfaceSolver::Dense(k_lu)),
            Some(_) => Ok(InterfaceSolver::Projected(ProjectedSolve::from_parts(
                s0,
                dem_inertia_diagonal(&self.masses, self.bem.contour.dt),
                k_lu,
            )?)),
        }
    }

    /// What its assembly samples: the BEM region condensed onto the interface.
    pub fn target(&self) -> Target<'_> {
        Target { loads: &self.load_forces, ..self.bem.target(Some(&self.condensation)) }
    }

    /// Assembles the condensed sequences S_c^(k), P_c^(k) (and G^(k), H^(k) of the whole
    /// boundary when `want.g_and_h`, for the paper path).
    pub fn operators(&self, want: Wanted, progress: &(dyn Fn(usize) + Sync)) -> Result<Operators> {
        crate::fast_history::build_operators(self.target(), self.bem.history, want, progress)
    }

    /// The CQ method name.
    pub fn method(&self) -> CqScheme {
        self.bem.contour.method
    }
}

/// The loads of `case` on the free surface of `mesh` and their unit nodal forces. Their
/// response is assembled over every lag, so a fast history that fits fewer lags than the run
/// has is refused.
fn bem_loads(
    case: &Case,
    mesh: &BoundaryMesh,
    history: Option<crate::history_tail::HistoryPlan>,
) -> Result<(Vec<BemLoad>, Vec<Vec<f64>>)> {
    let on_bem: Vec<(usize, (String, &bemdem_model::case::LoadSection))> =
        case.load.keyed().enumerate().filter(|(_, (_, l))| case.load_on_bem_side(l)).collect();
    if on_bem.is_empty() {
        return Ok((vec![], vec![]));
    }
    if let Some(plan) = history.filter(|p| p.fit_lags < p.steps) {
        return Err(invalid(
            "bem.history_fit_lags",
            format!(
                "{} is on the free surface, whose response the assembly needs at every lag (the run's {}, not {}): leave bem.history_fit_lags out",
                on_bem[0].1.0, plan.steps, plan.fit_lags
            ),
        ));
    }
    let ts = crate::traction_space::TractionSpace::new(mesh);
    let n = crate::assembly::traction_to_force(mesh, &ts, case.model.thickness);
    let n_mat = crate::linalg::row_major(n.as_ref());
    let mut loads = vec![];
    let mut forces = vec![];
    for (index, (key, l)) in on_bem {
        forces.push(crate::boundary_load::unit_nodal_forces(mesh, &n_mat, case.model.thickness, l, &key)?);
        loads.push(BemLoad { key, index, boundary: l.boundary.clone() });
    }
    Ok((loads, forces))
}

/// The BEM mesh, its interface particles and condensation, and the projection of a
/// non-conforming interface.
type InterfaceMesh = (BoundaryMesh, Vec<usize>, Condensation, Option<MortarProjection>);

/// The BEM mesh of a coupled case, the interface particles (in the order of the interface
/// nodes when conforming), the condensation and the projection when not.
fn interface_mesh(case: &Case, packing: &Packing) -> Result<InterfaceMesh> {
    let mut iface: Vec<usize> = packing.lining_on(INTERFACE).map(|n| n.particle).collect();
    if iface.len() < 3 {
        return Err(invalid("geometry", "the interface has fewer than 3 particles: d_ref is too large"));
    }
    match case.geometry {
        Geometry::Rod { length, height, dem_length: Some(d), element_length } => {
            // BEM on [0, length - d], DEM beyond; the interface is the line x = length - d.
            let x0 = length - d;
            let h_el = element_length.unwrap_or(packing.radius[iface[0]] * 2.0);
            iface.sort_by(|&a, &b| packing.centre[a].y.total_cmp(&packing.centre[b].y));
            // Counter-clockwise: bottom (0,0)->(x0,0), interface up, top back, fixed down.
            let mut pts = vec![];
            let mut names = vec![];
            let nb = ((x0 / h_el).round() as usize).max(1);
            for j in 0..nb {
                pts.push(P2::new(x0 * j as f64 / nb as f64, 0.0));
                names.push("bottom".to_owned());
            }
            let first_iface = pts.len();
            for &p in &iface[..iface.len() - 1] {
                pts.push(packing.centre[p]);
                names.push(INTERFACE.to_owned());
            }
            for j in 0..nb {
                pts.push(P2::new(x0 * (1.0 - j as f64 / nb as f64), height));
                names.push("top".to_owned());
            }
            let nl = ((height / h_el).round() as usize).max(1);
            let first_fixed = pts.len(); // index of (0, h)
            for j in 0..nl {
                pts.push(P2::new(0.0, height * (1.0 - j as f64 / nl as f64)));
                names.push("fixed".to_owned());
            }
            let mesh = BoundaryMesh::from_loops(vec![(pts, names)], false)?;
            let mut interface: Vec<usize> = (first_iface..first_iface + iface.len() - 1).collect();
            interface.push(first_iface + iface.len() - 1); // the corner (x0, h) starts the top edge
            let fixed: Vec<usize> = (first_fixed..mesh.node_count()).chain(std::iter::once(0)).collect();
            Ok((mesh, iface, Condensation { interface, fixed }, None))
        }
        Geometry::Cavity { element_length, .. } | Geometry::Domain { element_length, .. } => {
            // The exterior of the interface ring, clockwise: reverse the lining's order.
            iface.reverse();
            let pts: Vec<P2> = iface.iter().map(|&p| packing.centre[p]).collect();
            let n = pts.len();
            let length: f64 = (0..n).map(|i| (pts[(i + 1) % n] - pts[i]).norm()).sum();
            // geometry.element_length: as many BEM elements as fit; conforming when that is
            // one per pair of neighbouring particles (or more).
            let bem_nodes = element_length.map_or(n, |h| ((length / h).round() as usize).max(3));
            let (nodes, mortar) = if bem_nodes >= n {
                (pts, None)
            } else {
                let (nodes, p) = MortarProjection::on_loop(&pts, bem_nodes)?;
                (nodes, Some(p))
            };
            let m = nodes.len();
            let ring = (nodes, vec![INTERFACE.to_owned(); m]);
            // Under a free surface, the half-plane with the ring as its hole (the ring's nodes
            // first): the surface is cut at surface_element_length, else element_length, else
            // the particles' spacing along the interface; a Gmsh mesh's surface keeps its
            // elements unless one of the two lengths is given.
            let mesh = match &case.geometry {
                Geometry::Domain { surface: Some(surface), surface_element_length, mesh, .. } => {
                    let spacing = mesh.is_none().then_some(length / n as f64);
                    let h = surface_element_length.or(element_length).or(spacing);
                    BoundaryMesh::half_plane(surface_chain(case, surface, h)?, vec![ring])
                        .map_err(|e| invalid("geometry.surface", e.to_string()))?
                }
                _ => BoundaryMesh::from_loops(vec![ring], true)?,
            };
            Ok((mesh, iface, Condensation { interface: (0..m).collect(), fixed: vec![] }, mortar))
        }
        _ => Err(invalid(
            "geometry",
            "coupled runs need a rod with dem_length < length, a cavity with outer_radius or a domain with outer",
        )),
    }
}
