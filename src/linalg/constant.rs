//! A constant symmetric positive definite matrix, factored once and solved many times: the
//! global matrix of projective dynamics (`crate::integrate::pbd::projective`).
//!
//! Built from lower-triangle triplets `(i, j, value)` with `i >= j` (duplicates are summed, as
//! faer's `try_new_from_triplets` does). [`ConstantSpd::factor`] runs faer's symbolic analysis
//! (AMD ordering) and the numeric `L L^T` once; [`ConstantSpd::solve_in_place`] then solves
//! `A x = b` by the two triangular solves, in a scratch buffer allocated with the factor, so that
//! a solve allocates nothing. The number of numeric factorizations is kept
//! ([`ConstantSpd::factorizations`]), so a caller can show that it factored once.
//!
//! The factor is simplicial (one sparse column of `L` per unknown, not dense supernodes): on the
//! cloth and lattice matrices of projective dynamics (2D and 3D grids, 10^3 to 10^5 unknowns) its
//! solves were faster than the supernodal factor's, 0.5 to 0.7 times its time with three
//! right-hand sides (A/B, one process; `nnz(L)` is 0.77 times the supernodal's on the 64 x 64
//! cloth), and the factor is computed once. [`ConstantSpd::solve3_in_place`] solves three
//! right-hand sides stored interleaved (`[x, y, z]` per unknown, the coordinates of a particle)
//! in one pass over `L` and one over `L^T`: the three coordinates of projective dynamics' global
//! step, each entry of `L` read once for all three. It is this file's own loop over the CSC
//! arrays of faer's factor (column `j` of `L` holds its diagonal first), in the permuted order,
//! so the result equals three of faer's scalar solves to rounding (`tests/pbd.rs`).

use super::LinalgError;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, Triplet};
use faer::{ColMut, Conj, Par, Side};

/// A constant SPD matrix and its Cholesky factor.
pub struct ConstantSpd {
    n: usize,
    a: SparseColMat<usize, f64>,
    symbolic: Option<SymbolicCholesky<usize>>,
    l_values: Vec<f64>,
    /// CSC column starts and row indices of `L` (in the permuted order)
    l_col: Vec<usize>,
    l_row: Vec<usize>,
    /// the permuted three-column right-hand side of [`ConstantSpd::solve3_in_place`]
    work3: Vec<[f64; 3]>,
    mem: MemBuffer,
    factorizations: usize,
}

impl std::fmt::Debug for ConstantSpd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConstantSpd")
            .field("n", &self.n)
            .field("factorizations", &self.factorizations)
            .finish_non_exhaustive()
    }
}

impl ConstantSpd {
    /// The `n x n` matrix with the lower-triangle entries `lower` (`i >= j`; summed when repeated).
    pub fn from_lower(n: usize, lower: &[(usize, usize, f64)]) -> Result<Self, LinalgError> {
        let trip: Vec<Triplet<usize, usize, f64>> = lower
            .iter()
            .map(|&(i, j, v)| Triplet::new(i.max(j), i.min(j), v))
            .collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &trip)
            .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        Ok(ConstantSpd {
            n,
            a,
            symbolic: None,
            l_values: Vec::new(),
            l_col: Vec::new(),
            l_row: Vec::new(),
            work3: Vec::new(),
            mem: MemBuffer::new(StackReq::empty()),
            factorizations: 0,
        })
    }

    /// Order of the matrix.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Numeric factorizations done so far.
    pub fn factorizations(&self) -> usize {
        self.factorizations
    }

    /// Whether it has been factored.
    pub fn is_factored(&self) -> bool {
        self.symbolic.is_some()
    }

    /// The symbolic analysis and the numeric `L L^T` (a non-positive pivot is an error: the
    /// matrix is not positive definite).
    pub fn factor(&mut self) -> Result<(), LinalgError> {
        let sym = factorize_symbolic_cholesky(
            self.a.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
                ..Default::default()
            },
        )
        .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let req = StackReq::any_of(&[
            sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            sym.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        self.mem = MemBuffer::try_new(req).map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        self.l_values = vec![0.0; sym.len_val()];
        let SymbolicCholeskyRaw::Simplicial(simplicial) = sym.raw() else {
            return Err(LinalgError::Build("faer returned a supernodal factor".into()));
        };
        let l = simplicial.factor();
        self.l_col = l.col_ptr().to_vec();
        self.l_row = l.row_idx().to_vec();
        if self.l_col.len() != self.n + 1 || self.l_col[self.n] != self.l_values.len() {
            return Err(LinalgError::Build("unexpected simplicial factor layout".into()));
        }
        self.work3 = vec![[0.0; 3]; self.n];
        self.factorizations += 1;
        sym.factorize_numeric_llt::<f64>(
            &mut self.l_values,
            self.a.as_ref(),
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .map_err(|e| LinalgError::Factorization(format!("{e:?}")))?;
        self.symbolic = Some(sym);
        Ok(())
    }

    /// `b <- A^-1 b` with the factor (`b` is `n` long); an error when not factored.
    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<(), LinalgError> {
        let Some(sym) = &self.symbolic else {
            return Err(LinalgError::Factorization("the matrix was not factored".into()));
        };
        LltRef::<usize, f64>::new(sym, &self.l_values).solve_in_place_with_conj(
            Conj::No,
            ColMut::from_slice_mut(b).as_mat_mut(),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
        Ok(())
    }

    /// `b <- A^-1 b` for three right-hand sides at once, stored interleaved: `b[i]` holds row
    /// `i` of the three (`b` is `n` long); an error when not factored. Allocates nothing.
    pub fn solve3_in_place(&mut self, b: &mut [[f64; 3]]) -> Result<(), LinalgError> {
        let Some(sym) = &self.symbolic else {
            return Err(LinalgError::Factorization("the matrix was not factored".into()));
        };
        if b.len() != self.n {
            return Err(LinalgError::Build(format!(
                "{} rows for an order {}",
                b.len(),
                self.n
            )));
        }
        let x = &mut self.work3;
        match sym.perm() {
            Some(perm) => {
                for (xi, &p) in x.iter_mut().zip(perm.arrays().0) {
                    *xi = b[p];
                }
            }
            None => x.copy_from_slice(b),
        }
        lower_solve3(&self.l_col, &self.l_row, &self.l_values, x);
        lower_transpose_solve3(&self.l_col, &self.l_row, &self.l_values, x);
        match sym.perm() {
            Some(perm) => {
                for (bi, &p) in b.iter_mut().zip(perm.arrays().1) {
                    *bi = x[p];
                }
            }
            None => b.copy_from_slice(x),
        }
        Ok(())
    }
}

/// `x <- L^-1 x` (three columns, interleaved), `L` in CSC with its diagonal first in each column.
fn lower_solve3(col: &[usize], row: &[usize], l: &[f64], x: &mut [[f64; 3]]) {
    for j in 0..x.len() {
        let (s, e) = (col[j], col[j + 1]);
        let d = 1.0 / l[s];
        let xj = x[j].map(|v| v * d);
        x[j] = xj;
        for (&i, &v) in row[s + 1..e].iter().zip(&l[s + 1..e]) {
            let xi = &mut x[i];
            xi[0] -= v * xj[0];
            xi[1] -= v * xj[1];
            xi[2] -= v * xj[2];
        }
    }
}

/// `x <- L^-T x` (three columns, interleaved): column `j`'s dot products, in two interleaved
/// partial sums (two independent chains of multiply-adds).
fn lower_transpose_solve3(col: &[usize], row: &[usize], l: &[f64], x: &mut [[f64; 3]]) {
    for j in (0..x.len()).rev() {
        let (s, e) = (col[j], col[j + 1]);
        let (mut a, mut b) = (x[j], [0.0; 3]);
        let (rows, vals) = (&row[s + 1..e], &l[s + 1..e]);
        let (mut r2, mut v2) = (rows.chunks_exact(2), vals.chunks_exact(2));
        for (i2, w2) in (&mut r2).zip(&mut v2) {
            let (xi, xk) = (x[i2[0]], x[i2[1]]);
            for c in 0..3 {
                a[c] -= w2[0] * xi[c];
                b[c] -= w2[1] * xk[c];
            }
        }
        for (&i, &w) in r2.remainder().iter().zip(v2.remainder()) {
            let xi = x[i];
            for c in 0..3 {
                a[c] -= w * xi[c];
            }
        }
        let d = 1.0 / l[s];
        x[j] = [(a[0] + b[0]) * d, (a[1] + b[1]) * d, (a[2] + b[2]) * d];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_tridiagonal_system_after_one_factorization() {
        // A = tridiag(-1, 4, -1), x = (1..=5): b = A x
        let n = 5;
        let mut lower = Vec::new();
        for i in 0..n {
            lower.push((i, i, 4.0));
            if i > 0 {
                lower.push((i, i - 1, -1.0));
            }
        }
        let x: Vec<f64> = (1..=n).map(|i| i as f64).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| 4.0 * x[i] - if i > 0 { x[i - 1] } else { 0.0 } - if i + 1 < n { x[i + 1] } else { 0.0 })
            .collect();
        let mut a = ConstantSpd::from_lower(n, &lower).unwrap();
        assert!(a.solve_in_place(&mut b.clone()).is_err());
        a.factor().unwrap();
        a.solve_in_place(&mut b).unwrap();
        for (bi, xi) in b.iter().zip(&x) {
            assert!((bi - xi).abs() < 1e-12, "{bi} vs {xi}");
        }
        assert_eq!(a.factorizations(), 1);
    }

    #[test]
    fn an_indefinite_matrix_is_an_error() {
        let mut a = ConstantSpd::from_lower(2, &[(0, 0, 1.0), (1, 0, 2.0), (1, 1, 1.0)]).unwrap();
        assert!(matches!(a.factor(), Err(LinalgError::Factorization(_))));
    }
}
