//! Coupled BEM-DEM runs (paper §3, DESIGN §5), fast path: the BEM region enters through its
//! condensed interface sequence S_c^(k). One step n -> n+1: the DEM step gives f_D^(n) on the
//! interface particles and advances the others; then
//! (S_c^(0) + K_D) u^(n+1) = h_B + h_D (eq. 49), h_D = f_D^(n) + K_D (2 u^(n) - u^(n-1))
//! (eq. 44), h_B = -sum_{k<=n} S_c^(n+1-k) u^(k), K_D = diag(m_p / Δt^2) (eq. 43).
//! Operators are assembled in memory here; the operator store for coupled cases comes next.

use crate::dem::V2;
use crate::dem::setup::{INTERFACE, build_system};
use crate::probe::{Probe, particle_probes};
use crate::run::{RunResult, RunStats};
use crate::{Error, Result};
use bem_assembler::cq::{Contour, Multistep};
use bem_assembler::kernels::Elastic;
use bem_assembler::linalg::DenseLu;
use bem_assembler::mesh::{BoundaryMesh, P2};
use bem_assembler::operators::{Condensation, build_condensed};
use bemdem_model::case::{Case, Geometry};
use bemdem_model::packing::{Packing, generate};
use faer::Mat;
use std::time::Instant;

/// The BEM mesh of a coupled case, with the interface particles in the order of its
/// interface nodes.
fn bem_mesh(case: &Case, packing: &Packing) -> Result<(BoundaryMesh, Vec<usize>, Condensation)> {
    let mut iface: Vec<usize> = packing.lining_on(INTERFACE).map(|n| n.particle).collect();
    match case.geometry {
        Geometry::Rod { length, height, dem_length: Some(d), element_length } => {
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
            Ok((mesh, iface, Condensation { interface, fixed }))
        }
        Geometry::Cavity { .. } => {
            // The exterior of the interface ring, clockwise: reverse the lining's order.
            iface.reverse();
            let pts: Vec<P2> = iface.iter().map(|&p| packing.centre[p]).collect();
            let n = pts.len();
            let mesh = BoundaryMesh::from_loops(vec![(pts, vec![INTERFACE.to_owned(); n])], true)?;
            Ok((mesh, iface, Condensation { interface: (0..n).collect(), fixed: vec![] }))
        }
        _ => Err(Error::case(
            "geometry",
            "coupled runs need a rod with dem_length < length or a cavity with outer_radius",
        )),
    }
}

/// Runs a coupled case with operators assembled in memory.
pub fn run_coupled(case: &Case) -> Result<RunResult> {
    let t0 = Instant::now();
    let region = case.region()?.ok_or_else(|| Error::case("geometry", "no DEM region"))?;
    let spec = case.packing_spec().ok_or_else(|| Error::case("packing", "a coupled run needs [packing]"))?;
    let packing = generate(&region, &spec)?;
    let mut sys = build_system(case, &packing)?;
    let dt_cr = sys.critical_time_step();
    let (mesh, iface, cond) = bem_mesh(case, &packing)?;
    let m = &case.material;
    let mat = Elastic::from_young(m.young, m.poisson, m.density);
    let method = Multistep::parse(&case.bem.cq).ok_or_else(|| Error::case("bem.cq", "not bdf1 or bdf2"))?;
    let steps = case.time.steps();
    let dt = case.time.dt;
    let contour = Contour::new(method, dt, steps, case.bem.cq_eps);
    let ops = build_condensed(&mesh, &mat, case.model.thickness, &contour, &[], &cond, &|_| {})?;
    let sc = ops.stiffness.view();
    let mi = 2 * iface.len();
    // K = S_c^(0) + K_D, factorised once (eq. 49).
    let kd: Vec<f64> = iface.iter().flat_map(|&p| [sys.particles.mass[p] / (dt * dt); 2]).collect();
    let k = Mat::<f64>::from_fn(mi, mi, |i, j| sc.matrix(0)[i * mi + j] + if i == j { kd[i] } else { 0.0 });
    let lu = DenseLu::factor(k.as_ref())?;
    let probes = particle_probes(case, &sys.particles)?;
    let columns: Vec<String> = probes.iter().flat_map(Probe::columns).collect();
    let setup_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut u: Vec<Vec<f64>> = vec![vec![0.0; mi]];
    let (mut times, mut rows) = (vec![0.0], vec![]);
    let sample = |sys: &crate::dem::DemSystem| {
        let mut row = vec![];
        for p in &probes {
            p.sample(&sys.particles, &mut row);
        }
        row
    };
    rows.push(sample(&sys));
    for n in 0..steps {
        sys.step(); // f_D^(n) of the interface particles is in particles.force
        let un = &u[n];
        let uprev = if n == 0 { vec![0.0; mi] } else { u[n - 1].clone() };
        let mut rhs = vec![0.0; mi];
        for (a, &p) in iface.iter().enumerate() {
            let f = sys.particles.force[p];
            for c in 0..2 {
                let i = 2 * a + c;
                rhs[i] = [f.x, f.y][c] + kd[i] * (2.0 * un[i] - uprev[i]);
            }
        }
        // h_B = -sum_{k=0}^{n} S_c^(n+1-k) u^(k).
        for (kk, uk) in u.iter().enumerate() {
            let s = sc.matrix(n + 1 - kk);
            for i in 0..mi {
                rhs[i] -= s[i * mi..(i + 1) * mi].iter().zip(uk).map(|(a, b)| a * b).sum::<f64>();
            }
        }
        let mut x = Mat::<f64>::from_fn(mi, 1, |i, _| rhs[i]);
        lu.solve_in_place(x.as_mut());
        let next: Vec<f64> = (0..mi).map(|i| x[(i, 0)]).collect();
        for (a, &p) in iface.iter().enumerate() {
            let du = V2::new(next[2 * a], next[2 * a + 1]);
            let old = sys.particles.displacement(p);
            sys.particles.x[p] = sys.particles.x0[p] + du;
            sys.particles.v[p] = (du - old) / dt;
        }
        u.push(next);
        times.push(sys.time());
        rows.push(sample(&sys));
    }
    let step_seconds = t1.elapsed().as_secs_f64();
    let (analytic, errors) = crate::run::analytic_errors(case, &columns, &rows, &times);
    let n = sys.particles.len();
    let stats = RunStats {
        particles: n,
        bonds: sys.particles.initial_bonds.iter().map(|&b| b as usize).sum::<usize>() / 2,
        broken_bonds: 0,
        steps,
        dt,
        dt_critical: dt_cr,
        dt_ratio: dt / dt_cr,
        setup_seconds,
        step_seconds,
        particle_steps_per_second: (n * steps) as f64 / step_seconds.max(1e-12),
    };
    Ok(RunResult {
        columns,
        times,
        rows,
        analytic,
        errors,
        frames: vec![],
        radius: sys.particles.radius.clone(),
        stats,
    })
}
