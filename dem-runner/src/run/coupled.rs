//! Coupled BEM-DEM runs (paper §3, DESIGN §5). One step n -> n+1: the DEM step gives
//! f_D^(n) on the interface particles (contact plus external forces, left in
//! `particles.force`) and advances all the others; then the BEM stepper of
//! [`bem_assembler::coupled_march`] solves (S^(0) + K_D) u^(n+1) = h_B + h_D (eq. 49),
//! h_D = f_D^(n) + K_D (2 u^(n) - u^(n-1)) (eq. 44), K_D = diag(m_p / Δt^2) (eq. 43), and the
//! interface particles move to u^(n+1) with the velocity of eq. (5). That is
//! `bem.interface_force = "end"`; the default "average" solves (S^(0) / 2 + K_D) u^(n+1) =
//! h_B / 2 + h_D - f_B^(n-1) / 2 ([`bem_assembler::coupled_march::ForceRule`]).
//!
//! The operators come from an operator file (memory-mapped, checked against the case) or
//! are assembled in memory when no file is given.

use super::checkpoint::{MarchState, Snapshot, read_checkpoint, write_checkpoint};
use super::checks::{
    FrameSchedule, FrameTaker, LoadWork, Recorded, check_finite, checkpoint, checkpoint_due,
};
use super::multirate::{MAX_CORRECTIONS, March, Marched, MultirateCoupling, Substeps, sensitivity};
use super::types::{
    BemStepStats, CoupledTimings, CouplingPath, HistoryTimes, HistoryUse, OperatorFileUse, RunOptions,
    RunResult, RunStats,
};
use crate::probe::{Probe, particle_probes};
use crate::{Error, Result};
use bem_assembler::boundary_load::load_levels;
use bem_assembler::coupled_march::{FastCoupling, InterfaceStepper, LoadForcing, PaperCoupling};
use bem_assembler::coupled_problem::{CoupledProblem, InterfaceSolver, dem_inertia_diagonal};
use bem_assembler::history::StackRef;
use bem_assembler::history_tail::TailView;
use bem_assembler::march::{StackView, internal_history, stage_ends};
use bem_assembler::mortar::InterfaceTransfer;
use bem_assembler::operators::{Operators, Wanted};
use bem_assembler::store::operator_file::OperatorFile;
use bemdem_dem::setup::build_system;
use bemdem_dem::{DemSystem, V2};
use bemdem_model::case::{Case, InterfaceForce};
use bemdem_model::packing::Packing;
use std::time::Instant;

/// Where the BEM operators of a run live.
enum Source {
    Memory(Box<Operators>),
    File(Box<OperatorFile>),
}

/// Borrowed views of the operators a coupled run steps.
struct Views<'a> {
    /// S^(k), in single precision for a history built so.
    s: StackRef<'a>,
    p: StackView<'a>,
    g_and_h: Option<(StackView<'a>, StackView<'a>)>,
    n_mat: &'a [f64],
    /// A fast history's tails of S and P.
    tails: Option<(TailView<'a>, TailView<'a>)>,
    /// The response L^(k), Q^(k) to the loads on the BEM side.
    loads: Option<(StackView<'a>, StackView<'a>)>,
}

impl Source {
    fn views(&self) -> Views<'_> {
        match self {
            Self::Memory(ops) => Views {
                s: ops.history_weights(),
                p: ops.probes_view(),
                g_and_h: ops.g_and_h.as_ref().map(|(g, h)| (g.view(), h.view())),
                n_mat: &ops.traction_to_force,
                tails: ops.tail_views(),
                loads: ops.loads.as_ref().map(|l| (l.stiffness.view(), l.probes.view())),
            },
            Self::File(f) => Views {
                s: f.history_weights(),
                p: f.probes_view(),
                g_and_h: f.g_and_h_views(),
                n_mat: &f.traction_to_force,
                tails: f.tail_views(),
                loads: f.load_views(),
            },
        }
    }
}

/// Opens the operator file of a coupled case, or assembles the operators, and returns them
/// with the factors of K for the case's interface masses; notices go to `notices`.
fn operators(
    cp: &CoupledProblem,
    force: InterfaceForce,
    opts: &RunOptions,
    notices: &mut Vec<String>,
) -> Result<(Source, Option<InterfaceSolver>)> {
    if opts.coupling == CouplingPath::Paper && cp.mortar.is_some() {
        return Err(Error::case(
            "--coupling paper",
            "the paper's path couples one particle to each BEM node; this case's interface is non-conforming (geometry.element_length): use the fast path",
        ));
    }
    if opts.coupling == CouplingPath::Paper && !cp.loads.is_empty() {
        return Err(Error::case(
            "--coupling paper",
            format!(
                "the paper's path has no loads on the BEM side; {} is on the free surface: use the fast path",
                cp.loads[0].key
            ),
        ));
    }
    // A sub-stepped or staged march builds its own system (multirate.rs).
    let paper_step = !sub_stepped(cp);
    match &opts.operators {
        Some(path) => {
            let mut file = OperatorFile::open(path)?;
            file.check_matches_coupled(cp)?;
            file.use_steps(cp.bem.contour.steps)?;
            let stored = file.coupling.as_ref().expect("checked: a coupled file");
            let worst = stored
                .masses
                .iter()
                .zip(&cp.masses)
                .map(|(a, b)| (a - b).abs() / a.abs().max(b.abs()))
                .fold(0.0, f64::max);
            let k = if !paper_step {
                None
            } else if force != InterfaceForce::End {
                // The file's K is eq. 49's (w = 1): factorise w S^(0) + K_D here.
                Some(cp.solver(file.stiffness_view().matrix(0), force)?)
            } else if worst == 0.0 {
                Some(cp.stored_solver(file.stiffness_view().matrix(0), stored.k_lu.clone())?)
            } else {
                notices.push(format!(
                    "the interface masses differ from those of {} (largest relative difference {worst:.2e}): refactorising K = S^(0) + K_D",
                    path.display()
                ));
                Some(cp.solver(file.stiffness_view().matrix(0), force)?)
            };
            if opts.coupling == CouplingPath::Paper && file.g_and_h.is_none() {
                return Err(Error::case(
                    "--coupling paper",
                    format!("{} has no G, H stacks (it was built with --no-g-h)", path.display()),
                ));
            }
            Ok((Source::File(Box::new(file)), k))
        }
        None => {
            let want = Wanted { g_and_h: opts.coupling == CouplingPath::Paper };
            let ops = cp.operators(want, &|_| {})?;
            let k = paper_step.then(|| cp.solver(ops.stiffness.view().matrix(0), force)).transpose()?;
            Ok((Source::Memory(Box::new(ops)), k))
        }
    }
}

/// A probe of a coupled run: over particles, or at an internal point of the BEM region.
enum CoupledProbe {
    Particles(Probe),
    Bem { name: String, point: usize },
}

/// The probes of a coupled case in the case's order, and their column names.
fn coupled_probes(
    case: &Case,
    sys: &DemSystem,
    cp: &CoupledProblem,
) -> Result<(Vec<CoupledProbe>, Vec<String>)> {
    let mut probes = vec![];
    let mut dem_probes = particle_probes(case, sys.particles(), &cp.point_probes)?.into_iter();
    for (i, p) in case.probes.iter().enumerate() {
        match cp.point_probes.iter().position(|&k| k == i) {
            Some(point) => probes.push(CoupledProbe::Bem { name: p.name.clone(), point }),
            None => probes.push(CoupledProbe::Particles(dem_probes.next().expect("one per DEM probe"))),
        }
    }
    let columns = probes
        .iter()
        .flat_map(|p| match p {
            CoupledProbe::Particles(p) => p.columns(),
            CoupledProbe::Bem { name, .. } => vec![format!("{name}.ux"), format!("{name}.uy")],
        })
        .collect();
    Ok((probes, columns))
}

/// The energy the interface particles give the BEM region in one step: the BEM's force on
/// them is f_B^(n+1) = K_D (u^(n+1) - 2 u^(n) + u^(n-1)) - f_D^(n) (the interface equation, eq.
/// 43, solved for it), and they do the work -f_B^(n+1) . (u^(n+1) - u^(n-1)) / 2 on it, the
/// pairing under which their kinetic energy at half steps balances exactly.
pub(super) fn bem_work(
    sys: &DemSystem,
    iface: &[usize],
    kd: &[f64],
    (u_prev, un, next): (&[f64], &[f64], &[f64]),
) -> f64 {
    let mut w = 0.0;
    for (a, &p) in iface.iter().enumerate() {
        let f = sys.particles().force[p];
        for (d, f_d) in [(2 * a, f.x), (2 * a + 1, f.y)] {
            let f_b = kd[d] * (next[d] - 2.0 * un[d] + u_prev[d]) - f_d;
            w -= f_b * (next[d] - u_prev[d]) * 0.5;
        }
    }
    w
}

/// The right-hand side of the interface equation (eq. 43): h_D = f_D + K_D (2 u^(n) - u^(n-1))
/// per interface particle, with f_D the DEM contact forces on it.
fn interface_load(sys: &DemSystem, iface: &[usize], kd: &[f64], un: &[f64], u_prev: &[f64]) -> Vec<f64> {
    let mut h_d = vec![0.0; kd.len()];
    for (a, &p) in iface.iter().enumerate() {
        let f = sys.particles().force[p];
        h_d[2 * a] = f.x + kd[2 * a] * (2.0 * un[2 * a] - u_prev[2 * a]);
        h_d[2 * a + 1] = f.y + kd[2 * a + 1] * (2.0 * un[2 * a + 1] - u_prev[2 * a + 1]);
    }
    h_d
}

/// a += b, level by level (the levels of `b` past those of `a` are left out).
fn add_levels(a: &mut [Vec<f64>], b: &[Vec<f64>]) {
    for (x, y) in a.iter_mut().zip(b) {
        x.iter_mut().zip(y).for_each(|(x, y)| *x += y);
    }
}

/// Writes the internal-point displacements `u_int` (one row per level) into the probe columns
/// of the BEM point probes.
fn fill_internal_points(probes: &[CoupledProbe], rows: &mut [Vec<f64>], u_int: &[Vec<f64>]) {
    let mut col = 0;
    for p in probes {
        match p {
            CoupledProbe::Particles(p) => col += p.columns().len(),
            CoupledProbe::Bem { point, .. } => {
                for (row, ui) in rows.iter_mut().zip(u_int) {
                    row[col] = ui[2 * point];
                    row[col + 1] = ui[2 * point + 1];
                }
                col += 2;
            }
        }
    }
}

/// The loads on the BEM side at the levels of the BEM's history
/// ([`bem_assembler::boundary_load::load_levels`]), none without such loads.
fn bem_load_levels(case: &Case, cp: &CoupledProblem) -> Result<Vec<Vec<f64>>> {
    if cp.loads.is_empty() {
        return Ok(vec![]);
    }
    let all = case.load.all();
    let terms: Vec<(f64, bemdem_model::history::History)> = cp
        .loads
        .iter()
        .map(|l| Ok((all[l.index].magnitude, all[l.index].history_at(&l.key)?)))
        .collect::<Result<_>>()?;
    let factors = |t: f64| terms.iter().map(|(m, h)| m * h.factor(t)).collect::<Vec<f64>>();
    let c = &cp.bem.contour;
    Ok(load_levels(factors, c.dt, &cp.method().butcher().1, c.steps))
}

/// Whether the run sub-steps the DEM or marches stages (else it is the paper's step).
fn sub_stepped(cp: &CoupledProblem) -> bool {
    cp.step.substeps > 1 || cp.method().stages() > 1
}

/// The BEM step of a run, before any sub-stepping is counted.
fn bem_step_stats(cp: &CoupledProblem) -> BemStepStats {
    BemStepStats {
        substeps: cp.step.substeps,
        dt: cp.bem.contour.dt,
        beta: cp.step.beta,
        auto: cp.step.auto,
        cq: cp.method().name().into(),
        ..Default::default()
    }
}

/// Runs a coupled case on its packing.
pub fn run_coupled(case: &Case, packing: &Packing, opts: &RunOptions, t0: Instant) -> Result<RunResult> {
    let cp = CoupledProblem::from_case(case, packing)?;
    let mut sys = build_system(case, packing)?;
    let dt_cr = sys.critical_time_step();
    let dt = case.time.dt;
    if dt > dt_cr && !opts.allow_unstable {
        return Err(Error::Unstable { dt, dt_cr, ratio: dt / dt_cr });
    }
    debug_assert!(cp.particles.iter().zip(&cp.masses).all(|(&p, &m)| sys.particles().mass[p] == m));
    let (probes, columns) = coupled_probes(case, &sys, &cp)?;
    let t_ops = Instant::now();
    let mut notices = super::bem::truncation_notice(case, &cp.bem);
    let (source, k) = operators(&cp, case.bem.interface_force, opts, &mut notices)?;
    let mut views = source.views();
    views.tails = super::bem::summed_as_case(case, views.tails);
    let mut timings = CoupledTimings { operators: t_ops.elapsed().as_secs_f64(), ..Default::default() };
    let steps = case.time.steps();
    let schedule = FrameSchedule::new(case.output.frames, steps);
    let setup_seconds = t0.elapsed().as_secs_f64();
    let iface = &cp.particles;
    let kd = dem_inertia_diagonal(&cp.masses, dt);
    let sample = |sys: &DemSystem, rows: &mut Vec<Vec<f64>>| {
        let mut row = vec![];
        for p in &probes {
            match p {
                CoupledProbe::Particles(p) => p.sample(sys.particles(), &mut row),
                CoupledProbe::Bem { .. } => row.extend([0.0, 0.0]), // filled in after the run
            }
        }
        rows.push(row);
    };
    let (mut times, mut rows) = (vec![0.0], vec![]);
    let frame = FrameTaker::new(
        case,
        probes.iter().filter_map(|p| match p {
            CoupledProbe::Particles(p) => Some(p),
            CoupledProbe::Bem { .. } => None,
        }),
    );
    let fingerprint = crate::output::fingerprint(&case.to_toml());
    if sub_stepped(&cp) {
        let sub =
            Substeps { k: cp.step.substeps, nodes: cp.method().butcher().1, force: case.bem.interface_force };
        let steps = cp.bem.contour.steps * sub.k;
        if opts.coupling == CouplingPath::Paper {
            return Err(Error::case(
                "--coupling paper",
                format!(
                    "the paper's path steps the BEM with the DEM by BDF (k = 1); this case's BEM steps k = {} DEM steps by {}: use the fast path",
                    sub.k,
                    cp.method().name()
                ),
            ));
        }
        let t_sens = Instant::now();
        let link = InterfaceTransfer(cp.mortar.as_ref());
        let sens = sensitivity(&mut sys, iface, &kd, &sub, (link, views.s.rows() / sub.stages()))?;
        let stats =
            BemStepStats { sensitivity_seconds: t_sens.elapsed().as_secs_f64(), ..bem_step_stats(&cp) };
        let st = sub.stages();
        // A multistep march's levels are the step ends (t_1 first); its loads start at t_0.
        let offset = usize::from(st == 1);
        let p_levels = bem_load_levels(case, &cp)?;
        let forcing = views.loads.map(|(l, _)| LoadForcing::new(l, &p_levels, offset)).unwrap_or_default();
        // The history's making (an FFT history makes its spectra then) counts as BEM time.
        let t_make = Instant::now();
        let mut bem = MultirateCoupling::new(views.s, views.tails.map(|t| t.0), sub, sens, stats, link)?
            .with_loads(forcing);
        let make_seconds = t_make.elapsed().as_secs_f64();
        let march = March {
            opts,
            iface,
            kd: &kd,
            schedule: &schedule,
            frame: &frame,
            steps,
            dt_ratio: dt / dt_cr,
            fingerprint: &fingerprint,
        };
        let setup_seconds = t0.elapsed().as_secs_f64() - make_seconds;
        let Marched { times, mut rows, frames, start } = march.run(&mut sys, &mut bem, &sample)?;
        timings.dem = bem.dem_seconds;
        timings.bem = make_seconds + bem.total_seconds - bem.dem_seconds;
        let mut spent = HistoryTimes { made: make_seconds, sums: bem.history_seconds(), internal: 0.0 };
        if !cp.point_probes.is_empty() {
            let t_bem = Instant::now();
            let stages = internal_history(views.p, views.tails.map(|t| t.1), bem.stage_levels());
            let mut u_int = stage_ends(&stages, views.p.rows / st);
            if let Some((_, q)) = views.loads {
                let from_loads = internal_history(q, None, &p_levels);
                let from_loads = if st == 1 { from_loads } else { stage_ends(&from_loads, q.rows / st) };
                add_levels(&mut u_int, &from_loads);
            }
            fill_internal_points(&probes, &mut rows, &u_int);
            spent.internal = t_bem.elapsed().as_secs_f64();
            timings.bem += spent.internal;
        }
        let step_seconds = timings.dem + timings.bem;
        let mut stats =
            RunStats::of(&sys, steps, dt_cr, setup_seconds, step_seconds, timings.dem, Some(timings));
        stats.resumed_from = opts.resume.is_some().then_some(start);
        stats.bem_step = Some(bem.stats.clone());
        let tail = views.tails.as_ref().map(|t| &t.0);
        stats.history = Some(HistoryUse::of(views.s, tail, bem.history_spectra_bytes(), spent));
        if bem.stats.unconverged_steps > 0 {
            notices.push(format!(
                "{} of {} BEM steps ended with the stage forces and the DEM positions apart by up to {:.1e} of the largest force after {MAX_CORRECTIONS} corrections (a strongly nonlinear interface: lower bem.dt)",
                bem.stats.unconverged_steps,
                cp.bem.contour.steps,
                bem.stats.largest_gap
            ));
        }
        return finish(case, &sys, &frame, &source, stats, (columns, times, rows, frames), notices);
    }
    let k = k.expect("the paper's step has its K");
    let p_levels = bem_load_levels(case, &cp)?;
    // The history's making (an FFT history makes its spectra then) counts as BEM time.
    let t_make = Instant::now();
    let mut stepper: Box<dyn InterfaceStepper + '_> = match (opts.coupling, views.g_and_h) {
        (CouplingPath::Fast, _) => {
            let tail = views.tails.map(|t| t.0);
            let forcing = views.loads.map(|(l, _)| LoadForcing::new(l, &p_levels, 0)).unwrap_or_default();
            let stepper = FastCoupling::new(views.s, tail, k, case.bem.interface_force, cp.mortar.as_ref())?;
            Box::new(stepper.with_loads(forcing))
        }
        (CouplingPath::Paper, Some((g, h))) => Box::new(PaperCoupling::new(
            g,
            h,
            views.n_mat,
            &cp.condensation,
            &cp.masses,
            dt,
            case.bem.interface_force,
        )?),
        (CouplingPath::Paper, None) => unreachable!("checked when the operators were loaded"),
    };
    let make_seconds = t_make.elapsed().as_secs_f64();
    timings.bem += make_seconds;
    let mut frames = vec![];
    let (start, mut work, mut into_bem, mut u_prev) = match &opts.resume {
        Some(path) => {
            let ck = read_checkpoint(path, &fingerprint)?;
            let march =
                ck.march.ok_or_else(|| Error::case("--resume", "the checkpoint is of a DEM-only run"))?;
            sys.restore(ck.dem)?;
            stepper.resume(march.stepper)?;
            (times, rows, frames) = (ck.times, ck.rows, ck.frames);
            (ck.step, LoadWork::resumed(&sys, ck.work)?, march.into_bem, march.u_prev)
        }
        None => {
            if schedule.at_start() {
                frames.push(frame.take(&sys, 0.0, 0.0));
            }
            sample(&sys, &mut rows);
            (0, LoadWork::new(&sys), 0.0, vec![0.0; kd.len()])
        }
    };
    for n in start..steps {
        checkpoint(opts, n, steps)?;
        check_finite(&sys, n, dt / dt_cr, true)?;
        let t_dem = Instant::now();
        sys.step();
        timings.dem += t_dem.elapsed().as_secs_f64();
        let t_bem = Instant::now();
        let un = stepper.interface_levels()[n].clone();
        let next = stepper.step(&interface_load(&sys, iface, &kd, &un, &u_prev));
        timings.bem += t_bem.elapsed().as_secs_f64();
        work.after_step(&sys);
        into_bem += bem_work(&sys, iface, &kd, (&u_prev, &un, &next));
        for (a, &p) in iface.iter().enumerate() {
            sys.move_coupled(p, V2::new(next[2 * a], next[2 * a + 1]));
        }
        u_prev = un;
        times.push(sys.time());
        sample(&sys, &mut rows);
        if schedule.after_step(n) {
            frames.push(frame.take(&sys, work.work, into_bem));
        }
        if let Some(plan) = checkpoint_due(opts, n + 1, steps) {
            let march = Some(MarchState { stepper: stepper.saved(), u_prev: u_prev.clone(), into_bem });
            let (times, rows, frames) = (&times, &rows, &frames);
            let ck = Snapshot {
                case_fingerprint: &fingerprint,
                dem: &sys,
                times,
                rows,
                frames,
                work: work.state(),
                march,
            };
            write_checkpoint(&plan.path, &ck)?;
        }
    }
    // Internal points of the BEM region: u_int^(n) = sum_k P^(n-k) u_I^(k) (eq. 35).
    let mut spent = HistoryTimes { made: make_seconds, sums: stepper.history_seconds(), internal: 0.0 };
    if !cp.point_probes.is_empty() {
        let t_bem = Instant::now();
        let mut u_int = internal_history(views.p, views.tails.map(|t| t.1), stepper.bem_levels());
        if let Some((_, q)) = views.loads {
            add_levels(&mut u_int, &internal_history(q, None, &p_levels));
        }
        fill_internal_points(&probes, &mut rows, &u_int);
        spent.internal = t_bem.elapsed().as_secs_f64();
        timings.bem += spent.internal;
    }
    let step_seconds = timings.dem + timings.bem;
    let mut stats = RunStats::of(&sys, steps, dt_cr, setup_seconds, step_seconds, timings.dem, Some(timings));
    stats.resumed_from = opts.resume.is_some().then_some(start);
    stats.bem_step = Some(bem_step_stats(&cp));
    if opts.coupling == CouplingPath::Fast {
        let spectra = stepper.history_spectra_bytes();
        stats.history = Some(HistoryUse::of(views.s, views.tails.as_ref().map(|t| &t.0), spectra, spent));
    }
    finish(case, &sys, &frame, &source, stats, (columns, times, rows, frames), notices)
}

/// The probe columns, times, rows and frames a coupled march recorded.
type Record = (Vec<String>, Vec<f64>, Vec<Vec<f64>>, Vec<super::types::Frame>);

/// The result of either march: operators read from a file that changed meanwhile cannot be
/// trusted, so the file is checked before the record becomes a result.
fn finish(
    case: &Case,
    sys: &DemSystem,
    frame: &FrameTaker,
    source: &Source,
    mut stats: RunStats,
    (columns, times, rows, frames): Record,
    notices: Vec<String>,
) -> Result<RunResult> {
    if let Source::File(file) = source {
        file.unchanged()?;
        stats.operator_file = Some(OperatorFileUse::of(file));
    }
    let (breaks, stress_probes) = (sys.breaks().to_vec(), frame.probe_names());
    let radius = sys.particles().radius.clone();
    Recorded { columns, times, rows, frames, radius, breaks, stress_probes }.finish(case, stats, notices)
}
