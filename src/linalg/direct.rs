//! Sparse direct solver: faer's supernodal/simplicial Cholesky with the symbolic analysis (AMD
//! ordering, elimination tree, supernodes) done once per scene, and the numeric factorization redone
//! in place each step without allocation (`factorize_numeric_llt` into a preallocated value array and
//! one preallocated scratch buffer).
//!
//! When Cholesky meets a non-positive pivot (an indefinite matrix, e.g. with `--stiffness exact`) it
//! falls back to LDL^T on the same symbolic structure, and checks the solve's residual; when that is
//! inaccurate, or the matrix is not symmetric, it uses a sparse LU (which allocates: a fallback path).
//! When every attempt fails the error is returned, typed, for the run to record.

use super::{mul_csc, ImplicitMatrix, LinalgError};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LdltRef, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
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
}

/// Sparse direct solver with a reused symbolic factorization.
pub struct DirectSolver {
    symbolic: Option<SymbolicCholesky<usize>>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    par: Par,
    lu_symbolic: Option<SymbolicLu<usize>>,
    lu: Option<Lu<usize, f64>>,
    /// the factorization in use
    pub current: Factorization,
    b: Vec<f64>,
    r: Vec<f64>,
    /// relative residual above which an LDL^T solve is redone with LU
    pub residual_tol: f64,
}

impl DirectSolver {
    /// Symbolic analysis of `m`'s pattern.
    pub fn new(m: &ImplicitMatrix, parallel: bool) -> Result<Self, LinalgError> {
        let par = if parallel { Par::rayon(0) } else { Par::Seq };
        let n = m.n();
        let (symbolic, l_values, mem) = if m.symmetric {
            let sym = factorize_symbolic_cholesky(
                m.a.symbolic(),
                Side::Lower,
                SymmetricOrdering::Amd,
                Default::default(),
            )
            .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
            let req = StackReq::any_of(&[
                sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
                sym.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
                sym.solve_in_place_scratch::<f64>(1, par),
            ]);
            let mem = MemBuffer::try_new(req).map_err(|e| LinalgError::Build(format!("{e:?}")))?;
            let len = sym.len_val();
            (Some(sym), vec![0.0; len], mem)
        } else {
            (None, Vec::new(), MemBuffer::new(StackReq::empty()))
        };
        Ok(DirectSolver {
            symbolic,
            l_values,
            mem,
            par,
            lu_symbolic: None,
            lu: None,
            current: Factorization::Llt,
            b: vec![0.0; n],
            r: vec![0.0; n],
            residual_tol: 1e-8,
        })
    }

    /// Number of stored values of the Cholesky factor `L` (0 when not symmetric).
    pub fn nnz_l(&self) -> usize {
        self.l_values.len()
    }

    /// Numeric factorization of the current values of `m`.
    pub fn factor(&mut self, m: &ImplicitMatrix) -> Result<(), LinalgError> {
        if let Some(sym) = &self.symbolic {
            let llt = sym.factorize_numeric_llt::<f64>(
                &mut self.l_values,
                m.a.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                self.par,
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
                self.par,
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
        if self.lu_symbolic.is_none() {
            self.lu_symbolic = Some(
                SymbolicLu::try_new(m.a.symbolic()).map_err(|e| LinalgError::Factorization(format!("LU: {e:?}")))?,
            );
        }
        let sym = self.lu_symbolic.clone().expect("set above");
        match Lu::try_new_with_symbolic(sym, m.a.as_ref()) {
            Ok(lu) => {
                self.lu = Some(lu);
                self.current = Factorization::Lu;
                Ok(())
            }
            Err(e) => Err(LinalgError::Factorization(format!(
                "Cholesky, LDL^T and LU all failed (LU: {e:?})"
            ))),
        }
    }

    fn solve_with_current(&mut self, rhs: &mut [f64]) {
        let col = ColMut::from_slice_mut(rhs).as_mat_mut();
        match self.current {
            Factorization::Llt => {
                let sym = self.symbolic.as_ref().expect("symmetric");
                LltRef::<usize, f64>::new(sym, &self.l_values).solve_in_place_with_conj(
                    Conj::No,
                    col,
                    self.par,
                    MemStack::new(&mut self.mem),
                );
            }
            Factorization::Ldlt => {
                let sym = self.symbolic.as_ref().expect("symmetric");
                LdltRef::<usize, f64>::new(sym, &self.l_values).solve_in_place_with_conj(
                    Conj::No,
                    col,
                    self.par,
                    MemStack::new(&mut self.mem),
                );
            }
            Factorization::Lu => {
                self.lu.as_ref().expect("factored").solve_in_place(col);
            }
        }
    }

    /// Solves `A z = rhs` in place with the last factorization.
    pub fn solve(&mut self, m: &ImplicitMatrix, rhs: &mut [f64]) -> Result<(), LinalgError> {
        if self.current == Factorization::Llt {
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
