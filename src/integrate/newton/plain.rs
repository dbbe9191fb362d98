//! The unconstrained Newton solve ([`Plain`]): the implicit matrix and its linear solver, the
//! line search on the incremental potential or the residual merit (see the parent module).

use super::{roundoff_floor, ExactSwitch, Problem, Strategy, Work};
use crate::integrate::{Options, StepError};
use crate::linalg::{ImplicitMatrix, LinalgError, LinearSolver, SolveCounts};
use crate::model::Stiffness;

/// The unconstrained solve: the implicit matrix and its [`LinearSolver`]; a step is accepted
/// when the incremental potential `Phi` (variational forces) or the residual merit decreases by
/// Armijo; with projected stiffness, slow convergence switches to the exact Jacobian (see the
/// module documentation).
pub(super) struct Plain<'a> {
    solver: &'a mut LinearSolver,
    r_free: &'a mut [f64],
    variational: bool,
    merit: f64,
    scaled: f64,
    phi0: f64,
    slope: f64,
    scaled_before: f64,
    exact: ExactSwitch,
}

impl<'a> Plain<'a> {
    pub(super) fn new(solver: &'a mut LinearSolver, r_free: &'a mut [f64], variational: bool) -> Self {
        Plain {
            solver,
            r_free,
            variational,
            merit: 0.0,
            scaled: 0.0,
            phi0: 0.0,
            slope: 0.0,
            scaled_before: 0.0,
            exact: ExactSwitch::default(),
        }
    }
}

/// Largest `eps_mach kappa` (`kappa` the factor's condition estimate, its pivot ratio, a lower
/// bound on the 2-norm condition number) a Newton direction may have. A backward-stable solve
/// gives a direction with an error of about `eps_mach kappa` relative to it in the directions of
/// `A`'s smallest eigenvalues, the soft ones the motion happens in; Newton with a direction error
/// `d` converges at the linear rate `d` at best, so above 0.1 it gains less than a digit an
/// iteration and its stops (floor, small step) accept directions that are mostly round-off. The
/// chain swung sideways at ks = 1e14, h = 0.1 (primal, `kappa = 2.0e15`, `eps_mach kappa = 0.44`)
/// "completed" under implicit-euler with its energy going from 0 to +0.047 J; the primal chains
/// of the stiffness ladder reach `kappa = 2.2e12` (`eps_mach kappa = 5e-4`).
const MAX_EPS_KAPPA: f64 = 0.1;

/// Fails the solve when the fresh factorization's condition estimate puts the direction beyond
/// double precision ([`MAX_EPS_KAPPA`]).
fn beyond_precision(solver: &LinearSolver) -> Result<(), StepError> {
    let LinearSolver::Direct(d) = solver else {
        return Ok(());
    };
    match d.pivot_ratio() {
        Some(kappa) if f64::EPSILON * kappa > MAX_EPS_KAPPA => Err(LinalgError::Factorization(format!(
            "the Newton matrix is too ill-conditioned for double precision (condition estimate {kappa:.3e}; the compliant formulation keeps it well conditioned)"
        ))
        .into()),
        _ => Ok(()),
    }
}

impl Strategy for Plain<'_> {
    fn mode(&self, opts: &Options) -> Stiffness {
        self.exact.mode(opts)
    }
    fn evaluate(&mut self, p: &Problem, x: &[f64], v: &[f64], _r: &[f64], rm: (f64, f64)) {
        (self.merit, self.scaled) = rm;
        self.phi0 = if self.variational { p.phi(x, v) } else { 0.0 };
    }
    fn merit(&self) -> f64 {
        self.merit
    }
    fn converged(&self, tolv: f64, floor: f64) -> bool {
        self.scaled <= tolv.max(floor)
    }
    fn residual(&self) -> f64 {
        self.scaled
    }
    fn direction(
        &mut self,
        p: &Problem,
        m: &ImplicitMatrix,
        w: &mut Work,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        let floor = roundoff_floor(m, &w.x, p.sys, p.g);
        self.solver.factor(m, counts)?;
        beyond_precision(self.solver)?;
        self.scaled_before = self.scaled;
        for (o, &d) in self.r_free.iter_mut().zip(&m.dof_of) {
            *o = -w.r[d];
        }
        self.solver.solve(m, self.r_free, counts)?;
        m.scatter(self.r_free, &mut w.dv);
        // the line search is on the incremental potential Phi, or on |M^-1/2 R|^2
        self.slope = w.r.iter().zip(&w.dv).map(|(r, d)| r * d).sum();
        Ok(floor)
    }
    fn try_step(&mut self, p: &Problem, w: &Work, alpha: f64, rm: (f64, f64)) -> bool {
        let (m_try, s_try) = rm;
        let phi_try = if self.variational && self.slope < 0.0 {
            p.phi(&w.x_try, &w.v_try)
        } else {
            f64::NAN
        };
        let phi_ok = phi_try.is_finite() && phi_try <= self.phi0 + 1e-4 * alpha * self.slope;
        let res_ok = m_try.is_finite() && m_try <= (1.0 - 1e-4 * alpha) * self.merit;
        if !(phi_ok || res_ok) {
            return false;
        }
        self.phi0 = if !self.variational {
            0.0
        } else if phi_try.is_finite() {
            phi_try
        } else {
            p.phi(&w.x_try, &w.v_try)
        };
        (self.merit, self.scaled) = (m_try, s_try);
        true
    }
    fn watchdog(&self) -> bool {
        true
    }
    fn take(&mut self, p: &Problem, w: &Work, rm: (f64, f64)) {
        (self.merit, self.scaled) = rm;
        self.phi0 = if self.variational {
            p.phi(&w.x_try, &w.v_try)
        } else {
            0.0
        };
        // the exact stiffness at the overshooting point is the wrong model: back to projected
        self.exact.on = false;
    }
    fn floor_update(
        &mut self,
        m: &ImplicitMatrix,
        w: &mut Work,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        for (o, &d) in self.r_free.iter_mut().zip(&m.dof_of) {
            *o = -w.r[d];
        }
        self.solver.solve(m, self.r_free, counts)?;
        Ok(super::vmax(self.r_free))
    }
    fn retry(&mut self) -> bool {
        // the exact (possibly indefinite) Jacobian gave no descent: back to projected
        self.exact.retry()
    }
    fn small_step_converged(&self, _tolv: f64) -> bool {
        true
    }
    fn after_step(&mut self, m: &ImplicitMatrix, opts: &Options) {
        let eligible = opts.stiffness == Stiffness::Projected
            && m.symmetric
            && matches!(self.solver, LinearSolver::Direct(_));
        self.exact.after_step(eligible, self.scaled, self.scaled_before);
    }
}
