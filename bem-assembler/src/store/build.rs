//! From a case to the contents of its operator file: the one assembly path shared by
//! `bem-assembler build`, the runner's demo cache and the tests.

use super::operator_file::{coupled_fingerprint, fingerprint, write};
use crate::Result;
use crate::coupled_problem::CoupledProblem;
use crate::coupled_problem::CouplingData;
use crate::operators::{Operators, Wanted};
use crate::problem::BemProblem;
use bemdem_model::case::Case;
use std::path::Path;

/// What a case's operator file holds, assembled.
#[derive(Debug)]
pub struct Assembled {
    /// The store id: the fingerprint of the geometry, material and contour.
    pub id: String,
    /// The BEM region.
    pub problem: BemProblem,
    /// The coupled problem, for a case with `[packing]`.
    pub coupled: Option<CoupledProblem>,
    /// The CQ operators.
    pub ops: Operators,
    /// Interface data and factors of K, for a coupled case.
    pub coupling: Option<CouplingData>,
}

/// The BEM region of a case and, for a coupled case, its coupled problem (the packing is
/// generated to find the interface nodes), with the store id.
pub fn problem_of(case: &Case) -> Result<(BemProblem, Option<CoupledProblem>, String)> {
    if !case.has_bem() {
        return Err(crate::Error::Case {
            key: "geometry".into(),
            problem:
                "this case is DEM-only (no BEM region): it needs no operator file; run it with dem-runner run"
                    .into(),
        });
    }
    if case.has_dem() {
        let cp = CoupledProblem::generate(case)?.0;
        let id = coupled_fingerprint(&cp);
        Ok((cp.bem.clone(), Some(cp), id))
    } else {
        let p = BemProblem::from_case(case)?;
        let id = fingerprint(&p);
        Ok((p, None, id))
    }
}

/// Whether the operator file at `path` can serve a case of `steps` steps as it is: Ok(the
/// file's N) when it verifies and holds at least `steps`; Err(why it must be rebuilt) when it
/// is shorter, damaged or of another schema. Used before reusing a store or cache file.
pub fn reusable(path: &Path, steps: usize) -> std::result::Result<usize, String> {
    match super::operator_file::OperatorFile::open(path) {
        Ok(f) if f.meta.steps >= steps => Ok(f.meta.steps),
        Ok(f) => Err(format!("it holds N = {} steps, the case needs {steps}", f.meta.steps)),
        Err(e) => Err(crate::cli::error_chain(&e)),
    }
}

/// Assembles the operators of `case`; `progress` gets the number of frequencies done.
pub fn assemble(case: &Case, want: Wanted, progress: &(dyn Fn(usize) + Sync)) -> Result<Assembled> {
    let (problem, coupled, id) = problem_of(case)?;
    assemble_problem(problem, coupled, id, want, progress)
}

/// Assembles the operators of a problem found by [`problem_of`].
pub fn assemble_problem(
    problem: BemProblem,
    coupled: Option<CoupledProblem>,
    id: String,
    want: Wanted,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Assembled> {
    let ops = match &coupled {
        Some(cp) => cp.operators(want, progress)?,
        None => problem.operators(want, progress)?,
    };
    let coupling = match &coupled {
        Some(cp) => Some(cp.coupling_data(ops.stiffness.view().matrix(0))?),
        None => None,
    };
    Ok(Assembled { id, problem, coupled, ops, coupling })
}

impl Assembled {
    /// Writes the operator file (through a temporary name), with `case` as its resolved case.
    pub fn write(&self, path: &Path, case: &Case) -> Result<()> {
        write(path, &self.problem, self.coupling.as_ref(), &self.ops, &case.to_toml())
    }
}

/// Where [`build_operators`] puts the operator file.
#[derive(Debug, Clone, Copy)]
pub enum Destination<'a> {
    /// This file, rebuilt every time.
    File(&'a Path),
    /// A store directory: the file is `DIR/ID.h5`, reused when it is already there, whole
    /// and long enough (unless forced).
    Store(&'a Path),
}

/// What [`build_operators`] did.
#[derive(Debug, Clone)]
pub struct Built {
    /// The store id (fingerprint).
    pub id: String,
    /// The operator file.
    pub path: std::path::PathBuf,
    /// `Some(N held)` when a store file was reused instead of assembled.
    pub reused: Option<usize>,
    /// Seconds of assembly (0 when reused).
    pub seconds: f64,
}

/// The operator file `dest` names for store id `id` (a store directory is created and marked).
pub(super) fn destination_path(dest: Destination<'_>, id: &str) -> Result<std::path::PathBuf> {
    match dest {
        Destination::File(p) => {
            if p.is_dir() {
                return Err(crate::Error::Case {
                    key: "-o".into(),
                    problem: format!(
                        "{} is a directory; give the operator file's name (or a store directory)",
                        p.display()
                    ),
                });
            }
            Ok(p.to_path_buf())
        }
        Destination::Store(dir) => {
            std::fs::create_dir_all(dir).map_err(|source| crate::Error::Io {
                path: dir.to_path_buf(),
                what: "creating the store".into(),
                source,
            })?;
            super::catalog::mark_store(dir)?;
            Ok(dir.join(format!("{id}.h5")))
        }
    }
}

/// Says what is about to be assembled: sizes, N, frequencies, β (and warns when β is small).
pub(super) fn describe(problem: &BemProblem, coupled: Option<&CoupledProblem>, say: &dyn Fn(&str)) {
    let c = &problem.contour;
    say(&format!(
        "{} nodes, {} elements, N = {} steps of {:e} s, {} frequencies; beta = c_p Δt / element length = {:.3}",
        problem.mesh.node_count(),
        problem.mesh.elements.len(),
        c.steps,
        c.dt,
        problem.history.map_or(c.samples_needed(), |f| f.sampled_contour(c).samples_needed()),
        problem.beta()
    ));
    if let Some(cp) = coupled {
        match &cp.mortar {
            None => say(&format!(
                "coupled: {} interface nodes, {} fixed",
                cp.particles.len(),
                cp.condensation.fixed.len()
            )),
            Some(m) => say(&format!(
                "coupled: {} interface particles projected onto {} BEM nodes (non-conforming, geometry.element_length), {} fixed",
                m.particles,
                m.bem_nodes,
                cp.condensation.fixed.len()
            )),
        }
        if !cp.loads.is_empty() {
            let keys: Vec<String> =
                cp.loads.iter().map(|l| format!("{} on \"{}\"", l.key, l.boundary)).collect();
            say(&format!(
                "on the free surface: {} (their response reaches the interface through the BEM; any magnitude and history)",
                keys.join(", ")
            ));
        }
    }
    for (probe, t) in &problem.truncation {
        say(&format!(
            "free surface: waves come back from the mesh's ends to probe {probe} from t = {t:.4} s (c_p = {:.4} m/s)",
            problem.material.c_p()
        ));
    }
    if problem.beta() < 0.1 {
        say(
            "warning: beta < 0.1: CQ-BEM with small beta is known to lose accuracy (raise dt or coarsen the mesh)",
        );
    }
}

/// The one build path of `bem-assembler build` and the Python package: checks the case
/// against `limits`, reuses a store file when it can (`force` rebuilds), else assembles and
/// writes through a temporary name. `say` gets what is being done, one line each;
/// `progress(done, total)` the contour points assembled.
pub fn build_operators(
    case: &Case,
    dest: Destination<'_>,
    force: bool,
    want: Wanted,
    limits: &bemdem_model::limits::Limits,
    say: &dyn Fn(&str),
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Built> {
    use bemdem_model::limits::{Estimate, Use};
    limits.check(&Estimate::of(case), Use::Build { g_and_h: want.g_and_h })?;
    let (problem, coupled, id) = problem_of(case)?;
    let path = destination_path(dest, &id)?;
    if matches!(dest, Destination::Store(_)) && path.exists() && !force {
        // Reused only when whole: a damaged or outdated file is rebuilt.
        match reusable(&path, problem.contour.steps) {
            Ok(held) => {
                say(&format!(
                    "{} is already in the store with N = {held} steps (the case needs {}), verified; reused (force rebuilds it)",
                    path.display(),
                    problem.contour.steps
                ));
                return Ok(Built { id, path, reused: Some(held), seconds: 0.0 });
            }
            Err(why) => say(&format!("notice: rebuilding {}: {why}", path.display())),
        }
    }
    describe(&problem, coupled.as_ref(), say);
    let mut want = want;
    if problem.history.is_some() && want.g_and_h {
        say("notice: a fast history stores no G^(k), H^(k) (the paper's path sums its history directly)");
        want.g_and_h = false;
    }
    let c = &problem.contour;
    let total = problem.history.map_or(c.samples_needed(), |f| f.sampled_contour(c).samples_needed());
    let direct_lags = c.method.lags_read(c.steps);
    let steps = c.steps;
    let t0 = std::time::Instant::now();
    let built = assemble_problem(problem, coupled, id.clone(), want, &|done| progress(done, total))?;
    let seconds = t0.elapsed().as_secs_f64();
    if let Some((t, grid)) =
        built.ops.tails.as_ref().and_then(|t| t.stiffness.tail.decimation.map(|g| (t, g)))
    {
        let stored = t.window
            + 1
            + t.stiffness.tail.coefficients.data.len()
                / (t.stiffness.tail.coefficients.rows * t.stiffness.tail.coefficients.cols).max(1);
        say(&format!(
            "decimated history: lags 0..={} direct, then one lag in {} from lag {} ({} weights of S stored against {} direct): S off by {:.2e} (sum of the lags' largest errors over the largest weight; largest {:.2e}), P by {:.2e}",
            t.window,
            grid.stride,
            grid.first_lag,
            stored,
            direct_lags,
            t.stiffness.sum_error,
            t.stiffness.max_error,
            t.probes.sum_error
        ));
        if let Some(w) = &t.single {
            say(&format!(
                "single precision: the window and coarse samples of S in f32 (lag 0 in f64), {:.1} MiB against {:.1} MiB in f64; rounding off by {:.2e} (measured as above)",
                (w.window.data.len() + w.coarse.data.len()) as f64 * 4.0 / 1048576.0,
                (w.window.data.len() + w.coarse.data.len()) as f64 * 8.0 / 1048576.0,
                w.rounding_error
            ));
        }
    } else if let Some(t) = &built.ops.tails {
        say(&format!(
            "fast history: lags 0..={} direct, {} poles fitted over lags {}..={}: S off by {:.2e} (sum of the lags' largest errors over the largest weight; largest {:.2e}), P by {:.2e}",
            t.window,
            t.stiffness.tail.poles.len(),
            t.window + 1,
            t.fit_lags,
            t.stiffness.sum_error,
            t.stiffness.max_error,
            t.probes.sum_error
        ));
    } else if let Some(fast) = case.bem.fast_history() {
        say(&if fast.decimated.is_some() {
            format!(
                "notice: bem.history = \"decimated\" needs at least {} steps for a tail that pays, and N = {steps}: the history is direct",
                crate::history_tail::MIN_DECIMATED_STEPS
            )
        } else {
            format!(
                "notice: bem.history = \"fast\": the lags fitted (N = {steps} at most) are not more than the near window and the poles: the history is direct"
            )
        });
    }
    built.write(&path, case)?;
    Ok(Built { id, path, reused: None, seconds })
}
