//! Work after an integrator's step: the projection of hard constraints for integrators that do
//! not keep them inside (SHAKE along `W J(x0)^T`, then `J(x1) v = 0`), and the resolution of
//! contacts (the QP of [`crate::contact::qp`] or the simple response of [`crate::contact::simple`]).
//!
//! ```text
//! (x0, v0) --inner step--> (x1, v1) --SHAKE, v += dx/h--> --J v = 0--> --contacts--> (x1', v1')
//! ```
//! With RK methods the projection after the step keeps the constraints to the tolerance but costs
//! the method its order beyond two in the constrained directions; with implicit methods it serves
//! `projection` (`kkt`, the default there, solves the constraints inside Newton instead; see
//! docs/constraints.md).

use super::{Integrator, IntegratorInfo, StepError, StepStats};
use crate::constraint::projection::Projector;
use crate::contact::qp::ContactQp;
use crate::contact::simple::SimpleResponse;
use crate::contact::ContactMethod;
use crate::state::State;
use crate::system::System;

/// An integrator followed by a projection and contact resolution.
pub struct Constrained {
    inner: Box<dyn Integrator>,
    projector: Option<Projector>,
    qp: ContactQp,
    simple: SimpleResponse,
    x0: Vec<f64>,
    v0: Vec<f64>,
}

impl Constrained {
    /// Wraps `inner`; `project` adds the projection of the hard constraints after each step.
    pub fn new(sys: &System, inner: Box<dyn Integrator>, project: bool) -> Result<Self, StepError> {
        let projector = if project {
            Some(
                Projector::new(&sys.constraints, &sys.mass.inv_m)
                    .map_err(|e| StepError::Constraint(e.to_string()))?,
            )
        } else {
            None
        };
        Ok(Constrained {
            inner,
            projector,
            qp: ContactQp::default(),
            simple: SimpleResponse::default(),
            x0: vec![0.0; sys.layout.nx()],
            v0: vec![0.0; sys.nv()],
        })
    }
}

impl Integrator for Constrained {
    fn info(&self) -> IntegratorInfo {
        self.inner.info()
    }

    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<StepStats, StepError> {
        self.x0.copy_from_slice(&s.x);
        self.v0.copy_from_slice(&s.v);
        if let Some(p) = &mut self.projector {
            p.begin(&sys.constraints, &s.x);
        }
        let mut stats = self.inner.step(sys, s, h)?;
        let inv_m = &sys.mass.inv_m;
        if let Some(p) = &mut self.projector {
            let sweeps = p
                .positions(&sys.constraints, inv_m, &mut s.x, Some((&mut s.v, h)))
                .map_err(|e| StepError::Constraint(e.to_string()))?;
            p.velocities(&sys.constraints, inv_m, &s.x, &mut s.v)
                .map_err(|e| StepError::Constraint(e.to_string()))?;
            stats.projection_sweeps += sweeps;
        }
        if !sys.contacts.is_empty() {
            match sys.contacts.settings.method {
                ContactMethod::Qp => {
                    let q = self
                        .qp
                        .resolve(sys, &self.v0, &mut s.x, &mut s.v, h)
                        .map_err(|e| StepError::Contact(e.to_string()))?;
                    stats.contact_solves += q.solves;
                    stats.qp_iterations += q.iterations;
                }
                ContactMethod::Simple => {
                    self.simple
                        .resolve(sys, &self.x0, &self.v0, &mut s.x, &mut s.v, h);
                }
            }
        }
        Ok(stats)
    }
}
