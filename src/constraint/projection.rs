//! Projection: SHAKE on positions, then the velocity projection of RATTLE.
//!
//! After an unconstrained position update `x~`, SHAKE (Ryckaert, Ciccotti & Berendsen 1977) finds
//! multipliers `mu` with `C(x~ + W J(x0)^T mu) = 0`, the correction along the constraint normals of
//! the step's start `x0` (which is what makes the constrained Verlet scheme symplectic), by
//! Gauss-Seidel sweeps over the rows, each a scalar Newton step
//!
//! ```text
//! dmu_i = -C_i(x) / (J_i(x) W J_i(x0)^T),     x += W J_i(x0)^T dmu_i
//! ```
//! until `max |C| <= tol` (a recorded failure after `max_iter` sweeps). The velocity takes the same
//! correction divided by the step, `v += dx / h`. RATTLE (Andersen 1983) then projects the
//! velocity onto the tangent space at the new positions, `J(x1) v = 0`, in the mass metric:
//! `v -= W J^T (J W J^T)^-1 J v` (a sparse solve with [`super::rows::RowSolver`]).

use super::rows::{Multipliers, RowError};
use super::{ConstraintSet, RowValues, JAC_STRIDE};
use crate::model::soft::Condition;
use crate::model::MAX_K;

/// Failures of the projection.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum ProjectionError {
    /// SHAKE did not reach its tolerance
    #[error("SHAKE did not converge in {iterations} sweeps (max |C| = {violation:.3e})")]
    NotConverged {
        /// sweeps made
        iterations: usize,
        /// the remaining violation
        violation: f64,
    },
    /// a row's normal is orthogonal to its correction direction
    #[error("SHAKE: degenerate constraint {0} (its normal is orthogonal to the correction)")]
    Degenerate(usize),
    /// the velocity projection failed
    #[error("{0}")]
    Rows(#[from] RowError),
}

/// SHAKE/RATTLE with its scratch.
pub struct Projector {
    /// velocity projection (shares the sparse `J W J^T` solve)
    pub mult: Multipliers,
    start: RowValues,
    /// sweeps of the last position projection
    pub last_sweeps: usize,
}

impl Projector {
    /// For `set` with inverse masses `inv_m`.
    pub fn new(set: &ConstraintSet, inv_m: &[f64]) -> Result<Self, RowError> {
        Ok(Projector {
            mult: Multipliers::new(set, inv_m)?,
            start: set.values(),
            last_sweeps: 0,
        })
    }

    /// Remembers the constraint normals at the step's start `x0`.
    pub fn begin(&mut self, set: &ConstraintSet, x0: &[f64]) {
        set.eval(x0, None, &mut self.start);
    }

    /// SHAKE: projects `x` onto `C = 0` along `W J(x0)^T` (from [`Projector::begin`]); when `v` is
    /// given as `(v, h)`, adds the correction over `h` to it.
    pub fn positions(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &mut [f64],
        mut v: Option<(&mut [f64], f64)>,
    ) -> Result<usize, ProjectionError> {
        let d = set.dim;
        let tol = set.settings.tol;
        let mut xl = [0.0; MAX_K];
        let mut c = [0.0; 4];
        let mut jac = [0.0; 4 * MAX_K];
        for sweep in 0..=set.settings.max_iter {
            let mut worst = 0.0f64;
            for (e, it) in set.items.iter().enumerate() {
                let rows = it.rows();
                let k = set.gather(it, x, &mut xl);
                it.eval(&xl[..k], &mut c[..rows], &mut jac[..rows * k]);
                worst = worst.max(c[..rows].iter().fold(0.0f64, |m, a| m.max(a.abs())));
                if sweep == set.settings.max_iter {
                    continue;
                }
                let j0 = &self.start.jac[e * JAC_STRIDE..e * JAC_STRIDE + rows * k];
                for r in 0..rows {
                    if r > 0 {
                        // re-evaluate after the previous row's correction
                        let k2 = set.gather(it, x, &mut xl);
                        it.eval(&xl[..k2], &mut c[..rows], &mut jac[..rows * k]);
                    }
                    if c[r] == 0.0 {
                        continue;
                    }
                    let mut denom = 0.0;
                    for (lp, &p) in it.particles().iter().enumerate() {
                        for a in 0..d {
                            let i = lp * d + a;
                            denom += jac[r * k + i] * inv_m[p * d + a] * j0[r * k + i];
                        }
                    }
                    if denom.abs() <= 1e-300 {
                        if inv_m_zero(it.particles(), inv_m, d) {
                            continue;
                        }
                        return Err(ProjectionError::Degenerate(e));
                    }
                    let dmu = -c[r] / denom;
                    for (lp, &p) in it.particles().iter().enumerate() {
                        for a in 0..d {
                            let g = p * d + a;
                            let dx = inv_m[g] * j0[r * k + lp * d + a] * dmu;
                            x[g] += dx;
                            if let Some((v, h)) = v.as_mut() {
                                v[g] += dx / *h;
                            }
                        }
                    }
                }
            }
            if !worst.is_finite() {
                return Err(ProjectionError::NotConverged {
                    iterations: sweep,
                    violation: worst,
                });
            }
            if worst <= tol {
                self.last_sweeps = sweep;
                return Ok(sweep);
            }
            if sweep == set.settings.max_iter {
                return Err(ProjectionError::NotConverged {
                    iterations: sweep,
                    violation: worst,
                });
            }
        }
        unreachable!("the loop returns")
    }

    /// RATTLE's velocity step: `J(x) v = 0` in the mass metric.
    pub fn velocities(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &[f64],
        v: &mut [f64],
    ) -> Result<(), ProjectionError> {
        self.mult.project_velocity(set, inv_m, x, v)?;
        Ok(())
    }
}

fn inv_m_zero(parts: &[usize], inv_m: &[f64], d: usize) -> bool {
    parts.iter().all(|&p| inv_m[p * d] == 0.0)
}
