//! The step pipeline: one [`Stepper`] runs the stages of a step in order, as MuJoCo's `mj_step`
//! and Box2D's solver stages do.
//!
//! ```text
//!            +------------------+     +--------------------+     +---------------------+
//! (x0, v0) ->|    integrator    |---->|     projection     |---->|       contact       |-> (x1, v1)
//!            | (keeps inside:   |     | SHAKE along        |     | QP over velocities  |
//!            |  multipliers,    |     | W J(x0)^T, then    |     | (or the simple      |
//!            |  SHAKE/RATTLE,   |     | J(x1) v = 0        |     | response); restarts |
//!            |  KKT)            |     | (RK, implicit)     |     | multistep methods   |
//!            +------------------+     +--------------------+     +---------------------+
//!             IntegratorStats          projection_sweeps          contact_solves, qp_iterations
//!                       \___________________ summed into StepStats ___________________/
//! ```
//! [`Stepper::new`] resolves the constraint method from the scene's setting and the integrator's
//! declared [`ConstraintSupport`] ([`Method::resolve`]): the integrator keeps what it can inside
//! its own step ([`IntegratorKind::make`]); projection after the step is a stage for the
//! integrators that do not project inside (RK, implicit ones asked for `projection`); contacts are
//! a stage for every integrator when the system has obstacles or limits. Without stages a step
//! is the integrator's step alone: no copies of the state.
//!
//! With RK methods the projection after the step keeps the constraints to the tolerance but costs
//! the method its order beyond two in the constrained directions; with implicit methods it serves
//! `projection` (`kkt`, the default there, solves the constraints inside Newton instead; see
//! docs/constraints.md).
//!
//! The contact impulse `M dv` acts during the step, as a constant force `M dv / h` would: each
//! integrator then moves the end position by `w h dv`, with its position weight `w`
//! ([`crate::integrate::Integrator::position_weight`]), and the contact stage moves the positions
//! by as much (docs/constraints.md):
//!
//! ```text
//! a constant extra acceleration a over the step:   dv1 = c h a,   dx1 = w h dv1
//! explicit-euler        x1 = x0 + h v0                         w = 0
//! symplectic-euler, implicit-euler(-linearized)  x1 = x0 + h v1  w = 1
//! velocity-verlet, rk4, rk45, implicit-midpoint  dx1 = h^2/2 a   w = 1/2  (sum b_i c_i = 1/2)
//! bdf2                  x1 = 4/3 x0 - 1/3 x_-1 + 2h/3 v1      w = 2/3  (1 in its backward Euler start)
//! ```
//! An impact (a velocity jump that the step's forces do not explain) is no force: a multistep
//! method (BDF2) would read it from its history as one and keep accelerating (a ball dropped from
//! 1 m with `e = 0.5` rose to 1.56 m), so it restarts ([`crate::integrate::Integrator::restart`]).
//!
//! A step whose projection or contact stage fails leaves the state as it was at the step's start,
//! so that a run's recorded end (`steps`, `t_reached`) is the last completed step.

use crate::constraint::projection::Projector;
use crate::constraint::{ConstraintError, ConstraintSupport, Method};
use crate::contact::qp::ContactQp;
use crate::contact::simple::SimpleResponse;
use crate::contact::{ContactError, ContactMethod};
use crate::integrate::{Integrator, IntegratorKind, IntegratorStats, Options, StepError};
use crate::state::State;
use crate::system::System;
use serde::Serialize;
use std::ops::AddAssign;

/// What a step of the whole pipeline cost: the run's record (results.csv and summary.json
/// serialize it, in this field order), summed from the stages' reports.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct StepStats {
    /// evaluations of the full force `f(t, x, v)`
    pub force_evals: usize,
    /// assemblies of the force Jacobians
    pub jacobian_evals: usize,
    /// Newton iterations
    pub newton_iterations: usize,
    /// linear solves
    pub linear_solves: usize,
    /// numeric factorizations
    pub factorizations: usize,
    /// conjugate gradient iterations
    pub cg_iterations: usize,
    /// accepted internal steps (rk45; one per step for the others)
    pub accepted_steps: usize,
    /// rejected internal steps (rk45 and the adaptive stiff methods)
    pub rejected_steps: usize,
    /// internal steps rejected by the error test (CVODE's `netf`)
    pub error_test_failures: usize,
    /// SHAKE sweeps of the position projection (inside the integrator or its stage)
    pub projection_sweeps: usize,
    /// contact QP solves
    pub contact_solves: usize,
    /// interior-point iterations of the contact QPs
    pub qp_iterations: usize,
    /// Newton solves that ended without a solution (not converged in the iteration limit, no
    /// descent, a failed factorization or solve, a non-finite iterate); CVODE's `ncfn`. A
    /// fixed-step run stops at its first failed solve, so it reports 0 or 1; an adaptive method
    /// retries the step with a smaller one and counts every failure it recovered from
    pub newton_failures: usize,
    /// the largest condition estimate of the Newton matrices the run factorized: the ratio of the
    /// largest to the smallest pivot of their `L L^T` / `L D L^T` factors, a lower bound on the
    /// 2-norm condition number of a positive definite matrix (`crate::linalg::direct::pivot_ratio`);
    /// null when nothing was factorized (explicit integrators, CG, the LU fallback, the two-domain
    /// split). A maximum, not a sum, over the steps
    pub condition_estimate: Option<f64>,
    /// rebuilds of the implicit integrators' matrix pattern and symbolic factorization because
    /// the coupled set changed (`crate::system::System::pattern_epoch`; 0 for a fixed pattern,
    /// births and deaths included). In summary.json, not (yet) in results.csv
    pub pattern_rebuilds: usize,
}

impl AddAssign for StepStats {
    fn add_assign(&mut self, o: Self) {
        self.force_evals += o.force_evals;
        self.jacobian_evals += o.jacobian_evals;
        self.newton_iterations += o.newton_iterations;
        self.linear_solves += o.linear_solves;
        self.factorizations += o.factorizations;
        self.cg_iterations += o.cg_iterations;
        self.accepted_steps += o.accepted_steps;
        self.rejected_steps += o.rejected_steps;
        self.error_test_failures += o.error_test_failures;
        self.projection_sweeps += o.projection_sweeps;
        self.contact_solves += o.contact_solves;
        self.qp_iterations += o.qp_iterations;
        self.newton_failures += o.newton_failures;
        self.condition_estimate = match (self.condition_estimate, o.condition_estimate) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        self.pattern_rebuilds += o.pattern_rebuilds;
    }
}

impl From<IntegratorStats> for StepStats {
    #[inline]
    fn from(s: IntegratorStats) -> Self {
        StepStats {
            force_evals: s.force_evals,
            jacobian_evals: s.jacobian_evals,
            newton_iterations: s.newton_iterations,
            linear_solves: s.linear_solves,
            factorizations: s.factorizations,
            cg_iterations: s.cg_iterations,
            accepted_steps: s.accepted_steps,
            rejected_steps: s.rejected_steps,
            error_test_failures: s.error_test_failures,
            projection_sweeps: s.projection_sweeps,
            contact_solves: 0,
            qp_iterations: 0,
            newton_failures: s.newton_failures,
            condition_estimate: (s.condition_estimate > 0.0).then_some(s.condition_estimate),
            pattern_rebuilds: s.pattern_rebuilds,
        }
    }
}

/// What the contact stage of one step did: the QP's [`crate::contact::ContactStats`], or the rows
/// the simple response acted on (as a restart).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct ContactReport {
    solves: usize,
    iterations: usize,
    /// the stage changed the velocities discontinuously (impacts, reflections): restart
    restart: bool,
}

/// Why a step of the pipeline failed, by stage; its Display is the run's divergence reason.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum StepFailure {
    /// the integrator's step (or set-up) failed; the work it did is in the error
    /// ([`StepError::work`])
    #[error("{0}")]
    Integrator(#[from] StepError),
    /// the projection stage (SHAKE/RATTLE after the step) failed, or its set-up
    #[error("{cause}")]
    Projection {
        /// why
        cause: ConstraintError,
        /// the step's work before it failed (boxed: a failure is rare, a result is passed every step)
        work: Box<StepStats>,
    },
    /// the contact stage failed (an infeasible or failed QP)
    #[error("{cause}")]
    Contact {
        /// why
        cause: ContactError,
        /// the step's work before it failed (boxed: a failure is rare, a result is passed every step)
        work: Box<StepStats>,
    },
}

impl StepFailure {
    /// The work the failed step did before it failed.
    pub fn work(&self) -> StepStats {
        match self {
            StepFailure::Integrator(e) => e.work().into(),
            StepFailure::Projection { work, .. } | StepFailure::Contact { work, .. } => **work,
        }
    }
}

/// The constraint method an integrator named `integrator` uses under the setting `setting`
/// ([`Method::resolve`] with its declared support); an unknown name keeps the setting (`auto`
/// reads as multipliers).
pub fn resolve_method(setting: Method, integrator: &str) -> Method {
    match IntegratorKind::from_name(integrator) {
        Some(k) => setting.resolve(k.constraint_support()),
        None if setting == Method::Auto => Method::Multipliers,
        None => setting,
    }
}

/// The contact stage's solver.
enum ContactStage {
    Qp(Box<ContactQp>),
    Simple(SimpleResponse),
}

/// The stages after the integrator, with the step's start state (to restore on failure and for
/// the contact response).
struct Stages {
    projector: Option<Projector>,
    contact: Option<ContactStage>,
    x0: Vec<f64>,
    v0: Vec<f64>,
}

/// The step pipeline of one run: an integrator, then the projection and contact stages the
/// system and the constraint method need.
pub struct Stepper {
    kind: IntegratorKind,
    method: Method,
    integrator: Box<dyn Integrator>,
    /// `None` when there are no stages: a step is the integrator's step alone
    stages: Option<Box<Stages>>,
}

impl Stepper {
    /// The pipeline of integrator `kind` on `sys`: resolves the constraint method, builds the
    /// integrator (with what it keeps inside) and the stages after it.
    pub fn new(kind: IntegratorKind, sys: &System, opts: &Options) -> Result<Stepper, StepFailure> {
        // refused before the integrator is built (its set-up may be costly)
        if !sys.contacts.is_empty() && !kind.info().steps_contacts() {
            return Err(StepError::ContactsUnsupported {
                integrator: kind.name(),
            }
            .into());
        }
        Self::with_integrator(kind.make(sys, opts)?, sys)
    }

    /// The pipeline of a user's own `integrator` on `sys`: the constraint method and the stages
    /// after it as for a built-in integrator of its [`Integrator::kind`].
    pub fn with_integrator(integrator: Box<dyn Integrator>, sys: &System) -> Result<Stepper, StepFailure> {
        let kind = integrator.kind();
        let support: ConstraintSupport = kind.constraint_support();
        let method = sys.constraints.settings.method.resolve(support);
        if !sys.contacts.is_empty() && !integrator.info().steps_contacts() {
            return Err(StepError::ContactsUnsupported {
                integrator: kind.name(),
            }
            .into());
        }
        let project =
            !sys.constraints.is_empty() && method == Method::Projection && !support.projection_inside;
        let stages = if project || !sys.contacts.is_empty() {
            Some(Box::new(Stages::new(sys, project)?))
        } else {
            None
        };
        Ok(Stepper {
            kind,
            method,
            integrator,
            stages,
        })
    }

    /// The integrator.
    pub fn kind(&self) -> IntegratorKind {
        self.kind
    }

    /// The constraint method in use (what a run reports as `constraint_method`).
    pub fn method(&self) -> Method {
        self.method
    }

    /// Whether a projection stage runs after the integrator.
    pub fn projects(&self) -> bool {
        self.stages.as_ref().is_some_and(|s| s.projector.is_some())
    }

    /// The integrator stage.
    pub fn integrator(&mut self) -> &mut dyn Integrator {
        self.integrator.as_mut()
    }

    /// Advances `s` by `h` through every stage. A failed projection or contact stage leaves `s`
    /// at the step's start.
    pub fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<StepStats, StepFailure> {
        // pair lists follow the configuration between steps ([`System::between_steps`])
        sys.between_steps(s.t, &s.x);
        let Some(st) = self.stages.as_deref_mut() else {
            return Ok(self.integrator.step(sys, s, h)?.into());
        };
        st.x0.copy_from_slice(&s.x);
        st.v0.copy_from_slice(&s.v);
        let t0 = s.t;
        if let Some(p) = &mut st.projector {
            p.begin(&sys.constraints, &s.x);
        }
        let stats = StepStats::from(self.integrator.step(sys, s, h)?);
        let r = st.after(sys, s, h, stats, self.integrator.as_mut());
        if r.is_err() {
            // the step did not complete: back to where it started
            s.x.copy_from_slice(&st.x0);
            s.v.copy_from_slice(&st.v0);
            s.t = t0;
        }
        r
    }
}

impl Stages {
    fn new(sys: &System, project: bool) -> Result<Self, StepFailure> {
        let projector = if project {
            let p = Projector::new(&sys.constraints, &sys.layout, &sys.mass.inv_m).map_err(|e| {
                StepFailure::Projection {
                    cause: e.into(),
                    work: Box::default(),
                }
            })?;
            Some(p)
        } else {
            None
        };
        let contact = (!sys.contacts.is_empty()).then(|| match sys.contacts.settings.method {
            ContactMethod::Qp => ContactStage::Qp(Box::new(ContactQp::new(&sys.constraints))),
            ContactMethod::Simple => ContactStage::Simple(SimpleResponse::default()),
        });
        Ok(Stages {
            projector,
            contact,
            x0: vec![0.0; sys.layout.nx()],
            v0: vec![0.0; sys.nv()],
        })
    }

    /// The projection and contact stages after the integrator's step; a failure carries the
    /// step's work.
    fn after(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        mut stats: StepStats,
        integrator: &mut dyn Integrator,
    ) -> Result<StepStats, StepFailure> {
        if let Some(p) = &mut self.projector {
            stats.projection_sweeps += project(p, sys, s, h).map_err(|cause| StepFailure::Projection {
                cause,
                work: Box::new(stats),
            })?;
        }
        if let Some(c) = &mut self.contact {
            let w = integrator.position_weight();
            let report =
                c.resolve(sys, &self.x0, &self.v0, s, h, w)
                    .map_err(|cause| StepFailure::Contact {
                        cause,
                        work: Box::new(stats),
                    })?;
            stats.contact_solves += report.solves;
            stats.qp_iterations += report.iterations;
            if report.restart {
                integrator.restart();
            }
        }
        Ok(stats)
    }
}

/// SHAKE (`v += dx / h`), then RATTLE's `J(x1) v = 0`; returns the sweeps.
fn project(p: &mut Projector, sys: &System, s: &mut State, h: f64) -> Result<usize, ConstraintError> {
    let inv_m = &sys.mass.inv_m;
    let sweeps = p.positions(&sys.constraints, inv_m, &mut s.x, Some((&mut s.v, h)))?;
    p.velocities(&sys.constraints, inv_m, &s.x, &mut s.v)?;
    Ok(sweeps)
}

impl ContactStage {
    /// Resolves the contacts of the step from `(x0, v0)` that produced `s`; `w` is the
    /// integrator's position weight.
    fn resolve(
        &mut self,
        sys: &System,
        x0: &[f64],
        v0: &[f64],
        s: &mut State,
        h: f64,
        w: f64,
    ) -> Result<ContactReport, ContactError> {
        match self {
            ContactStage::Qp(qp) => {
                let q = qp.resolve(
                    &sys.contacts,
                    &sys.layout,
                    &sys.mass,
                    v0,
                    &mut s.x,
                    &mut s.v,
                    h,
                    w,
                )?;
                Ok(ContactReport {
                    solves: q.solves,
                    iterations: q.iterations,
                    restart: q.impacts > 0,
                })
            }
            ContactStage::Simple(simple) => {
                let rows = simple.resolve(
                    &sys.contacts,
                    &sys.layout,
                    &sys.mass,
                    x0,
                    v0,
                    &mut s.x,
                    &mut s.v,
                    h,
                );
                // it reflects velocities and moves positions without a force model
                Ok(ContactReport {
                    restart: rows > 0,
                    ..ContactReport::default()
                })
            }
        }
    }
}
