//! The local error's weighted norm and the PI step-size controller.
//!
//! Norm: `err = rms_k(e_k / (atol + rtol max(|y0_k|, |y1_k|)))` over every velocity coordinate
//! `k` and the position coordinate it moves (in the tangent space: one position error per
//! velocity coordinate, scaled by the size of the position coordinate it moves, a rotation by the
//! unit size of its quaternion), as rk45 measures it.
//!
//! Controller (Gustafsson 1991, "Control theoretic techniques for stepsize selection in explicit
//! Runge-Kutta methods"; Hairer & Wanner, "Solving ODEs II", IV.8): after an accepted step
//! `h_new = h * clamp(0.9 err^(-0.7/k) err_prev^(0.4/k), 0.2, 5)` with `k = q + 1`; after a
//! rejection `h_new = h * clamp(0.9 err^(-1/k), 0.2, 1)` and the memory `err_prev` is kept; the
//! step accepted right after a rejection does not grow the next one (`h_new <= h`, Hairer &
//! Wanner's `facmax = 1` after a rejection), so a step that just failed is not retried at once.

use super::Tolerance;
use crate::state::{BodyKind, Layout};

/// A velocity coordinate whose position error has no position coordinate of its own.
pub const NO_POSITION: usize = usize::MAX;

/// For each velocity coordinate of `layout`, the position coordinate it moves: a particle's `k`-th
/// velocity moves its `k`-th position, a rigid body's centre velocity its centre; a rigid body's
/// angular velocity turns its quaternion ([`NO_POSITION`]).
pub fn position_of(layout: &Layout) -> Vec<usize> {
    let mut out = vec![NO_POSITION; layout.nv()];
    for b in 0..layout.n_bodies() {
        let paired = match layout.kind(b) {
            BodyKind::Particle => layout.dim,
            BodyKind::Rigid => 3,
            // the angle moves like a coordinate, but has no length scale: as the quaternion's
            BodyKind::Rigid2 => 2,
        };
        for (dv, dx) in layout.dofs(b).zip(layout.positions(b)).take(paired) {
            out[dv] = dx;
        }
    }
    out
}

/// The weights of the error norm for one layout.
#[derive(Clone, Debug)]
pub struct ErrorWeights {
    position_of: Vec<usize>,
}

impl ErrorWeights {
    /// The weights for `layout`.
    pub fn new(layout: &Layout) -> Self {
        ErrorWeights {
            position_of: position_of(layout),
        }
    }

    /// The weighted RMS norm of the local error: `ex` (tangent-space position error, one per
    /// velocity coordinate) and `ev` (velocity error), between the states `(x0, v0)` and
    /// `(x1, v1)` whose sizes scale the relative tolerance. Fixed coordinates count as zero.
    #[allow(clippy::too_many_arguments)]
    pub fn norm(
        &self,
        tol: &Tolerance,
        ex: &[f64],
        ev: &[f64],
        x0: &[f64],
        x1: &[f64],
        v0: &[f64],
        v1: &[f64],
    ) -> f64 {
        let nv = ev.len();
        if nv == 0 {
            return 0.0;
        }
        let mut sum = 0.0;
        for k in 0..nv {
            let sv = tol.atol + tol.rtol * v0[k].abs().max(v1[k].abs());
            sum += (ev[k] / sv).powi(2);
            let j = self.position_of[k];
            let size = if j == NO_POSITION {
                1.0
            } else {
                x0[j].abs().max(x1[j].abs())
            };
            let sx = tol.atol + tol.rtol * size;
            sum += (ex[k] / sx).powi(2);
        }
        (sum / (2 * nv) as f64).sqrt()
    }
}

/// Gustafsson's PI step-size controller.
#[derive(Clone, Copy, Debug)]
pub struct PiController {
    /// the error of the last accepted step (1 before the first)
    err_prev: f64,
    /// safety factor
    pub safety: f64,
    /// the largest growth of one step
    pub max_growth: f64,
    /// the largest shrink of one step
    pub min_shrink: f64,
    /// whether the last attempt was rejected
    rejected: bool,
}

impl Default for PiController {
    fn default() -> Self {
        PiController {
            err_prev: 1.0,
            safety: 0.9,
            max_growth: 5.0,
            min_shrink: 0.2,
            rejected: false,
        }
    }
}

impl PiController {
    /// The next step after a step of `h` with error `err` from a method whose error estimate is of
    /// order `q`; `accepted` says whether the step was taken.
    pub fn propose(&mut self, h: f64, err: f64, q: u32, accepted: bool) -> f64 {
        let k = f64::from(q + 1);
        let after_rejection = std::mem::replace(&mut self.rejected, !accepted);
        if !err.is_finite() {
            return h * self.min_shrink;
        }
        let err = err.max(1e-10);
        if accepted {
            let fac = self.safety * err.powf(-0.7 / k) * self.err_prev.powf(0.4 / k);
            self.err_prev = err;
            let max = if after_rejection { 1.0 } else { self.max_growth };
            h * fac.clamp(self.min_shrink.min(max), max)
        } else {
            let fac = self.safety * err.powf(-1.0 / k);
            h * fac.clamp(self.min_shrink, 1.0)
        }
    }

    /// Forgets the error memory (after a restart).
    pub fn reset(&mut self) {
        self.err_prev = 1.0;
        self.rejected = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pi_grows_on_small_error_and_shrinks_on_large() {
        let mut c = PiController::default();
        let up = c.propose(1.0, 1e-3, 3, true);
        assert!(up > 1.0 && up <= 5.0, "{up}");
        let down = c.propose(1.0, 10.0, 3, false);
        // 0.9 * 10^(-1/4) = 0.506
        assert!((down - 0.9 * 10f64.powf(-0.25)).abs() < 1e-12, "{down}");
        assert_eq!(c.propose(1.0, f64::NAN, 3, false), 0.2);
    }

    #[test]
    fn no_growth_right_after_a_rejection() {
        let mut c = PiController::default();
        c.propose(1.0, 3.0, 2, false);
        assert_eq!(c.propose(0.5, 0.5, 2, true), 0.5);
        // the next accepted step grows again: 0.9 (1e-3)^(-0.7/3) 0.5^(0.4/3) = 4.1
        let up = c.propose(0.5, 1e-3, 2, true);
        assert!((up / 0.5 - 0.9 * 1e-3f64.powf(-0.7 / 3.0) * 0.5f64.powf(0.4 / 3.0)).abs() < 1e-12);
    }

    #[test]
    fn pi_memory_damps_growth_after_a_small_error() {
        let (mut a, mut b) = (PiController::default(), PiController::default());
        a.propose(1.0, 0.9, 2, true);
        b.propose(1.0, 0.01, 2, true);
        // the same error now: the controller whose last error was small grows less (the
        // integral term damps the oscillation of the step size), by (0.9/0.01)^(0.4/3)
        let (fa, fb) = (a.propose(1.0, 0.1, 2, true), b.propose(1.0, 0.1, 2, true));
        assert!((fa / fb - 90f64.powf(0.4 / 3.0)).abs() < 1e-12, "{fa} {fb}");
    }
}
