//! Rigid rod: a distance constraint between two particles, or from a particle to a fixed anchor.
//!
//! With `d = x_a - x_b` (or `x_a - anchor`), `l = |d|`, `u = d / l` and the rod length `L > 0`:
//!
//! ```text
//! C       = l - L                       (one row, m)
//! J       = [ u^T, -u^T ]
//! H       = d2C/dx2 = [[P, -P], [-P, P]],   P = (I - u u^T) / l
//! Jdot v  = v^T H v = |w|^2 / l - (u . w)^2 / l,   w = v_a - v_b   (the centripetal term)
//! ```
//! This is the spring condition of [`crate::model::spring`] with rest length `L`, used hard: the
//! derivatives are the spring's (and checked there by finite differences). Joint limits use the same
//! condition as an inequality (`l - min >= 0`, `max - l >= 0`, see [`crate::contact`]).
//!
//! Source: Witkin, "Physically Based Modeling: Constrained Dynamics" (SIGGRAPH 2001 course), the
//! bead-on-a-wire and tinkertoy examples.

use crate::model::condition::Condition;
use crate::model::spring::Spring;

/// A rigid rod of length `length` (m).
#[derive(Clone, Debug)]
pub struct Distance {
    inner: Spring,
}

impl Distance {
    /// Between particles `a` and `b`.
    pub fn between(dim: usize, a: usize, b: usize, length: f64) -> Self {
        Distance {
            inner: Spring::between(dim, a, b, length),
        }
    }
    /// From particle `a` to a fixed point.
    pub fn anchored(dim: usize, a: usize, anchor: &[f64], length: f64) -> Self {
        Distance {
            inner: Spring::anchored(dim, a, anchor, length),
        }
    }
    /// The rod length `L` (m).
    pub fn length(&self) -> f64 {
        self.inner.rest
    }
}

impl Condition for Distance {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        self.inner.particles()
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        self.inner.eval(xl, c, jac)
    }
    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]) {
        self.inner.hessian(xl, row, out)
    }
}
