//! Envelope (profile, "skyline") Cholesky `A = L L^T` in the matrix's own order, for the small and
//! banded symmetric matrices where a general sparse factorization costs more in bookkeeping than in
//! arithmetic: the constraint-space matrix `J W J^T` of a chain of joints is block tridiagonal in
//! the order the joints are listed, so its envelope is its band and the factorization has no fill
//! beyond it.
//!
//! Row `i` of the lower triangle is stored from its first nonzero column `f_i` to the diagonal.
//! `L` has the same envelope (fill stays inside it: George & Liu 1981, ch. 4). Row by row,
//! ```text
//! L_ij = (A_ij - sum_{k = max(f_i, f_j)}^{j-1} L_ik L_jk) / L_jj     (f_i <= j < i)
//! L_ii = sqrt(A_ii - sum_{k = f_i}^{i-1} L_ik^2)
//! ```
//! costing `sum_i (i - f_i)^2 / 2` multiply-adds (`n b^2 / 2` for a band of half-width `b`), and a
//! solve `2 sum_i (i - f_i + 1)`. Nothing is allocated after [`Envelope::new`].
//! Source: George & Liu, "Computer Solution of Large Sparse Positive Definite Systems" (1981),
//! the envelope method.

/// The envelope of a symmetric matrix's lower triangle and its factor, in place.
#[derive(Clone, Debug)]
pub struct Envelope {
    /// first stored column of each row
    first: Vec<usize>,
    /// where each row's entries start in `vals` (`n + 1` offsets)
    start: Vec<usize>,
    /// the matrix (before [`Envelope::factor`]) or `L` (after), row by row
    vals: Vec<f64>,
}

/// A pivot that is not positive (the matrix is not positive definite): its row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NotPositive(pub usize);

impl Envelope {
    /// The envelope whose row `i` starts at column `first[i] <= i`.
    pub fn new(first: Vec<usize>) -> Self {
        let mut start = Vec::with_capacity(first.len() + 1);
        let mut n = 0;
        for (i, &f) in first.iter().enumerate() {
            start.push(n);
            n += i + 1 - f.min(i);
        }
        start.push(n);
        Envelope {
            first,
            start,
            vals: vec![0.0; n],
        }
    }

    /// The envelope's size: the stored entries of the lower triangle, diagonal included.
    pub fn len(&self) -> usize {
        self.vals.len()
    }

    /// Whether it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.vals.is_empty()
    }

    /// Multiply-adds of one factorization.
    pub fn factor_cost(&self) -> usize {
        (0..self.first.len())
            .map(|i| (i - self.first[i]) * (i - self.first[i] + 1) / 2)
            .sum()
    }

    /// The place of entry `(i, j)`, `first[i] <= j <= i`, in the values.
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        debug_assert!(j <= i && j >= self.first[i]);
        self.start[i] + j - self.first[i]
    }

    /// The values, to fill before [`Envelope::factor`].
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.vals
    }

    /// Factors in place.
    pub fn factor(&mut self) -> Result<(), NotPositive> {
        for i in 0..self.first.len() {
            let (fi, si) = (self.first[i], self.start[i]);
            for j in fi..=i {
                let (fj, sj) = (self.first[j], self.start[j]);
                let k0 = fi.max(fj);
                let mut s = self.vals[si + j - fi];
                for k in k0..j {
                    s -= self.vals[si + k - fi] * self.vals[sj + k - fj];
                }
                if j < i {
                    s /= self.vals[sj + j - fj];
                } else if s > 0.0 && s.is_finite() {
                    s = s.sqrt();
                } else {
                    return Err(NotPositive(i));
                }
                self.vals[si + j - fi] = s;
            }
        }
        Ok(())
    }

    /// Solves `L L^T z = b` in place with the factor.
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.first.len();
        for i in 0..n {
            let (fi, si) = (self.first[i], self.start[i]);
            let mut s = b[i];
            for k in fi..i {
                s -= self.vals[si + k - fi] * b[k];
            }
            b[i] = s / self.vals[si + i - fi];
        }
        for i in (0..n).rev() {
            let (fi, si) = (self.first[i], self.start[i]);
            b[i] /= self.vals[si + i - fi];
            let bi = b[i];
            for k in fi..i {
                b[k] -= self.vals[si + k - fi] * bi;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block-tridiagonal SPD matrix (3x3 blocks), factored and solved against a dense check.
    #[test]
    fn solves_a_banded_matrix() {
        let n = 12;
        let a = |i: usize, j: usize| -> f64 {
            let d = i.abs_diff(j);
            if i == j {
                6.0 + (i % 3) as f64
            } else if d <= 5 && (i / 3).abs_diff(j / 3) <= 1 {
                0.3 / (1.0 + d as f64)
            } else {
                0.0
            }
        };
        let first: Vec<usize> = (0..n)
            .map(|i| (0..=i).find(|&j| a(i, j) != 0.0).unwrap())
            .collect();
        let mut env = Envelope::new(first.clone());
        for i in 0..n {
            for j in first[i]..=i {
                let k = env.index(i, j);
                env.values_mut()[k] = a(i, j);
            }
        }
        env.factor().unwrap();
        let z: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut b: Vec<f64> = (0..n).map(|i| (0..n).map(|j| a(i, j) * z[j]).sum()).collect();
        env.solve(&mut b);
        for i in 0..n {
            assert!((b[i] - z[i]).abs() < 1e-14, "{i}: {} vs {}", b[i], z[i]);
        }
        // a band of half-width <= 5: n b^2 / 2 at most
        assert!(env.factor_cost() <= n * 15, "{}", env.factor_cost());
        let mut bad = Envelope::new(vec![0, 0]);
        bad.values_mut().copy_from_slice(&[1.0, 2.0, 1.0]);
        assert_eq!(bad.factor(), Err(NotPositive(1)));
    }
}
