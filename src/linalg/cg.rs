//! The preconditioned conjugate gradient, and the Jacobi-preconditioned solver on `A`.
//!
//! [`Pcg`] is the one PCG of the crate, on any [`LinearOperator`] (`y = A w`, symmetric) with any
//! [`Preconditioner`] (`z = P^-1 r`); its vectors are allocated once. Two solvers use it:
//! - [`CgSolver`], the iterative alternative to the direct solver: Jacobi preconditioner, zero
//!   start (Baraff & Witkin 1998, section 5.3, without their constraint filter: fixed particles
//!   are removed from the system instead);
//! - the direct solver's factorization reuse ([`super::direct::Reuse`]): the preconditioner is the
//!   last (stale) Cholesky factor and the start `P^-1 b`.

use super::{ImplicitMatrix, LinalgError};

/// `y = A w` for a symmetric matrix `A`.
pub trait LinearOperator {
    /// `y = A w` (`y` is overwritten).
    fn mul(&self, w: &[f64], y: &mut [f64]);
}

impl LinearOperator for ImplicitMatrix {
    #[inline]
    fn mul(&self, w: &[f64], y: &mut [f64]) {
        ImplicitMatrix::mul(self, w, y);
    }
}

/// `z = P^-1 r` for a symmetric positive definite `P ~ A`.
pub trait Preconditioner {
    /// `z = P^-1 r` (`z` is overwritten).
    fn apply(&mut self, r: &[f64], z: &mut [f64]);
    /// `z = P^-1 z`, in place.
    fn apply_in_place(&mut self, z: &mut [f64]);
}

/// Where a [`Pcg`] solve starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PcgStart {
    /// `z0 = 0` (the first residual is `b`, of relative size 1)
    Zero,
    /// `z0 = P^-1 b`, computed in place: `z` holds `b` on entry (a solve in place has it there)
    Preconditioned,
}

/// Settings of one [`Pcg`] solve.
#[derive(Clone, Copy, Debug)]
pub struct PcgSettings {
    /// relative residual `|b - A z| / |b|` to reach
    pub tol: f64,
    /// iteration limit
    pub max_iter: usize,
    /// the start
    pub start: PcgStart,
    /// stop with [`PcgOutcome::Breakdown`] at a curvature `p^T A p <= 0` or not finite (`A` is not
    /// positive definite); without it, the iteration stops at a non-finite residual instead
    pub stop_on_breakdown: bool,
}

/// How a [`Pcg`] solve ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PcgOutcome {
    /// `b = 0`: nothing was done (`z` is untouched)
    ZeroRhs,
    /// the tolerance was reached after `iterations` iterations, at relative residual `residual`
    Converged {
        /// iterations made
        iterations: usize,
        /// relative residual reached
        residual: f64,
    },
    /// the iteration limit (or a non-finite residual) stopped it
    NotConverged {
        /// iterations made
        iterations: usize,
        /// relative residual reached
        residual: f64,
    },
    /// a non-positive or non-finite curvature in iteration `iterations` (counting it)
    Breakdown {
        /// iterations made, the failed one included
        iterations: usize,
        /// relative residual before it
        residual: f64,
    },
}

/// The preconditioned conjugate gradient's work vectors (`r`, `p`, `q`; `q` holds `A p` and then
/// `P^-1 r`).
#[derive(Debug, Default)]
pub struct Pcg {
    r: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

impl Pcg {
    /// Work vectors for systems of size `n`.
    pub fn new(n: usize) -> Self {
        Pcg {
            r: vec![0.0; n],
            p: vec![0.0; n],
            q: vec![0.0; n],
        }
    }

    /// Solves `A z = b` to `s.tol`; `z` (length `n`) holds the iterate, also when the solve fails.
    /// No allocation.
    pub fn solve(
        &mut self,
        a: &impl LinearOperator,
        pre: &mut impl Preconditioner,
        b: &[f64],
        z: &mut [f64],
        s: &PcgSettings,
    ) -> PcgOutcome {
        let n = b.len();
        let bnorm = dot(b, b).sqrt();
        if bnorm == 0.0 {
            return PcgOutcome::ZeroRhs;
        }
        let (r, p, q) = (&mut self.r[..n], &mut self.p[..n], &mut self.q[..n]);
        let mut res = match s.start {
            PcgStart::Zero => {
                z.iter_mut().for_each(|e| *e = 0.0);
                r.copy_from_slice(b);
                1.0
            }
            PcgStart::Preconditioned => {
                debug_assert!(
                    z.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "PcgStart::Preconditioned: z holds b on entry"
                );
                pre.apply_in_place(z);
                a.mul(z, q);
                for i in 0..n {
                    r[i] = b[i] - q[i];
                }
                dot(r, r).sqrt() / bnorm
            }
        };
        pre.apply(r, p);
        let mut rz = dot(r, p);
        let mut it = 0;
        // `!(res <= tol)` is also true for a NaN residual
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        while !(res <= s.tol) && it < s.max_iter && (s.stop_on_breakdown || res.is_finite()) {
            a.mul(p, q);
            let pq = dot(p, q);
            if s.stop_on_breakdown && (pq <= 0.0 || !pq.is_finite()) {
                return PcgOutcome::Breakdown {
                    iterations: it + 1,
                    residual: res,
                };
            }
            let alpha = rz / pq;
            for i in 0..n {
                z[i] += alpha * p[i];
                r[i] -= alpha * q[i];
            }
            it += 1;
            res = dot(r, r).sqrt() / bnorm;
            if res <= s.tol {
                break;
            }
            pre.apply(r, q);
            let rz_new = dot(r, q);
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                p[i] = q[i] + beta * p[i];
            }
        }
        if res <= s.tol {
            PcgOutcome::Converged {
                iterations: it,
                residual: res,
            }
        } else {
            PcgOutcome::NotConverged {
                iterations: it,
                residual: res,
            }
        }
    }
}

/// The diagonal (Jacobi) preconditioner `P = diag(A)` (1 where the diagonal is not positive).
#[derive(Debug)]
pub struct Jacobi {
    inv_diag: Vec<f64>,
}

impl Jacobi {
    /// The identity of size `n`.
    pub fn new(n: usize) -> Self {
        Jacobi {
            inv_diag: vec![1.0; n],
        }
    }
    /// Reads the diagonal of `m`.
    pub fn prepare(&mut self, m: &ImplicitMatrix) {
        let (sym, vals) = m.a.parts();
        let (cp, ri) = (sym.col_ptr(), sym.row_idx());
        for j in 0..m.n() {
            let mut d = 0.0;
            for k in cp[j]..cp[j + 1] {
                if ri[k] == j {
                    d = vals[k];
                }
            }
            self.inv_diag[j] = if d > 0.0 { 1.0 / d } else { 1.0 };
        }
    }
}

impl Preconditioner for Jacobi {
    #[inline]
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        for i in 0..r.len() {
            z[i] = self.inv_diag[i] * r[i];
        }
    }
    #[inline]
    fn apply_in_place(&mut self, z: &mut [f64]) {
        for i in 0..z.len() {
            z[i] *= self.inv_diag[i];
        }
    }
}

/// CG with a diagonal (Jacobi) preconditioner on an [`ImplicitMatrix`], from a zero start.
pub struct CgSolver {
    tol: f64,
    max_iter: usize,
    jacobi: Jacobi,
    z: Vec<f64>,
    pcg: Pcg,
}

impl CgSolver {
    /// A solver for systems of size `n`, to relative residual `tol`.
    pub fn new(n: usize, tol: f64, max_iter: usize) -> Self {
        CgSolver {
            tol,
            max_iter,
            jacobi: Jacobi::new(n),
            z: vec![0.0; n],
            pcg: Pcg::new(n),
        }
    }

    /// Reads the diagonal of `A` for the preconditioner.
    pub fn prepare(&mut self, m: &ImplicitMatrix) {
        self.jacobi.prepare(m);
    }

    /// Solves in place from a zero initial guess; returns the iterations used. On failure `b` is
    /// left as it was.
    pub fn solve(&mut self, m: &ImplicitMatrix, b: &mut [f64]) -> Result<usize, LinalgError> {
        let settings = PcgSettings {
            tol: self.tol,
            max_iter: self.max_iter,
            start: PcgStart::Zero,
            stop_on_breakdown: true,
        };
        match self.pcg.solve(m, &mut self.jacobi, b, &mut self.z, &settings) {
            PcgOutcome::ZeroRhs => Ok(0),
            PcgOutcome::Converged { iterations, .. } => {
                b.copy_from_slice(&self.z);
                Ok(iterations)
            }
            PcgOutcome::NotConverged { iterations, residual }
            | PcgOutcome::Breakdown { iterations, residual } => {
                Err(LinalgError::CgNotConverged { iterations, residual })
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
