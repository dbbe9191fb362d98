//! The stage solver: every singly implicit stage equation of the adaptive methods,
//!
//! ```text
//! v = vb + g M^-1 f(t1, xb (+) g v, v),   x = xb (+) g v,
//! ```
//! goes through [`StageSolver::solve`] (BDF's corrector, each implicit ESDIRK stage).
//!
//! PLACEHOLDER (to be replaced by the simplified Newton with Jacobian and factorization reuse):
//! today it calls the full Newton of [`crate::integrate::newton`].

use super::Tolerance;
use crate::integrate::newton::Newton;
use crate::integrate::{IntegratorStats, Options, StepError};
use crate::system::System;

/// Solves the stage equations of one system.
pub struct StageSolver {
    newton: Newton,
}

impl StageSolver {
    /// Builds the matrix pattern and the solver for `sys` (with the hard constraints in the KKT
    /// system when `kkt`).
    pub fn new(sys: &System, opts: &Options, kkt: bool) -> Result<Self, StepError> {
        Ok(StageSolver {
            newton: Newton::new(sys, opts, kkt, true)?,
        })
    }

    /// Solves `v = vb + g M^-1 f(t1, xb (+) g v, v)` from the guess in `v`; leaves the solution
    /// in `v` and `xb (+) g v` in `x_out`. `tol` is the integrator's: the solve stops well inside
    /// it. An error means the stage did not converge: the caller shrinks its step.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        v: &mut [f64],
        x_out: &mut [f64],
        _tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        self.newton.solve(sys, t1, xb, vb, g, g, v, x_out, stats)
    }

    /// Forgets the Jacobian and factorization: the next solve assembles and factorizes afresh.
    pub fn invalidate(&mut self) {}
}
