//! Explicit one-step methods of the Euler family.
//!
//! ```text
//! explicit-euler    x1 = x0 (+) h v0,        v1 = v0 + h a(x0, v0)                 order 1
//! symplectic-euler  v1 = v0 + h a(x0, v0),   x1 = x0 (+) h v1   (kick, then drift) order 1, symplectic
//! velocity-verlet   v_half = v0 + h/2 a(x0, v0),  x1 = x0 (+) h v_half,
//!                   v1 = v_half + h/2 a(x1, v1)                                    order 2, symplectic
//! ```
//! On the harmonic oscillator (m = k = 1): explicit Euler multiplies `E` by exactly `1 + h^2` each
//! step; symplectic Euler conserves `E - h x v / 2`; velocity Verlet conserves
//! `v^2/2 + (1 - h^2/4) x^2/2`; both symplectic methods are stable for `h omega < 2`.
//!
//! Velocity Verlet's second half kick is implicit in the velocity when a force depends on it (drag,
//! spring damping, wind, vortex), as in molecular dynamics codes with friction. Every such force
//! here is affine in `v` with a Jacobian `dfdv(x)` that does not depend on `v`, so
//! `v1 = v_half + h/2 M^-1 f(x1, v1)` is one linear solve:
//!
//! ```text
//! (M - h/2 dfdv(x1)) (v1 - v_half) = h/2 f(t1, x1, v_half)
//! ```
//! (`dfdv` assembled as the implicit integrators assemble it, `M - h/2 dfdv` symmetric positive
//! definite, solved by Jacobi-preconditioned CG: one iteration when `dfdv` is diagonal, as for drag).
//! The step is then the composition of symplectic Euler over `h/2` and its adjoint, symmetric and of
//! order 2 with damping too (an explicit second half kick, at `v_half`, is of order 1). Without
//! velocity-dependent forces nothing is solved and the step is the usual one, bit for bit. A force
//! not affine in `v` would be linearized at `v_half` (one Newton step: the error is of the size of
//! its curvature in `v` times `h^3`); none exists today. The multiplier force of hard constraints
//! (its `Jdot v` and `kd Cdot` terms) stays evaluated at `v_half`, so with velocity-dependent
//! constraint terms the order in them is one.

use super::dynamics::Dynamics;
use super::{Integrator, IntegratorInfo, IntegratorKind, IntegratorStats, StepError};
use crate::constraint::projection::Projector;
use crate::constraint::ConstraintError;
use crate::linalg::cg::CgSolver;
use crate::linalg::ImplicitMatrix;
use crate::model::Stiffness;
use crate::state::State;
use crate::system::System;

/// Explicit (forward) Euler.
pub const EXPLICIT_EULER: IntegratorInfo = IntegratorInfo {
    name: "explicit-euler",
    order: 1,
    implicit: false,
    symplectic: false,
    stability: "conditional",
    adaptive: false,
    summary: "forward Euler on positions and velocities; gains energy on oscillators",
    position_weight: 0.0,
    projection_inside: false,
};
/// Symplectic Euler.
pub const SYMPLECTIC_EULER: IntegratorInfo = IntegratorInfo {
    name: "symplectic-euler",
    order: 1,
    implicit: false,
    symplectic: true,
    stability: "conditional",
    adaptive: false,
    summary: "kick then drift (semi-implicit Euler); stable for h omega < 2",
    position_weight: 1.0,
    projection_inside: true,
};
/// Velocity Verlet.
pub const VELOCITY_VERLET: IntegratorInfo = IntegratorInfo {
    name: "velocity-verlet",
    order: 2,
    implicit: false,
    symplectic: true,
    stability: "conditional",
    adaptive: false,
    summary:
        "half kick, drift, half kick (Stormer-Verlet), the second implicit in damping; stable for h omega < 2",
    position_weight: 0.5,
    projection_inside: true,
};

struct Scratch {
    dynamics: Dynamics,
    a: Vec<f64>,
    /// SHAKE/RATTLE, when the hard constraints are kept by projection
    projector: Option<Projector>,
}

impl Scratch {
    fn new(sys: &System, multipliers: bool, projection: bool) -> Result<Self, StepError> {
        let projector = if projection && !sys.constraints.is_empty() {
            Some(
                Projector::new(&sys.constraints, &sys.layout, &sys.mass.inv_m)
                    .map_err(ConstraintError::from)?,
            )
        } else {
            None
        };
        Ok(Scratch {
            dynamics: Dynamics::new(sys, multipliers)?,
            a: vec![0.0; sys.nv()],
            projector,
        })
    }

    fn acceleration(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64]) -> Result<(), StepError> {
        self.dynamics.acceleration(sys, t, x, v, &mut self.a)
    }

    /// SHAKE after the drift from `x0` (normals remembered by `begin`), with `v += dx / h`;
    /// returns the sweeps.
    fn shake(&mut self, sys: &System, x: &mut [f64], v: &mut [f64], h: f64) -> Result<usize, StepError> {
        match &mut self.projector {
            None => Ok(0),
            Some(p) => p
                .positions(&sys.constraints, &sys.mass.inv_m, x, Some((v, h)))
                .map_err(|e| ConstraintError::from(e).into()),
        }
    }

    /// RATTLE's velocity projection `J(x) v = 0`.
    fn rattle(&mut self, sys: &System, x: &[f64], v: &mut [f64]) -> Result<(), StepError> {
        match &mut self.projector {
            None => Ok(()),
            Some(p) => p
                .velocities(&sys.constraints, &sys.mass.inv_m, x, v)
                .map_err(|e| ConstraintError::from(e).into()),
        }
    }

    fn begin(&mut self, sys: &System, x0: &[f64]) {
        if let Some(p) = &mut self.projector {
            p.begin(&sys.constraints, x0);
        }
    }
}

/// Explicit Euler.
pub struct ExplicitEuler(Scratch);
impl ExplicitEuler {
    /// For `sys`; with `multipliers` the hard constraints add their multiplier force.
    pub fn new(sys: &System, multipliers: bool) -> Result<Self, StepError> {
        Ok(ExplicitEuler(Scratch::new(sys, multipliers, false)?))
    }
}
impl Integrator for ExplicitEuler {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::ExplicitEuler
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let w = &mut self.0;
        w.acceleration(sys, s.t, &s.x, &s.v)?;
        sys.layout.advance(&mut s.x, &s.v, h);
        for (v, a) in s.v.iter_mut().zip(&w.a) {
            *v += h * a;
        }
        s.t += h;
        Ok(IntegratorStats {
            force_evals: 1,
            accepted_steps: 1,
            ..Default::default()
        })
    }
}

/// Symplectic Euler (kick, then drift); with projection, SHAKE after the drift and RATTLE's
/// velocity projection.
pub struct SymplecticEuler(Scratch);
impl SymplecticEuler {
    /// For `sys`; `multipliers` or `projection` keep the hard constraints.
    pub fn new(sys: &System, multipliers: bool, projection: bool) -> Result<Self, StepError> {
        Ok(SymplecticEuler(Scratch::new(sys, multipliers, projection)?))
    }
}
impl Integrator for SymplecticEuler {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::SymplecticEuler
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let w = &mut self.0;
        w.begin(sys, &s.x);
        w.acceleration(sys, s.t, &s.x, &s.v)?;
        for (v, a) in s.v.iter_mut().zip(&w.a) {
            *v += h * a;
        }
        sys.layout.advance(&mut s.x, &s.v, h);
        let sweeps = w.shake(sys, &mut s.x, &mut s.v, h)?;
        w.rattle(sys, &s.x, &mut s.v)?;
        s.t += h;
        Ok(IntegratorStats {
            force_evals: 1,
            accepted_steps: 1,
            projection_sweeps: sweeps,
            ..Default::default()
        })
    }
}

/// The second half kick of velocity Verlet, implicit in the velocity-dependent forces:
/// `(M - h/2 dfdv) dv = h/2 M a` on the free coordinates, `v += dv` (see the module documentation).
struct ImplicitKick {
    matrix: ImplicitMatrix,
    cg: CgSolver,
    rhs: Vec<f64>,
}

impl ImplicitKick {
    /// Relative residual of the CG solve: far below the step's local error.
    const TOL: f64 = 1e-13;

    /// For `sys`, when one of its forces depends on the velocity.
    fn new(sys: &System) -> Result<Option<Self>, StepError> {
        if !sys.forces.iter().any(|f| f.velocity_dependent()) {
            return Ok(None);
        }
        // the stiffness enters with weight zero: exact blocks, which cost no projection
        let matrix = ImplicitMatrix::new(sys, Stiffness::Exact)?;
        let n = matrix.n();
        Ok(Some(ImplicitKick {
            cg: CgSolver::new(n, Self::TOL, 100 + n),
            rhs: vec![0.0; n],
            matrix,
        }))
    }

    /// `v += dv` with `(M - h/2 dfdv(t, x)) dv = h/2 M a`, `a` the acceleration at `(t, x, v)`.
    fn kick(
        &mut self,
        sys: &System,
        t: f64,
        x: &[f64],
        v: &mut [f64],
        a: &[f64],
        h: f64,
    ) -> Result<IntegratorStats, StepError> {
        let g = 0.5 * h;
        // dfdv does not depend on v (affine forces); the stiffness enters with weight zero
        self.matrix.assemble(sys, t, x, v, Stiffness::Exact, g, 0.0, None);
        self.cg.prepare(&self.matrix);
        for (r, &d) in self.rhs.iter_mut().zip(&self.matrix.dof_of) {
            *r = sys.mass.m[d] * (g * a[d]);
        }
        let iterations = self.cg.solve(&self.matrix, &mut self.rhs)?;
        for (dv, &d) in self.rhs.iter().zip(&self.matrix.dof_of) {
            v[d] += dv;
        }
        if self.rhs.iter().any(|dv| !dv.is_finite()) {
            return Err(StepError::NonFinite);
        }
        Ok(IntegratorStats {
            jacobian_evals: 1,
            linear_solves: 1,
            cg_iterations: iterations,
            ..Default::default()
        })
    }
}

/// Velocity Verlet. When no force depends on velocity the acceleration at the end of a step is
/// reused at the start of the next (one force evaluation per step). With projection this is
/// RATTLE (Andersen 1983): SHAKE after the drift (the half-step velocity takes the correction),
/// the second half kick at the projected positions, then `J(x1) v1 = 0`.
pub struct VelocityVerlet {
    w: Scratch,
    cached: Option<(f64, Vec<f64>)>,
    x_cached: Vec<f64>,
    /// the implicit second half kick, when a force depends on the velocity
    kick: Option<ImplicitKick>,
    /// the system's `pattern_epoch` the kick's matrix was built at
    epoch: u64,
}
impl VelocityVerlet {
    /// For `sys`; `multipliers` or `projection` keep the hard constraints.
    pub fn new(sys: &System, multipliers: bool, projection: bool) -> Result<Self, StepError> {
        Ok(VelocityVerlet {
            w: Scratch::new(sys, multipliers, projection)?,
            cached: None,
            x_cached: vec![0.0; sys.layout.nx()],
            kick: ImplicitKick::new(sys)?,
            epoch: sys.pattern_epoch(),
        })
    }
}
impl Integrator for VelocityVerlet {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::VelocityVerlet
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let mut evals = 0;
        let reuse = matches!(&self.cached, Some((t, _)) if *t == s.t && self.x_cached == s.x);
        if let (true, Some((_, a))) = (reuse, &self.cached) {
            self.w.a.copy_from_slice(a);
        } else {
            self.w.acceleration(sys, s.t, &s.x, &s.v)?;
            evals += 1;
        }
        self.w.begin(sys, &s.x);
        for (v, a) in s.v.iter_mut().zip(&self.w.a) {
            *v += 0.5 * h * a;
        }
        sys.layout.advance(&mut s.x, &s.v, h);
        let sweeps = self.w.shake(sys, &mut s.x, &mut s.v, h)?;
        self.w.acceleration(sys, s.t + h, &s.x, &s.v)?;
        evals += 1;
        let mut stats = IntegratorStats::default();
        // a changed coupled set (a pair list): the kick's matrix pattern is built again
        if self.kick.is_some() && sys.pattern_epoch() != self.epoch {
            self.kick = ImplicitKick::new(sys)?;
            self.epoch = sys.pattern_epoch();
            stats.pattern_rebuilds = 1;
        }
        match &mut self.kick {
            Some(k) => {
                stats = IntegratorStats {
                    pattern_rebuilds: stats.pattern_rebuilds,
                    ..k.kick(sys, s.t + h, &s.x, &mut s.v, &self.w.a, h)?
                }
            }
            None => {
                for (v, a) in s.v.iter_mut().zip(&self.w.a) {
                    *v += 0.5 * h * a;
                }
            }
        }
        self.w.rattle(sys, &s.x, &mut s.v)?;
        s.t += h;
        let velocity_free =
            !sys.forces.iter().any(|f| f.velocity_dependent()) && !self.w.dynamics.velocity_dependent();
        if velocity_free {
            let buf = match self.cached.take() {
                Some((_, mut b)) => {
                    b.copy_from_slice(&self.w.a);
                    b
                }
                None => self.w.a.clone(),
            };
            self.cached = Some((s.t, buf));
            self.x_cached.copy_from_slice(&s.x);
        } else {
            self.cached = None;
        }
        Ok(IntegratorStats {
            force_evals: evals,
            accepted_steps: 1,
            projection_sweeps: sweeps,
            ..stats
        })
    }
    /// The state was changed between steps (births and deaths of particles, an impact): the
    /// cached acceleration is stale. Its buffer is kept (no allocation), only its time forgotten.
    fn restart(&mut self) {
        if let Some((t, _)) = &mut self.cached {
            *t = f64::NAN;
        }
    }
}
