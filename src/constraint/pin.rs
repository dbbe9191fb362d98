//! Pin: a particle held at a fixed point.
//!
//! ```text
//! C = x - p      (dim rows, m)
//! J = I,   H_i = 0,   Jdot v = 0
//! ```
//! Unlike `fixed = true` (which removes the particle from the system), a pin is a constraint with a
//! reaction force, so the force that holds the point is measured, and it can be kept by any method
//! (multipliers, projection or penalty).

use crate::model::condition::Condition;

/// A particle pinned at a point.
#[derive(Clone, Debug)]
pub struct Pin {
    part: [usize; 1],
    dim: usize,
    point: [f64; 3],
}

impl Pin {
    /// Particle `a` at `point`.
    pub fn new(dim: usize, a: usize, point: &[f64]) -> Self {
        let mut p = [0.0; 3];
        p[..dim].copy_from_slice(&point[..dim]);
        Pin {
            part: [a],
            dim,
            point: p,
        }
    }
}

impl Condition for Pin {
    fn rows(&self) -> usize {
        self.dim
    }
    fn particles(&self) -> &[usize] {
        &self.part
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        jac[..d * d].iter_mut().for_each(|j| *j = 0.0);
        for r in 0..d {
            c[r] = xl[r] - self.point[r];
            jac[r * d + r] = 1.0;
        }
    }
    fn hessian(&self, _xl: &[f64], _row: usize, out: &mut [f64]) {
        let d = self.dim;
        out[..d * d].iter_mut().for_each(|o| *o = 0.0);
    }
}
