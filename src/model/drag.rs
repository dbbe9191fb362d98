//! Viscous drag on every moving particle.
//!
//! ```text
//! f_p = -kd v_p        dfdv = -kd I        dfdx = 0        (no potential: it only dissipates)
//! ```
//! Source: Witkin 2001, "Particle System Dynamics", viscous drag.

use super::{Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness};
use crate::state::ParticleCoords;

/// Viscous drag `f = -kd v` (kd in N s/m).
pub struct Drag {
    coords: ParticleCoords,
    kd: f64,
    moving: Vec<usize>,
    /// the active flags of a scene with emitters
    activity: Option<std::sync::Arc<crate::particles::Activity>>,
}

impl Drag {
    /// Drag `kd` on the particles that are not `fixed`.
    pub fn new(dim: usize, kd: f64, fixed: &[bool]) -> Self {
        Drag {
            coords: ParticleCoords::new(dim),
            kd,
            moving: (0..fixed.len()).filter(|&p| !fixed[p]).collect(),
            activity: None,
        }
    }
}

super::derived_accessors!([] Drag);

impl Force for Drag {
    fn name(&self) -> &str {
        "drag"
    }
    /// One element per moving particle; variational with `Psi = kd/2 |v|^2`.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.moving.len(),
            variational: true,
            velocity_dependent: true,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn add_force(&self, _t: f64, _x: &[f64], v: &[f64], f: &mut [f64]) {
        for &p in &self.moving {
            let r = self.coords.v(p);
            for (fk, vk) in f[r.clone()].iter_mut().zip(&v[r]) {
                *fk -= self.kd * vk;
            }
        }
    }
    fn attach_activity(&mut self, activity: &std::sync::Arc<crate::particles::Activity>) {
        self.activity = Some(activity.clone());
    }
    /// `Psi = kd/2 |v|^2`
    fn dissipation(&self, _t: f64, _x: &[f64], v: &[f64]) -> Option<f64> {
        let mut psi = 0.0;
        let on = crate::particles::ActiveView::of(self.activity.as_deref());
        for &p in self.moving.iter().filter(|p| on.on(**p)) {
            for vk in &v[self.coords.v(p)] {
                psi += 0.5 * self.kd * vk * vk;
            }
        }
        Some(psi)
    }
}

impl ForceJacobian for Drag {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let mut dofs = [0usize; 3];
        for p in &self.moving {
            let d = self.coords.stencil_dofs(core::slice::from_ref(p), &mut dofs);
            block(&dofs[..d]);
        }
    }
    fn add_blocks(&self, _t: f64, _x: &[f64], _v: &[f64], _mode: Stiffness, sink: &mut dyn JacobianSink) {
        let d = self.coords.dim();
        let mut kv = [0.0; 9];
        for k in 0..d {
            kv[k * d + k] = -self.kd;
        }
        let mut dofs = [0usize; 3];
        for p in &self.moving {
            self.coords.stencil_dofs(core::slice::from_ref(p), &mut dofs);
            sink.add_block(&dofs[..d], None, Some(&kv[..d * d]));
        }
    }
}
