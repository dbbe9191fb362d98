//! Conditions and their use as soft energies.
//!
//! A condition is a vector function `C(x)` (`rows` values) of the positions of a few particles (its
//! stencil, `k = particles * dim` coordinates), with its Jacobian `jac = dC/dx` (`rows x k`) and the
//! second derivatives `d2C_i/dx2` (`k x k`). Used as a soft energy (Witkin 2001, "Physically Based
//! Modeling", energy functions; Baraff & Witkin 1998, section 4):
//!
//! ```text
//! E    = ks/2 |C|^2
//! f    = -ks jac^T C - kd jac^T Cdot,         Cdot = jac v
//! s    = ks C + kd Cdot                       (the force along each row: a spring's tension)
//! dfdx = -(ks jac^T jac + sum_i s_i d2C_i/dx2)    (or its PSD projection)
//! dfdv = -kd jac^T jac
//! ```
//! The geometric term uses the whole row force `s`, damping included: the position derivative of
//! the damping force is `-kd (sum_i Cdot_i d2C_i/dx2 + jac^T d(jac v)/dx)`, and its symmetric first
//! part is kept (for a spring, the transverse stiffness is the tension over the length,
//! `(ks (l - L) + kd ldot) / l`). Leaving it out, as Baraff & Witkin do, costs Newton its quadratic
//! convergence on a fast-falling damped cloth, where it is as large as the mass in the
//! out-of-plane directions (Newton then oscillated and stalled). The second part,
//! `-kd jac^T d(jac v)/dx`, is not symmetric and is left out (a spring: `-kd/l u v_rel^T (I - u u^T)`).
//! With `kd = 0` everything is exact.

use super::{Force, JacobianSink, Stiffness, MAX_K, MAX_ROWS};

/// A vector condition `C(x)` on a stencil of particles.
pub trait Condition: Send + Sync {
    /// Number of rows of `C` (at most [`MAX_ROWS`]).
    fn rows(&self) -> usize;
    /// The particles of the stencil, in the order of the local coordinates.
    fn particles(&self) -> &[usize];
    /// Writes `c` (`rows`) and `jac` (`rows x k`, row-major) at the stencil positions `xl` (`k`).
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]);
    /// Writes `d2C_row/dx2` (`k x k`, row-major) at `xl`.
    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]);
    /// Writes the PSD projection of the stiffness `ks jac^T jac + sum_i s_i d2C_i/dx2` in closed
    /// form and returns true, or returns false to let the caller project numerically; `s` holds the
    /// row forces `ks c_i + kd cdot_i`.
    fn projected_stiffness(&self, _xl: &[f64], _s: &[f64], _jac: &[f64], _ks: f64, _out: &mut [f64]) -> bool {
        false
    }
    /// For a two-particle condition whose Jacobian is `[Ja, -Ja]` and whose stiffness has the pair
    /// form `[[B, -B], [-B, B]]` (springs): writes the `d x d` block `B` (row-major, stride 3) of
    /// the projected stiffness (`projected`) or of the exact one, and returns true. The default
    /// (false) sends the element through the general `k x k` path.
    fn pair_stiffness(
        &self,
        _xl: &[f64],
        _s: &[f64],
        _ks: f64,
        _projected: bool,
        _out: &mut [f64; 9],
    ) -> bool {
        false
    }
}

/// One soft element: a condition with its stiffness and damping.
#[derive(Clone, Debug)]
pub struct Element<C> {
    /// the condition
    pub cond: C,
    /// stiffness (N/m for a length condition)
    pub ks: f64,
    /// damping along the condition (N s/m for a length condition)
    pub kd: f64,
}

/// A list of conditions used as the soft energy `E = ks/2 |C|^2` with damping `-kd jac^T Cdot`.
pub struct SoftCondition<C> {
    name: String,
    dim: usize,
    /// the elements
    pub elements: Vec<Element<C>>,
}

impl<C: Condition> SoftCondition<C> {
    /// A soft term named `name` over `elements`, in `dim` dimensions.
    pub fn new(name: impl Into<String>, dim: usize, elements: Vec<Element<C>>) -> Self {
        SoftCondition {
            name: name.into(),
            dim,
            elements,
        }
    }

    #[inline]
    fn gather(&self, cond: &C, q: &[f64], out: &mut [f64; MAX_K]) -> usize {
        let d = self.dim;
        let mut k = 0;
        for &p in cond.particles() {
            out[k..k + d].copy_from_slice(&q[p * d..p * d + d]);
            k += d;
        }
        k
    }

    #[inline]
    fn dofs(&self, cond: &C, out: &mut [usize; MAX_K]) -> usize {
        let d = self.dim;
        let mut k = 0;
        for &p in cond.particles() {
            for a in 0..d {
                out[k + a] = p * d + a;
            }
            k += d;
        }
        k
    }
}

/// `out = ks jac^T jac + sum_i s_i H_i` (`k x k`): the stiffness with row forces `s` (`s = ks c`
/// without damping: the exact Hessian of `ks/2 |C|^2`).
pub fn exact_stiffness<C: Condition>(
    cond: &C,
    xl: &[f64],
    s: &[f64],
    jac: &[f64],
    ks: f64,
    k: usize,
    out: &mut [f64],
) {
    let rows = cond.rows();
    for i in 0..k {
        for j in 0..k {
            let mut acc = 0.0;
            for r in 0..rows {
                acc += jac[r * k + i] * jac[r * k + j];
            }
            out[i * k + j] = ks * acc;
        }
    }
    let mut hess = [0.0; MAX_K * MAX_K];
    for r in 0..rows {
        if s[r] == 0.0 {
            continue;
        }
        cond.hessian(xl, r, &mut hess[..k * k]);
        for e in 0..k * k {
            out[e] += s[r] * hess[e];
        }
    }
}

impl<C: Condition> Force for SoftCondition<C> {
    fn name(&self) -> &str {
        &self.name
    }
    fn len(&self) -> usize {
        self.elements.len()
    }

    fn velocity_dependent(&self) -> bool {
        self.elements.iter().any(|e| e.kd != 0.0)
    }
    fn add_force(&self, _t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        let mut xl = [0.0; MAX_K];
        let mut vl = [0.0; MAX_K];
        let mut c = [0.0; MAX_ROWS];
        let mut jac = [0.0; MAX_ROWS * MAX_K];
        let mut dofs = [0; MAX_K];
        for e in &self.elements {
            let k = self.gather(&e.cond, x, &mut xl);
            let rows = e.cond.rows();
            e.cond.eval(&xl[..k], &mut c[..rows], &mut jac[..rows * k]);
            // s_r = ks c_r + kd cdot_r ; f_l = -jac^T s
            let mut s = [0.0; MAX_ROWS];
            if e.kd != 0.0 {
                self.gather(&e.cond, v, &mut vl);
            }
            for r in 0..rows {
                let mut cdot = 0.0;
                if e.kd != 0.0 {
                    for i in 0..k {
                        cdot += jac[r * k + i] * vl[i];
                    }
                }
                s[r] = e.ks * c[r] + e.kd * cdot;
            }
            self.dofs(&e.cond, &mut dofs);
            for i in 0..k {
                let mut fi = 0.0;
                for r in 0..rows {
                    fi -= jac[r * k + i] * s[r];
                }
                f[dofs[i]] += fi;
            }
        }
    }

    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut xl = [0.0; MAX_K];
        let mut c = [0.0; MAX_ROWS];
        let mut jac = [0.0; MAX_ROWS * MAX_K];
        let mut e_total = 0.0;
        for e in &self.elements {
            let k = self.gather(&e.cond, x, &mut xl);
            let rows = e.cond.rows();
            e.cond.eval(&xl[..k], &mut c[..rows], &mut jac[..rows * k]);
            e_total += 0.5 * e.ks * c[..rows].iter().map(|ci| ci * ci).sum::<f64>();
        }
        Some(e_total)
    }

    /// `Psi = sum kd/2 |jac v|^2` (the position derivative of the damping is not part of it, as it
    /// is left out of `dfdx`).
    fn variational(&self) -> bool {
        true
    }
    fn dissipation(&self, _t: f64, x: &[f64], v: &[f64]) -> Option<f64> {
        let mut xl = [0.0; MAX_K];
        let mut vl = [0.0; MAX_K];
        let mut c = [0.0; MAX_ROWS];
        let mut jac = [0.0; MAX_ROWS * MAX_K];
        let mut psi = 0.0;
        for e in &self.elements {
            if e.kd == 0.0 {
                continue;
            }
            let k = self.gather(&e.cond, x, &mut xl);
            self.gather(&e.cond, v, &mut vl);
            let rows = e.cond.rows();
            e.cond.eval(&xl[..k], &mut c[..rows], &mut jac[..rows * k]);
            for r in 0..rows {
                let cdot: f64 = (0..k).map(|i| jac[r * k + i] * vl[i]).sum();
                psi += 0.5 * e.kd * cdot * cdot;
            }
        }
        Some(psi)
    }

    fn jacobian_pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let mut dofs = [0; MAX_K];
        for e in &self.elements {
            let k = self.dofs(&e.cond, &mut dofs);
            block(&dofs[..k]);
        }
    }

    fn add_jacobians(&self, _t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        let mut vl = [0.0; MAX_K];
        let mut srow = [0.0; MAX_ROWS];
        let mut xl = [0.0; MAX_K];
        let mut c = [0.0; MAX_ROWS];
        let mut jac = [0.0; MAX_ROWS * MAX_K];
        let mut dofs = [0; MAX_K];
        let mut kx = [0.0; MAX_K * MAX_K];
        let mut kv = [0.0; MAX_K * MAX_K];
        let mut bx = [0.0; 9];
        let mut bv = [0.0; 9];
        let d = self.dim;
        for e in &self.elements {
            let k = self.gather(&e.cond, x, &mut xl);
            self.dofs(&e.cond, &mut dofs);
            let rows = e.cond.rows();
            e.cond.eval(&xl[..k], &mut c[..rows], &mut jac[..rows * k]);
            // row forces s = ks c + kd cdot
            if e.kd != 0.0 {
                self.gather(&e.cond, v, &mut vl);
            }
            for r in 0..rows {
                let cdot: f64 = if e.kd != 0.0 {
                    (0..k).map(|i| jac[r * k + i] * vl[i]).sum()
                } else {
                    0.0
                };
                srow[r] = e.ks * c[r] + e.kd * cdot;
            }
            // two-particle pair form: dfdx = -[[K, -K], [-K, K]], dfdv = -kd [[G, -G], [-G, G]]
            // with G = Ja^T Ja
            let projected = mode == Stiffness::Projected;
            if k == 2 * d
                && e.cond
                    .pair_stiffness(&xl[..k], &srow[..rows], e.ks, projected, &mut bx)
            {
                bx.iter_mut().for_each(|b| *b = -*b);
                let dfdv = if e.kd != 0.0 {
                    for i in 0..d {
                        for j in 0..d {
                            let g: f64 = (0..rows).map(|r| jac[r * k + i] * jac[r * k + j]).sum();
                            bv[i * 3 + j] = -e.kd * g;
                        }
                    }
                    Some(&bv)
                } else {
                    None
                };
                sink.add_pair_block(&dofs[..k], &bx, dfdv);
                continue;
            }
            let kk = k * k;
            let closed = mode == Stiffness::Projected
                && e.cond
                    .projected_stiffness(&xl[..k], &srow[..rows], &jac[..rows * k], e.ks, &mut kx[..kk]);
            if !closed {
                exact_stiffness(
                    &e.cond,
                    &xl[..k],
                    &srow[..rows],
                    &jac[..rows * k],
                    e.ks,
                    k,
                    &mut kx[..kk],
                );
                if mode == Stiffness::Projected {
                    super::project_psd(&mut kx[..kk], k);
                }
            }
            kx[..kk].iter_mut().for_each(|a| *a = -*a);
            let dfdv = if e.kd != 0.0 {
                for i in 0..k {
                    for j in 0..k {
                        let mut s = 0.0;
                        for r in 0..rows {
                            s += jac[r * k + i] * jac[r * k + j];
                        }
                        kv[i * k + j] = -e.kd * s;
                    }
                }
                Some(&kv[..kk])
            } else {
                None
            };
            sink.add_block(&dofs[..k], Some(&kx[..kk]), dfdv);
        }
    }
}
