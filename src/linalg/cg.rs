//! Jacobi-preconditioned conjugate gradient on `A z = b` (A symmetric positive definite), the
//! iterative alternative to the direct solver (Baraff & Witkin 1998, section 5.3, without their
//! constraint filter: fixed particles are removed from the system instead). All vectors are
//! allocated once.

use super::{ImplicitMatrix, LinalgError};

/// CG with a diagonal (Jacobi) preconditioner.
pub struct CgSolver {
    tol: f64,
    max_iter: usize,
    inv_diag: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    s: Vec<f64>,
}

impl CgSolver {
    /// A solver for systems of size `n`, to relative residual `tol`.
    pub fn new(n: usize, tol: f64, max_iter: usize) -> Self {
        CgSolver {
            tol,
            max_iter,
            inv_diag: vec![1.0; n],
            z: vec![0.0; n],
            r: vec![0.0; n],
            p: vec![0.0; n],
            q: vec![0.0; n],
            s: vec![0.0; n],
        }
    }

    /// Reads the diagonal of `A` for the preconditioner.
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

    /// Solves in place from a zero initial guess; returns the iterations used.
    pub fn solve(&mut self, m: &ImplicitMatrix, b: &mut [f64]) -> Result<usize, LinalgError> {
        let n = b.len();
        let bnorm = b.iter().map(|e| e * e).sum::<f64>().sqrt();
        if bnorm == 0.0 {
            return Ok(0);
        }
        self.z.iter_mut().for_each(|e| *e = 0.0);
        self.r.copy_from_slice(b);
        for i in 0..n {
            self.s[i] = self.inv_diag[i] * self.r[i];
        }
        self.p.copy_from_slice(&self.s);
        let mut rs = dot(&self.r, &self.s);
        let mut res = 1.0;
        for it in 1..=self.max_iter {
            m.mul(&self.p, &mut self.q);
            let pq = dot(&self.p, &self.q);
            if pq <= 0.0 || !pq.is_finite() {
                return Err(LinalgError::CgNotConverged {
                    iterations: it,
                    residual: res,
                });
            }
            let alpha = rs / pq;
            for i in 0..n {
                self.z[i] += alpha * self.p[i];
                self.r[i] -= alpha * self.q[i];
            }
            res = dot(&self.r, &self.r).sqrt() / bnorm;
            if res <= self.tol {
                b.copy_from_slice(&self.z);
                return Ok(it);
            }
            for i in 0..n {
                self.s[i] = self.inv_diag[i] * self.r[i];
            }
            let rs_new = dot(&self.r, &self.s);
            let beta = rs_new / rs;
            rs = rs_new;
            for i in 0..n {
                self.p[i] = self.s[i] + beta * self.p[i];
            }
        }
        Err(LinalgError::CgNotConverged {
            iterations: self.max_iter,
            residual: res,
        })
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
