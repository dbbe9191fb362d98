//! Time integrators: one family a file, all behind the small [`Integrator`] trait.
//!
//! Every integrator moves positions through [`crate::state::Layout::advance`], never by writing
//! `x += h v` itself, so bodies whose positions are not plain vectors fit later. Each owns its
//! scratch vectors (and, for the implicit ones, the sparse matrix and the factorization), allocated
//! once in its constructor: the step loop does not allocate.

pub mod constrained;
pub mod dynamics;
pub mod explicit;
pub mod implicit;
pub mod newton;
pub mod rk;

use crate::linalg::{LinalgError, SolveCounts, SolverSettings};
use crate::model::Stiffness;
use crate::state::State;
use crate::system::System;
use serde::Serialize;
use std::ops::AddAssign;

/// Static properties of an integrator, for `stiffbench list`, reports and tests.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct IntegratorInfo {
    /// command-line name
    pub name: &'static str,
    /// nominal order of global accuracy
    pub order: u32,
    /// solves a (non)linear system each step
    pub implicit: bool,
    /// symplectic for separable Hamiltonian systems
    pub symplectic: bool,
    /// linear stability: "conditional", "A-stable" or "L-stable"
    pub stability: &'static str,
    /// adapts its internal step to a tolerance
    pub adaptive: bool,
    /// one line of description
    pub summary: &'static str,
}

/// The integrators of the contract, in the order `stiffbench list` prints them.
pub const INTEGRATORS: [IntegratorInfo; 9] = [
    explicit::EXPLICIT_EULER,
    explicit::SYMPLECTIC_EULER,
    explicit::VELOCITY_VERLET,
    rk::RK4,
    rk::RK45,
    implicit::IMPLICIT_EULER,
    implicit::IMPLICIT_EULER_LINEARIZED,
    implicit::IMPLICIT_MIDPOINT,
    implicit::BDF2,
];

/// Looks up an integrator by name.
pub fn info(name: &str) -> Option<IntegratorInfo> {
    INTEGRATORS.iter().copied().find(|i| i.name == name)
}

/// What a step cost (names after CVODE's statistics where they exist).
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq, Eq)]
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
    /// rejected internal steps (rk45)
    pub rejected_steps: usize,
    /// SHAKE sweeps of the position projection
    pub projection_sweeps: usize,
    /// contact QP solves
    pub contact_solves: usize,
    /// interior-point iterations of the contact QPs
    pub qp_iterations: usize,
    /// Newton solves that ended without a solution (not converged in the iteration limit, no
    /// descent, a failed factorization or solve, a non-finite iterate); CVODE's `ncfn`. A run
    /// stops at its first failed step, so a run reports 0 or 1
    pub newton_failures: usize,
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
        self.projection_sweeps += o.projection_sweeps;
        self.contact_solves += o.contact_solves;
        self.qp_iterations += o.qp_iterations;
        self.newton_failures += o.newton_failures;
    }
}

impl StepStats {
    /// Adds the linear solver's counts.
    pub fn add_solves(&mut self, c: &SolveCounts) {
        self.factorizations += c.factorizations;
        self.linear_solves += c.solves;
        self.cg_iterations += c.cg_iterations;
    }
}

/// Why a step failed. A run records it as its divergence reason.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum StepError {
    /// the linear algebra failed (factorization, inaccurate solve, CG)
    #[error("{0}")]
    Linalg(#[from] LinalgError),
    /// Newton's method did not reach its tolerance
    #[error("Newton did not converge in {iterations} iterations (scaled residual {residual:.3e})")]
    NewtonNotConverged {
        /// iterations made
        iterations: usize,
        /// the last scaled residual (m/s)
        residual: f64,
    },
    /// the state became non-finite inside the step
    #[error("non-finite state inside the step")]
    NonFinite,
    /// the adaptive step size fell below what the arithmetic can resolve
    #[error("step size underflow (h = {0:.3e} s)")]
    StepSizeTooSmall(f64),
    /// a hard constraint solve (multipliers, projection) failed
    #[error("{0}")]
    Constraint(String),
    /// the contact resolution failed (an infeasible or failed QP)
    #[error("{0}")]
    Contact(String),
    /// a step that failed after doing work: the cause, and the work done before it failed (so a
    /// failed run still reports what it cost; see [`StepError::work`])
    #[error("{cause}")]
    AfterWork {
        /// why the step failed
        cause: Box<StepError>,
        /// the work the failed step did
        work: StepStats,
    },
}

impl StepError {
    /// Attaches the work a failed step did (added to work attached before).
    pub fn with_work(self, work: StepStats) -> Self {
        match self {
            StepError::AfterWork { cause, work: mut w } => {
                w += work;
                StepError::AfterWork { cause, work: w }
            }
            e if work == StepStats::default() => e,
            e => StepError::AfterWork {
                cause: Box::new(e),
                work,
            },
        }
    }

    /// The work the failed step did before it failed (zero when none was attached).
    pub fn work(&self) -> StepStats {
        match self {
            StepError::AfterWork { work, .. } => *work,
            _ => StepStats::default(),
        }
    }

    /// Why the step failed, without the attached work.
    pub fn cause(&self) -> &StepError {
        match self {
            StepError::AfterWork { cause, .. } => cause.cause(),
            e => e,
        }
    }
}

/// Settings shared by the integrators.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// force Jacobian used by implicit integrators
    pub stiffness: Stiffness,
    /// linear solver
    pub solver: SolverSettings,
    /// relative tolerance (rk45)
    pub rtol: f64,
    /// absolute tolerance (rk45)
    pub atol: f64,
    /// rk45 adapts its step (true) or takes one Dormand-Prince step of `h` (false)
    pub adaptive: bool,
    /// Newton's absolute tolerance `atol` (m/s): Newton stops when the scaled residual
    /// `max_i |R_i / m_i| <= atol + rtol max |v|` (see [`Options::newton_tolerance`])
    pub newton_tol: f64,
    /// Newton's relative tolerance `rtol`; `None` means `rtol = atol`, today's criterion
    /// `newton_tol (1 + max |v|)` (`--newton-tol T` sets both to `T`)
    pub newton_rtol: Option<f64>,
    /// Newton iteration limit
    pub newton_max_iter: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            stiffness: Stiffness::Projected,
            solver: SolverSettings::default(),
            rtol: 1e-6,
            atol: 1e-9,
            adaptive: true,
            newton_tol: 1e-10,
            newton_rtol: None,
            newton_max_iter: 50,
        }
    }
}

impl Options {
    /// Newton's tolerance on the scaled residual `max_i |R_i / m_i|` (m/s) at a velocity whose
    /// largest component is `vmax`: the mixed `atol + rtol vmax`.
    pub fn newton_tolerance(&self, vmax: f64) -> f64 {
        self.newton_tol + self.newton_rtol.unwrap_or(self.newton_tol) * vmax
    }
}

/// A time integrator.
pub trait Integrator: Send {
    /// Its static properties.
    fn info(&self) -> IntegratorInfo;
    /// Advances `state` by `h`.
    fn step(&mut self, sys: &System, state: &mut State, h: f64) -> Result<StepStats, StepError>;
}

/// Builds the integrator `name` for `sys`. Returns `None` for an unknown name, `Some(Err)` when
/// its set-up failed (for example a CG solver on a non-symmetric system).
///
/// Hard constraints are kept by the method of `sys.constraints.settings` (resolved per integrator,
/// [`crate::constraint::Method::resolve`]): multipliers inside the explicit integrators' force
/// evaluations ([`dynamics::Dynamics`]), SHAKE/RATTLE inside symplectic Euler and Verlet, the
/// velocity-level KKT system inside the implicit integrators' Newton iterations (`kkt`,
/// [`newton::KktRows`]), and projection with RK or implicit integrators after the step
/// ([`constrained::Constrained`]), which also resolves contacts.
pub fn make(name: &str, sys: &System, opts: &Options) -> Option<Result<Box<dyn Integrator>, StepError>> {
    use crate::constraint::Method;
    let method = sys.constraints.settings.method.resolve(name);
    let hard = !sys.constraints.is_empty() && method != Method::Penalty;
    let mult = hard && method == Method::Multipliers;
    let proj = hard && method == Method::Projection;
    let kkt = hard && method == Method::Kkt;
    let implicit = info(name)?.implicit;
    let inner: Result<Box<dyn Integrator>, StepError> = match name {
        "explicit-euler" => explicit::ExplicitEuler::new(sys, mult).map(|i| Box::new(i) as _),
        "symplectic-euler" => explicit::SymplecticEuler::new(sys, mult, proj).map(|i| Box::new(i) as _),
        "velocity-verlet" => explicit::VelocityVerlet::new(sys, mult, proj).map(|i| Box::new(i) as _),
        "rk4" => rk::ExplicitRk::rk4(sys, mult).map(|i| Box::new(i) as _),
        "rk45" => rk::ExplicitRk::dopri5(sys, opts, mult).map(|i| Box::new(i) as _),
        "implicit-euler" => {
            implicit::Implicit::new(sys, opts, implicit::Method::Euler, kkt).map(|i| Box::new(i) as _)
        }
        "implicit-euler-linearized" => {
            implicit::Implicit::new(sys, opts, implicit::Method::Linearized, kkt).map(|i| Box::new(i) as _)
        }
        "implicit-midpoint" => {
            implicit::Implicit::new(sys, opts, implicit::Method::Midpoint, kkt).map(|i| Box::new(i) as _)
        }
        "bdf2" => implicit::Implicit::new(sys, opts, implicit::Method::Bdf2, kkt).map(|i| Box::new(i) as _),
        _ => return None,
    };
    let symplectic_inside = matches!(name, "symplectic-euler" | "velocity-verlet");
    // multipliers never reach an implicit integrator (they resolve to kkt), but a caller passing
    // them explicitly is still served: by projection after the step
    let post_project = hard && ((proj && !symplectic_inside) || (mult && implicit));
    if !post_project && sys.contacts.is_empty() {
        return Some(inner);
    }
    Some(inner.and_then(|i| constrained::Constrained::new(sys, i, post_project).map(|c| Box::new(c) as _)))
}
