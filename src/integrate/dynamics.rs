//! The acceleration every explicit integrator evaluates: `a = M^-1 f(t, x, v)`, plus, when the
//! system has hard constraints kept by multipliers, the constraint force `J^T lambda` of the
//! acceleration-level equation (Witkin 2001)
//!
//! ```text
//! J W J^T lambda = -Jdot v - J W f - ks C - kd Cdot,     a = W (f + J^T lambda)
//! ```
//! solved with the sparse Cholesky of [`crate::constraint::rows`]. The helper owns its scratch, so
//! the step loop does not allocate.

use super::StepError;
use crate::constraint::rows::Multipliers;
use crate::constraint::ConstraintError;
use crate::system::System;

/// `a = M^-1 (f + f_constraint)` with its scratch.
pub struct Dynamics {
    f: Vec<f64>,
    /// the multiplier solve, when the constraints are kept by multipliers
    pub mult: Option<Multipliers>,
}

impl Dynamics {
    /// For `sys`; with `multipliers` the hard constraints add their force.
    pub fn new(sys: &System, multipliers: bool) -> Result<Self, StepError> {
        let mult = if multipliers && !sys.constraints.is_empty() {
            Some(Multipliers::new(&sys.constraints, &sys.mass.inv_m).map_err(ConstraintError::from)?)
        } else {
            None
        };
        Ok(Dynamics {
            f: vec![0.0; sys.nv()],
            mult,
        })
    }

    /// Whether the acceleration depends on the velocity through the constraints (`Jdot v`, `Cdot`).
    pub fn velocity_dependent(&self) -> bool {
        self.mult.is_some()
    }

    /// `a = M^-1 (f(t, x, v) + J^T lambda)`.
    pub fn acceleration(
        &mut self,
        sys: &System,
        t: f64,
        x: &[f64],
        v: &[f64],
        a: &mut [f64],
    ) -> Result<(), StepError> {
        sys.force(t, x, v, &mut self.f);
        if let Some(m) = &mut self.mult {
            let s = &sys.constraints.settings;
            m.add_force(&sys.constraints, &sys.mass.inv_m, x, v, &mut self.f, s.ks, s.kd)
                .map_err(ConstraintError::from)?;
        }
        sys.mass.solve(&self.f, a);
        Ok(())
    }
}
