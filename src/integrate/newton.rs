//! Newton's method for the velocity equation shared by the implicit integrators.
//!
//! Every implicit method here solves, for the unknown velocity `v`,
//!
//! ```text
//! R(v) = M (v - vb) - g f(t1, xb (+) g v, v) = 0
//! dR/dv = M - g dfdv - g^2 dfdx = A
//! ```
//! with a base state `(xb, vb)` and an effective step `g`: backward Euler `(x0, v0, h)`, the implicit
//! midpoint rule `(x0, v0, h/2)` for the midpoint velocity, BDF2
//! `(4/3 x_n - 1/3 x_n-1, 4/3 v_n - 1/3 v_n-1, 2h/3)`. Each iteration assembles `A` in place,
//! factorizes it, solves `A dv = -R`, and backtracks (halving) until a merit decreases.
//!
//! The merit: when the forces derive from potentials `U` and Rayleigh dissipation functions `Psi`
//! (`f = -dU/dx - dPsi/dv`; see [`crate::system::System::variational`]), `R` is the gradient of the
//! incremental potential
//! `Phi(v) = 1/2 (v - vb)^T M (v - vb) + U(xb (+) g v) + g Psi(xb (+) g v, v)` (up to the position
//! derivative of the damping, which `dfdx` leaves out too), and `A` its (PSD-projected) Hessian, so
//! `dv` is a descent direction: a step is accepted when `Phi` decreases by the Armijo condition
//! `Phi(v + a dv) <= Phi(v) + 1e-4 a R.dv` (Gast et al. 2015, "Optimization Integrator for Large
//! Time Steps"). This converges on stiff, fast-swinging chains where the residual norm stalls.
//! A step is also accepted when the residual merit `|M^-1/2 R|^2` decreases by Armijo: that is the
//! only merit for non-variational forces (a vortex field), and it takes over near convergence, where
//! the change of `Phi` falls below its round-off, and with damping, whose position derivative `Phi`'s
//! gradient leaves out (so `Phi`'s minimum is near, not at, `R = 0`).
//!
//! It stops when `max_i |R_i / m_i| <= max(tol (1 + max |v|), floor)`, `floor` the round-off level of
//! the residual ([`Newton::roundoff_floor`]), or when the update is that small; otherwise it fails with `NewtonNotConverged` after `max_iter` iterations.

use super::{Options, StepError, StepStats};
use crate::linalg::{ImplicitMatrix, LinearSolver, SolveCounts};
use crate::system::System;

/// Newton's method with its matrix, factorization and scratch vectors.
pub struct Newton {
    /// the system matrix `A` (pattern built once)
    pub matrix: ImplicitMatrix,
    /// the linear solver bound to its pattern
    pub solver: LinearSolver,
    opts: Options,
    x: Vec<f64>,
    f: Vec<f64>,
    r: Vec<f64>,
    r_free: Vec<f64>,
    dv: Vec<f64>,
    v_try: Vec<f64>,
    x_try: Vec<f64>,
    r_try: Vec<f64>,
}

impl Newton {
    /// Builds the matrix pattern and the solver for `sys`.
    pub fn new(sys: &System, opts: &Options) -> Result<Self, StepError> {
        let matrix = ImplicitMatrix::new(sys, opts.stiffness)?;
        let solver = LinearSolver::new(&matrix, opts.solver)?;
        let (nx, nv, n) = (sys.layout.nx(), sys.nv(), matrix.n());
        Ok(Newton {
            matrix,
            solver,
            opts: *opts,
            x: vec![0.0; nx],
            f: vec![0.0; nv],
            r: vec![0.0; nv],
            r_free: vec![0.0; n],
            dv: vec![0.0; nv],
            v_try: vec![0.0; nv],
            x_try: vec![0.0; nx],
            r_try: vec![0.0; nv],
        })
    }

    /// `r = M (v - vb) - g f(t1, xb (+) g v, v)` with `x` set to `xb (+) g v`; returns the merit
    /// `sum r_i^2 / m_i` and the scaled residual `max |r_i / m_i|`.
    #[allow(clippy::too_many_arguments)]
    fn residual(sys: &System, t1: f64, xb: &[f64], vb: &[f64], g: f64, v: &[f64], x: &mut [f64], f: &mut [f64], r: &mut [f64]) -> (f64, f64) {
        x.copy_from_slice(xb);
        sys.layout.advance(x, v, g);
        sys.force(t1, x, v, f);
        let mut merit = 0.0;
        let mut scaled = 0.0f64;
        for i in 0..v.len() {
            let im = sys.mass.inv_m[i];
            r[i] = if im == 0.0 { 0.0 } else { sys.mass.m[i] * (v[i] - vb[i]) - g * f[i] };
            merit += r[i] * r[i] * im;
            scaled = scaled.max((r[i] * im).abs());
        }
        (merit, scaled)
    }

    /// Round-off floor of the scaled residual (m/s): `R_i = m_i (v_i - vb_i) - g f_i` is computed
    /// with an error of about `eps g K_ii |x|`, `K_ii = (A_ii - m_i)/g^2` the stiffness on the
    /// diagonal. Without this floor a very stiff system (ks = 1e10 N/m on 1 g) could never meet an
    /// absolute tolerance of 1e-10 m/s, and Newton would report a failure that is only round-off.
    fn roundoff_floor(&self, sys: &System, g: f64) -> f64 {
        let xscale = 1.0 + self.x.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        let mut floor = 0.0f64;
        for (i, &d) in self.matrix.dof_of.iter().enumerate() {
            let m = sys.mass.m[d];
            let k_g = (self.matrix.diag(i) - m).abs() / g;
            floor = floor.max(64.0 * f64::EPSILON * k_g * xscale / m);
        }
        floor
    }

    /// Solves `R(v) = 0` starting from the guess in `v`; leaves the solution in `v` and the
    /// position `xb (+) g v` in `x_out`.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(&mut self, sys: &System, t1: f64, xb: &[f64], vb: &[f64], g: f64, v: &mut [f64], x_out: &mut [f64], stats: &mut StepStats) -> Result<(), StepError> {
        let mut counts = SolveCounts::default();
        let result = self.iterate(sys, t1, xb, vb, g, v, stats, &mut counts);
        stats.add_solves(&counts);
        x_out.copy_from_slice(&self.x);
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn iterate(&mut self, sys: &System, t1: f64, xb: &[f64], vb: &[f64], g: f64, v: &mut [f64], stats: &mut StepStats, counts: &mut SolveCounts) -> Result<(), StepError> {
        let (mut merit, mut scaled) = Self::residual(sys, t1, xb, vb, g, v, &mut self.x, &mut self.f, &mut self.r);
        stats.force_evals += 1;
        let vmax = |v: &[f64]| v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        let variational = sys.variational(t1, &self.x, v);
        let phi = |sys: &System, x: &[f64], v: &[f64]| -> f64 {
            let mut kin = 0.0;
            for i in 0..v.len() {
                if sys.mass.inv_m[i] != 0.0 {
                    kin += 0.5 * sys.mass.m[i] * (v[i] - vb[i]).powi(2);
                }
            }
            kin + sys.potential_and_dissipation(t1, x, v, g)
        };
        // the residual cannot be resolved below the round-off of the force evaluation
        let mut floor = 0.0f64;
        let mut phi0 = if variational { phi(sys, &self.x, v) } else { 0.0 };
        for it in 0..self.opts.newton_max_iter {
            if !merit.is_finite() {
                return Err(StepError::NonFinite);
            }
            if scaled <= (self.opts.newton_tol * (1.0 + vmax(v))).max(floor) {
                return Ok(());
            }
            stats.newton_iterations += 1;
            stats.jacobian_evals += 1;
            self.matrix.assemble(sys, t1, &self.x, v, self.opts.stiffness, g, g * g, None);
            floor = self.roundoff_floor(sys, g);
            self.solver.factor(&self.matrix, counts)?;
            for (o, &d) in self.r_free.iter_mut().zip(&self.matrix.dof_of) {
                *o = -self.r[d];
            }
            self.solver.solve(&self.matrix, &mut self.r_free, counts)?;
            self.matrix.scatter(&self.r_free, &mut self.dv);
            // backtracking line search on the incremental potential Phi, or on |M^-1/2 R|^2
            let slope: f64 = self.r.iter().zip(&self.dv).map(|(r, d)| r * d).sum();
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..12 {
                for i in 0..v.len() {
                    self.v_try[i] = v[i] + alpha * self.dv[i];
                }
                let (m_try, s_try) = Self::residual(sys, t1, xb, vb, g, &self.v_try, &mut self.x_try, &mut self.f, &mut self.r_try);
                stats.force_evals += 1;
                let phi_try = if variational && slope < 0.0 { phi(sys, &self.x_try, &self.v_try) } else { f64::NAN };
                let phi_ok = phi_try.is_finite() && phi_try <= phi0 + 1e-4 * alpha * slope;
                let res_ok = m_try.is_finite()
                    && m_try <= (1.0 - 1e-4 * alpha) * merit;
                if phi_ok || res_ok {
                    phi0 = if variational { if phi_try.is_finite() { phi_try } else { phi(sys, &self.x_try, &self.v_try) } } else { 0.0 };
                    v.copy_from_slice(&self.v_try);
                    std::mem::swap(&mut self.x, &mut self.x_try);
                    std::mem::swap(&mut self.r, &mut self.r_try);
                    merit = m_try;
                    scaled = s_try;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            let step_small = alpha * vmax(&self.dv) <= self.opts.newton_tol * (1.0 + vmax(v));
            if !accepted {
                if step_small {
                    // no further decrease is possible at this precision: converged to round-off
                    return Ok(());
                }
                return Err(StepError::NewtonNotConverged { iterations: it + 1, residual: scaled });
            }
            if step_small {
                return Ok(());
            }
        }
        if scaled <= (self.opts.newton_tol * (1.0 + vmax(v))).max(floor) {
            return Ok(());
        }
        Err(StepError::NewtonNotConverged { iterations: self.opts.newton_max_iter, residual: scaled })
    }
}
