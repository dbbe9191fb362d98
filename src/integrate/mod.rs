//! Time integrators: one family a file, all behind the small [`Integrator`] trait.
//!
//! Files:
//! - `mod.rs` (this file): [`IntegratorKind`] (the integrators by name, with their
//!   declared properties), [`IntegratorInfo`], [`IntegratorStats`], [`StepError`], [`Options`],
//!   the [`Integrator`] trait and [`make`];
//! - [`explicit`]: explicit, symplectic Euler and velocity Verlet (with SHAKE/RATTLE inside);
//! - [`rk`]: explicit Runge-Kutta, classical RK4 and adaptive Dormand-Prince 5(4);
//! - [`implicit`]: backward Euler (Newton or linearized), implicit midpoint and BDF2
//!   ([`implicit::ImplicitScheme`]);
//! - [`newton`]: the Newton solve the implicit integrators share (with the KKT rows of hard
//!   constraints);
//! - [`adaptive`]: the adaptive stiff integrators behind one driver (`radau5`, ...);
//! - [`pbd`]: the position-based comparators, `xpbd` and `projective-dynamics`;
//! - [`dynamics`]: the acceleration `M^-1 (f + J^T lambda)` the explicit integrators evaluate.
//!
//! An integrator keeps hard constraints only in the ways that live inside its own step
//! (multipliers, SHAKE/RATTLE, KKT); the projection after a step and the contacts are stages of
//! the step pipeline (`crate::step::Stepper`), which this module does not know.
//!
//! Every integrator moves positions through [`crate::state::Layout::advance`], never by writing
//! `x += h v` itself, so bodies whose positions are not plain vectors (rigid bodies: 7 positions,
//! 6 velocities) fit. Each owns its scratch vectors (and, for the implicit ones, the sparse matrix
//! and the factorization), allocated once in its constructor: the step loop does not allocate.

pub mod adaptive;
pub mod dynamics;
pub mod explicit;
pub mod implicit;
pub mod newton;
pub mod pbd;
pub mod rk;
pub mod splitting;

use crate::constraint::{ConstraintError, ConstraintSupport, Method};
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
    /// linear stability: "conditional", "A-stable", "L-stable" or "A(alpha)" (bdf's orders 3-5)
    pub stability: &'static str,
    /// adapts its internal step to a tolerance
    pub adaptive: bool,
    /// one line of description
    pub summary: &'static str,
    /// the position weight `w`: a constant extra acceleration over a step changes its end
    /// velocity by `dv` and its end position by `w h dv` (see [`Integrator::position_weight`])
    #[serde(skip)]
    pub position_weight: f64,
    /// keeps hard constraints by SHAKE/RATTLE inside its own step (`auto` is projection for it)
    #[serde(skip)]
    pub projection_inside: bool,
}

impl IntegratorInfo {
    /// Whether it steps contacts: every integrator but the adaptive implicit ones, whose steps
    /// would cross an impact (they refuse scenes with contacts; see [`StepError::ContactsUnsupported`]).
    pub const fn steps_contacts(&self) -> bool {
        !(self.adaptive && self.implicit)
    }
}

/// The integrators of the contract. Every list of integrator names (`stiffbench list`, the
/// command line, scene and experiment validation) comes from [`IntegratorKind::ALL`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum IntegratorKind {
    /// forward Euler
    ExplicitEuler,
    /// kick then drift
    SymplecticEuler,
    /// Stormer-Verlet
    VelocityVerlet,
    /// classical RK4
    Rk4,
    /// adaptive Dormand-Prince 5(4)
    Rk45,
    /// backward Euler by Newton
    ImplicitEuler,
    /// one linearized backward Euler step
    ImplicitEulerLinearized,
    /// implicit midpoint rule
    ImplicitMidpoint,
    /// second-order backward differentiation
    Bdf2,
    /// adaptive TR-BDF2 (ESDIRK)
    TrBdf2,
    /// adaptive ESDIRK4(3)6L[2]SA
    Esdirk34,
    /// variable-order variable-step BDF (NDF), orders 1-5
    Bdf,
    /// adaptive Radau IIA of order 5 (Hairer & Wanner's RADAU5)
    Radau5,
    /// XPBD, compliant position-based dynamics with substeps
    Xpbd,
    /// projective dynamics, local/global iterations of the backward Euler step
    ProjectiveDynamics,
    /// Dullweber-Leimkuhler-McLachlan splitting for rigid bodies (Verlet for particles)
    RigidSplitting,
}

impl IntegratorKind {
    /// Every integrator, in the order `stiffbench list` prints them.
    pub const ALL: [IntegratorKind; 16] = [
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::VelocityVerlet,
        IntegratorKind::Rk4,
        IntegratorKind::Rk45,
        IntegratorKind::ImplicitEuler,
        IntegratorKind::ImplicitEulerLinearized,
        IntegratorKind::ImplicitMidpoint,
        IntegratorKind::Bdf2,
        IntegratorKind::Bdf,
        IntegratorKind::TrBdf2,
        IntegratorKind::Esdirk34,
        IntegratorKind::Radau5,
        IntegratorKind::Xpbd,
        IntegratorKind::ProjectiveDynamics,
        IntegratorKind::RigidSplitting,
    ];

    /// Its static properties.
    pub const fn info(self) -> IntegratorInfo {
        match self {
            IntegratorKind::ExplicitEuler => explicit::EXPLICIT_EULER,
            IntegratorKind::SymplecticEuler => explicit::SYMPLECTIC_EULER,
            IntegratorKind::VelocityVerlet => explicit::VELOCITY_VERLET,
            IntegratorKind::Rk4 => rk::RK4,
            IntegratorKind::Rk45 => rk::RK45,
            IntegratorKind::ImplicitEuler => implicit::IMPLICIT_EULER,
            IntegratorKind::ImplicitEulerLinearized => implicit::IMPLICIT_EULER_LINEARIZED,
            IntegratorKind::ImplicitMidpoint => implicit::IMPLICIT_MIDPOINT,
            IntegratorKind::Bdf2 => implicit::BDF2,
            IntegratorKind::TrBdf2 => adaptive::esdirk::TR_BDF2,
            IntegratorKind::Esdirk34 => adaptive::esdirk::ESDIRK34,
            IntegratorKind::Bdf => adaptive::bdf::BDF,
            IntegratorKind::Radau5 => adaptive::radau::RADAU5,
            IntegratorKind::Xpbd => pbd::xpbd::XPBD,
            IntegratorKind::ProjectiveDynamics => pbd::projective::PROJECTIVE_DYNAMICS,
            IntegratorKind::RigidSplitting => splitting::RIGID_SPLITTING,
        }
    }

    /// Its command-line name.
    pub const fn name(self) -> &'static str {
        self.info().name
    }

    /// The integrator named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        IntegratorKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The names of every integrator, comma-separated (for messages).
    pub fn names() -> String {
        IntegratorKind::ALL.map(|k| k.name()).join(", ")
    }

    /// What it can do with hard constraints inside its own step.
    pub const fn constraint_support(self) -> ConstraintSupport {
        let i = self.info();
        ConstraintSupport {
            implicit: i.implicit,
            projection_inside: i.projection_inside,
            // xpbd keeps the hard rows inside (compliance 0): a projection, whatever the setting;
            // projective dynamics has no rows for them and projects after its step
            projection_after: matches!(self, IntegratorKind::Xpbd | IntegratorKind::ProjectiveDynamics),
        }
    }

    /// Builds it for `sys`, keeping the hard constraints inside its step when the method of
    /// `sys.constraints.settings` (resolved by [`Method::resolve`]) is one it keeps inside:
    /// multipliers in the explicit integrators' force evaluations ([`dynamics::Dynamics`]),
    /// SHAKE/RATTLE in symplectic Euler and Verlet, the velocity-level KKT system in the implicit
    /// integrators' Newton iterations ([`newton::KktRows`]). Projection after the step (RK and
    /// implicit integrators) and contacts are not its business: `crate::step::Stepper` adds them.
    pub fn make(self, sys: &System, opts: &Options) -> Result<Box<dyn Integrator>, StepError> {
        use IntegratorKind as K;
        let method = sys.constraints.settings.method.resolve(self.constraint_support());
        let hard = !sys.constraints.is_empty();
        let mult = hard && method == Method::Multipliers;
        let proj = hard && method == Method::Projection;
        let kkt = hard && method == Method::Kkt;
        let scheme = |s| implicit::Implicit::new(sys, opts, s, kkt).map(|i| Box::new(i) as _);
        let tol = adaptive::Tolerance {
            rtol: opts.rtol,
            atol: opts.atol,
        };
        let esdirk = |t| {
            adaptive::esdirk::Esdirk::new(sys, opts, t, kkt)
                .map(|m| Box::new(adaptive::driver::Adaptive::new(m, tol, opts.adaptive)) as _)
        };
        match self {
            K::ExplicitEuler => explicit::ExplicitEuler::new(sys, mult).map(|i| Box::new(i) as _),
            K::SymplecticEuler => explicit::SymplecticEuler::new(sys, mult, proj).map(|i| Box::new(i) as _),
            K::VelocityVerlet => explicit::VelocityVerlet::new(sys, mult, proj).map(|i| Box::new(i) as _),
            K::Rk4 => rk::ExplicitRk::rk4(sys, mult).map(|i| Box::new(i) as _),
            K::Rk45 => rk::ExplicitRk::dopri5(sys, opts, mult).map(|i| Box::new(i) as _),
            K::ImplicitEuler => scheme(implicit::ImplicitScheme::Euler),
            K::ImplicitEulerLinearized => scheme(implicit::ImplicitScheme::Linearized),
            K::ImplicitMidpoint => scheme(implicit::ImplicitScheme::Midpoint),
            K::Bdf2 => scheme(implicit::ImplicitScheme::Bdf2),
            K::TrBdf2 => esdirk(adaptive::esdirk::Tableau::tr_bdf2()),
            K::Esdirk34 => esdirk(adaptive::esdirk::Tableau::esdirk34()),
            K::Bdf => adaptive::bdf::Bdf::new(sys, opts, kkt)
                .map(|m| Box::new(adaptive::driver::Adaptive::new(m, tol, opts.adaptive)) as _),
            K::Radau5 => adaptive::radau::Radau5::new(sys, opts, kkt)
                .map(|m| Box::new(adaptive::driver::Adaptive::new(m, tol, opts.adaptive)) as _),
            K::Xpbd => pbd::xpbd::Xpbd::new(sys, opts.pbd).map(|i| Box::new(i) as _),
            K::ProjectiveDynamics => {
                pbd::projective::Projective::new(sys, opts.pbd).map(|i| Box::new(i) as _)
            }
            K::RigidSplitting => splitting::RigidSplitting::new(sys, mult).map(|i| Box::new(i) as _),
        }
    }
}

/// The integrators of the contract, in the order `stiffbench list` prints them.
pub const INTEGRATORS: [IntegratorInfo; 16] = [
    IntegratorKind::ExplicitEuler.info(),
    IntegratorKind::SymplecticEuler.info(),
    IntegratorKind::VelocityVerlet.info(),
    IntegratorKind::Rk4.info(),
    IntegratorKind::Rk45.info(),
    IntegratorKind::ImplicitEuler.info(),
    IntegratorKind::ImplicitEulerLinearized.info(),
    IntegratorKind::ImplicitMidpoint.info(),
    IntegratorKind::Bdf2.info(),
    IntegratorKind::Bdf.info(),
    IntegratorKind::TrBdf2.info(),
    IntegratorKind::Esdirk34.info(),
    IntegratorKind::Radau5.info(),
    IntegratorKind::Xpbd.info(),
    IntegratorKind::ProjectiveDynamics.info(),
    IntegratorKind::RigidSplitting.info(),
];

/// Looks up an integrator by name.
pub fn info(name: &str) -> Option<IntegratorInfo> {
    IntegratorKind::from_name(name).map(IntegratorKind::info)
}

/// What an integrator's step cost (names after CVODE's statistics where they exist). The run's
/// record `crate::step::StepStats` adds the projection and contact stages' counts to it.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct IntegratorStats {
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
    /// rejected internal steps (rk45 and the adaptive stiff methods): error-test failures and
    /// failed stage solves
    pub rejected_steps: usize,
    /// internal steps rejected by the error test (CVODE's `netf`)
    pub error_test_failures: usize,
    /// SHAKE sweeps of the position projection inside the step (symplectic Euler, Verlet)
    pub projection_sweeps: usize,
    /// Newton solves that ended without a solution (not converged in the iteration limit, no
    /// descent, a failed factorization or solve, a non-finite iterate); CVODE's `ncfn`. A
    /// fixed-step run stops at its first failed solve, so it reports 0 or 1; an adaptive method
    /// retries the step with a smaller one and counts every failure it recovered from
    pub newton_failures: usize,
    /// the largest condition estimate of the Newton matrices factorized (the pivot ratio of
    /// `crate::linalg::direct::pivot_ratio`; 0 when none was measured); kept as a maximum
    pub condition_estimate: f64,
    /// rebuilds of the matrix pattern and symbolic factorization because the coupled set changed
    /// ([`crate::system::System::pattern_epoch`]; docs/particles.md)
    pub pattern_rebuilds: usize,
}

impl AddAssign for IntegratorStats {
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
        self.newton_failures += o.newton_failures;
        self.condition_estimate = self.condition_estimate.max(o.condition_estimate);
        self.pattern_rebuilds += o.pattern_rebuilds;
    }
}

impl IntegratorStats {
    /// Adds the linear solver's counts.
    pub fn add_solves(&mut self, c: &SolveCounts) {
        self.factorizations += c.factorizations;
        self.linear_solves += c.solves;
        self.cg_iterations += c.cg_iterations;
        self.condition_estimate = self.condition_estimate.max(c.condition_estimate);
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
    /// a hard constraint solve (multipliers, SHAKE/RATTLE inside the step) or set-up failed
    #[error("{0}")]
    Constraint(#[from] ConstraintError),
    /// the integrator cannot step contacts (an adaptive implicit method)
    #[error(
        "{integrator} does not step contacts (its adaptive steps would cross the impacts): \
         use a fixed-step integrator such as implicit-euler or bdf2"
    )]
    ContactsUnsupported {
        /// the integrator's name
        integrator: &'static str,
    },
    /// the integrator cannot step rigid bodies (`bdf`: its history of differences needs positions
    /// that are vectors; `radau5`: its stage positions are linear in the stage velocities)
    #[error("{integrator} does not step rigid bodies (particles only): use bdf2, implicit-euler or rk45")]
    RigidBodiesUnsupported {
        /// the integrator's name
        integrator: &'static str,
    },
    /// a position-based integrator cannot step a term of the scene (projective dynamics needs
    /// energies that are distances to projections)
    #[error("{integrator} cannot step the term `{term}`: {why}")]
    TermUnsupported {
        /// the integrator's name
        integrator: &'static str,
        /// the term's name
        term: String,
        /// why, and what to use instead
        why: &'static str,
    },
    /// a step that failed after doing work: the cause, and the work done before it failed (so a
    /// failed run still reports what it cost; see [`StepError::work`])
    #[error("{cause}")]
    AfterWork {
        /// why the step failed
        cause: Box<StepError>,
        /// the work the failed step did
        work: IntegratorStats,
    },
}

impl StepError {
    /// Attaches the work a failed step did (added to work attached before).
    pub fn with_work(self, work: IntegratorStats) -> Self {
        match self {
            StepError::AfterWork { cause, work: mut w } => {
                w += work;
                StepError::AfterWork { cause, work: w }
            }
            e if work == IntegratorStats::default() => e,
            e => StepError::AfterWork {
                cause: Box::new(e),
                work,
            },
        }
    }

    /// The work the failed step did before it failed (zero when none was attached).
    pub fn work(&self) -> IntegratorStats {
        match self {
            StepError::AfterWork { work, .. } => *work,
            _ => IntegratorStats::default(),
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
    /// the run's step `h` (s), when known: the `auto` formulation of the soft terms reads it
    /// (`crate::system::System::compliant_mask`); `None`: `auto` is primal (unless `ks = inf`)
    pub step: Option<f64>,
    /// the position-based integrators' settings (`[integrator] iterations`, `substeps`, ...)
    pub pbd: pbd::PbdSettings,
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
            step: None,
            pbd: pbd::PbdSettings::default(),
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
    /// Which integrator it is.
    fn kind(&self) -> IntegratorKind;
    /// Its static properties.
    fn info(&self) -> IntegratorInfo {
        self.kind().info()
    }
    /// Advances `state` by `h`.
    fn step(&mut self, sys: &System, state: &mut State, h: f64) -> Result<IntegratorStats, StepError>;
    /// The position weight `w` of the last step: a constant extra acceleration over that step
    /// changes its end velocity by `dv` and its end position by `w h dv`. The contact stage moves
    /// positions by it (docs/constraints.md). The declared [`IntegratorInfo::position_weight`]
    /// unless the step's weight varies (BDF2's backward Euler start).
    fn position_weight(&self) -> f64 {
        self.info().position_weight
    }
    /// The state was changed discontinuously after the last step (an impact): a multistep method
    /// forgets its history and restarts. Nothing for one-step methods.
    fn restart(&mut self) {}
}

/// Builds the integrator `name` for `sys` ([`IntegratorKind::make`]: the hard constraints it keeps
/// inside its step, no projection or contact stage). Returns `None` for an unknown name,
/// `Some(Err)` when its set-up failed (for example a CG solver on a non-symmetric system).
pub fn make(name: &str, sys: &System, opts: &Options) -> Option<Result<Box<dyn Integrator>, StepError>> {
    IntegratorKind::from_name(name).map(|k| k.make(sys, opts))
}
