//! Explicit one-step methods of the Euler family.
//!
//! ```text
//! explicit-euler    x1 = x0 (+) h v0,        v1 = v0 + h a(x0, v0)                 order 1
//! symplectic-euler  v1 = v0 + h a(x0, v0),   x1 = x0 (+) h v1   (kick, then drift) order 1, symplectic
//! velocity-verlet   v_half = v0 + h/2 a(x0, v0),  x1 = x0 (+) h v_half,
//!                   v1 = v_half + h/2 a(x1, v_half)                                order 2, symplectic
//! ```
//! On the harmonic oscillator (m = k = 1): explicit Euler multiplies `E` by exactly `1 + h^2` each
//! step; symplectic Euler conserves `E - h x v / 2`; velocity Verlet conserves
//! `v^2/2 + (1 - h^2/4) x^2/2`; both symplectic methods are stable for `h omega < 2`.
//! With velocity-dependent forces Verlet's second half-kick uses `v_half` (it stays explicit), and
//! its order drops to one in the damping terms.

use super::{Integrator, IntegratorInfo, StepError, StepStats};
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
};
/// Velocity Verlet.
pub const VELOCITY_VERLET: IntegratorInfo = IntegratorInfo {
    name: "velocity-verlet",
    order: 2,
    implicit: false,
    symplectic: true,
    stability: "conditional",
    adaptive: false,
    summary: "half kick, drift, half kick (Stormer-Verlet); stable for h omega < 2",
};

struct Scratch {
    f: Vec<f64>,
    a: Vec<f64>,
}

impl Scratch {
    fn new(sys: &System) -> Self {
        Scratch {
            f: vec![0.0; sys.nv()],
            a: vec![0.0; sys.nv()],
        }
    }
}

/// Explicit Euler.
pub struct ExplicitEuler(Scratch);
impl ExplicitEuler {
    /// For `sys`.
    pub fn new(sys: &System) -> Self {
        ExplicitEuler(Scratch::new(sys))
    }
}
impl Integrator for ExplicitEuler {
    fn info(&self) -> IntegratorInfo {
        EXPLICIT_EULER
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<StepStats, StepError> {
        let w = &mut self.0;
        sys.acceleration(s.t, &s.x, &s.v, &mut w.f, &mut w.a);
        sys.layout.advance(&mut s.x, &s.v, h);
        for (v, a) in s.v.iter_mut().zip(&w.a) {
            *v += h * a;
        }
        s.t += h;
        Ok(StepStats { force_evals: 1, accepted_steps: 1, ..Default::default() })
    }
}

/// Symplectic Euler (kick, then drift).
pub struct SymplecticEuler(Scratch);
impl SymplecticEuler {
    /// For `sys`.
    pub fn new(sys: &System) -> Self {
        SymplecticEuler(Scratch::new(sys))
    }
}
impl Integrator for SymplecticEuler {
    fn info(&self) -> IntegratorInfo {
        SYMPLECTIC_EULER
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<StepStats, StepError> {
        let w = &mut self.0;
        sys.acceleration(s.t, &s.x, &s.v, &mut w.f, &mut w.a);
        for (v, a) in s.v.iter_mut().zip(&w.a) {
            *v += h * a;
        }
        sys.layout.advance(&mut s.x, &s.v, h);
        s.t += h;
        Ok(StepStats { force_evals: 1, accepted_steps: 1, ..Default::default() })
    }
}

/// Velocity Verlet. When no force depends on velocity the acceleration at the end of a step is
/// reused at the start of the next (one force evaluation per step).
pub struct VelocityVerlet {
    w: Scratch,
    cached: Option<(f64, Vec<f64>)>,
    x_cached: Vec<f64>,
}
impl VelocityVerlet {
    /// For `sys`.
    pub fn new(sys: &System) -> Self {
        VelocityVerlet {
            w: Scratch::new(sys),
            cached: None,
            x_cached: vec![0.0; sys.layout.nx()],
        }
    }
}
impl Integrator for VelocityVerlet {
    fn info(&self) -> IntegratorInfo {
        VELOCITY_VERLET
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<StepStats, StepError> {
        let mut evals = 0;
        let reuse = matches!(&self.cached, Some((t, _)) if *t == s.t && self.x_cached == s.x);
        if let (true, Some((_, a))) = (reuse, &self.cached) {
            self.w.a.copy_from_slice(a);
        } else {
            sys.acceleration(s.t, &s.x, &s.v, &mut self.w.f, &mut self.w.a);
            evals += 1;
        }
        for (v, a) in s.v.iter_mut().zip(&self.w.a) {
            *v += 0.5 * h * a;
        }
        sys.layout.advance(&mut s.x, &s.v, h);
        sys.acceleration(s.t + h, &s.x, &s.v, &mut self.w.f, &mut self.w.a);
        evals += 1;
        for (v, a) in s.v.iter_mut().zip(&self.w.a) {
            *v += 0.5 * h * a;
        }
        s.t += h;
        let velocity_free = !sys.forces.iter().any(|f| f.velocity_dependent());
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
        Ok(StepStats { force_evals: evals, accepted_steps: 1, ..Default::default() })
    }
}
