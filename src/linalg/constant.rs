//! A constant symmetric positive definite matrix, factored once and solved many times: the
//! global matrix of projective dynamics (`crate::integrate::pbd::projective`).
//!
//! Built from lower-triangle triplets `(i, j, value)` with `i >= j` (duplicates are summed, as
//! faer's `try_new_from_triplets` does). [`ConstantSpd::factor`] runs faer's symbolic analysis
//! (AMD ordering) and the numeric `L L^T` once; [`ConstantSpd::solve_in_place`] then solves
//! `A x = b` by the two triangular solves, in a scratch buffer allocated with the factor, so that
//! a solve allocates nothing. The number of numeric factorizations is kept
//! ([`ConstantSpd::factorizations`]), so a caller can show that it factored once.

use super::LinalgError;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{ColMut, Conj, Par, Side};

/// A constant SPD matrix and its Cholesky factor.
pub struct ConstantSpd {
    n: usize,
    a: SparseColMat<usize, f64>,
    symbolic: Option<SymbolicCholesky<usize>>,
    l_values: Vec<f64>,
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
            super::cholesky_params(),
        )
        .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let req = StackReq::any_of(&[
            sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            sym.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        self.mem = MemBuffer::try_new(req).map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        self.l_values = vec![0.0; sym.len_val()];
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
