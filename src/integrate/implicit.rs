//! Implicit integrators built on one Newton solver ([`super::newton`]).
//!
//! ```text
//! implicit-euler             v1 = v0 + h M^-1 f(x1, v1),  x1 = x0 (+) h v1         order 1, L-stable
//!                            (Newton with line search to a tolerance)
//! implicit-euler-linearized  (M - h dfdv - h^2 dfdx) dv = h (f0 + h dfdx v0),
//!                            v1 = v0 + dv, x1 = x0 (+) h v1                         order 1, L-stable
//!                            (one Newton step linearized at (x0, v0): Baraff & Witkin 1998, eq. 18)
//! implicit-midpoint          vm = v0 + h/2 M^-1 f(xm, vm),  xm = x0 (+) h/2 vm,
//!                            v1 = 2 vm - v0,  x1 = x0 (+) h vm                     order 2, A-stable,
//!                            symplectic; conserves quadratic energies exactly
//! bdf2                       x1 = 4/3 x0 - 1/3 x_-1 + 2h/3 v1,
//!                            v1 = 4/3 v0 - 1/3 v_-1 + 2h/3 M^-1 f(x1, v1)           order 2, L-stable
//!                            (started by one backward Euler step; restarted when h changes)
//! ```
//! For the midpoint rule the Newton unknown is `vm` with effective step `h/2`, so its matrix is
//! `M - h/2 dfdv - h^2/4 dfdx`; for BDF2 it is `M - 2h/3 dfdv - 4h^2/9 dfdx`.
//!
//! With hard constraints kept by `kkt`, every Newton iteration solves the bordered system of
//! [`super::newton::KktRows`], the constraints holding at the step's end (`x1`, which for the
//! midpoint rule is `x0 (+) h vm`); the linearized step solves it once with the row targets
//! `J dv = -(C0/h + J v0 + h/2 Jdot v0)`.

use super::newton::Newton;
use super::{Integrator, IntegratorInfo, IntegratorKind, IntegratorStats, Options, StepError};
use crate::linalg::SolveCounts;
use crate::state::State;
use crate::system::System;

/// Backward Euler solved by Newton.
pub const IMPLICIT_EULER: IntegratorInfo = IntegratorInfo {
    name: "implicit-euler",
    order: 1,
    implicit: true,
    symplectic: false,
    stability: "L-stable",
    adaptive: false,
    summary: "backward Euler, Newton with line search to tolerance; damps oscillations",
    position_weight: 1.0,
    projection_inside: false,
};
/// Linearized backward Euler.
pub const IMPLICIT_EULER_LINEARIZED: IntegratorInfo = IntegratorInfo {
    name: "implicit-euler-linearized",
    order: 1,
    implicit: true,
    symplectic: false,
    stability: "L-stable",
    adaptive: false,
    summary: "one Newton step of backward Euler (Baraff & Witkin 1998)",
    position_weight: 1.0,
    projection_inside: false,
};
/// Implicit midpoint.
pub const IMPLICIT_MIDPOINT: IntegratorInfo = IntegratorInfo {
    name: "implicit-midpoint",
    order: 2,
    implicit: true,
    symplectic: true,
    stability: "A-stable",
    adaptive: false,
    summary: "implicit midpoint rule, Newton; conserves quadratic energies",
    position_weight: 0.5,
    projection_inside: false,
};
/// BDF2.
pub const BDF2: IntegratorInfo = IntegratorInfo {
    name: "bdf2",
    order: 2,
    implicit: true,
    symplectic: false,
    stability: "L-stable",
    adaptive: false,
    summary: "second-order backward differentiation, Newton; backward Euler start",
    position_weight: 2.0 / 3.0,
    projection_inside: false,
};

/// Which implicit method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImplicitScheme {
    /// backward Euler
    Euler,
    /// one linearized backward Euler step
    Linearized,
    /// implicit midpoint
    Midpoint,
    /// BDF2
    Bdf2,
}

/// An implicit integrator.
pub struct Implicit {
    method: ImplicitScheme,
    newton: Newton,
    stiffness: crate::model::Stiffness,
    xb: Vec<f64>,
    vb: Vec<f64>,
    v: Vec<f64>,
    x1: Vec<f64>,
    f: Vec<f64>,
    y: Vec<f64>,
    rhs: Vec<f64>,
    // BDF2 history: the previous state, its time and the step that led from it
    x_prev: Vec<f64>,
    v_prev: Vec<f64>,
    history: Option<(f64, f64)>,
    diff: Vec<f64>,
    // the position weight of the last BDF2 step: 2/3, or 1 for a backward Euler (re)start
    bdf2_weight: f64,
}

impl Implicit {
    /// Builds the matrix pattern and symbolic factorization for `sys`; with `kkt` the hard
    /// constraints are solved inside every Newton iteration (the KKT system of
    /// [`super::newton::KktRows`]).
    pub fn new(sys: &System, opts: &Options, method: ImplicitScheme, kkt: bool) -> Result<Self, StepError> {
        let (nx, nv) = (sys.layout.nx(), sys.nv());
        // the linearized step stays primal in every soft term
        let newton = Newton::new(sys, opts, kkt, method != ImplicitScheme::Linearized)?;
        let n = newton.matrix.n();
        Ok(Implicit {
            method,
            newton,
            stiffness: opts.stiffness,
            xb: vec![0.0; nx],
            vb: vec![0.0; nv],
            v: vec![0.0; nv],
            x1: vec![0.0; nx],
            f: vec![0.0; nv],
            y: vec![0.0; nv],
            rhs: vec![0.0; n],
            x_prev: vec![0.0; nx],
            v_prev: vec![0.0; nv],
            history: None,
            diff: vec![0.0; nv],
            bdf2_weight: 1.0,
        })
    }

    /// The sparse system matrix (for benchmarks and `check`).
    pub fn newton(&self) -> &Newton {
        &self.newton
    }

    fn midpoint(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        let g = 0.5 * h;
        self.v.copy_from_slice(&s.v);
        // the constraints hold at the step's end x0 (+) h vm: gc = h
        self.newton
            .solve(sys, s.t + g, &s.x, &s.v, g, h, &mut self.v, &mut self.x1, stats)?;
        // x1 = x0 (+) h vm ; v1 = 2 vm - v0
        sys.layout.advance(&mut s.x, &self.v, h);
        for (v0, vm) in s.v.iter_mut().zip(&self.v) {
            *v0 = 2.0 * vm - *v0;
        }
        Ok(())
    }

    /// One backward Euler step: Newton from the guess `v0`.
    fn euler(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        // the guess is the previous velocity: the extrapolation 2 v0 - v_-1 was measured and
        // dropped (fewer iterations at ks <= 1e4, more above, and ks = 1e12 fails with it)
        self.v.copy_from_slice(&s.v);
        self.newton
            .solve(sys, s.t + h, &s.x, &s.v, h, h, &mut self.v, &mut self.x1, stats)?;
        s.v.copy_from_slice(&self.v);
        s.x.copy_from_slice(&self.x1);
        Ok(())
    }

    /// One linearized backward Euler step (Baraff & Witkin 1998).
    fn linearized(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        self.y.iter_mut().for_each(|e| *e = 0.0);
        let parallel = self.newton.parallel();
        let m = &mut self.newton.matrix;
        let (f, y, stiffness) = (&mut self.f, &mut self.y, self.stiffness);
        let mut assemble = || m.assemble(sys, s.t, &s.x, &s.v, stiffness, h, h * h, Some((&s.v, y)));
        if parallel {
            // the force and the matrix are independent: on two threads
            rayon::join(|| sys.force(s.t, &s.x, &s.v, f), assemble);
        } else {
            sys.force(s.t, &s.x, &s.v, f);
            assemble();
        }
        let m = &self.newton.matrix;
        for (o, &d) in self.rhs.iter_mut().zip(&m.dof_of) {
            *o = h * (self.f[d] + h * self.y[d]);
        }
        let mut counts = SolveCounts::default();
        let r = self
            .newton
            .linear_solve(sys, &s.x, &s.v, h, &mut self.rhs, &mut counts);
        stats.force_evals += 1;
        stats.jacobian_evals += 1;
        stats.newton_iterations += 1;
        stats.add_solves(&counts);
        r?;
        for (&dv, &d) in self.rhs.iter().zip(&self.newton.matrix.dof_of) {
            s.v[d] += dv;
        }
        sys.layout.advance(&mut s.x, &s.v, h);
        Ok(())
    }
}

impl Integrator for Implicit {
    fn kind(&self) -> IntegratorKind {
        match self.method {
            ImplicitScheme::Euler => IntegratorKind::ImplicitEuler,
            ImplicitScheme::Linearized => IntegratorKind::ImplicitEulerLinearized,
            ImplicitScheme::Midpoint => IntegratorKind::ImplicitMidpoint,
            ImplicitScheme::Bdf2 => IntegratorKind::Bdf2,
        }
    }

    /// BDF2's weight is 2/3 after a step that used its history, 1 after its backward Euler (re)start.
    fn position_weight(&self) -> f64 {
        match self.method {
            ImplicitScheme::Bdf2 => self.bdf2_weight,
            _ => self.info().position_weight,
        }
    }

    fn restart(&mut self) {
        self.history = None;
    }

    /// A failed step's error carries the work it did ([`StepError::with_work`]).
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let mut stats = IntegratorStats::default();
        match self.advance(sys, s, h, &mut stats) {
            Ok(()) => {
                stats.accepted_steps = 1;
                Ok(stats)
            }
            Err(e) => Err(e.with_work(stats)),
        }
    }
}

impl Implicit {
    /// One step of the method, counting its work into `stats` also when it fails.
    fn advance(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        // a changed coupled set (a pair list): a new pattern and symbolic factorization
        sys.between_steps(s.t, &s.x);
        if self.newton.refresh(sys, stats)? {
            self.rhs.resize(self.newton.matrix.n(), 0.0);
        }
        match self.method {
            ImplicitScheme::Euler => self.euler(sys, s, h, stats)?,
            ImplicitScheme::Linearized => self.linearized(sys, s, h, stats)?,
            ImplicitScheme::Midpoint => self.midpoint(sys, s, h, stats)?,
            ImplicitScheme::Bdf2 => {
                // the history is this step's when it ended at this step's start with the same step,
                // both to round-off: the run's `h = t0 + (i + 1) dt - t` varies by ulps of `t`, at
                // t = 30 s 1.4e-12 of a 0.0025 s step; a bound of 1e-12 h restarted BDF2 with a
                // backward Euler step at steps past t = 16 s (0.0025 s) or 8 s (0.00125 s), where
                // the ulp exceeds it: the free top lost 2.2 % of its energy over 30 s at 0.0025 s,
                // 9.9e-5 at 0.005 s. 1e-9 h is far above the ulps, far below a real change of step.
                let usable = matches!(self.history, Some((t, hp))
                    if (t - s.t).abs() <= 1e-9 * h && (hp - h).abs() <= 1e-9 * h);
                self.bdf2_weight = 2.0 / 3.0;
                // remember the state this step starts from
                self.xb.copy_from_slice(&s.x);
                self.vb.copy_from_slice(&s.v);
                if usable {
                    // xb' = 4/3 x0 - 1/3 x_-1 = x0 (+) (h/3) (x0 (-) x_-1)/h
                    sys.layout.difference(&s.x, &self.x_prev, h, &mut self.diff);
                    let mut xhat = std::mem::take(&mut self.x1);
                    xhat.copy_from_slice(&s.x);
                    sys.layout.advance(&mut xhat, &self.diff, h / 3.0);
                    for i in 0..self.vb.len() {
                        self.diff[i] = (4.0 * s.v[i] - self.v_prev[i]) / 3.0;
                    }
                    // predictor: linear extrapolation of the velocity
                    for i in 0..self.v.len() {
                        self.v[i] = 2.0 * s.v[i] - self.v_prev[i];
                    }
                    let g = 2.0 * h / 3.0;
                    let mut x_new = std::mem::take(&mut self.x_prev);
                    let res = self.newton.solve(
                        sys,
                        s.t + h,
                        &xhat,
                        &self.diff,
                        g,
                        g,
                        &mut self.v,
                        &mut x_new,
                        stats,
                    );
                    self.x1 = xhat;
                    self.x_prev = x_new;
                    if let Err(e) = res {
                        self.x_prev.copy_from_slice(&self.xb);
                        return Err(e);
                    }
                    // x_prev now holds x1: swap into place
                    s.x.copy_from_slice(&self.x_prev);
                    s.v.copy_from_slice(&self.v);
                } else {
                    // start (and restart) with backward Euler: one step of local error O(h^2)
                    // keeps the global order 2, and unlike a midpoint start it cannot gain
                    // energy (a midpoint start stretches a stiff chain by 4x its midpoint
                    // stretch: +27 J at ks = 1e10 on the swinging chain)
                    self.bdf2_weight = 1.0;
                    self.euler(sys, s, h, stats)?;
                }
                self.x_prev.copy_from_slice(&self.xb);
                self.v_prev.copy_from_slice(&self.vb);
                self.history = Some((s.t + h, h));
            }
        }
        s.t += h;
        Ok(())
    }
}
