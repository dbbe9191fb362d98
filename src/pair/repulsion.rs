//! A soft repulsion between particles closer than a contact distance: particle-particle
//! collisions as a stiff one-sided spring (the linear "soft sphere" of discrete-element codes).
//!
//! With `r = |d|`, `d = x_i - x_j` (minimum image in a periodic box) and the contact distance
//! `r_c` (the `cutoff` key: the sum of the two radii):
//!
//! ```text
//! U(r)   = ks/2 (r_c - r)^2          for r < r_c, zero beyond (U and U' continuous at r_c)
//! U'(r)  = -ks (r_c - r)
//! U''(r) = ks                        (jumps to 0 at r_c)
//! force on i:   f_i = g d,  f_j = -f_i,   g = -U'(r)/r = ks (r_c - r) / r
//! Jacobian:     B = g I + ((-ks - g) / r^2) d d^T = -ks u u^T + g (I - u u^T),
//!               dfdx = [[B, -B], [-B, B]],   dfdv = 0
//! projected:    K = -B is PSD already for r < r_c (ks u u^T + (U'/r -> clamped) ...):
//!               K = ks u u^T + max(0, -g) (I - u u^T) = ks u u^T (g >= 0 inside contact)
//! ```
//! Coincident points (`r = 0`): the direction is undefined; the force is taken as zero there
//! (as a spring's at `l = 0`), so every value stays finite.
//!
//! Source: Cundall & Strack, "A discrete numerical model for granular assemblies",
//! Geotechnique 29 (1979) (the linear normal contact spring), without its dashpot; Witkin 2001
//! for the particle-system collision force.

use super::PairLaw;

/// Soft repulsion `U = ks/2 (r_c - r)^2` for `r < r_c` (ks in N/m, r_c in m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Repulsion {
    ks: f64,
    cutoff: f64,
}

impl Repulsion {
    /// Repulsion of stiffness `ks` inside the contact distance `cutoff`.
    pub fn new(ks: f64, cutoff: f64) -> Self {
        Repulsion { ks, cutoff }
    }
}

impl PairLaw for Repulsion {
    fn cutoff(&self) -> f64 {
        self.cutoff
    }
    #[inline(always)]
    fn energy_force(&self, r2: f64) -> (f64, f64) {
        let r = r2.sqrt();
        let gap = self.cutoff - r;
        let u = 0.5 * self.ks * gap * gap;
        let g = if r > 0.0 { self.ks * gap / r } else { 0.0 };
        (u, g)
    }
    #[inline]
    fn curvature(&self, r2: f64) -> (f64, f64) {
        let r = r2.sqrt();
        let g = if r > 0.0 {
            self.ks * (self.cutoff - r) / r
        } else {
            0.0
        };
        (g, self.ks)
    }
}
