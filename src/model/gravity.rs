//! Uniform gravity.
//!
//! ```text
//! f_p = m_p g          E = -sum_p m_p g . x_p          dfdx = dfdv = 0
//! ```
//! `g` may point anywhere (smoke and flames have it pointing up). Fixed particles feel no force.

use super::Force;

/// Uniform gravity `g` (m/s^2) on the moving particles.
pub struct Gravity {
    dim: usize,
    g: [f64; 3],
    /// (particle, mass) of each moving particle
    moving: Vec<(usize, f64)>,
}

impl Gravity {
    /// Gravity `g` on particles with masses `m` (fixed ones excluded).
    pub fn new(dim: usize, g: &[f64], m: &[f64], fixed: &[bool]) -> Self {
        let mut gg = [0.0; 3];
        gg[..dim].copy_from_slice(&g[..dim]);
        Gravity {
            dim,
            g: gg,
            moving: (0..m.len()).filter(|&p| !fixed[p]).map(|p| (p, m[p])).collect(),
        }
    }
}

impl Force for Gravity {
    fn name(&self) -> &str {
        "gravity"
    }
    fn len(&self) -> usize {
        self.moving.len()
    }
    fn add_force(&self, _t: f64, _x: &[f64], _v: &[f64], f: &mut [f64]) {
        let d = self.dim;
        for &(p, m) in &self.moving {
            for k in 0..d {
                f[p * d + k] += m * self.g[k];
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let d = self.dim;
        let mut e = 0.0;
        for &(p, m) in &self.moving {
            for k in 0..d {
                e -= m * self.g[k] * x[p * d + k];
            }
        }
        Some(e)
    }
    fn variational(&self) -> bool {
        true
    }
    fn dissipation(&self, _t: f64, _x: &[f64], _v: &[f64]) -> Option<f64> {
        Some(0.0)
    }
    fn energy_scale(&self, x: &[f64]) -> f64 {
        // m |g| times the size of the scene (plus one metre): what a fall across the scene releases.
        let d = self.dim;
        let g = (self.g.iter().map(|a| a * a).sum::<f64>()).sqrt();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        let mut mass = 0.0;
        for &(p, m) in &self.moving {
            mass += m;
            for k in 0..d {
                lo[k] = lo[k].min(x[p * d + k]);
                hi[k] = hi[k].max(x[p * d + k]);
            }
        }
        let diag: f64 = (0..d)
            .map(|k| (hi[k] - lo[k]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt();
        mass * g * (diag + 1.0)
    }
}
