//! Uniform gravity.
//!
//! ```text
//! f_p = m_p g          E = -sum_p m_p g . x_p          dfdx = dfdv = 0
//! ```
//! `g` may point anywhere (smoke and flames have it pointing up). Fixed particles feel no force.

use super::{Force, ForceDecl, ForceJacobian};
use crate::state::ParticleCoords;

/// Uniform gravity `g` (m/s^2) on the moving particles.
pub struct Gravity {
    coords: ParticleCoords,
    g: [f64; 3],
    /// (particle, mass) of each moving particle
    moving: Vec<(usize, f64)>,
    /// the active flags of a scene with emitters (inactive particles feel nothing)
    activity: Option<std::sync::Arc<crate::particles::Activity>>,
}

impl Gravity {
    /// Gravity `g` on particles with masses `m` (fixed ones excluded).
    pub fn new(dim: usize, g: &[f64], m: &[f64], fixed: &[bool]) -> Self {
        let mut gg = [0.0; 3];
        gg[..dim].copy_from_slice(&g[..dim]);
        Gravity {
            coords: ParticleCoords::new(dim),
            g: gg,
            moving: (0..m.len()).filter(|&p| !fixed[p]).map(|p| (p, m[p])).collect(),
            activity: None,
        }
    }
}

impl Force for Gravity {
    fn name(&self) -> &str {
        "gravity"
    }
    /// One element per moving particle; variational (`E` above, `Psi = 0`).
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.moving.len(),
            variational: true,
            velocity_dependent: false,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    /// None: the force depends on neither `x` nor `v`, its Jacobians are zero.
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        None
    }
    fn attach_activity(&mut self, activity: &std::sync::Arc<crate::particles::Activity>) {
        self.activity = Some(activity.clone());
    }
    fn add_force(&self, _t: f64, _x: &[f64], _v: &[f64], f: &mut [f64]) {
        let on = crate::particles::ActiveView::of(self.activity.as_deref());
        for &(p, m) in self.moving.iter().filter(|(p, _)| on.on(*p)) {
            for (fk, gk) in f[self.coords.v(p)].iter_mut().zip(&self.g) {
                *fk += m * gk;
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut e = 0.0;
        let on = crate::particles::ActiveView::of(self.activity.as_deref());
        for &(p, m) in self.moving.iter().filter(|(p, _)| on.on(*p)) {
            for (xk, gk) in x[self.coords.x(p)].iter().zip(&self.g) {
                e -= m * gk * xk;
            }
        }
        Some(e)
    }
    fn dissipation(&self, _t: f64, _x: &[f64], _v: &[f64]) -> Option<f64> {
        Some(0.0)
    }
    fn energy_scale(&self, x: &[f64]) -> f64 {
        // m |g| times the size of the scene (plus one metre): what a fall across the scene releases.
        let d = self.coords.dim();
        let g = (self.g.iter().map(|a| a * a).sum::<f64>()).sqrt();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        let mut mass = 0.0;
        // every slot counts (a scene's emitters are full at some time); at its parking place
        for &(p, m) in &self.moving {
            mass += m;
            for (k, &xk) in x[self.coords.x(p)].iter().enumerate() {
                lo[k] = lo[k].min(xk);
                hi[k] = hi[k].max(xk);
            }
        }
        let diag: f64 = (0..d)
            .map(|k| (hi[k] - lo[k]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt();
        mass * g * (diag + 1.0)
    }
}

super::derived_accessors!([] Gravity);
