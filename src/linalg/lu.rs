//! The sparse LU fallback shared by the direct and KKT solvers: used when a symmetric
//! factorization fails or is inaccurate (or the matrix is not symmetric). Its symbolic analysis is
//! done on first use and kept; the numeric factorization allocates (faer's high-level `Lu`), which
//! is acceptable on a fallback path.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::SparseColMat;
use faer::ColMut;

/// A sparse LU with its symbolic analysis kept between factorizations.
#[derive(Default)]
pub struct LuFallback {
    symbolic: Option<SymbolicLu<usize>>,
    lu: Option<Lu<usize, f64>>,
}

impl LuFallback {
    /// Factorizes `a` (same pattern every call); the error describes faer's failure.
    pub fn factor(&mut self, a: &SparseColMat<usize, f64>) -> Result<(), String> {
        if self.symbolic.is_none() {
            self.symbolic =
                Some(SymbolicLu::try_new(a.symbolic()).map_err(|e| format!("LU symbolic: {e:?}"))?);
        }
        let sym = self.symbolic.clone().expect("set above");
        let lu = Lu::try_new_with_symbolic(sym, a.as_ref()).map_err(|e| format!("LU: {e:?}"))?;
        self.lu = Some(lu);
        Ok(())
    }

    /// Solves in place with the last factorization.
    pub fn solve(&self, rhs: &mut [f64]) {
        self.lu
            .as_ref()
            .expect("factored before solving")
            .solve_in_place(ColMut::from_slice_mut(rhs).as_mat_mut());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::Triplet;

    #[test]
    fn solves_a_nonsymmetric_system_and_refactors_on_the_same_pattern() {
        // A = [[2, 1, 0], [0, 3, 1], [1, 0, 4]], x = [1, 2, 3] -> b = [4, 9, 13]
        let t = |v: [f64; 5]| {
            let ij = [(0, 0), (0, 1), (1, 1), (1, 2), (2, 0)];
            let mut tr: Vec<Triplet<usize, usize, f64>> = ij
                .iter()
                .zip(v)
                .map(|(&(i, j), v)| Triplet::new(i, j, v))
                .collect();
            tr.push(Triplet::new(2, 2, 4.0));
            SparseColMat::<usize, f64>::try_new_from_triplets(3, 3, &tr).unwrap()
        };
        let mut lu = LuFallback::default();
        lu.factor(&t([2.0, 1.0, 3.0, 1.0, 1.0])).unwrap();
        let mut b = [4.0, 9.0, 13.0];
        lu.solve(&mut b);
        for (got, want) in b.iter().zip([1.0, 2.0, 3.0]) {
            assert!((got - want).abs() < 1e-12, "{b:?}");
        }
        // new values, same pattern: A = [[1, 1, 0], [0, 1, 1], [1, 0, 4]], x = [1, 1, 1] -> [2, 2, 5]
        lu.factor(&t([1.0, 1.0, 1.0, 1.0, 1.0])).unwrap();
        let mut b = [2.0, 2.0, 5.0];
        lu.solve(&mut b);
        for got in b {
            assert!((got - 1.0).abs() < 1e-12, "{b:?}");
        }
    }
}
