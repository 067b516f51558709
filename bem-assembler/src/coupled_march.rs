//! The BEM half of one coupled step (paper §3.3, DESIGN §5): given the DEM's
//! h_D^(n+1) = f_D^(n) + K_D (2 u^(n) - u^(n-1)) on the interface DOFs (eq. 44), solve
//! K u^(n+1) = h_B^(n+1) + h_D^(n+1) (eq. 49) and advance the BEM history.
//!
//! Two steppers that are the same method in exact arithmetic:
//! - [`FastCoupling`]: h_B^(n+1) = -sum_{k<=n} S^(n+1-k) u^(k) with the interface-condensed
//!   sequence S^(k) and K = S^(0) + K_D;
//! - [`PaperCoupling`]: the stored G^(k), H^(k) of the whole boundary (eqs. 34, 36-39), the
//!   free boundary DOFs eliminated from K_B = N G0^-1 H0 by a Schur complement each step,
//!   tractions and boundary displacements kept as history.
//!
//! Both sum their history with [`History`] (blocked, in a fixed order: results do not
//! depend on the thread count).

use crate::coupled_problem::dem_inertia_diagonal;
use crate::history::{History, Levels, SavedHistory, StackView, Term};
use crate::linalg::DenseLu;
use crate::operators::Condensation;
use crate::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// One coupled BEM step at a time.
pub trait InterfaceStepper {
    /// Solves eq. (49) for the next level u_I^(n+1) given h_D^(n+1), records it, returns it.
    fn step(&mut self, h_d: &[f64]) -> Vec<f64>;
    /// The interface displacements u_I^(0..=n) so far.
    fn interface_levels(&self) -> &Levels;
    /// What a checkpoint keeps of the stepper.
    fn saved(&self) -> SavedStepper;
    /// Continues from `saved` (of a stepper of the same operators), bit for bit.
    fn resume(&mut self, saved: SavedStepper) -> Result<()>;
}

/// An [`InterfaceStepper`] as a checkpoint keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct SavedStepper {
    /// The BEM history.
    pub history: SavedHistory,
    /// The interface levels u_I^(0..=n) (the paper path keeps them beside its history).
    pub interface: Levels,
}

fn resumed(history: &mut History<'_>, saved: SavedHistory) -> Result<()> {
    history.resume(saved).map_err(|problem| Error::Case { key: "(checkpoint)".into(), problem })
}

/// The fast path: interface-sized S^(k).
pub struct FastCoupling<'a> {
    k: DenseLu<f64>,
    /// sum_{k<=n} S^(n+1-k) u^(k), with the levels u^(k) as its input.
    history: History<'a>,
    /// 0..rows of S, the rows every history sum covers.
    rows: Vec<usize>,
}

impl<'a> FastCoupling<'a> {
    /// Starts at rest (u^(0) = 0) with the condensed sequence `s` and the factors of K.
    pub fn new(s: StackView<'a>, k: DenseLu<f64>) -> Result<Self> {
        if s.rows != s.cols || k.dim() != s.rows {
            return Err(Error::Shape {
                what: "condensed interface sequence",
                expected: format!(
                    "square matrices of the size of K ({}), got {}x{}",
                    k.dim(),
                    s.rows,
                    s.cols
                ),
            });
        }
        let mut history = History::new(vec![Term { weights: s, sign: 1.0 }], s.len());
        history.push(vec![vec![0.0; s.rows]]);
        Ok(Self { k, history, rows: (0..s.rows).collect() })
    }
}

impl InterfaceStepper for FastCoupling<'_> {
    fn step(&mut self, h_d: &[f64]) -> Vec<f64> {
        let hist = self.history.sum(&self.rows);
        let rhs: Vec<f64> = h_d.iter().zip(&hist).map(|(d, b)| d - b).collect();
        let next = self.k.solve_vec(&rhs);
        self.history.push(vec![next.clone()]);
        next
    }

    fn interface_levels(&self) -> &Levels {
        self.history.input(0)
    }

    fn saved(&self) -> SavedStepper {
        SavedStepper { history: self.history.saved(), interface: vec![] }
    }

    fn resume(&mut self, saved: SavedStepper) -> Result<()> {
        resumed(&mut self.history, saved.history)
    }
}

/// The paper's path: the whole boundary's G^(k), H^(k), N.
pub struct PaperCoupling<'a> {
    n_mat: Mat<f64>,
    g0: DenseLu<f64>,
    /// G0^-1 H0.
    a: Mat<f64>,
    /// K_B = N G0^-1 H0 (eq. 38).
    kb: Mat<f64>,
    idof: Vec<usize>,
    fdof: Vec<usize>,
    kff: Option<DenseLu<f64>>,
    /// K_c + K_D, K_c = K_II - K_IF K_FF^-1 K_FI.
    k: DenseLu<f64>,
    /// sum_{k<n} (H^(n-k) u^(k) - G^(n-k) t^(k)): inputs u (term 0) and t (term 1).
    history: History<'a>,
    ui: Levels,
    /// 0..rows of G and H.
    rows: Vec<usize>,
}

fn dofs(nodes: &[usize]) -> Vec<usize> {
    nodes.iter().flat_map(|&k| [2 * k, 2 * k + 1]).collect()
}

impl<'a> PaperCoupling<'a> {
    /// Starts at rest. `n_mat` is N (2n x 2nt, row-major); `masses` one per interface node.
    pub fn new(
        g: StackView<'a>,
        h: StackView<'a>,
        n_mat: &[f64],
        cond: &Condensation,
        masses: &[f64],
        dt: f64,
    ) -> Result<Self> {
        let (mt, m) = (g.rows, h.cols);
        if g.cols != mt || h.rows != mt || n_mat.len() != m * mt || masses.len() != cond.interface.len() {
            return Err(Error::Shape {
                what: "G, H, N of the paper path",
                expected: format!("G {mt}x{mt}, H {mt}x{m}, N {m}x{mt}, one mass per interface node"),
            });
        }
        let g0 = DenseLu::factor(MatRef::from_row_major_slice(g.matrix(0), mt, mt))?;
        let n_ref = MatRef::from_row_major_slice(n_mat, m, mt);
        let a = g0.solve(MatRef::from_row_major_slice(h.matrix(0), mt, m));
        let mut kb = Mat::<f64>::zeros(m, m);
        matmul(kb.as_mut(), Accum::Replace, n_ref, a.as_ref(), 1.0, Par::Seq);
        let idof = dofs(&cond.interface);
        let mut held = vec![false; m / 2];
        for &k in cond.interface.iter().chain(&cond.fixed) {
            held[k] = true;
        }
        let fdof = dofs(&(0..m / 2).filter(|&k| !held[k]).collect::<Vec<_>>());
        let pick = |rows: &[usize], cols: &[usize]| {
            Mat::<f64>::from_fn(rows.len(), cols.len(), |i, j| kb[(rows[i], cols[j])])
        };
        let mut kc = pick(&idof, &idof);
        let kff = if fdof.is_empty() {
            None
        } else {
            let lu = DenseLu::factor(pick(&fdof, &fdof).as_ref())?;
            let x = lu.solve(pick(&fdof, &idof).as_ref());
            kc = &kc - pick(&idof, &fdof) * &x;
            Some(lu)
        };
        for (i, kd) in dem_inertia_diagonal(masses, dt).into_iter().enumerate() {
            kc[(i, i)] += kd;
        }
        let k = DenseLu::factor(kc.as_ref())?;
        let n_mat = n_ref.to_owned();
        let mut history =
            History::new(vec![Term { weights: h, sign: 1.0 }, Term { weights: g, sign: -1.0 }], g.len());
        history.push(vec![vec![0.0; m], vec![0.0; mt]]);
        Ok(Self {
            n_mat,
            g0,
            a,
            kb,
            idof: idof.clone(),
            fdof,
            kff,
            k,
            history,
            ui: vec![vec![0.0; idof.len()]],
            rows: (0..mt).collect(),
        })
    }
}

impl InterfaceStepper for PaperCoupling<'_> {
    fn step(&mut self, h_d: &[f64]) -> Vec<f64> {
        let (mt, m) = (self.rows.len(), self.n_mat.nrows());
        // b = G0^-1 hist; r = N b, so that the boundary forces are f = N t = K_B u + r
        // (eqs. 37-39).
        let hist = self.history.sum(&self.rows);
        let mut b = Mat::<f64>::from_fn(mt, 1, |r, _| hist[r]);
        self.g0.solve_in_place(b.as_mut());
        let r = &self.n_mat * &b;
        // Free DOFs carry no force: u_F = -K_FF^-1 (K_FI u_I + r_F); the interface sees
        // r_c = r_I - K_IF K_FF^-1 r_F.
        let (idof, fdof) = (&self.idof, &self.fdof);
        let r_f: Vec<f64> = fdof.iter().map(|&f| r[(f, 0)]).collect();
        let y_f = match &self.kff {
            Some(lu) => lu.solve_vec(&r_f),
            None => vec![],
        };
        let rhs: Vec<f64> = idof
            .iter()
            .zip(h_d)
            .map(|(&i, d)| {
                let rc = r[(i, 0)] - fdof.iter().zip(&y_f).map(|(&f, y)| self.kb[(i, f)] * y).sum::<f64>();
                d - rc
            })
            .collect();
        let ui = self.k.solve_vec(&rhs);
        let mut un = vec![0.0; m];
        for (&i, &v) in idof.iter().zip(&ui) {
            un[i] = v;
        }
        if let Some(lu) = &self.kff {
            let z: Vec<f64> = fdof
                .iter()
                .enumerate()
                .map(|(a, &f)| idof.iter().zip(&ui).map(|(&i, v)| self.kb[(f, i)] * v).sum::<f64>() + r_f[a])
                .collect();
            for (&f, v) in fdof.iter().zip(lu.solve_vec(&z)) {
                un[f] = -v;
            }
        }
        let uvec = Mat::<f64>::from_fn(m, 1, |i, _| un[i]);
        let tn = &self.a * &uvec + &b;
        self.history.push(vec![un, (0..mt).map(|i| tn[(i, 0)]).collect()]);
        self.ui.push(ui.clone());
        ui
    }

    fn interface_levels(&self) -> &Levels {
        &self.ui
    }

    fn saved(&self) -> SavedStepper {
        SavedStepper { history: self.history.saved(), interface: self.ui.clone() }
    }

    fn resume(&mut self, saved: SavedStepper) -> Result<()> {
        if saved.interface.len() != saved.history.inputs.first().map_or(0, Vec::len) {
            return Err(Error::Case {
                key: "(checkpoint)".into(),
                problem: "interface levels and history disagree".into(),
            });
        }
        resumed(&mut self.history, saved.history)?;
        self.ui = saved.interface;
        Ok(())
    }
}
