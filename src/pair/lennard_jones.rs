//! The Lennard-Jones 12-6 pair potential, truncated at a cutoff and optionally shifted.
//!
//! With `r = |d|`, `d = x_i - x_j` (minimum image in a periodic box), `s6 = (sigma/r)^6`:
//!
//! ```text
//! U(r)   = 4 epsilon (s6^2 - s6) - U_shift          for r < r_c, zero beyond
//!          U_shift = 4 epsilon (sc6^2 - sc6), sc6 = (sigma/r_c)^6, when `shift`; else 0
//! U'(r)  = -(24 epsilon / r) (2 s6^2 - s6)
//! U''(r) = (4 epsilon / r^2) (156 s6^2 - 42 s6)
//! force on i:   f_i = g d,  f_j = -f_i,   g = -U'(r)/r = (24 epsilon / r^2) (2 s6^2 - s6)
//! Jacobian:     d f_i / d x_i = B = g I + ((-U'' - g) / r^2) d d^T,
//!               dfdx = [[B, -B], [-B, B]],   dfdv = 0
//!               (stiffness K = -B: U'' along u = d/r, U'/r across)
//! projected:    K = max(0, U'') u u^T + max(0, U'/r) (I - u u^T)
//! ```
//! Without the shift `U` jumps by `U(r_c)` at the cutoff (LAMMPS's `pair_style lj/cut` without
//! `pair_modify shift yes`, what its `bench/in.lj` uses); the force jumps by `g(r_c) d` either
//! way (this is the truncated, not the force-shifted, potential). Energy drift in MD from that
//! jump is part of what the benchmark compares.
//!
//! Source: Lennard-Jones, Proc. R. Soc. A 106 (1924); Allen & Tildesley, "Computer Simulation of
//! Liquids" (2nd ed. 2017), section 1.4.3 and 5.2 (truncation and shift); LAMMPS `pair_lj_cut.cpp`
//! for the `forcelj * r2inv` form.

use super::PairLaw;

/// Lennard-Jones with `epsilon` (J), `sigma` (m) and a cutoff length `r_c` (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LennardJones {
    epsilon: f64,
    sigma6: f64,
    cutoff: f64,
    shift: f64,
}

impl LennardJones {
    /// `U = 4 epsilon ((sigma/r)^12 - (sigma/r)^6)` for `r < cutoff`, shifted to `U(cutoff) = 0`
    /// when `shift`.
    pub fn new(epsilon: f64, sigma: f64, cutoff: f64, shift: bool) -> Self {
        let sigma6 = sigma.powi(6);
        let sc6 = sigma6 / cutoff.powi(6);
        LennardJones {
            epsilon,
            sigma6,
            cutoff,
            shift: if shift {
                4.0 * epsilon * (sc6 * sc6 - sc6)
            } else {
                0.0
            },
        }
    }
}

impl PairLaw for LennardJones {
    fn cutoff(&self) -> f64 {
        self.cutoff
    }
    #[inline(always)]
    fn energy_force(&self, r2: f64) -> (f64, f64) {
        let inv2 = 1.0 / r2;
        let s6 = self.sigma6 * inv2 * inv2 * inv2;
        let u = 4.0 * self.epsilon * s6 * (s6 - 1.0) - self.shift;
        let g = 24.0 * self.epsilon * s6 * (2.0 * s6 - 1.0) * inv2;
        (u, g)
    }
    #[inline]
    fn curvature(&self, r2: f64) -> (f64, f64) {
        let inv2 = 1.0 / r2;
        let s6 = self.sigma6 * inv2 * inv2 * inv2;
        let g = 24.0 * self.epsilon * s6 * (2.0 * s6 - 1.0) * inv2;
        let upp = 4.0 * self.epsilon * (156.0 * s6 * s6 - 42.0 * s6) * inv2;
        (g, upp)
    }
}
