//! Uniform gravity on rigid bodies: the term "body-gravity".
//!
//! ```text
//! f_c = m g (on the centre of mass; no torque)      E = -m g . c      dfdx = dfdv = 0
//! ```

use crate::model::{Force, ForceDecl, ForceJacobian};

/// Gravity `g` on the moving bodies.
pub struct BodyGravity {
    dim: usize,
    g: [f64; 3],
    /// (x offset, v offset, mass) of each moving body
    bodies: Vec<(usize, usize, f64)>,
}

impl BodyGravity {
    /// Gravity `g` on the bodies `(x offset, v offset, mass)`.
    pub fn new(dim: usize, g: [f64; 3], bodies: Vec<(usize, usize, f64)>) -> Self {
        BodyGravity { dim, g, bodies }
    }
}

impl Force for BodyGravity {
    fn name(&self) -> &str {
        "body-gravity"
    }
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.bodies.len(),
            variational: true,
            velocity_dependent: false,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    /// None: a constant force.
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        None
    }
    fn add_force(&self, _t: f64, _x: &[f64], _v: &[f64], f: &mut [f64]) {
        for &(_, vo, m) in &self.bodies {
            for k in 0..self.dim {
                f[vo + k] += m * self.g[k];
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut e = 0.0;
        for &(xo, _, m) in &self.bodies {
            for k in 0..self.dim {
                e -= m * self.g[k] * x[xo + k];
            }
        }
        Some(e)
    }
    fn dissipation(&self, _t: f64, _x: &[f64], _v: &[f64]) -> Option<f64> {
        Some(0.0)
    }
    /// `m |g|` times the bodies' spread plus one metre (as particle gravity).
    fn energy_scale(&self, x: &[f64]) -> f64 {
        let g = self.g.iter().map(|a| a * a).sum::<f64>().sqrt();
        let (mut lo, mut hi, mut mass) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3], 0.0);
        for &(xo, _, m) in &self.bodies {
            mass += m;
            for k in 0..self.dim {
                lo[k] = lo[k].min(x[xo + k]);
                hi[k] = hi[k].max(x[xo + k]);
            }
        }
        let size: f64 = (0..self.dim)
            .map(|k| (hi[k] - lo[k]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt();
        mass * g * (size + 1.0)
    }
}
