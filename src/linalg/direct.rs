//! Sparse direct solver: faer's supernodal/simplicial Cholesky with the symbolic analysis (AMD
//! ordering, elimination tree, supernodes) done once per scene, and the numeric factorization redone
//! in place each step without allocation (`factorize_numeric_llt` into a preallocated value array and
//! one preallocated scratch buffer).
//!
//! When Cholesky meets a non-positive pivot (an indefinite matrix, e.g. with `--stiffness exact`) it
//! falls back to LDL^T on the same symbolic structure, and checks the solve's residual; when that is
//! inaccurate, or the matrix is not symmetric, it uses a sparse LU (which allocates: a fallback path).
//! When every attempt fails the error is returned, typed, for the run to record.

use super::cg::{Pcg, PcgOutcome, PcgSettings, PcgStart, Preconditioner};
use super::lu::LuFallback;
use super::split::SplitSolver;
use super::{mul_csc, ordering, ImplicitMatrix, LinalgError, Ordering, SolverSettings};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LdltRef, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::{ColMut, Conj, Par, Side};

/// Which factorization the last `factor` produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Factorization {
    /// Cholesky `L L^T`
    Llt,
    /// `L D L^T` without pivoting (indefinite symmetric)
    Ldlt,
    /// sparse LU with partial pivoting
    Lu,
    /// Cholesky split over two threads by a separator ([`super::split`])
    Split,
}

/// Sparse direct solver with a reused symbolic factorization.
pub struct DirectSolver {
    /// the two-domain solver (`parallel` on a system large enough to split)
    split: Option<Box<SplitSolver>>,
    /// whole-matrix symbolic factorization (built on first need when `split` is used)
    symbolic: Option<SymbolicCholesky<usize>>,
    ordering: Ordering,
    l_values: Vec<f64>,
    mem: MemBuffer,
    lu: LuFallback,
    /// the factorization in use
    pub current: Factorization,
    b: Vec<f64>,
    r: Vec<f64>,
    /// relative residual above which an LDL^T solve is redone with LU
    pub residual_tol: f64,
    /// factorization reuse ([`SolverSettings::refactor_every`]): the state of the stale-factor solves
    pub reuse: Reuse,
}

/// Factorization reuse over several steps: between fresh factorizations, `factor` only marks the
/// factor stale, and `solve` runs CG on the current matrix preconditioned by the stale `L L^T`.
#[derive(Debug)]
pub struct Reuse {
    /// factorize every `every` calls of `factor` (1: always)
    pub every: usize,
    /// CG relative residual tolerance of the refinement
    pub tol: f64,
    /// CG iterations after which the solver gives up, refactorizes and solves directly
    pub max_iter: usize,
    /// `factor` calls since the last fresh factorization
    pub since: usize,
    /// whether the factor is older than the matrix
    pub stale: bool,
    /// CG iterations of the last solve (0 after a direct solve)
    pub last_iterations: usize,
    /// relative residual reached by the last refined solve
    pub last_residual: f64,
    /// whether the last solve gave up on CG and refactorized
    pub last_refactored: bool,
    /// the refinement's PCG and the saved right side (empty unless `every > 1`)
    pcg: Pcg,
    b: Vec<f64>,
}

impl DirectSolver {
    /// Symbolic analysis of `m`'s pattern, with the default settings but `parallel`.
    pub fn new(m: &ImplicitMatrix, parallel: bool) -> Result<Self, LinalgError> {
        Self::with_settings(
            m,
            &SolverSettings {
                parallel,
                ..SolverSettings::default()
            },
        )
    }

    /// Symbolic analysis of `m`'s pattern with `settings.ordering`; `settings.parallel` and
    /// `settings.refactor_every` (with `cg_tol`) set the numeric phase.
    pub fn with_settings(m: &ImplicitMatrix, settings: &SolverSettings) -> Result<Self, LinalgError> {
        // `parallel`: the two-domain split when the system splits; otherwise (and in the fallback
        // factorizations) sequential, since faer's own parallel factorization was slower at every
        // size on 2 cores (docs/performance.md)
        let n = m.n();
        let split = if settings.parallel {
            SplitSolver::try_new(m)?.map(Box::new)
        } else {
            None
        };
        let reuse_n = if settings.refactor_every > 1 { n } else { 0 };
        let (symbolic, l_values, mem) = if m.symmetric && split.is_none() {
            let (sym, l, mem) = Self::symbolic(m, settings.ordering)?;
            (Some(sym), l, mem)
        } else {
            (None, Vec::new(), MemBuffer::new(StackReq::empty()))
        };
        Ok(DirectSolver {
            split,
            symbolic,
            ordering: settings.ordering,
            l_values,
            mem,
            lu: LuFallback::default(),
            current: Factorization::Llt,
            b: vec![0.0; n],
            r: vec![0.0; n],
            residual_tol: 1e-8,
            reuse: Reuse {
                every: settings.refactor_every.max(1),
                tol: settings.cg_tol,
                max_iter: 10,
                since: usize::MAX - 1,
                stale: false,
                last_iterations: 0,
                last_residual: 0.0,
                last_refactored: false,
                pcg: Pcg::new(reuse_n),
                b: vec![0.0; reuse_n],
            },
        })
    }

    /// The whole-matrix symbolic analysis with `order`, its value array and its scratch.
    fn symbolic(
        m: &ImplicitMatrix,
        order: Ordering,
    ) -> Result<(SymbolicCholesky<usize>, Vec<f64>, MemBuffer), LinalgError> {
        let nd = match order {
            Ordering::NestedDissection => Some(ordering::nested_dissection(m)),
            Ordering::Amd => None,
        };
        let ord = match &nd {
            Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, m.n())),
            None => SymmetricOrdering::Amd,
        };
        let sym = factorize_symbolic_cholesky(m.a.symbolic(), Side::Lower, ord, super::cholesky_params())
            .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let req = StackReq::any_of(&[
            sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            sym.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
            sym.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let len = sym.len_val();
        Ok((sym, vec![0.0; len], mem))
    }

    /// Number of stored values of the Cholesky factor `L` (0 when not symmetric).
    pub fn nnz_l(&self) -> usize {
        match &self.split {
            Some(split) if self.symbolic.is_none() => split.nnz_l(),
            _ => self.l_values.len(),
        }
    }

    /// The condition estimate of the last fresh factorization: [`pivot_ratio`] of its `L L^T` or
    /// `L D L^T` factor; None after the LU fallback or the two-domain split (not measured there).
    pub fn pivot_ratio(&self) -> Option<f64> {
        let sym = self.symbolic.as_ref()?;
        match self.current {
            Factorization::Llt => pivot_ratio(sym, &self.l_values, true),
            Factorization::Ldlt => pivot_ratio(sym, &self.l_values, false),
            Factorization::Lu | Factorization::Split => None,
        }
    }

    /// The two-domain solver, when this solver splits the system over two threads.
    pub fn split(&self) -> Option<&SplitSolver> {
        self.split.as_deref()
    }

    /// Numeric factorization of the current values of `m` (with `refactor_every = k > 1`, only every
    /// `k`-th call factorizes; the others mark the Cholesky factor stale for [`Self::solve`]).
    pub fn factor(&mut self, m: &ImplicitMatrix) -> Result<(), LinalgError> {
        let r = &mut self.reuse;
        let cholesky = matches!(self.current, Factorization::Llt | Factorization::Split);
        if r.every > 1 && cholesky && r.since + 1 < r.every {
            r.since += 1;
            r.stale = true;
            return Ok(());
        }
        r.since = 0;
        r.stale = false;
        self.factor_fresh(m)
    }

    fn factor_fresh(&mut self, m: &ImplicitMatrix) -> Result<(), LinalgError> {
        if let Some(split) = &mut self.split {
            if split.factor(m).is_ok() {
                self.current = Factorization::Split;
                return Ok(());
            }
            // not positive definite: the whole-matrix LDL^T and LU below (built on first need)
            if self.symbolic.is_none() && m.symmetric {
                let (sym, l, mem) = Self::symbolic(m, self.ordering)?;
                (self.symbolic, self.l_values, self.mem) = (Some(sym), l, mem);
            }
        }
        if let Some(sym) = &self.symbolic {
            let llt = sym.factorize_numeric_llt::<f64>(
                &mut self.l_values,
                m.a.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            );
            if llt.is_ok() {
                self.current = Factorization::Llt;
                return Ok(());
            }
            let ldlt = sym.factorize_numeric_ldlt::<f64>(
                &mut self.l_values,
                m.a.as_ref(),
                Side::Lower,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            );
            if ldlt.is_ok() && self.l_values.iter().all(|v| v.is_finite()) {
                self.current = Factorization::Ldlt;
                return Ok(());
            }
        }
        self.factor_lu(m)
    }

    fn factor_lu(&mut self, m: &ImplicitMatrix) -> Result<(), LinalgError> {
        self.lu
            .factor(&m.a)
            .map_err(|e| LinalgError::Factorization(format!("Cholesky, LDL^T and LU all failed ({e})")))?;
        self.current = Factorization::Lu;
        Ok(())
    }

    fn solve_with_current(&mut self, rhs: &mut [f64]) {
        if self.current == Factorization::Lu {
            self.lu.solve(rhs);
            return;
        }
        if self.current == Factorization::Split {
            self.split.as_mut().expect("split factor").solve(rhs);
            return;
        }
        let col = ColMut::from_slice_mut(rhs).as_mat_mut();
        match self.current {
            Factorization::Llt => {
                let sym = self.symbolic.as_ref().expect("symmetric");
                LltRef::<usize, f64>::new(sym, &self.l_values).solve_in_place_with_conj(
                    Conj::No,
                    col,
                    Par::Seq,
                    MemStack::new(&mut self.mem),
                );
            }
            Factorization::Ldlt => {
                let sym = self.symbolic.as_ref().expect("symmetric");
                LdltRef::<usize, f64>::new(sym, &self.l_values).solve_in_place_with_conj(
                    Conj::No,
                    col,
                    Par::Seq,
                    MemStack::new(&mut self.mem),
                );
            }
            Factorization::Lu | Factorization::Split => unreachable!("handled above"),
        }
    }

    /// Solves `A z = rhs` in place with the last factorization (refined by preconditioned CG when
    /// the factor is stale; when CG does not reach its tolerance, refactorizes and solves directly).
    pub fn solve(&mut self, m: &ImplicitMatrix, rhs: &mut [f64]) -> Result<(), LinalgError> {
        self.reuse.last_iterations = 0;
        self.reuse.last_refactored = false;
        if self.reuse.stale {
            if self.refine(m, rhs) {
                return Ok(());
            }
            self.reuse.stale = false;
            self.reuse.since = 0;
            self.reuse.last_refactored = true;
            self.factor_fresh(m)?;
        }
        if matches!(self.current, Factorization::Llt | Factorization::Split) {
            self.solve_with_current(rhs);
            return if rhs.iter().all(|z| z.is_finite()) {
                Ok(())
            } else {
                Err(LinalgError::Inaccurate(f64::INFINITY))
            };
        }
        self.b.copy_from_slice(rhs);
        self.solve_with_current(rhs);
        let mut rel = self.residual(m, rhs);
        if rel > self.residual_tol && self.current == Factorization::Ldlt {
            self.factor_lu(m)?;
            rhs.copy_from_slice(&self.b);
            self.solve_with_current(rhs);
            rel = self.residual(m, rhs);
        }
        if rel > self.residual_tol || !rel.is_finite() {
            return Err(LinalgError::Inaccurate(rel));
        }
        Ok(())
    }

    /// CG on `A z = rhs` preconditioned by the (stale) Cholesky factor, from `z0 = (L L^T)^-1 rhs`
    /// ([`Pcg`]); `rhs` becomes `z`, or stays as it was when the relative residual does not reach
    /// `reuse.tol`. Returns whether it did.
    fn refine(&mut self, m: &ImplicitMatrix, rhs: &mut [f64]) -> bool {
        let mut pcg = std::mem::take(&mut self.reuse.pcg);
        let mut b = std::mem::take(&mut self.reuse.b);
        b.copy_from_slice(rhs);
        let settings = PcgSettings {
            tol: self.reuse.tol,
            max_iter: self.reuse.max_iter,
            start: PcgStart::Preconditioned,
            stop_on_breakdown: false,
        };
        let (ok, it, rel) = match pcg.solve(m, self, &b, rhs, &settings) {
            PcgOutcome::ZeroRhs => (true, 0, 0.0),
            PcgOutcome::Converged { iterations, residual } => (true, iterations, residual),
            PcgOutcome::NotConverged { iterations, residual }
            | PcgOutcome::Breakdown { iterations, residual } => (false, iterations, residual),
        };
        if !ok {
            rhs.copy_from_slice(&b);
        }
        self.reuse.pcg = pcg;
        self.reuse.b = b;
        self.reuse.last_iterations = it;
        self.reuse.last_residual = rel;
        ok
    }

    fn residual(&mut self, m: &ImplicitMatrix, z: &[f64]) -> f64 {
        mul_csc(&m.a, z, &mut self.r);
        let mut num = 0.0f64;
        let mut den = 0.0f64;
        for i in 0..z.len() {
            num += (self.r[i] - self.b[i]).powi(2);
            den += self.b[i].powi(2);
        }
        if den == 0.0 {
            return if num == 0.0 { 0.0 } else { f64::INFINITY };
        }
        (num / den).sqrt()
    }
}

/// The last factorization as the preconditioner of the refinement.
impl Preconditioner for DirectSolver {
    #[inline]
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
        self.solve_with_current(z);
    }
    #[inline]
    fn apply_in_place(&mut self, z: &mut [f64]) {
        self.solve_with_current(z);
    }
}

/// A cheap condition estimate of a factorized symmetric matrix `A = P^T L D L^T P`: the ratio
/// `max |d_i| / min |d_i|` of its pivots, read off the factor's diagonal (`values` laid out by
/// `sym`; `llt`: a Cholesky factor `L L^T`, whose pivots are `d_i = L_ii^2`; else `L D L^T` with
/// `D` stored on the diagonal). One pass over the `n` diagonal entries, no allocation.
///
/// For a positive definite `A` every pivot is a Schur complement's diagonal entry, so
/// `lambda_min(A) <= d_i <= max_j a_jj <= lambda_max(A)`, and the ratio is a lower bound on the
/// 2-norm condition number `kappa_2(A) = lambda_max / lambda_min` (often within a small factor of
/// it on banded systems such as a chain, where it grows like `1 + c h^2 ks / m`). For an
/// indefinite (KKT) matrix it is only indicative. None when a pivot is zero or not finite, or the
/// factor's layout is not the one expected.
pub fn pivot_ratio(sym: &SymbolicCholesky<usize>, values: &[f64], llt: bool) -> Option<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    let mut note = |l: f64| {
        let d = if llt { l * l } else { l.abs() };
        lo = lo.min(d);
        hi = hi.max(d);
    };
    match sym.raw() {
        SymbolicCholeskyRaw::Simplicial(s) => {
            let (col_ptr, row_idx) = (s.col_ptr(), s.row_idx());
            for j in 0..s.nrows() {
                let p = col_ptr[j];
                // the diagonal entry comes first in each column of the simplicial factor
                if p >= col_ptr[j + 1] || row_idx[p] != j {
                    return None;
                }
                note(*values.get(p)?);
            }
        }
        SymbolicCholeskyRaw::Supernodal(s) => {
            let (begin, end, ptr) = (s.supernode_begin(), s.supernode_end(), s.col_ptr_for_val());
            for k in 0..s.n_supernodes() {
                // supernode k: a column-major block of (ncols + its off-diagonal rows) x ncols
                let ncols = end[k] - begin[k];
                let len = ptr[k + 1] - ptr[k];
                if ncols == 0 || len % ncols != 0 {
                    return None;
                }
                let nrows = len / ncols;
                for j in 0..ncols {
                    note(*values.get(ptr[k] + j * nrows + j)?);
                }
            }
        }
    }
    (lo > 0.0 && hi.is_finite()).then(|| hi / lo)
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::linalg::cholesky::CholeskySymbolicParams;
    use faer::sparse::linalg::SupernodalThreshold;
    use faer::sparse::{SparseColMat, Triplet};

    /// The pivot ratio of the symmetric matrix `entries` (both triangles) of size `n`, factorized
    /// as `L L^T` (`llt`) or `L D L^T`, with a simplicial or a supernodal factor.
    fn ratio(n: usize, entries: &[(usize, usize, f64)], llt: bool, supernodal: bool) -> Option<f64> {
        let t: Vec<Triplet<usize, usize, f64>> =
            entries.iter().map(|&(i, j, v)| Triplet::new(i, j, v)).collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t).unwrap();
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: if supernodal {
                SupernodalThreshold::FORCE_SUPERNODAL
            } else {
                SupernodalThreshold::FORCE_SIMPLICIAL
            },
            ..Default::default()
        };
        let sym =
            factorize_symbolic_cholesky(a.symbolic(), Side::Lower, SymmetricOrdering::Amd, params).unwrap();
        let req = StackReq::any_of(&[
            sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            sym.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
        ]);
        let mut mem = MemBuffer::new(req);
        let mut l = vec![0.0; sym.len_val()];
        if llt {
            sym.factorize_numeric_llt::<f64>(
                &mut l,
                a.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .unwrap();
        } else {
            sym.factorize_numeric_ldlt::<f64>(
                &mut l,
                a.as_ref(),
                Side::Lower,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .unwrap();
        }
        pivot_ratio(&sym, &l, llt)
    }

    #[test]
    fn pivot_ratio_of_a_diagonal_matrix_is_its_condition_number() {
        let d = [(0, 0, 1.0), (1, 1, 4.0), (2, 2, 100.0), (3, 3, 2.5)];
        for llt in [true, false] {
            for supernodal in [false, true] {
                let r = ratio(4, &d, llt, supernodal).unwrap();
                assert!(
                    (r - 100.0).abs() < 1e-12,
                    "llt {llt} supernodal {supernodal}: {r}"
                );
            }
        }
        // indefinite, L D L^T: |d| ratio
        let r = ratio(2, &[(0, 0, 2.0), (1, 1, -8.0)], false, true).unwrap();
        assert!((r - 4.0).abs() < 1e-12, "{r}");
    }

    #[test]
    fn pivot_ratio_bounds_the_condition_number_from_below_in_both_layouts() {
        // the fixed-free chain's stiffness tridiag(-1, 2, -1) with a last diagonal of 1, plus a
        // mass 0.01 on the diagonal: kappa_2 from its eigenvalues 0.01 + 4 sin^2((2k-1) pi / (4n + 2))
        let n = 8;
        let mut e = Vec::new();
        for i in 0..n {
            e.push((i, i, if i + 1 == n { 1.0 } else { 2.0 } + 0.01));
            if i + 1 < n {
                e.push((i, i + 1, -1.0));
                e.push((i + 1, i, -1.0));
            }
        }
        let lam = |k: usize| {
            let s = ((2 * k - 1) as f64 * std::f64::consts::PI / (4 * n + 2) as f64).sin();
            0.01 + 4.0 * s * s
        };
        let kappa = lam(n) / lam(1);
        let r: Vec<f64> = [(true, false), (true, true), (false, false), (false, true)]
            .iter()
            .map(|&(llt, sn)| ratio(n, &e, llt, sn).unwrap())
            .collect();
        for &x in &r {
            assert!((1.0..=kappa).contains(&x), "{x} against kappa {kappa}");
            assert!(
                (x - r[0]).abs() <= 1e-9 * r[0],
                "the layouts read the same pivots: {r:?}"
            );
        }
        // L L^T: the pivots are the squares of the diagonal of L; with unit L, D: the same pivots
        assert!(r[0] > 2.0, "{r:?}");
    }
}
