//! Damped springs: between two particles, or from a particle to a fixed anchor point.
//!
//! With `d = x_a - x_b` (or `x_a - anchor`), `l = |d|`, `u = d / l` and rest length `L`:
//!
//! ```text
//! L > 0:  C = l - L                     (one row)
//!         jac = [ u^T, -u^T ]
//!         d2C/dx_a2 = (I - u u^T) / l   (blocks [[H, -H], [-H, H]])
//!         f_a = -ks (l - L) u - kd u (u . (v_a - v_b)),   f_b = -f_a
//!         stiffness block  K = ks u u^T + (T / l) (I - u u^T),  dfdx = -[[K, -K], [-K, K]],
//!                          with the tension T = ks (l - L) + kd u.(v_a - v_b)  (T/l = ks (1 - L/l)
//!                          without damping: the exact Hessian of the energy; see soft.rs for kd)
//!         projected:       K = ks u u^T + max(0, T / l) (I - u u^T)   (Baraff & Witkin 1998 clamp)
//! L = 0:  C = d                         (dim rows, a zero-length spring, Witkin 2001)
//!         jac = [ I, -I ],  E = ks/2 |d|^2,  K = ks I  (smooth even when the points coincide)
//! ```
//! The transverse term `(1 - L/l)` is negative for a compressed spring: that is the indefinite part
//! that the projection clamps. When the points coincide and `L > 0` the direction is undefined: `u`
//! is taken as zero (no force), which keeps every value finite.
//!
//! Source: Witkin, "Physically Based Modeling: Particle System Dynamics" (SIGGRAPH 2001 course), damped
//! springs; Baraff & Witkin, "Large Steps in Cloth Simulation" (SIGGRAPH 1998), section 5.

use super::soft::Condition;

/// A spring condition between particles `a` and `b`, or from `a` to `anchor`.
#[derive(Clone, Debug)]
pub struct Spring {
    parts: [usize; 2],
    n_parts: usize,
    dim: usize,
    anchor: [f64; 3],
    /// rest length `L` (m), `>= 0`
    pub rest: f64,
}

impl Spring {
    /// A spring between particles `a` and `b`.
    pub fn between(dim: usize, a: usize, b: usize, rest: f64) -> Self {
        Spring {
            parts: [a, b],
            n_parts: 2,
            dim,
            anchor: [0.0; 3],
            rest,
        }
    }
    /// A spring from particle `a` to a fixed point.
    pub fn anchored(dim: usize, a: usize, anchor: &[f64], rest: f64) -> Self {
        let mut p = [0.0; 3];
        p[..dim].copy_from_slice(&anchor[..dim]);
        Spring {
            parts: [a, a],
            n_parts: 1,
            dim,
            anchor: p,
            rest,
        }
    }

    /// `d = x_a - x_b` (or `x_a - anchor`) from the local coordinates.
    #[inline]
    fn d(&self, xl: &[f64]) -> [f64; 3] {
        let mut d = [0.0; 3];
        for k in 0..self.dim {
            let other = if self.n_parts == 2 {
                xl[self.dim + k]
            } else {
                self.anchor[k]
            };
            d[k] = xl[k] - other;
        }
        d
    }

    /// Writes the `dim x dim` block `B` into the stencil matrix as `[[B, -B], [-B, B]]` (or `B` alone
    /// for an anchored spring).
    #[inline]
    fn write_blocks(&self, blk: &[f64; 9], out: &mut [f64]) {
        let d = self.dim;
        let k = d * self.n_parts;
        for i in 0..d {
            for j in 0..d {
                let b = blk[i * 3 + j];
                out[i * k + j] = b;
                if self.n_parts == 2 {
                    out[i * k + d + j] = -b;
                    out[(d + i) * k + j] = -b;
                    out[(d + i) * k + d + j] = b;
                }
            }
        }
    }

    fn length_and_dir(&self, xl: &[f64]) -> (f64, [f64; 3]) {
        let d = self.d(xl);
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if l > 0.0 {
            (l, [d[0] / l, d[1] / l, d[2] / l])
        } else {
            (0.0, [0.0; 3])
        }
    }
}

impl Condition for Spring {
    fn rows(&self) -> usize {
        if self.rest > 0.0 {
            1
        } else {
            self.dim
        }
    }
    fn particles(&self) -> &[usize] {
        &self.parts[..self.n_parts]
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let dim = self.dim;
        let k = dim * self.n_parts;
        if self.rest > 0.0 {
            let (l, u) = self.length_and_dir(xl);
            c[0] = l - self.rest;
            for a in 0..dim {
                jac[a] = u[a];
                if self.n_parts == 2 {
                    jac[dim + a] = -u[a];
                }
            }
        } else {
            let d = self.d(xl);
            jac[..dim * k].iter_mut().for_each(|j| *j = 0.0);
            for r in 0..dim {
                c[r] = d[r];
                jac[r * k + r] = 1.0;
                if self.n_parts == 2 {
                    jac[r * k + dim + r] = -1.0;
                }
            }
        }
    }

    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]) {
        let _ = row;
        let k = self.dim * self.n_parts;
        out[..k * k].iter_mut().for_each(|o| *o = 0.0);
        if self.rest > 0.0 {
            let (l, u) = self.length_and_dir(xl);
            if l == 0.0 {
                return;
            }
            let mut blk = [0.0; 9];
            for i in 0..self.dim {
                for j in 0..self.dim {
                    let id = if i == j { 1.0 } else { 0.0 };
                    blk[i * 3 + j] = (id - u[i] * u[j]) / l;
                }
            }
            self.write_blocks(&blk, out);
        }
    }

    fn projected_stiffness(&self, xl: &[f64], s: &[f64], _jac: &[f64], ks: f64, out: &mut [f64]) -> bool {
        let mut blk = [0.0; 9];
        self.stiffness_block(xl, s, ks, true, &mut blk);
        self.write_blocks(&blk, out);
        true
    }

    fn pair_stiffness(&self, xl: &[f64], s: &[f64], ks: f64, projected: bool, out: &mut [f64; 9]) -> bool {
        if self.n_parts != 2 {
            return false;
        }
        self.stiffness_block(xl, s, ks, projected, out);
        true
    }
}

impl Spring {
    /// The block `K = ks u u^T + (T / l) (I - u u^T)` (clamped `max(0, T / l)` when `projected`;
    /// `ks I` for a zero rest length), with the tension `T = s[0]`.
    fn stiffness_block(&self, xl: &[f64], s: &[f64], ks: f64, projected: bool, blk: &mut [f64; 9]) {
        *blk = [0.0; 9];
        if self.rest > 0.0 {
            let (l, u) = self.length_and_dir(xl);
            // transverse stiffness: the tension over the length, clamped at zero when projected
            // (s = ks (l - L) + kd ldot; without damping ks (1 - L/l))
            let t = if l > 0.0 { s[0] / l } else { 0.0 };
            let tr = if projected { t.max(0.0) } else { t };
            for i in 0..self.dim {
                for j in 0..self.dim {
                    let id = if i == j { 1.0 } else { 0.0 };
                    blk[i * 3 + j] = ks * u[i] * u[j] + tr * (id - u[i] * u[j]);
                }
            }
        } else {
            for i in 0..self.dim {
                blk[i * 3 + i] = ks;
            }
        }
    }
}
