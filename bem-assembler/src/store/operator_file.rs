//! The operator file (DESIGN §6): what `bem-assembler build` writes and the runner maps.
//!
//! Layout (schema version [`SCHEMA_VERSION`]):
//! - root attributes: `format` = "bemdem-operators", `schema_version`, `dt`, `steps`,
//!   `cq_method`, `cq_radius`, `cq_points`, `young`, `poisson`, `density`,
//!   `thickness`, `exterior`, `fingerprint`, `crate_version`, `case_toml` (the resolved case),
//!   `history` ("direct", "fast" or "decimated"; schema 4);
//! - `/mesh/nodes` (n x 2), `/mesh/elements` (ne x 2, node indices, u64),
//!   attribute `/mesh` `element_names` (one per line);
//! - `/probes/points` (p x 2);
//! - `/cq/S` (N+1, 2n, 2n), `/cq/P` (N+1, 2p, 2n), `/cq/G` (N+1, 2nt, 2nt),
//!   `/cq/H` (N+1, 2nt, 2n), `/N` (2n, 2nt), nt the traction nodes
//!   ([`crate::traction_space`]): contiguous, unfiltered, 64-byte aligned f64; a Runge-Kutta
//!   scheme's S and P hold s x s stage blocks, W_0..W_(N-1) (N, 2sn, 2sn) and (N, 2sp, 2sn):
//!   the N steps' stage levels read no W_N ([`CqScheme::lags_read`]);
//! - a fast history (`history` = "fast", [`crate::history_tail`]): `/cq/S` and `/cq/P` hold
//!   lags 0..=J only (J the attribute `history_window`), and `/cq/tail_poles` (R),
//!   `/cq/S_tail` (R, 2n, 2n), `/cq/P_tail` (R, 2p, 2n) the rest; attributes
//!   `history_fit_lags` and the fits' errors `history_error_S`, `history_error_P` (sum over
//!   the fitted lags of the largest error, over the largest entry of lag 0);
//! - a decimated history (`history` = "decimated", [`crate::history_tail::decimate_tail`]):
//!   `/cq/S` holds lags 0..=J less the interpolation where the grid reaches them, `/cq/S_tail`
//!   (M, 2n, 2n) the coarse samples S^(l_m), l_m = `history_first_lag` + `history_stride` m,
//!   interpolated with `history_half_width` samples either side by a Kaiser sinc of
//!   `history_beta`; `/cq/P` keeps every lag (`history_window_P` = N), `/cq/tail_poles` and
//!   `/cq/P_tail` are empty; with `history_precision` = "f32" (`bem.history_precision`),
//!   `/cq/S` holds lag 0 alone (f64: it enters the step's system), `/cq/S_tail` is empty, and
//!   `/cq/S32` (J+1, 2n, 2n) and `/cq/S_tail32` (M, 2n, 2n) hold the window and the coarse
//!   samples in f32;
//! - coupled files: `/coupling/interface`, `fixed`, `particles`, `K_perm` (indices, u64),
//!   `masses` (one per particle), `K_lu` (f64, on the particles' DOFs), and for a
//!   non-conforming interface `/coupling/projection` (n_B x n_D, f64: u_B = P u_D,
//!   [`crate::mortar`]); without it the interface is conforming, one particle per node;
//! - coupled files of a generated packing: `/packing/centre` (n x 2), `radius`, `alpha` (one
//!   per particle), attribute `/packing` `key` (`bemdem_model::packing::packing_key`): the
//!   assembler's packing, which a run whose key is the same takes instead of generating it;
//! - loads on the free surface of a coupled case ([`crate::operators::LoadResponse`]):
//!   `/coupling/load_forces` (loads x 2n, their unit nodal forces) and `/cq/L_S` (N+1, 2m,
//!   loads), `/cq/L_P` (N+1, 2p, loads), every lag even with a fast history (stage blocks as S).
//!   Files without them keep their fingerprints; a file with them gets another, so a build that
//!   does not know them refuses it.
//!
//! Every dataset has the attribute `xxh3` (XXH3-64 of its bytes) and the root `meta_xxh3`
//! (of every attribute), checked before first use ([`super::verify`]). The file is written as
//! `NAME.tmp` and renamed when complete.

use super::SCHEMA_VERSION;
use super::mapped::{
    Mapped, MappedF32, MappedF64, MappedValue, create_aligned, write_contiguous_f32, write_contiguous_f64,
    write_u64,
};
use crate::coupled_problem::{CoupledProblem, CouplingData, KeptPacking};
use crate::cq::CqScheme;
use crate::history::StackRef;
use crate::history_tail::{Decimation, TailView};
use crate::linalg::DenseLu;
use crate::march::StackView;
use crate::mesh::{BoundaryMesh, P2, Region};
use crate::mortar::MortarProjection;
use crate::operators::Condensation;
use crate::operators::Operators;
use crate::problem::BemProblem;
use crate::traction_space::TractionSpace;
use crate::{Error, Result};
use bemdem_model::case::Case;
use hdf5::types::VarLenUnicode;
use std::path::{Path, PathBuf};

/// Value of the root attribute `format`.
pub const FORMAT: &str = "bemdem-operators";

/// Fingerprint of what the operators depend on: mesh, material, thickness, Δt and CQ method,
/// points. Not the step count: a file of N steps serves every case of at most N steps (the
/// weights of an N-step contour differ from an n-step one's only by the contour error), so the
/// store keeps one file per geometry, the longest built.
pub fn fingerprint(problem: &BemProblem) -> String {
    fingerprint_with(problem, None)
}

/// The fingerprint of a coupled problem: that of its BEM region and its condensation.
pub fn coupled_fingerprint(cp: &CoupledProblem) -> String {
    fingerprint_with(&cp.bem, Some((&cp.condensation, cp.mortar.as_ref(), &cp.load_forces)))
}

/// A coupled file's condensation, projection and loads on the BEM side.
type CouplingKey<'a> = (&'a Condensation, Option<&'a MortarProjection>, &'a [Vec<f64>]);

fn fingerprint_with(problem: &BemProblem, cond: Option<CouplingKey<'_>>) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    let mut f = |x: f64| h.update(x.to_bits().to_le_bytes());
    for p in &problem.mesh.nodes {
        f(p.x);
        f(p.y);
    }
    for e in &problem.mesh.elements {
        f(e[0] as f64);
        f(e[1] as f64);
    }
    let m = &problem.material;
    for x in [m.mu, m.lambda, m.rho, problem.thickness, problem.contour.dt] {
        f(x);
    }
    for p in &problem.points {
        f(p.x);
        f(p.y);
    }
    h.update(problem.mesh.element_names.join("\n").as_bytes());
    h.update([problem.mesh.region.code(), problem.contour.method as u8]);
    // Absent for a direct history: those files keep their fingerprints.
    if let Some(f) = &problem.history {
        h.update(b"fast history");
        for x in [f.window, f.probe_window, f.poles, f.fit_lags] {
            h.update((x as u64).to_le_bytes());
        }
        // Absent for poles: those files keep their fingerprints.
        if let Some(stride) = f.decimated {
            h.update(b"decimated");
            h.update((stride.unwrap_or(0) as u64).to_le_bytes());
            h.update(f.tol.to_bits().to_le_bytes());
            // Absent in double precision: those files keep their fingerprints.
            if f.single {
                h.update(b"single");
            }
        }
    }
    if let Some((c, mortar, loads)) = cond {
        h.update(b"coupled");
        for list in [&c.interface, &c.fixed] {
            h.update((list.len() as u64).to_le_bytes());
            for &k in list {
                h.update((k as u64).to_le_bytes());
            }
        }
        // Absent for a conforming interface: those files keep their fingerprints.
        if let Some(m) = mortar {
            h.update(b"mortar");
            h.update((m.particles as u64).to_le_bytes());
            for x in &m.p {
                h.update(x.to_bits().to_le_bytes());
            }
        }
        // Absent without loads on the BEM side: those files keep their fingerprints.
        if !loads.is_empty() {
            h.update(b"loads");
            for x in loads.iter().flatten() {
                h.update(x.to_bits().to_le_bytes());
            }
        }
    }
    h.finalize().iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// "direct", "fast" or "decimated": the history a problem's plan asks for.
fn history_kind(plan: Option<&crate::history_tail::HistoryPlan>) -> &'static str {
    match plan {
        None => "direct",
        Some(p) if p.decimated.is_some() => "decimated",
        Some(_) => "fast",
    }
}

pub(super) fn h5err(path: &Path, what: &str) -> impl FnOnce(hdf5::Error) -> Error {
    let (path, what) = (path.to_path_buf(), what.to_owned());
    move |source| Error::Hdf5 { path, what, source }
}

pub(super) fn attr_f64(loc: &hdf5::Location, path: &Path, name: &str, v: f64) -> Result<()> {
    loc.new_attr::<f64>()
        .create(name)
        .and_then(|a| a.write_scalar(&v))
        .map_err(h5err(path, &format!("writing attribute {name}")))
}

pub(super) fn attr_u64(loc: &hdf5::Location, path: &Path, name: &str, v: u64) -> Result<()> {
    loc.new_attr::<u64>()
        .create(name)
        .and_then(|a| a.write_scalar(&v))
        .map_err(h5err(path, &format!("writing attribute {name}")))
}

pub(super) fn attr_str(loc: &hdf5::Location, path: &Path, name: &str, v: &str) -> Result<()> {
    let s: VarLenUnicode = v.parse().map_err(|_| Error::Dataset {
        path: path.to_path_buf(),
        dataset: name.to_owned(),
        problem: "text contains a NUL byte".into(),
    })?;
    loc.new_attr::<VarLenUnicode>()
        .create(name)
        .and_then(|a| a.write_scalar(&s))
        .map_err(h5err(path, &format!("writing attribute {name}")))
}

/// Writes `ops` of `problem` to `path` (through `path.tmp`); `coupling` for coupled cases.
pub fn write(
    path: &Path,
    problem: &BemProblem,
    coupling: Option<&CouplingData>,
    ops: &Operators,
    case_toml: &str,
) -> Result<()> {
    write_through_temp(path, |tmp| write_inner(tmp, problem, coupling, ops, case_toml))
}

/// Runs `write` on `PATH.tmp` and renames it to `path` when it succeeds (removes it when it
/// fails), so that no half-written file ever has the final name.
pub(super) fn write_through_temp(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = PathBuf::from(format!("{}.tmp", path.display()));
    let result = write(&tmp);
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return result;
    }
    std::fs::rename(&tmp, path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        what: "renaming into place".into(),
        source,
    })
}

fn write_inner(
    path: &Path,
    problem: &BemProblem,
    coupling: Option<&CouplingData>,
    ops: &Operators,
    case_toml: &str,
) -> Result<()> {
    let file = create_aligned(path)?;
    let c = &problem.contour;
    let m = &problem.material;
    attr_str(&file, path, "format", FORMAT)?;
    // Counts and flags are integers (h5py reads them as int); readers convert either type,
    // so files written before they were still read.
    for (name, v) in [
        ("schema_version", u64::from(SCHEMA_VERSION)),
        ("steps", c.steps as u64),
        ("cq_points", c.points as u64),
        ("exterior", u64::from(problem.mesh.region.code())),
    ] {
        attr_u64(&file, path, name, v)?;
    }
    for (name, v) in [
        ("dt", c.dt),
        ("cq_radius", c.radius),
        ("young", m.young()),
        ("poisson", m.poisson()),
        ("density", m.rho),
        ("thickness", problem.thickness),
    ] {
        attr_f64(&file, path, name, v)?;
    }
    attr_str(&file, path, "cq_method", c.method.name())?;
    let grid = ops.tails.as_ref().and_then(|t| t.stiffness.tail.decimation);
    let history = match (&ops.tails, grid) {
        (None, _) => "direct",
        (Some(_), None) => "fast",
        (Some(_), Some(_)) => "decimated",
    };
    attr_str(&file, path, "history", history)?;
    if let Some(g) = grid {
        attr_u64(&file, path, "history_first_lag", g.first_lag as u64)?;
        attr_u64(&file, path, "history_stride", g.stride as u64)?;
        attr_u64(&file, path, "history_half_width", g.half_width as u64)?;
        attr_f64(&file, path, "history_beta", g.beta)?;
    }
    let single = ops.tails.as_ref().and_then(|t| t.single.as_ref());
    if let Some(w) = single {
        attr_str(&file, path, "history_precision", "f32")?;
        attr_f64(&file, path, "history_rounding_S", w.rounding_error)?;
    }
    if let Some(t) = &ops.tails {
        attr_u64(&file, path, "history_window", t.window as u64)?;
        attr_u64(&file, path, "history_window_P", t.probe_window as u64)?;
        attr_u64(&file, path, "history_fit_lags", t.fit_lags as u64)?;
        attr_f64(&file, path, "history_error_S", t.stiffness.sum_error)?;
        attr_f64(&file, path, "history_error_P", t.probes.sum_error)?;
    }
    let fp = match coupling {
        Some(c) => fingerprint_with(
            problem,
            Some((
                &Condensation { interface: c.interface.clone(), fixed: c.fixed.clone() },
                c.mortar.as_ref(),
                &c.load_forces,
            )),
        ),
        None => fingerprint(problem),
    };
    attr_str(&file, path, "fingerprint", &fp)?;
    let kind = if coupling.is_some() { FileKind::Coupled } else { FileKind::Bem };
    attr_str(&file, path, "kind", kind.name())?;
    attr_str(&file, path, "crate_version", env!("CARGO_PKG_VERSION"))?;
    attr_str(&file, path, "case_toml", case_toml)?;
    let mesh_g = file.create_group("mesh").map_err(h5err(path, "creating /mesh"))?;
    let nodes: Vec<f64> = problem.mesh.nodes.iter().flat_map(|p| [p.x, p.y]).collect();
    write_contiguous_f64(&mesh_g, path, "nodes", &[problem.mesh.node_count(), 2], &nodes)?;
    let els: Vec<u64> = problem.mesh.elements.iter().flat_map(|e| [e[0] as u64, e[1] as u64]).collect();
    write_u64(&mesh_g, path, "elements", &els)?;
    attr_str(&mesh_g, path, "element_names", &problem.mesh.element_names.join("\n"))?;
    let probes_g = file.create_group("probes").map_err(h5err(path, "creating /probes"))?;
    let pts: Vec<f64> = problem.points.iter().flat_map(|p| [p.x, p.y]).collect();
    write_contiguous_f64(&probes_g, path, "points", &[problem.points.len(), 2], &pts)?;
    let cq = file.create_group("cq").map_err(h5err(path, "creating /cq"))?;
    // A direct history's lags that a march reads (a Runge-Kutta stack's W_N is never read).
    let steps = ops.tails.as_ref().map_or(ops.lags_read(), |t| t.window + 1);
    let (rows, cols) = (ops.stiffness.rows, ops.stiffness.cols);
    match single {
        // Lag 0 in f64, the window in f32.
        Some(w) => {
            write_contiguous_f64(&cq, path, "S", &[1, rows, cols], &ops.stiffness.data[..rows * cols])?;
            write_contiguous_f32(&cq, path, "S32", &[steps, rows, cols], &w.window.data)?;
        }
        None => write_contiguous_f64(
            &cq,
            path,
            "S",
            &[steps, rows, cols],
            ops.stiffness.view().first(steps).data,
        )?,
    }
    let probe_lags = ops.tails.as_ref().map_or(ops.lags_read(), |t| t.probe_window + 1);
    let p = ops.probes.view().first(probe_lags);
    write_contiguous_f64(&cq, path, "P", &[probe_lags, p.rows, p.cols], p.data)?;
    if let Some(t) = &ops.tails {
        let (s, p) = (&t.stiffness.tail.coefficients, &t.probes.tail.coefficients);
        let r = t.stiffness.tail.poles.len();
        write_contiguous_f64(&cq, path, "tail_poles", &[r], &t.stiffness.tail.poles)?;
        // One matrix per pole, or per coarse sample of a decimated tail.
        let count = |m: &crate::operators::Stack| {
            if grid.is_some() { m.data.len().checked_div(m.rows * m.cols).unwrap_or(0) } else { r }
        };
        match single {
            Some(w) => {
                write_contiguous_f64(&cq, path, "S_tail", &[0, s.rows, s.cols], &[])?;
                write_contiguous_f32(&cq, path, "S_tail32", &[count(s), s.rows, s.cols], &w.coarse.data)?;
            }
            None => write_contiguous_f64(&cq, path, "S_tail", &[count(s), s.rows, s.cols], &s.data)?,
        }
        write_contiguous_f64(&cq, path, "P_tail", &[count(p), p.rows, p.cols], &p.data)?;
    }
    if let Some(l) = &ops.loads {
        let (s, p) = (&l.stiffness, &l.probes);
        write_contiguous_f64(&cq, path, "L_S", &[c.steps + 1, s.rows, s.cols], &s.data)?;
        write_contiguous_f64(&cq, path, "L_P", &[c.steps + 1, p.rows, p.cols], &p.data)?;
    }
    if let Some((g, h)) = &ops.g_and_h {
        write_contiguous_f64(&cq, path, "G", &[steps, g.rows, g.cols], &g.data)?;
        write_contiguous_f64(&cq, path, "H", &[steps, h.rows, h.cols], &h.data)?;
    }
    let dofs = 2 * problem.mesh.node_count();
    write_contiguous_f64(
        &file,
        path,
        "N",
        &[dofs, ops.traction_to_force.len() / dofs],
        &ops.traction_to_force,
    )?;
    if let Some(c) = coupling {
        let g = file.create_group("coupling").map_err(h5err(path, "creating /coupling"))?;
        let as_u64 = |v: &[usize]| v.iter().map(|&k| k as u64).collect::<Vec<u64>>();
        write_u64(&g, path, "interface", &as_u64(&c.interface))?;
        write_u64(&g, path, "fixed", &as_u64(&c.fixed))?;
        write_u64(&g, path, "particles", &as_u64(&c.particles))?;
        write_contiguous_f64(&g, path, "masses", &[c.masses.len()], &c.masses)?;
        let lu = c.k_lu.packed();
        let n = lu.nrows();
        let packed = crate::linalg::row_major(lu);
        write_contiguous_f64(&g, path, "K_lu", &[n, n], &packed)?;
        write_u64(&g, path, "K_perm", &as_u64(c.k_lu.row_perm()))?;
        if let Some(m) = &c.mortar {
            write_contiguous_f64(&g, path, "projection", &[m.bem_nodes, m.particles], &m.p)?;
        }
        if !c.load_forces.is_empty() {
            let flat: Vec<f64> = c.load_forces.iter().flatten().copied().collect();
            write_contiguous_f64(&g, path, "load_forces", &[c.load_forces.len(), dofs], &flat)?;
        }
        if let Some(k) = &c.packing {
            let g = file.create_group("packing").map_err(h5err(path, "creating /packing"))?;
            attr_str(&g, path, "key", &k.key)?;
            let xy: Vec<f64> = k.centre.iter().flat_map(|c| [c.x, c.y]).collect();
            write_contiguous_f64(&g, path, "centre", &[k.centre.len(), 2], &xy)?;
            write_contiguous_f64(&g, path, "radius", &[k.radius.len()], &k.radius)?;
            write_contiguous_f64(&g, path, "alpha", &[k.alpha.len()], &k.alpha)?;
        }
    }
    let meta = super::verify::meta_digest(&file, path)?;
    file.new_attr::<u64>()
        .create(super::verify::META_CHECKSUM_ATTR)
        .and_then(|a| a.write_scalar(&meta))
        .map_err(h5err(path, "writing the attributes' checksum"))?;
    file.flush().map_err(h5err(path, "flushing"))?;
    Ok(())
}

/// The scalar metadata of an operator file.
#[derive(Debug, Clone, PartialEq)]
pub struct Metadata {
    /// Schema version.
    pub schema_version: u32,
    /// Δt, s.
    pub dt: f64,
    /// N.
    pub steps: usize,
    /// CQ method.
    pub cq_method: CqScheme,
    /// The material.
    pub material: StoredMaterial,
    /// Thickness.
    pub thickness: f64,
    /// Fingerprint.
    pub fingerprint: String,
    /// Version of the crate that wrote it.
    pub crate_version: String,
    /// The resolved case it was built from.
    pub case_toml: String,
    /// BEM-only or coupled.
    pub kind: FileKind,
    /// The fast history's windows J of S and J_P of P, or None for a direct history.
    pub fast_history: Option<(usize, usize)>,
    /// A decimated history's grid (its tails are then coarse samples, not poles).
    pub decimation: Option<Decimation>,
    /// Whether a decimated history's weights are in single precision (`history_precision`).
    pub single: bool,
}

/// The scalars an operator file and a case must share.
struct Scalars {
    method: CqScheme,
    /// None: not known before the mesh is (a coupled case with `bem.dt = "auto"`).
    dt: Option<f64>,
    steps: usize,
    young: f64,
    poisson: f64,
    density: f64,
    thickness: f64,
}

impl Scalars {
    fn of(p: &BemProblem) -> Self {
        let (c, mat) = (&p.contour, &p.material);
        Self {
            method: c.method,
            dt: Some(c.dt),
            steps: c.steps,
            young: mat.young(),
            poisson: mat.poisson(),
            density: mat.rho,
            thickness: p.thickness,
        }
    }
}

/// An operator file opened for a run: metadata in memory, stacks memory-mapped.
#[derive(Debug)]
pub struct OperatorFile {
    /// The file.
    pub path: PathBuf,
    /// Scalars.
    pub meta: Metadata,
    /// Boundary mesh.
    pub mesh: BoundaryMesh,
    /// Internal probe points.
    pub points: Vec<P2>,
    /// S^(k), mapped.
    pub stiffness: MappedF64,
    /// P^(k), mapped.
    pub probes: MappedF64,
    /// N, row-major.
    pub traction_to_force: Vec<f64>,
    /// G^(k), H^(k), mapped, when the file has them (paper path).
    pub g_and_h: Option<(MappedF64, MappedF64)>,
    /// A fast history's poles and the tails of S and P, mapped.
    pub tails: Option<[MappedF64; 3]>,
    /// A single-precision history's window of S and its coarse samples (`/cq/S32`,
    /// `/cq/S_tail32`), mapped.
    pub single: Option<[MappedF32; 2]>,
    /// The response L^(k), Q^(k) to the loads on the BEM side of a coupled case, mapped.
    pub loads: Option<[MappedF64; 2]>,
    /// The coupling data of a coupled file.
    pub coupling: Option<CouplingData>,
    /// The file's identity when it was verified; [`OperatorFile::unchanged`] compares.
    pub identity: super::verify::FileIdentity,
    /// Steps the views give (the first `steps_used + 1` weights); `meta.steps` until
    /// [`OperatorFile::use_steps`].
    pub steps_used: usize,
    /// Holds the shared lock that marks the file in use ([`super::catalog`]).
    _in_use: std::fs::File,
}

/// What a store listing shows of a file, read without verifying it (cheap: attributes and
/// dataset shapes only).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The scalar metadata.
    pub meta: Metadata,
    /// Model name of the case it was built from.
    pub case_name: String,
    /// Kind and node counts, in words.
    pub geometry: String,
}

/// The metadata of the operator file at `path`, for listings.
pub fn read_summary(path: &Path) -> Result<Summary> {
    let bad = |problem: String| Error::Dataset { path: path.to_path_buf(), dataset: "/".into(), problem };
    let file = super::open_read_only(path).map_err(h5err(path, "opening operator file"))?;
    let meta = read_metadata(&file, path, &bad)?;
    let nodes = file.dataset("/mesh/nodes").map(|d| d.shape().first().copied().unwrap_or(0)).unwrap_or(0);
    let code = read_attr_f64(&file, path, "exterior").unwrap_or(0.0);
    let domain = Region::from_code(code).map_or("unknown", Region::describe);
    let geometry = match file.dataset("/coupling/interface").map(|d| d.size()) {
        Ok(m) => format!("{domain} domain, {nodes} nodes, {m} interface nodes"),
        Err(_) => format!("{domain} domain, {nodes} nodes"),
    };
    let case_name = Case::from_toml(&meta.case_toml, &[]).map(|c| c.model.name).unwrap_or_default();
    Ok(Summary { meta, case_name, geometry })
}

pub(super) fn read_attr_f64(file: &hdf5::File, path: &Path, name: &str) -> Result<f64> {
    file.attr(name)
        .and_then(|a| a.read_scalar::<f64>())
        .map_err(h5err(path, &format!("reading attribute {name}")))
}

pub(super) fn read_attr_str(loc: &hdf5::Location, path: &Path, name: &str) -> Result<String> {
    loc.attr(name)
        .and_then(|a| a.read_scalar::<VarLenUnicode>())
        .map(|s| s.as_str().to_owned())
        .map_err(h5err(path, &format!("reading attribute {name}")))
}

/// Whether a file holds a BEM region alone or the condensed interface of a coupled case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A BEM-only case: S^(k) over every boundary DOF.
    Bem,
    /// A coupled case: S^(k) condensed onto the interface, with `/coupling`.
    Coupled,
}

impl FileKind {
    /// The name in the file's `kind` attribute.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bem => "bem",
            Self::Coupled => "coupled",
        }
    }
}

/// The material an operator file was built for, as stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoredMaterial {
    /// Young's modulus, Pa.
    pub young: f64,
    /// Poisson's ratio.
    pub poisson: f64,
    /// Density, kg/m^3.
    pub density: f64,
}

type Bad<'a> = &'a dyn Fn(String) -> Error;

fn read_metadata(file: &hdf5::File, path: &Path, bad: Bad<'_>) -> Result<Metadata> {
    let format = read_attr_str(file, path, "format")
        .map_err(|_| bad("not a bemdem operator file (no `format` attribute)".into()))?;
    if format != FORMAT {
        return Err(bad(format!("format is \"{format}\", expected \"{FORMAT}\"")));
    }
    let version = read_attr_f64(file, path, "schema_version")? as u32;
    if version != SCHEMA_VERSION {
        return Err(bad(format!(
            "schema version {version}; this build reads version {SCHEMA_VERSION}: rebuild the operators"
        )));
    }
    let method = read_attr_str(file, path, "cq_method")?;
    let cq_method = CqScheme::parse(&method).ok_or_else(|| {
        bad(format!("cq_method is \"{method}\", expected \"bdf1\", \"bdf2\", \"radau2\" or \"radau3\""))
    })?;
    let kind = match read_attr_str(file, path, "kind")?.as_str() {
        "bem" => FileKind::Bem,
        "coupled" => FileKind::Coupled,
        other => return Err(bad(format!("kind is \"{other}\", expected \"bem\" or \"coupled\""))),
    };
    let history = read_attr_str(file, path, "history")?;
    let fast_history = match history.as_str() {
        "direct" => None,
        "fast" | "decimated" => Some((
            read_attr_f64(file, path, "history_window")? as usize,
            read_attr_f64(file, path, "history_window_P")? as usize,
        )),
        other => {
            return Err(bad(format!(
                "history is \"{other}\", expected \"direct\", \"fast\" or \"decimated\""
            )));
        }
    };
    let decimation = if history == "decimated" {
        let grid = Decimation {
            first_lag: read_attr_f64(file, path, "history_first_lag")? as usize,
            stride: read_attr_f64(file, path, "history_stride")? as usize,
            half_width: read_attr_f64(file, path, "history_half_width")? as usize,
            beta: read_attr_f64(file, path, "history_beta")?,
        };
        if grid.stride == 0 || grid.half_width == 0 || grid.first_lag <= grid.reach() {
            return Err(bad(format!(
                "the decimated history's grid {grid:?} is not one the assembler writes"
            )));
        }
        Some(grid)
    } else {
        None
    };
    let single = match file.attr("history_precision") {
        Err(_) => false,
        Ok(_) => match read_attr_str(file, path, "history_precision")?.as_str() {
            "f64" => false,
            "f32" if decimation.is_some() => true,
            other => {
                return Err(bad(format!(
                    "history_precision is \"{other}\" for a {history} history; the assembler writes \"f32\" for a decimated one only"
                )));
            }
        },
    };
    Ok(Metadata {
        schema_version: version,
        dt: read_attr_f64(file, path, "dt")?,
        steps: read_attr_f64(file, path, "steps")? as usize,
        cq_method,
        material: StoredMaterial {
            young: read_attr_f64(file, path, "young")?,
            poisson: read_attr_f64(file, path, "poisson")?,
            density: read_attr_f64(file, path, "density")?,
        },
        thickness: read_attr_f64(file, path, "thickness")?,
        fingerprint: read_attr_str(file, path, "fingerprint")?,
        crate_version: read_attr_str(file, path, "crate_version")?,
        case_toml: read_attr_str(file, path, "case_toml")?,
        kind,
        fast_history,
        decimation,
        single,
    })
}

pub(super) fn read_f64(file: &hdf5::File, path: &Path, name: &str) -> Result<Vec<f64>> {
    file.dataset(name).and_then(|d| d.read_raw::<f64>()).map_err(h5err(path, &format!("reading {name}")))
}

fn read_u64(file: &hdf5::File, path: &Path, name: &str) -> Result<Vec<u64>> {
    file.dataset(name).and_then(|d| d.read_raw::<u64>()).map_err(h5err(path, &format!("reading {name}")))
}

fn read_mesh(file: &hdf5::File, path: &Path, bad: Bad<'_>) -> Result<BoundaryMesh> {
    let nodes = read_f64(file, path, "/mesh/nodes")?;
    let els = read_u64(file, path, "/mesh/elements")?;
    let mesh_g = file.group("mesh").map_err(h5err(path, "opening /mesh"))?;
    let names: Vec<String> =
        read_attr_str(&mesh_g, path, "element_names")?.split('\n').map(String::from).collect();
    let code = read_attr_f64(file, path, "exterior")?;
    let region =
        Region::from_code(code).ok_or_else(|| bad(format!("attribute exterior is {code}, not 0, 1 or 2")))?;
    let n = nodes.len() / 2;
    let index = |k: u64| usize::try_from(k).unwrap_or(usize::MAX);
    let elements: Vec<[usize; 2]> = els.chunks_exact(2).map(|e| [index(e[0]), index(e[1])]).collect();
    if names.len() != elements.len() || elements.iter().any(|e| e[0] >= n || e[1] >= n || e[0] == e[1]) {
        return Err(bad("mesh datasets are inconsistent".into()));
    }
    Ok(BoundaryMesh {
        nodes: nodes.chunks_exact(2).map(|p| P2::new(p[0], p[1])).collect(),
        elements,
        element_names: names,
        region,
    })
}

/// `stages` of the CQ scheme: K of a staged file holds the stage blocks (K_D repeated).
fn read_coupling(
    file: &hdf5::File,
    path: &Path,
    nodes: usize,
    stages: usize,
    bad: Bad<'_>,
) -> Result<CouplingData> {
    let index = |name: &str| -> Result<Vec<usize>> {
        let v = read_u64(file, path, name)?;
        v.iter()
            .map(|&k| usize::try_from(k).map_err(|_| bad(format!("{name} holds {k}, not an index"))))
            .collect()
    };
    let interface = index("/coupling/interface")?;
    let fixed = index("/coupling/fixed")?;
    let particles = index("/coupling/particles")?;
    let masses = read_f64(file, path, "/coupling/masses")?;
    let packed = read_f64(file, path, "/coupling/K_lu")?;
    let perm = index("/coupling/K_perm")?;
    let mortar = if file.link_exists("/coupling/projection") {
        let p = read_f64(file, path, "/coupling/projection")?;
        Some(MortarProjection { bem_nodes: interface.len(), particles: particles.len(), p })
    } else {
        None
    };
    // K's factors on the particles' DOFs, or its capacitance matrix's on the BEM's.
    let m2 = 2 * stages * if mortar.is_some() { interface.len() } else { particles.len() };
    let projection_fits = match &mortar {
        Some(m) => m.p.len() == m.bem_nodes * m.particles && m.particles > m.bem_nodes,
        None => particles.len() == interface.len(),
    };
    if interface.iter().chain(&fixed).any(|&k| k >= nodes)
        || !projection_fits
        || masses.len() != particles.len()
        || packed.len() != m2 * m2
    {
        return Err(bad("/coupling datasets are inconsistent".into()));
    }
    let packed = faer::Mat::<f64>::from_fn(m2, m2, |i, j| packed[i * m2 + j]);
    let k_lu = DenseLu::from_parts(packed, perm).map_err(|e| bad(format!("/coupling/K_lu: {e}")))?;
    let load_forces = if file.link_exists("/coupling/load_forces") {
        let flat = read_f64(file, path, "/coupling/load_forces")?;
        if flat.is_empty() || !flat.len().is_multiple_of(2 * nodes) {
            return Err(bad("/coupling/load_forces does not match the mesh".into()));
        }
        flat.chunks_exact(2 * nodes).map(<[f64]>::to_vec).collect()
    } else {
        vec![]
    };
    let packing = read_packing(file, path, bad)?;
    Ok(CouplingData { interface, fixed, particles, masses, mortar, k_lu, load_forces, packing })
}

/// `/packing`, where the file keeps one.
fn read_packing(file: &hdf5::File, path: &Path, bad: Bad<'_>) -> Result<Option<KeptPacking>> {
    if !file.link_exists("/packing") {
        return Ok(None);
    }
    let g = file.group("packing").map_err(h5err(path, "opening /packing"))?;
    let key = read_attr_str(&g, path, "key")?;
    let centre: Vec<P2> =
        read_f64(file, path, "/packing/centre")?.chunks_exact(2).map(|c| P2::new(c[0], c[1])).collect();
    let (radius, alpha) = (read_f64(file, path, "/packing/radius")?, read_f64(file, path, "/packing/alpha")?);
    if radius.len() != centre.len() || alpha.len() != centre.len() {
        return Err(bad("/packing datasets are inconsistent".into()));
    }
    Ok(Some(KeptPacking { key, centre, radius, alpha }))
}

/// The packing an operator file keeps, read alone (no stacks mapped, no factors read) after
/// the file's format, schema and checksums are checked as [`OperatorFile::open`] checks them.
pub fn kept_packing(path: &Path) -> Result<Option<KeptPacking>> {
    let bad = |problem: String| Error::Dataset { path: path.to_path_buf(), dataset: "/".into(), problem };
    let file = super::open_read_only(path).map_err(h5err(path, "opening operator file"))?;
    read_metadata(&file, path, &bad)?;
    super::verify::verify_cached(path)?;
    read_packing(&file, path, &bad)
}

/// A mapped (k, rows, cols) dataset as a stack of matrices.
fn stack<T: MappedValue>(m: &Mapped<T>) -> StackView<'_, T> {
    let sh = m.shape();
    StackView { rows: sh[1], cols: sh[2], data: m.as_slice() }
}

impl OperatorFile {
    /// Opens and checks an operator file: format, schema version, shapes.
    pub fn open(path: &Path) -> Result<Self> {
        let bad = |problem: String| Error::Dataset { path: path.to_path_buf(), dataset: "/".into(), problem };
        let in_use = std::fs::File::open(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            what: "opening".into(),
            source,
        })?;
        super::catalog::lock_shared(&in_use, path)?;
        let file = super::open_read_only(path).map_err(h5err(path, "opening operator file"))?;
        // The format and schema first (an old file is "rebuild", not "damaged"), then every
        // checksum, before any value is used.
        let meta = read_metadata(&file, path, &bad)?;
        let identity = super::verify::verify_cached(path)?;
        let mesh = read_mesh(&file, path, &bad)?;
        let n = mesh.node_count();
        let points: Vec<P2> =
            read_f64(&file, path, "/probes/points")?.chunks_exact(2).map(|p| P2::new(p[0], p[1])).collect();
        let traction_to_force = read_f64(&file, path, "/N")?;
        let coupling = match meta.kind {
            FileKind::Bem => None,
            FileKind::Coupled => Some(read_coupling(&file, path, n, meta.cq_method.stages(), &bad)?),
        };
        let has_g = file.link_exists("/cq/G");
        drop(file);
        let stiffness = MappedF64::open(path, "/cq/S")?;
        let probes = MappedF64::open(path, "/cq/P")?;
        let g_and_h = if has_g {
            Some((MappedF64::open(path, "/cq/G")?, MappedF64::open(path, "/cq/H")?))
        } else {
            None
        };
        let tails = match meta.fast_history {
            None => None,
            Some(_) => Some([
                MappedF64::open(path, "/cq/tail_poles")?,
                MappedF64::open(path, "/cq/S_tail")?,
                MappedF64::open(path, "/cq/P_tail")?,
            ]),
        };
        let single = if meta.single {
            Some([MappedF32::open(path, "/cq/S32")?, MappedF32::open(path, "/cq/S_tail32")?])
        } else {
            None
        };
        let loads = if coupling.as_ref().is_some_and(|c| !c.load_forces.is_empty()) {
            Some([MappedF64::open(path, "/cq/L_S")?, MappedF64::open(path, "/cq/L_P")?])
        } else {
            None
        };
        let lags = meta.cq_method.lags_read(meta.steps);
        let (steps, probe_steps) = meta.fast_history.map_or((lags, lags), |(j, jp)| (j + 1, jp + 1));
        let meta_steps = meta.steps;
        // A Runge-Kutta CQ stores stage blocks: `stages` times the DOFs each way.
        let st = meta.cq_method.stages();
        let dofs = st * coupling.as_ref().map_or(2 * n, |c| 2 * c.interface.len());
        let nt2 = 2 * TractionSpace::new(&mesh).len();
        if let Some((g, h)) = &g_and_h
            && (g.shape() != [steps, nt2, nt2] || h.shape() != [steps, nt2, 2 * n])
        {
            return Err(bad(format!("G / H shapes {:?} / {:?} do not match the mesh", g.shape(), h.shape())));
        }
        let stored_lags = if single.is_some() { 1 } else { steps };
        let single_fits = single.as_ref().is_none_or(|[w, c]| {
            w.shape() == [steps, dofs, dofs] && c.shape().get(1..) == Some(&[dofs, dofs][..])
        });
        if stiffness.shape() != [stored_lags, dofs, dofs]
            || !single_fits
            || probes.shape() != [probe_steps, st * 2 * points.len(), dofs]
            || traction_to_force.len() != 2 * n * nt2
        {
            // Runge-Kutta files of builds before 2026-12-25 stored an unread W_N.
            let older = if st > 1 && stiffness.shape().first() == Some(&(stored_lags + 1)) {
                format!(
                    " (a {} file stores W_0..W_(N-1); this one is of an older build: rebuild it)",
                    meta.cq_method.name()
                )
            } else {
                String::new()
            };
            return Err(bad(format!(
                "stack shapes {:?} / {:?} do not match {n} nodes and N = {}{older}",
                stiffness.shape(),
                probes.shape(),
                meta.steps
            )));
        }
        if let Some([poles, s, p]) = &tails {
            // A decimated history keeps P direct: no coarse samples.
            let (r, rp) = match meta.decimation {
                None => {
                    (poles.shape().first().copied().unwrap_or(0), poles.shape().first().copied().unwrap_or(0))
                }
                Some(_) => (s.shape().first().copied().unwrap_or(0), 0),
            };
            if s.shape() != [r, dofs, dofs] || p.shape() != [rp, st * 2 * points.len(), dofs] {
                return Err(bad(format!(
                    "tail shapes {:?} / {:?} do not match {} poles and {dofs} DOFs",
                    s.shape(),
                    p.shape(),
                    r
                )));
            }
        }
        if let Some([ls, lp]) = &loads {
            let nl = st * coupling.as_ref().map_or(0, |c| c.load_forces.len());
            if ls.shape() != [meta_steps + 1, dofs, nl]
                || lp.shape() != [meta_steps + 1, st * 2 * points.len(), nl]
            {
                return Err(bad(format!(
                    "load response shapes {:?} / {:?} do not match {dofs} DOFs, {nl} loads and N = {meta_steps}",
                    ls.shape(),
                    lp.shape()
                )));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            meta,
            mesh,
            points,
            stiffness,
            probes,
            traction_to_force,
            g_and_h,
            tails,
            single,
            loads,
            coupling,
            identity,
            steps_used: meta_steps,
            _in_use: {
                super::catalog::mark_used(path);
                in_use
            },
        })
    }

    /// Refuses operators built for something else than the coupled `cp`, naming the field.
    pub fn check_matches_coupled(&self, cp: &CoupledProblem) -> Result<()> {
        if self.coupling.is_none() {
            return Err(Error::Mismatch {
                path: self.path.clone(),
                field: "kind".into(),
                file: self.meta.kind.name().into(),
                case: "coupled".into(),
            });
        }
        self.check_scalars(Scalars::of(&cp.bem))?;
        let case_kind = history_kind(cp.bem.history.as_ref());
        if self.history_kind() != case_kind {
            return Err(self.history_mismatch(case_kind));
        }
        self.check_precision(cp.bem.history.as_ref())?;
        let stored = self.coupling.as_ref().map_or(0, |c| c.load_forces.len());
        let same_loads = self.coupling.as_ref().is_some_and(|c| c.load_forces == cp.load_forces);
        if !same_loads {
            return Err(Error::Mismatch {
                path: self.path.clone(),
                field: "load (on the free surface: boundary, kind or count)".into(),
                file: format!("{stored} loads on the BEM side"),
                case: format!("{} loads on the BEM side", cp.load_forces.len()),
            });
        }
        self.check_fingerprint(
            coupled_fingerprint(cp),
            "geometry (interface nodes, mesh, probes or CQ options)",
        )
    }

    /// Refuses operators built for something else than `problem`, naming the field.
    pub fn check_matches(&self, problem: &BemProblem) -> Result<()> {
        if self.coupling.is_some() {
            return Err(Error::Mismatch {
                path: self.path.clone(),
                field: "kind".into(),
                file: "coupled".into(),
                case: "bem".into(),
            });
        }
        self.check_scalars(Scalars::of(problem))?;
        let case_kind = history_kind(problem.history.as_ref());
        if self.history_kind() != case_kind {
            return Err(self.history_mismatch(case_kind));
        }
        self.check_precision(problem.history.as_ref())?;
        self.check_fingerprint(fingerprint(problem), "geometry (mesh, probes or CQ options)")
    }

    /// "direct", "fast" or "decimated": the history the file holds.
    fn history_kind(&self) -> &'static str {
        match (self.meta.fast_history, self.meta.decimation) {
            (None, _) => "direct",
            (Some(_), None) => "fast",
            (Some(_), Some(_)) => "decimated",
        }
    }

    /// Refuses a file whose history weights are in another precision than the case asks.
    fn check_precision(&self, plan: Option<&crate::history_tail::HistoryPlan>) -> Result<()> {
        let name = |single: bool| if single { "f32" } else { "f64" };
        let case = plan.is_some_and(|p| p.single);
        if self.meta.single != case {
            return Err(Error::Mismatch {
                path: self.path.clone(),
                field: "bem.history_precision".into(),
                file: name(self.meta.single).into(),
                case: name(case).into(),
            });
        }
        Ok(())
    }

    fn history_mismatch(&self, case: &str) -> Error {
        Error::Mismatch {
            path: self.path.clone(),
            field: "bem.history".into(),
            file: self.history_kind().into(),
            case: case.into(),
        }
    }

    fn check_fingerprint(&self, fp: String, field: &str) -> Result<()> {
        if self.meta.fingerprint != fp {
            return Err(Error::Mismatch {
                path: self.path.clone(),
                field: field.to_owned(),
                file: self.meta.fingerprint.clone(),
                case: fp,
            });
        }
        Ok(())
    }

    /// The checks that need no packing: the file's kind (coupled or BEM-only) and its time
    /// step, step count, material and thickness against the case's. Cheap; the geometry
    /// (fingerprint) is checked when the run builds its problem.
    pub fn check_case_scalars(&self, case: &Case) -> Result<()> {
        let coupled = self.coupling.is_some();
        if coupled != case.has_dem() {
            let name = |c: bool| if c { "coupled" } else { "bem" };
            return Err(Error::Mismatch {
                path: self.path.clone(),
                field: "kind".into(),
                file: name(coupled).into(),
                case: name(case.has_dem()).into(),
            });
        }
        let m = &case.material;
        let (dt, steps) = match (coupled, case.bem.dt.given_substeps(case.time.dt)) {
            (false, _) => (Some(case.time.dt), case.time.steps()),
            (true, Some(k)) => (Some(k as f64 * case.time.dt), case.time.steps_of(k as f64 * case.time.dt)),
            // k follows from the mesh: checked when the run builds its problem.
            (true, None) => (None, 0),
        };
        // (A fast case may be served by a direct file: one too short for a tail to pay is built
        // direct. The run's problem decides, [`Self::check_matches_coupled`].)
        if case.bem.history.is_direct() && self.meta.fast_history.is_some() {
            return Err(self.history_mismatch("direct"));
        }
        self.check_scalars(Scalars {
            method: case.bem.cq.into(),
            dt,
            steps,
            young: m.young,
            poisson: m.poisson,
            density: m.density,
            thickness: case.model.thickness,
        })
    }

    fn check_scalars(&self, want: Scalars) -> Result<()> {
        let m = &self.meta;
        let mismatch = |field: &str, file: String, case: String| {
            Err(Error::Mismatch { path: self.path.clone(), field: field.to_owned(), file, case })
        };
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
        if m.cq_method != want.method {
            return mismatch("bem.cq", m.cq_method.name().into(), want.method.name().into());
        }
        if let Some(dt) = want.dt
            && !close(m.dt, dt)
        {
            let field = if self.coupling.is_some() { "bem.dt (Δt_B = k time.dt)" } else { "time.dt" };
            return mismatch(field, m.dt.to_string(), dt.to_string());
        }
        if want.steps > m.steps {
            return Err(Error::Case {
                key: "time.duration".into(),
                problem: format!(
                    "the case needs N = {} steps; {} holds {} (build it for the longer duration)",
                    want.steps,
                    self.path.display(),
                    m.steps
                ),
            });
        }
        for (field, file, case) in [
            ("material.young", m.material.young, want.young),
            ("material.poisson", m.material.poisson, want.poisson),
            ("material.density", m.material.density, want.density),
            ("model.thickness", m.thickness, want.thickness),
        ] {
            if !close(file, case) {
                return mismatch(field, file.to_string(), case.to_string());
            }
        }
        Ok(())
    }

    /// Fails when the file is no longer the one verified at open (rewritten, truncated or
    /// replaced since): results read from it cannot be trusted.
    pub fn unchanged(&self) -> Result<()> {
        let faulted = self.stiffness.damaged()
            || self.probes.damaged()
            || self.g_and_h.as_ref().is_some_and(|(g, h)| g.damaged() || h.damaged())
            || self.tails.as_ref().is_some_and(|t| t.iter().any(MappedF64::damaged))
            || self.single.as_ref().is_some_and(|t| t.iter().any(MappedF32::damaged))
            || self.loads.as_ref().is_some_and(|t| t.iter().any(MappedF64::damaged));
        match super::verify::FileIdentity::of(&self.path) {
            Ok(now) if now == self.identity && !faulted => Ok(()),
            _ => Err(Error::Dataset {
                path: self.path.clone(),
                dataset: "/".into(),
                problem: "the file changed while it was in use (rewritten or replaced): results from it are discarded".into(),
            }),
        }
    }

    /// Limits the views to the weights a case of `n` steps reads (`n + 1`, or `n` for a
    /// Runge-Kutta scheme), at most the file's N.
    pub fn use_steps(&mut self, n: usize) -> Result<()> {
        if n > self.meta.steps {
            return Err(Error::Case {
                key: "time.duration".into(),
                problem: format!(
                    "the case needs N = {n} steps; {} holds {}",
                    self.path.display(),
                    self.meta.steps
                ),
            });
        }
        self.steps_used = n;
        Ok(())
    }

    /// Lags of a direct stack that the case's N steps read ([`CqScheme::lags_read`]; a fast
    /// history's window is shorter).
    fn lags_used(&self) -> usize {
        self.meta.cq_method.lags_read(self.steps_used)
    }

    /// The stiffness sequence.
    pub fn stiffness_view(&self) -> StackView<'_> {
        stack(&self.stiffness).first(self.lags_used())
    }

    /// S^(k) as the march sums it: the stack, or a single-precision history's f32 window with
    /// lag 0 in f64 beside it.
    pub fn history_weights(&self) -> StackRef<'_> {
        match &self.single {
            Some([w, _]) => StackRef::F32 {
                lags: stack(w).first(self.lags_used()),
                lag0: self.stiffness_view().matrix(0),
            },
            None => self.stiffness_view().into(),
        }
    }

    /// The G^(k), H^(k) stacks, when the file has them.
    pub fn g_and_h_views(&self) -> Option<(StackView<'_>, StackView<'_>)> {
        let steps = self.lags_used();
        self.g_and_h.as_ref().map(|(g, h)| (stack(g).first(steps), stack(h).first(steps)))
    }

    /// The tails of S and P of a fast history (S's coarse samples in f32 for a
    /// single-precision one).
    pub fn tail_views(&self) -> Option<(TailView<'_>, TailView<'_>)> {
        self.tails.as_ref().map(|[poles, s, p]| {
            let (poles, decimation) = (poles.as_slice(), self.meta.decimation);
            let coefficients = match &self.single {
                Some([_, c]) => StackRef::F32 { lags: stack(c), lag0: &[] },
                None => stack(s).into(),
            };
            (
                TailView { poles, coefficients, decimation, fft: true },
                TailView { poles, coefficients: stack(p).into(), decimation, fft: true },
            )
        })
    }

    /// The response L^(k), Q^(k) to the loads on the BEM side, when the case has any.
    pub fn load_views(&self) -> Option<(StackView<'_>, StackView<'_>)> {
        let steps = self.steps_used + 1;
        self.loads.as_ref().map(|[ls, lp]| (stack(ls).first(steps), stack(lp).first(steps)))
    }

    /// The probe sequence.
    pub fn probes_view(&self) -> StackView<'_> {
        stack(&self.probes).first(self.lags_used())
    }
}
