//! Dense LU with partial pivoting on faer matrices, real or complex, sequential on purpose.
//!
//! The assembler parallelises over CQ frequencies, so each factorisation runs on one thread
//! (`Par::Seq`): that keeps results bitwise identical for any thread count and avoids
//! oversubscribing rayon. The packed factors and the row permutation are plain data, so the
//! operator store can save them and the runner can solve without refactorising.

use crate::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::perm::PermRef;
use faer::traits::ComplexField;
use faer::{Mat, MatMut, MatRef, Par, c64};

/// The entries of `m` row by row (the operator file's and the runners' layout of N and K).
pub fn row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows()).flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)])).collect()
}

/// Modulus of a real or complex scalar, for pivot checks.
pub trait Modulus: ComplexField + Copy {
    /// |x|.
    fn modulus(&self) -> f64;
}
impl Modulus for f64 {
    fn modulus(&self) -> f64 {
        self.abs()
    }
}
impl Modulus for c64 {
    fn modulus(&self) -> f64 {
        self.norm()
    }
}

/// P A = L U of a square matrix: L unit lower (strict lower part of `packed`), U upper.
#[derive(Debug, Clone)]
pub struct DenseLu<T> {
    packed: Mat<T>,
    /// `perm[i]` = row of A that became row i of P A.
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
}

impl<T: Modulus> DenseLu<T> {
    /// Factorises `a`. Fails with [`Error::Singular`] when a pivot is zero, not finite, or
    /// below `n * eps` times the largest pivot: the solve would be meaningless.
    pub fn factor(a: MatRef<'_, T>) -> Result<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(Error::Shape {
                what: "LU",
                expected: format!("square matrix, got {n}x{}", a.ncols()),
            });
        }
        let mut packed = a.to_owned();
        let mut perm = vec![0usize; n];
        let mut perm_inv = vec![0usize; n];
        let mut buf =
            MemBuffer::new(factor::lu_in_place_scratch::<usize, T>(n, n, Par::Seq, Default::default()));
        factor::lu_in_place(
            packed.as_mut(),
            &mut perm,
            &mut perm_inv,
            Par::Seq,
            MemStack::new(&mut buf),
            Default::default(),
        );
        let lu = Self { packed, perm, perm_inv };
        lu.check_pivots()?;
        Ok(lu)
    }

    /// Rebuilds factors saved with [`DenseLu::packed`] and [`DenseLu::row_perm`].
    pub fn from_parts(packed: Mat<T>, perm: Vec<usize>) -> Result<Self> {
        let n = packed.nrows();
        if packed.ncols() != n || perm.len() != n {
            return Err(Error::Shape {
                what: "LU factors",
                expected: format!("n x n with n pivots, got {}x{} and {}", n, packed.ncols(), perm.len()),
            });
        }
        let mut perm_inv = vec![usize::MAX; n];
        for (i, &p) in perm.iter().enumerate() {
            if p >= n || perm_inv[p] != usize::MAX {
                return Err(Error::Shape { what: "LU pivots", expected: format!("a permutation of 0..{n}") });
            }
            perm_inv[p] = i;
        }
        let lu = Self { packed, perm, perm_inv };
        lu.check_pivots()?;
        Ok(lu)
    }

    fn check_pivots(&self) -> Result<()> {
        let n = self.packed.nrows();
        let largest = (0..n).map(|i| self.packed[(i, i)].modulus()).fold(0.0, f64::max);
        let floor = largest * f64::EPSILON * n as f64;
        for index in 0..n {
            let p = self.packed[(index, index)].modulus();
            if !p.is_finite() || p <= floor {
                return Err(Error::Singular { index, pivot: p, largest });
            }
        }
        Ok(())
    }

    /// Order of the matrix.
    pub fn dim(&self) -> usize {
        self.perm.len()
    }

    /// L (strictly below the diagonal, unit diagonal implied) and U packed in one matrix.
    pub fn packed(&self) -> MatRef<'_, T> {
        self.packed.as_ref()
    }

    /// Row permutation: row i of P A is row `row_perm()[i]` of A.
    pub fn row_perm(&self) -> &[usize] {
        &self.perm
    }

    /// Overwrites `rhs` (n x k) with A^-1 rhs.
    pub fn solve_in_place(&self, rhs: MatMut<'_, T>) {
        let n = self.dim();
        assert_eq!(rhs.nrows(), n, "right-hand side has the wrong number of rows");
        // SAFETY: `perm`/`perm_inv` are inverse permutations of 0..n (built by faer or checked
        // in `from_parts`).
        let perm = unsafe { PermRef::new_unchecked(&self.perm, &self.perm_inv, n) };
        let mut buf = MemBuffer::new(solve::solve_in_place_scratch::<usize, T>(n, rhs.ncols(), Par::Seq));
        let lu = self.packed.as_ref();
        solve::solve_in_place(lu, lu, perm, rhs, Par::Seq, MemStack::new(&mut buf));
    }

    /// A^-1 rhs as a new matrix.
    pub fn solve(&self, rhs: MatRef<'_, T>) -> Mat<T> {
        let mut x = rhs.to_owned();
        self.solve_in_place(x.as_mut());
        x
    }

    /// A^-1 rhs for one right-hand side.
    pub fn solve_vec(&self, rhs: &[T]) -> Vec<T> {
        let mut x = Mat::<T>::from_fn(rhs.len(), 1, |i, _| rhs[i]);
        self.solve_in_place(x.as_mut());
        (0..rhs.len()).map(|i| x[(i, 0)]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic, well-conditioned complex test matrix (diagonally dominant).
    fn test_matrix(n: usize) -> Mat<c64> {
        Mat::from_fn(n, n, |i, j| {
            let (a, b) = (i as f64, j as f64);
            let off = c64::new((0.7 * a + 1.3 * b).sin(), (0.4 * a * b + 0.1).cos());
            if i == j { off + c64::new(2.0 * n as f64, -(n as f64)) } else { off }
        })
    }

    #[test]
    fn complex_lu_solve_recovers_a_known_solution() {
        let n = 40;
        let a = test_matrix(n);
        let x = Mat::from_fn(n, 3, |i, k| c64::new(i as f64 - 7.0, (k + 1) as f64 * 0.5));
        let b = &a * &x;
        let lu = DenseLu::factor(a.as_ref()).unwrap();
        let got = lu.solve(b.as_ref());
        let err =
            (0..n).flat_map(|i| (0..3).map(move |k| (i, k))).map(|(i, k)| (got[(i, k)] - x[(i, k)]).norm());
        let max_err = err.fold(0.0, f64::max);
        assert!(max_err < 1e-12 * n as f64, "max error {max_err:e}");
    }

    #[test]
    fn saved_factors_solve_like_the_original() {
        let a = test_matrix(12);
        let lu = DenseLu::factor(a.as_ref()).unwrap();
        let again = DenseLu::from_parts(lu.packed().to_owned(), lu.row_perm().to_vec()).unwrap();
        let b = Mat::from_fn(12, 1, |i, _| c64::new(1.0, i as f64));
        let (x1, x2) = (lu.solve(b.as_ref()), again.solve(b.as_ref()));
        assert!((0..12).all(|i| x1[(i, 0)] == x2[(i, 0)]));
    }

    #[test]
    fn singular_matrix_is_refused_with_the_pivot_index() {
        let mut a = Mat::<f64>::from_fn(4, 4, |i, j| (i * 4 + j) as f64 + 1.0);
        // Rows 0..4 of (i*4+j+1) span only rank 2.
        a[(0, 0)] = 1.0;
        let err = DenseLu::factor(a.as_ref()).unwrap_err();
        assert!(matches!(err, Error::Singular { index: 2 | 3, .. }), "{err}");
    }

    #[test]
    fn bad_permutation_is_refused() {
        let err = DenseLu::from_parts(Mat::<f64>::identity(3, 3), vec![0, 0, 2]).unwrap_err();
        assert!(err.to_string().contains("permutation"), "{err}");
    }
}
