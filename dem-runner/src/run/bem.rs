//! BEM-only runs (DESIGN §4): the loaded boundary is the BEM boundary; the march of
//! `bem_assembler::march` on the case's CQ operators, probes on boundary nodes (ring,
//! section) and at internal points (eq. 35).

use super::checks::Recorded;
use super::types::OperatorFileUse;
use super::types::{RunResult, RunStats};
use crate::{Error, Result};
use bem_assembler::boundary_load::unit_nodal_forces;
use bem_assembler::history::StackRef;
use bem_assembler::history_tail::TailView;
use bem_assembler::march::{Levels, Prescribed, StackView, internal_history, march, stage_ends};
use bem_assembler::mesh::BoundaryMesh;
use bem_assembler::operators::{Operators, Wanted};
use bem_assembler::problem::BemProblem;
use bem_assembler::store::operator_file::OperatorFile;
use bemdem_model::case::{At, Case, ProbeKind};
use bemdem_model::history::History;
use std::time::Instant;

/// How a probe reads the BEM solution.
enum BemProbe {
    /// Mean u_x of these nodes.
    SectionNodes(Vec<usize>),
    /// Mean radial displacement of these nodes about a centre (the cavity's).
    RingNodes(Vec<usize>, bemdem_model::geometry::P2),
    /// Internal point number k.
    Point(usize),
    /// On a free surface: (1 - t) u_a + t u_b.
    OnSurface(usize, usize, f64),
}

/// Degrees of freedom held at zero: nodes touching a `fixed` element.
pub fn kinds(mesh: &BoundaryMesh) -> Vec<Prescribed> {
    let mut k = vec![Prescribed::Force; 2 * mesh.node_count()];
    for (e, &[a, b]) in mesh.elements.iter().enumerate() {
        if mesh.element_names[e] == "fixed" {
            for n in [a, b] {
                k[2 * n] = Prescribed::Displacement;
                k[2 * n + 1] = Prescribed::Displacement;
            }
        }
    }
    k
}

/// The loads of a BEM-only case: each load's nodal forces for a unit magnitude, with its
/// magnitude and history; the load vector at t is their sum.
struct BoundaryLoads {
    terms: Vec<(Vec<f64>, f64, History)>,
}

impl BoundaryLoads {
    /// Nodal forces of each load of `case` for a unit magnitude: a pressure acts against the
    /// outward normal of the BEM domain (t = -p n), a force along it, spread over its boundary
    /// (t = P / (L t_h) n); N maps the traction-node values to nodal forces.
    fn of(case: &Case, mesh: &BoundaryMesh, n_mat: &[f64]) -> Result<Self> {
        let terms = case
            .load
            .keyed()
            .map(|(key, l)| {
                Ok((
                    unit_nodal_forces(mesh, n_mat, case.model.thickness, l, &key)?,
                    l.magnitude,
                    l.history_at(&key)?,
                ))
            })
            .collect::<Result<_>>()?;
        Ok(Self { terms })
    }

    /// The load vector at `t` into `v` (zero where displacements are prescribed); a single
    /// load is its unit forces times magnitude * history(t).
    fn fill(&self, t: f64, kinds: &[Prescribed], v: &mut [f64]) {
        let g: Vec<f64> = self.terms.iter().map(|(_, mag, h)| mag * h.factor(t)).collect();
        for (d, x) in v.iter_mut().enumerate() {
            *x = if kinds[d] == Prescribed::Force {
                let mut f = self.terms[0].0[d] * g[0];
                for ((unit, _, _), g) in self.terms.iter().zip(&g).skip(1) {
                    f += unit[d] * g;
                }
                f
            } else {
                0.0
            };
        }
    }
}

fn probes(case: &Case, mesh: &BoundaryMesh) -> Result<(Vec<String>, Vec<BemProbe>)> {
    let (mut cols, mut out, mut point) = (vec![], vec![], 0);
    let tol = 1e-6 * mesh.nodes.iter().map(|p| p.norm()).fold(1.0, f64::max);
    for (i, p) in case.probes.iter().enumerate() {
        match (p.kind, p.at, p.radius) {
            (ProbeKind::Section, Some(At::X(x)), _) => {
                let ids: Vec<usize> =
                    (0..mesh.node_count()).filter(|&n| (mesh.nodes[n].x - x).abs() < tol).collect();
                if ids.is_empty() {
                    return Err(Error::case(
                        format!("probe[{i}].at"),
                        format!("no boundary node lies on x = {x}"),
                    ));
                }
                cols.push(format!("{}.ux", p.name));
                out.push(BemProbe::SectionNodes(ids));
            }
            (ProbeKind::Ring, _, Some(r)) => {
                let o = case.geometry.centre();
                let ids: Vec<usize> = (0..mesh.node_count())
                    .filter(|&n| ((mesh.nodes[n] - o).norm() - r).abs() < tol)
                    .collect();
                if ids.is_empty() {
                    return Err(Error::case(
                        format!("probe[{i}].radius"),
                        format!("no boundary node lies on r = {r}"),
                    ));
                }
                cols.push(format!("{}.ur", p.name));
                out.push(BemProbe::RingNodes(ids, o));
            }
            (ProbeKind::Point, Some(At::Point([x, y])), _) => {
                cols.push(format!("{}.ux", p.name));
                cols.push(format!("{}.uy", p.name));
                // The same rule as the problem's internal points (which leave these out).
                if let Some((e, t)) = mesh.surface_point(bemdem_model::geometry::P2::new(x, y)) {
                    let [a, b] = mesh.elements[e];
                    out.push(BemProbe::OnSurface(a, b, t));
                } else {
                    out.push(BemProbe::Point(point));
                    point += 1;
                }
            }
            _ => return Err(Error::case(format!("probe[{i}]"), "kind and position do not match")),
        }
    }
    Ok((cols, out))
}

/// A BEM-only march of a Runge-Kutta CQ (DESIGN §4; Lubich and Ostermann 1993): the unknowns
/// of step n are the stage values U_n (stage-major, `stages` blocks of the DOFs) at
/// t_n + c_i Δt, solved from sum_j W_j U_{n-j} = F_n with the stage blocks W_j of the stored
/// sequence; the scheme is stiffly accurate (c_s = 1), so u(t_{n+1}) is U_n's last stage.
/// Returns the boundary and internal-point displacements at the N + 1 step ends.
#[allow(clippy::too_many_arguments)]
fn march_stages(
    scheme: bem_assembler::cq::CqScheme,
    ops: OperatorViews<'_>,
    kinds: &[Prescribed],
    loads: &BoundaryLoads,
    steps: usize,
    dt: f64,
    points: bool,
) -> Result<(Levels, Levels)> {
    let (st, m) = (scheme.stages(), kinds.len());
    let (_, nodes) = scheme.butcher();
    let stage_kinds: Vec<Prescribed> = (0..st).flat_map(|_| kinds.iter().copied()).collect();
    let stages = march(ops.stiffness, ops.tails.map(|t| t.0), &stage_kinds, steps - 1, |n, v| {
        for (i, &c) in nodes.iter().enumerate() {
            loads.fill((n as f64 + c) * dt, kinds, &mut v[i * m..(i + 1) * m]);
        }
    })?;
    let u = stage_ends(&stages, m);
    let ui = if points {
        stage_ends(&internal_history(ops.probes, ops.tails.map(|t| t.1), &stages), ops.probes.rows / st)
    } else {
        vec![vec![]; steps + 1]
    };
    Ok((u, ui))
}

/// The smallest β = c_p Δt / element length at which each Radau IIA scheme was seen stable on
/// rod-bem.toml on 0.0625 m elements (radau2 fine at 0.41, a growing mode at 0.21; radau3 fine
/// at 0.83, growing at 0.41): below, the collocation BEM's spurious high-frequency modes are not
/// damped enough.
fn radau_beta_floor(scheme: bem_assembler::cq::CqScheme) -> f64 {
    match scheme {
        bem_assembler::cq::CqScheme::Radau2 => 0.4,
        bem_assembler::cq::CqScheme::Radau3 => 0.8,
        _ => 0.0,
    }
}

/// A notice when a Radau IIA run's β is below what was seen stable.
fn low_beta_notice(problem: &BemProblem) -> Vec<String> {
    let (scheme, beta) = (problem.contour.method, problem.beta());
    let floor = radau_beta_floor(scheme);
    if beta < floor {
        vec![format!(
            "β = c_p Δt / element length = {beta:.2} is below {floor} for {}: growing spurious modes were measured there (raise time.dt or coarsen the mesh, or use a smaller-stage scheme)",
            scheme.name()
        )]
    } else {
        vec![]
    }
}

/// The operator sequences a BEM-only run reads, in memory or memory-mapped.
#[derive(Debug, Clone, Copy)]
pub struct OperatorViews<'a> {
    /// S^(k), in single precision for a history built so.
    pub stiffness: StackRef<'a>,
    /// P^(k).
    pub probes: StackView<'a>,
    /// N, row-major.
    pub traction_to_force: &'a [f64],
    /// A fast history's tails of S and P.
    pub tails: Option<(TailView<'a>, TailView<'a>)>,
}

impl<'a> From<&'a Operators> for OperatorViews<'a> {
    fn from(o: &'a Operators) -> Self {
        Self {
            stiffness: o.history_weights(),
            probes: o.probes_view(),
            traction_to_force: &o.traction_to_force,
            tails: o.tail_views(),
        }
    }
}

impl<'a> From<&'a OperatorFile> for OperatorViews<'a> {
    fn from(o: &'a OperatorFile) -> Self {
        Self {
            stiffness: o.history_weights(),
            probes: o.probes_view(),
            traction_to_force: &o.traction_to_force,
            tails: o.tail_views(),
        }
    }
}

/// Runs a BEM-only case on operators built in memory.
pub fn run_bem(case: &Case) -> Result<RunResult> {
    let t0 = Instant::now();
    let problem = BemProblem::from_case(case)?;
    let ops = problem.operators(Wanted { g_and_h: false }, &|_| {})?;
    run_bem_with(case, &problem, (&ops).into(), t0)
}

/// Runs a BEM-only case on the operators of an operator file, refused if they were built
/// for something else.
pub fn run_bem_from_file(case: &Case, path: &std::path::Path) -> Result<RunResult> {
    let t0 = Instant::now();
    let problem = BemProblem::from_case(case)?;
    let mut file = OperatorFile::open(path)?;
    file.check_matches(&problem)?;
    file.use_steps(case.time.steps())?;
    let mut result = run_bem_with(case, &problem, (&file).into(), t0)?;
    file.unchanged()?;
    result.stats.operator_file = Some(OperatorFileUse::of(&file));
    Ok(result)
}

/// The tails of S and P with S's far lags summed as `bem.history_sum` says (P's full
/// convolution after the march sums its own way).
pub(super) fn summed_as_case<'a>(
    case: &Case,
    tails: Option<(TailView<'a>, TailView<'a>)>,
) -> Option<(TailView<'a>, TailView<'a>)> {
    let fft = case.bem.history_by_fft();
    tails.map(|(s, p)| (s.summed_by_fft(fft), p))
}

/// Runs a BEM-only case on given operators.
pub fn run_bem_with(
    case: &Case,
    problem: &BemProblem,
    mut ops: OperatorViews<'_>,
    t0: Instant,
) -> Result<RunResult> {
    ops.tails = summed_as_case(case, ops.tails);
    let mesh = &problem.mesh;
    let setup_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let kinds = kinds(mesh);
    let loads = BoundaryLoads::of(case, mesh, ops.traction_to_force)?;
    let (dt, steps) = (case.time.dt, case.time.steps());
    let scheme = problem.contour.method;
    let (u, ui) = if scheme.stages() == 1 {
        let u = march(ops.stiffness, ops.tails.map(|t| t.0), &kinds, steps, |n, v| {
            loads.fill(n as f64 * dt, &kinds, v)
        })?;
        let ui = if problem.points.is_empty() {
            vec![vec![]; u.len()]
        } else {
            internal_history(ops.probes, ops.tails.map(|t| t.1), &u)
        };
        (u, ui)
    } else {
        march_stages(scheme, ops, &kinds, &loads, steps, dt, !problem.points.is_empty())?
    };
    let (columns, plist) = probes(case, mesh)?;
    let rows: Vec<Vec<f64>> = (0..=steps)
        .map(|n| {
            let mut row = vec![];
            for p in &plist {
                match p {
                    BemProbe::SectionNodes(ids) => {
                        row.push(ids.iter().map(|&k| u[n][2 * k]).sum::<f64>() / ids.len() as f64)
                    }
                    BemProbe::RingNodes(ids, o) => row.push(
                        ids.iter()
                            .map(|&k| {
                                let d = (mesh.nodes[k] - o).normalize();
                                u[n][2 * k] * d.x + u[n][2 * k + 1] * d.y
                            })
                            .sum::<f64>()
                            / ids.len() as f64,
                    ),
                    BemProbe::Point(k) => {
                        row.push(ui[n][2 * k]);
                        row.push(ui[n][2 * k + 1]);
                    }
                    BemProbe::OnSurface(a, b, t) => {
                        for c in 0..2 {
                            row.push((1.0 - t) * u[n][2 * a + c] + t * u[n][2 * b + c]);
                        }
                    }
                }
            }
            row
        })
        .collect();
    let times: Vec<f64> = (0..=steps).map(|n| n as f64 * dt).collect();
    let step_seconds = t1.elapsed().as_secs_f64();
    let stats = RunStats::bem_only(steps, dt, setup_seconds, step_seconds);
    Recorded { columns, times, rows, frames: vec![], radius: vec![], breaks: vec![], stress_probes: vec![] }
        .finish(case, stats, [low_beta_notice(problem), truncation_notice(case, problem)].concat())
}

/// A run past the time the truncated free surface is felt at a probe (issue 14).
pub(super) fn truncation_notice(case: &Case, problem: &BemProblem) -> Vec<String> {
    let duration = case.time.duration;
    problem
        .truncation
        .iter()
        .filter(|(_, t)| duration > *t)
        .map(|(probe, t)| {
            format!(
                "probe {probe}: after t = {t:.4} s waves come back from the ends of the free surface's mesh (the run goes to {duration} s): lengthen geometry.surface for later times"
            )
        })
        .collect()
}
