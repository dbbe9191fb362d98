//! A distance limit on a rod (a joint limit), as a one-row [`Condition`] `phi(x) >= 0`.
//!
//! The rod's geometry is the spring's ([`Spring::length_and_dir`], the same as the rigid rod of
//! `crate::constraint::distance`): with `d = x_a - x_b` (or `x_a - anchor`), `l = |d|`,
//! `u = d / l` and `P = (I - u u^T) / l`,
//!
//! ```text
//! lower limit  l >= min:   phi = l - min,   J = [ u^T, -u^T],   H = [[P, -P], [-P, P]]
//! upper limit  l <= max:   phi = max - l,   J = [-u^T,  u^T],   H = -[[P, -P], [-P, P]]
//! ```
//! (for an anchored limit only the first block of `J` and of `H`).
//!
//! Coincident points (`l = 0`): the spring takes `u = 0` there (no force from a spring of any rest
//! length), but a gap with a zero Jacobian cannot be enforced (a lower limit `min > 0` would be
//! violated with nothing to push along, and the QP would be infeasible). The limit therefore pushes
//! along the first axis, `u = e_1`: particle `a` is moved towards `+x` (a lower limit) and `b`
//! towards `-x`. `phi` is `-min` (or `max`) there, every value finite, and `H` is taken as zero.
//! This is the choice the contact rows always made (docs/constraints.md).

use super::Limit;
use crate::model::spring::Spring;
use crate::model::Condition;

/// The gap of one side of a distance limit.
#[derive(Clone, Debug)]
pub struct LimitGap {
    /// the rod (its rest length is the bound; only its geometry is used)
    rod: Spring,
    /// `min` (lower) or `max` (upper), m
    bound: f64,
    /// the upper limit `max - l` rather than the lower `l - min`
    upper: bool,
    dim: usize,
}

impl LimitGap {
    /// The lower (`upper = false`: `l - min`, `min` 0 when unset) or upper (`max - l`, `max`
    /// infinite when unset) side of `lim` in `dim` dimensions.
    #[inline]
    pub fn new(dim: usize, lim: &Limit, upper: bool) -> Self {
        let bound = if upper {
            lim.max.unwrap_or(f64::INFINITY)
        } else {
            lim.min.unwrap_or(0.0)
        };
        let [a, b] = lim.parts;
        let rod = if lim.n_parts == 2 {
            Spring::between(dim, a, b, bound)
        } else {
            Spring::anchored(dim, a, &lim.anchor[..dim], bound)
        };
        LimitGap {
            rod,
            bound,
            upper,
            dim,
        }
    }

    /// `-1` for the upper side, `+1` for the lower one: `phi = sign (l - bound)`.
    #[inline]
    fn sign(&self) -> f64 {
        if self.upper {
            -1.0
        } else {
            1.0
        }
    }
}

impl Condition for LimitGap {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        self.rod.particles()
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        let (len, u) = self.rod.length_and_dir(xl);
        // coincident points: the rod has no direction; the gap pushes along the first axis
        let u = if len > 0.0 { u } else { [1.0, 0.0, 0.0] };
        let s = self.sign();
        c[0] = if self.upper {
            self.bound - len
        } else {
            len - self.bound
        };
        let two = self.particles().len() == 2;
        for k in 0..d {
            jac[k] = s * u[k];
            if two {
                jac[d + k] = -s * u[k];
            }
        }
    }
    fn hessian(&self, xl: &[f64], _row: usize, out: &mut [f64]) {
        let d = self.dim;
        let k = d * self.particles().len();
        out[..k * k].iter_mut().for_each(|o| *o = 0.0);
        let (len, u) = self.rod.length_and_dir(xl);
        if len == 0.0 {
            return;
        }
        let s = self.sign();
        for i in 0..d {
            for j in 0..d {
                let id = if i == j { 1.0 } else { 0.0 };
                let p = s * (id - u[i] * u[j]) / len;
                out[i * k + j] = p;
                if k == 2 * d {
                    out[i * k + d + j] = -p;
                    out[(d + i) * k + j] = -p;
                    out[(d + i) * k + d + j] = p;
                }
            }
        }
    }
}
