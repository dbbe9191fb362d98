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
//!
//! The contact impulse `M dv` acts during the step, as a constant force `M dv / h` would: each
//! integrator then moves the end position by `w h dv`, with its position weight `w`
//! ([`position_weight`]), and the contact stage moves the positions by as much (docs/constraints.md):
//!
//! ```text
//! a constant extra acceleration a over the step:   dv1 = c h a,   dx1 = w h dv1
//! explicit-euler        x1 = x0 + h v0                         w = 0
//! symplectic-euler, implicit-euler(-linearized)  x1 = x0 + h v1  w = 1
//! velocity-verlet, rk4, rk45, implicit-midpoint  dx1 = h^2/2 a   w = 1/2  (sum b_i c_i = 1/2)
//! bdf2                  x1 = 4/3 x0 - 1/3 x_-1 + 2h/3 v1      w = 2/3  (1/2 in its midpoint start)
//! ```
//! An impact (a velocity jump that the step's forces do not explain) is no force: a multistep
//! method (BDF2) would read it from its history as one and keep accelerating (a ball dropped from
//! 1 m with `e = 0.5` rose to 1.56 m), so it restarts ([`Integrator::restart`]).
//!
//! A step whose projection or contact resolution fails leaves the state as it was at the step's
//! start, so that a run's recorded end (`steps`, `t_reached`) is the last completed step.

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
            qp: ContactQp::new(&sys.constraints),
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

    fn position_weight(&self) -> f64 {
        self.inner.position_weight()
    }

    fn restart(&mut self) {
        self.inner.restart();
    }

    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<StepStats, StepError> {
        self.x0.copy_from_slice(&s.x);
        self.v0.copy_from_slice(&s.v);
        let t0 = s.t;
        if let Some(p) = &mut self.projector {
            p.begin(&sys.constraints, &s.x);
        }
        let stats = self.inner.step(sys, s, h)?;
        let r = self.after(sys, s, h, stats);
        if r.is_err() {
            // the step did not complete: back to where it started
            s.x.copy_from_slice(&self.x0);
            s.v.copy_from_slice(&self.v0);
            s.t = t0;
        }
        r
    }
}

impl Constrained {
    /// The projection and the contacts after the inner step; a failure carries the step's work.
    fn after(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        mut stats: StepStats,
    ) -> Result<StepStats, StepError> {
        let inv_m = &sys.mass.inv_m;
        if let Some(p) = &mut self.projector {
            let sweeps = p
                .positions(&sys.constraints, inv_m, &mut s.x, Some((&mut s.v, h)))
                .map_err(|e| StepError::Constraint(e.to_string()).with_work(stats))?;
            p.velocities(&sys.constraints, inv_m, &s.x, &mut s.v)
                .map_err(|e| StepError::Constraint(e.to_string()).with_work(stats))?;
            stats.projection_sweeps += sweeps;
        }
        if !sys.contacts.is_empty() {
            match sys.contacts.settings.method {
                ContactMethod::Qp => {
                    let q = self
                        .qp
                        .resolve(
                            &sys.contacts,
                            &sys.layout,
                            &sys.mass,
                            &self.v0,
                            &mut s.x,
                            &mut s.v,
                            h,
                            self.inner.position_weight(),
                        )
                        .map_err(|e| StepError::Contact(e.to_string()).with_work(stats))?;
                    stats.contact_solves += q.solves;
                    stats.qp_iterations += q.iterations;
                    if q.impacts > 0 {
                        self.inner.restart();
                    }
                }
                ContactMethod::Simple => {
                    let rows = self.simple.resolve(
                        &sys.contacts,
                        &sys.layout,
                        &sys.mass,
                        &self.x0,
                        &self.v0,
                        &mut s.x,
                        &mut s.v,
                        h,
                    );
                    if rows > 0 {
                        // it reflects velocities and moves positions without a force model
                        self.inner.restart();
                    }
                }
            }
        }
        Ok(stats)
    }
}

/// The position weight `w` of integrator `name` (see the module's doc): the end position's change
/// `dx1 = w h dv1` under a constant extra acceleration that changes the end velocity by `dv1`.
/// 1 (`x1 = x0 + h v1`) for a name it does not know. BDF2's own weight depends on whether its
/// step used its history ([`Integrator::position_weight`]); this gives its multistep value.
pub fn position_weight(name: &str) -> f64 {
    match name {
        "explicit-euler" => 0.0,
        "velocity-verlet" | "rk4" | "rk45" | "implicit-midpoint" => 0.5,
        "bdf2" => 2.0 / 3.0,
        _ => 1.0,
    }
}
