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
//! Both sum the history in blocks of 32 steps (each matrix read once per block) in a
//! fixed order, so results do not depend on the thread count.

use crate::linalg::DenseLu;
use crate::march::{BLOCK, Levels, StackView, add_far, add_near};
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
}

fn solve(lu: &DenseLu<f64>, rhs: &[f64]) -> Vec<f64> {
    let mut x = Mat::<f64>::from_fn(rhs.len(), 1, |i, _| rhs[i]);
    lu.solve_in_place(x.as_mut());
    (0..rhs.len()).map(|i| x[(i, 0)]).collect()
}

/// The fast path: interface-sized S^(k).
pub struct FastCoupling<'a> {
    s: StackView<'a>,
    k: DenseLu<f64>,
    u: Levels,
    /// far[:, n - n0] = sum_{k < n0} S^(n-k) u^(k) for the levels n of the current block.
    far: Mat<f64>,
    n0: usize,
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
        Ok(Self {
            s,
            k,
            u: vec![vec![0.0; s.rows]],
            far: Mat::zeros(s.rows, 0),
            n0: 1,
            rows: (0..s.rows).collect(),
        })
    }
}

impl InterfaceStepper for FastCoupling<'_> {
    fn step(&mut self, h_d: &[f64]) -> Vec<f64> {
        let n = self.u.len(); // the level being solved
        let m = self.s.rows;
        if n >= self.n0 + self.far.ncols() {
            self.n0 = n;
            let n1 = (n + BLOCK).min(self.s.len());
            self.far = Mat::zeros(m, n1 - n);
            add_far(self.s, &self.u, n, n1, 1.0, &mut self.far);
        }
        let mut hist: Vec<f64> = (0..m).map(|r| self.far[(r, n - self.n0)]).collect();
        add_near(self.s, &self.u, self.n0, n, &self.rows, 1.0, &mut hist);
        let rhs: Vec<f64> = h_d.iter().zip(&hist).map(|(d, b)| d - b).collect();
        let next = solve(&self.k, &rhs);
        self.u.push(next.clone());
        next
    }

    fn interface_levels(&self) -> &Levels {
        &self.u
    }
}

/// The paper's path: the whole boundary's G^(k), H^(k), N.
pub struct PaperCoupling<'a> {
    g: StackView<'a>,
    h: StackView<'a>,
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
    u: Levels,
    t: Levels,
    ui: Levels,
    far: Mat<f64>,
    n0: usize,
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
        for (i, &mass) in masses.iter().enumerate() {
            for c in 0..2 {
                kc[(2 * i + c, 2 * i + c)] += mass / (dt * dt);
            }
        }
        let k = DenseLu::factor(kc.as_ref())?;
        let n_mat = n_ref.to_owned();
        Ok(Self {
            g,
            h,
            n_mat,
            g0,
            a,
            kb,
            idof: idof.clone(),
            fdof,
            kff,
            k,
            u: vec![vec![0.0; m]],
            t: vec![vec![0.0; mt]],
            ui: vec![vec![0.0; idof.len()]],
            far: Mat::zeros(mt, 0),
            n0: 1,
            rows: (0..mt).collect(),
        })
    }
}

impl InterfaceStepper for PaperCoupling<'_> {
    fn step(&mut self, h_d: &[f64]) -> Vec<f64> {
        let n = self.u.len();
        let (mt, m) = (self.g.rows, self.h.cols);
        if n >= self.n0 + self.far.ncols() {
            self.n0 = n;
            let n1 = (n + BLOCK).min(self.g.len());
            self.far = Mat::zeros(mt, n1 - n);
            add_far(self.h, &self.u, n, n1, 1.0, &mut self.far);
            add_far(self.g, &self.t, n, n1, -1.0, &mut self.far);
        }
        // hist = sum_{k<n} (H^(n-k) u^(k) - G^(n-k) t^(k)); b = G0^-1 hist; r = N b, so that
        // the boundary forces are f = N t = K_B u + r (eqs. 37-39).
        let mut hist: Vec<f64> = (0..mt).map(|r| self.far[(r, n - self.n0)]).collect();
        add_near(self.h, &self.u, self.n0, n, &self.rows, 1.0, &mut hist);
        add_near(self.g, &self.t, self.n0, n, &self.rows, -1.0, &mut hist);
        let mut b = Mat::<f64>::from_fn(mt, 1, |r, _| hist[r]);
        self.g0.solve_in_place(b.as_mut());
        let r = &self.n_mat * &b;
        // Free DOFs carry no force: u_F = -K_FF^-1 (K_FI u_I + r_F); the interface sees
        // r_c = r_I - K_IF K_FF^-1 r_F.
        let (idof, fdof) = (&self.idof, &self.fdof);
        let r_f: Vec<f64> = fdof.iter().map(|&f| r[(f, 0)]).collect();
        let y_f = match &self.kff {
            Some(lu) => solve(lu, &r_f),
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
        let ui = solve(&self.k, &rhs);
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
            for (&f, v) in fdof.iter().zip(solve(lu, &z)) {
                un[f] = -v;
            }
        }
        let uvec = Mat::<f64>::from_fn(m, 1, |i, _| un[i]);
        let tn = &self.a * &uvec + &b;
        self.u.push(un);
        self.t.push((0..mt).map(|i| tn[(i, 0)]).collect());
        self.ui.push(ui.clone());
        ui
    }

    fn interface_levels(&self) -> &Levels {
        &self.ui
    }
}
