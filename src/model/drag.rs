//! Viscous drag on every moving particle.
//!
//! ```text
//! f_p = -kd v_p        dfdv = -kd I        dfdx = 0        (no potential: it only dissipates)
//! ```
//! Source: Witkin 2001, "Particle System Dynamics", viscous drag.

use super::{Force, JacobianSink, Stiffness};

/// Viscous drag `f = -kd v` (kd in N s/m).
pub struct Drag {
    dim: usize,
    kd: f64,
    moving: Vec<usize>,
}

impl Drag {
    /// Drag `kd` on the particles that are not `fixed`.
    pub fn new(dim: usize, kd: f64, fixed: &[bool]) -> Self {
        Drag {
            dim,
            kd,
            moving: (0..fixed.len()).filter(|&p| !fixed[p]).collect(),
        }
    }
}

impl Force for Drag {
    fn name(&self) -> &str {
        "drag"
    }
    fn len(&self) -> usize {
        self.moving.len()
    }
    fn velocity_dependent(&self) -> bool {
        true
    }
    fn add_force(&self, _t: f64, _x: &[f64], v: &[f64], f: &mut [f64]) {
        let d = self.dim;
        for &p in &self.moving {
            for k in 0..d {
                f[p * d + k] -= self.kd * v[p * d + k];
            }
        }
    }
    /// `Psi = kd/2 |v|^2`
    fn variational(&self) -> bool {
        true
    }
    fn dissipation(&self, _t: f64, _x: &[f64], v: &[f64]) -> Option<f64> {
        let d = self.dim;
        let mut psi = 0.0;
        for &p in &self.moving {
            for k in 0..d {
                psi += 0.5 * self.kd * v[p * d + k] * v[p * d + k];
            }
        }
        Some(psi)
    }
    fn jacobian_pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let d = self.dim;
        let mut dofs = [0usize; 3];
        for &p in &self.moving {
            for k in 0..d {
                dofs[k] = p * d + k;
            }
            block(&dofs[..d]);
        }
    }
    fn add_jacobians(&self, _t: f64, _x: &[f64], _v: &[f64], _mode: Stiffness, sink: &mut dyn JacobianSink) {
        let d = self.dim;
        let mut kv = [0.0; 9];
        for k in 0..d {
            kv[k * d + k] = -self.kd;
        }
        let mut dofs = [0usize; 3];
        for &p in &self.moving {
            for k in 0..d {
                dofs[k] = p * d + k;
            }
            sink.add_block(&dofs[..d], None, Some(&kv[..d * d]));
        }
    }
}
