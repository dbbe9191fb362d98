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

#[cfg(test)]
mod tests {
    //! The PCG against the two loops it replaced (the Jacobi CG of this file and the stale-factor
    //! refinement of `direct.rs`, copied here as they were): the same iterates bit for bit, the same
    //! iteration counts and residuals, also when they fail.
    use super::*;

    /// A dense symmetric matrix, row-major.
    struct Dense {
        n: usize,
        a: Vec<f64>,
    }
    impl LinearOperator for Dense {
        fn mul(&self, w: &[f64], y: &mut [f64]) {
            for i in 0..self.n {
                y[i] = (0..self.n).map(|j| self.a[i * self.n + j] * w[j]).sum();
            }
        }
    }
    /// `P^-1` given as a dense matrix (a stale factor stands in as the inverse of a nearby matrix).
    struct DenseInverse(Dense);
    impl Preconditioner for DenseInverse {
        fn apply(&mut self, r: &[f64], z: &mut [f64]) {
            self.0.mul(r, z);
        }
        fn apply_in_place(&mut self, z: &mut [f64]) {
            let r = z.to_vec();
            self.0.mul(&r, z);
        }
    }

    /// `A = B B^T + shift I` for a pseudo-random `B` (indefinite for a negative shift).
    fn matrix(n: usize, seed: u64, shift: f64) -> Dense {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let b: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| b[i * n + k] * b[j * n + k]).sum::<f64>();
            }
            a[i * n + i] += shift;
        }
        Dense { n, a }
    }

    /// The inverse of `a` by Gauss-Jordan (small, well-conditioned test matrices).
    fn inverse(a: &Dense) -> Dense {
        let n = a.n;
        let mut m = a.a.clone();
        let mut inv: Vec<f64> = (0..n * n).map(|k| f64::from(u8::from(k / n == k % n))).collect();
        for c in 0..n {
            let p = m[c * n + c];
            for j in 0..n {
                m[c * n + j] /= p;
                inv[c * n + j] /= p;
            }
            for r in (0..n).filter(|&r| r != c) {
                let f = m[r * n + c];
                for j in 0..n {
                    m[r * n + j] -= f * m[c * n + j];
                    inv[r * n + j] -= f * inv[c * n + j];
                }
            }
        }
        Dense { n, a: inv }
    }

    /// The Jacobi CG as it was: `(z, Ok(iterations) | Err((iterations, residual)))`.
    fn old_cg(
        a: &Dense,
        inv_diag: &[f64],
        b: &[f64],
        tol: f64,
        max_iter: usize,
    ) -> (Vec<f64>, Result<usize, (usize, f64)>) {
        let n = b.len();
        let bnorm = dot(b, b).sqrt();
        let (mut z, mut r, mut p, mut q, mut s) =
            (vec![0.0; n], b.to_vec(), vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        if bnorm == 0.0 {
            return (z, Ok(0));
        }
        for i in 0..n {
            s[i] = inv_diag[i] * r[i];
        }
        p.copy_from_slice(&s);
        let mut rs = dot(&r, &s);
        let mut res = 1.0;
        for it in 1..=max_iter {
            a.mul(&p, &mut q);
            let pq = dot(&p, &q);
            if pq <= 0.0 || !pq.is_finite() {
                return (z, Err((it, res)));
            }
            let alpha = rs / pq;
            for i in 0..n {
                z[i] += alpha * p[i];
                r[i] -= alpha * q[i];
            }
            res = dot(&r, &r).sqrt() / bnorm;
            if res <= tol {
                return (z, Ok(it));
            }
            for i in 0..n {
                s[i] = inv_diag[i] * r[i];
            }
            let rs_new = dot(&r, &s);
            let beta = rs_new / rs;
            rs = rs_new;
            for i in 0..n {
                p[i] = s[i] + beta * p[i];
            }
        }
        (z, Err((max_iter, res)))
    }

    /// The stale-factor refinement as it was: `(z, ok, iterations, residual)`.
    fn old_refine(
        a: &Dense,
        pinv: &Dense,
        rhs: &[f64],
        tol: f64,
        max_iter: usize,
    ) -> (Vec<f64>, bool, usize, f64) {
        let n = rhs.len();
        let b = rhs.to_vec();
        let (mut z, mut r, mut p, mut q) = (rhs.to_vec(), vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let bnorm = dot(&b, &b).sqrt();
        let (mut ok, mut it, mut rel) = (bnorm == 0.0, 0, 0.0);
        if !ok {
            pinv.mul(&b, &mut z);
            a.mul(&z, &mut q);
            for i in 0..n {
                r[i] = b[i] - q[i];
            }
            rel = dot(&r, &r).sqrt() / bnorm;
            pinv.mul(&r, &mut p);
            let mut rz = dot(&r, &p);
            while rel > tol && it < max_iter && rel.is_finite() {
                a.mul(&p, &mut q);
                let alpha = rz / dot(&p, &q);
                for i in 0..n {
                    z[i] += alpha * p[i];
                    r[i] -= alpha * q[i];
                }
                it += 1;
                rel = dot(&r, &r).sqrt() / bnorm;
                if rel <= tol {
                    break;
                }
                pinv.mul(&r, &mut q);
                let rz_new = dot(&r, &q);
                let beta = rz_new / rz;
                rz = rz_new;
                for i in 0..n {
                    p[i] = q[i] + beta * p[i];
                }
            }
            ok = rel <= tol;
        }
        (z, ok, it, rel)
    }

    fn bits(a: &[f64]) -> Vec<u64> {
        a.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn jacobi_start_matches_the_old_cg_bit_for_bit() {
        let n = 30;
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        // converged, iteration limit, breakdown (indefinite)
        for (shift, max_iter, expect_ok) in [(0.5, 200, true), (0.5, 5, false), (-2.0, 200, false)] {
            let a = matrix(n, 7, shift);
            let inv_diag: Vec<f64> = (0..n)
                .map(|i| a.a[i * n + i])
                .map(|d| if d > 0.0 { 1.0 / d } else { 1.0 })
                .collect();
            let (z_old, old) = old_cg(&a, &inv_diag, &b, 1e-12, max_iter);
            let mut jacobi = Jacobi { inv_diag };
            let mut z = vec![f64::NAN; n];
            let s = PcgSettings {
                tol: 1e-12,
                max_iter,
                start: PcgStart::Zero,
                stop_on_breakdown: true,
            };
            let new = Pcg::new(n).solve(&a, &mut jacobi, &b, &mut z, &s);
            match (old, new) {
                (Ok(i0), PcgOutcome::Converged { iterations, .. }) => {
                    assert!(expect_ok);
                    assert_eq!(i0, iterations);
                    assert!(i0 > 5, "{i0} iterations");
                }
                (Err((i0, r0)), PcgOutcome::NotConverged { iterations, residual })
                | (Err((i0, r0)), PcgOutcome::Breakdown { iterations, residual }) => {
                    assert!(!expect_ok);
                    assert_eq!((i0, r0.to_bits()), (iterations, residual.to_bits()));
                }
                (old, new) => panic!("shift {shift}: old {old:?}, new {new:?}"),
            }
            assert_eq!(bits(&z_old), bits(&z), "shift {shift}, max_iter {max_iter}");
        }
    }

    #[test]
    fn preconditioned_start_matches_the_old_refinement_bit_for_bit() {
        let n = 30;
        let a = matrix(n, 11, 0.3);
        // the stale factor: the inverse of a nearby matrix
        let mut near = matrix(n, 11, 0.3);
        near.a
            .iter_mut()
            .enumerate()
            .for_each(|(k, v)| *v *= 1.0 + 0.02 * ((k % 7) as f64 - 3.0) / 3.0);
        let sym: Vec<f64> = (0..n * n)
            .map(|k| 0.5 * (near.a[k] + near.a[(k % n) * n + k / n]))
            .collect();
        let pinv = inverse(&Dense { n, a: sym });
        let b: Vec<f64> = (0..n).map(|i| 1.0 + (i as f64).cos()).collect();
        for (tol, max_iter) in [(1e-12, 50), (1e-14, 2), (1e-12, 0)] {
            let (z_old, ok, it, rel) = old_refine(&a, &pinv, &b, tol, max_iter);
            let mut z = b.clone();
            let s = PcgSettings {
                tol,
                max_iter,
                start: PcgStart::Preconditioned,
                stop_on_breakdown: false,
            };
            let mut pre = DenseInverse(Dense { n, a: pinv.a.clone() });
            let new = Pcg::new(n).solve(&a, &mut pre, &b, &mut z, &s);
            let (ok_new, it_new, rel_new) = match new {
                PcgOutcome::Converged { iterations, residual } => (true, iterations, residual),
                PcgOutcome::NotConverged { iterations, residual } => (false, iterations, residual),
                other => panic!("{other:?}"),
            };
            assert_eq!(
                (ok, it, rel.to_bits()),
                (ok_new, it_new, rel_new.to_bits()),
                "tol {tol}, max_iter {max_iter}"
            );
            assert_eq!(bits(&z_old), bits(&z), "tol {tol}, max_iter {max_iter}");
        }
        // the first case converges in a few iterations, the second stops at its limit
        assert!(old_refine(&a, &pinv, &b, 1e-12, 50).1);
        assert!(!old_refine(&a, &pinv, &b, 1e-14, 2).1);
    }

    #[test]
    fn zero_right_side_leaves_the_iterate_alone() {
        let a = matrix(4, 3, 1.0);
        let mut z = vec![7.0; 4];
        let s = PcgSettings {
            tol: 1e-12,
            max_iter: 10,
            start: PcgStart::Zero,
            stop_on_breakdown: true,
        };
        let out = Pcg::new(4).solve(&a, &mut Jacobi::new(4), &[0.0; 4], &mut z, &s);
        assert_eq!(out, PcgOutcome::ZeroRhs);
        assert_eq!(z, vec![7.0; 4]);
    }
}
