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
