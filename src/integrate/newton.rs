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
//! The Jacobian: with `--stiffness projected` (the default) each iteration uses the projected
//! element stiffness, which keeps `A` positive definite far from the solution; when an iteration
//! reduces the residual by less than a factor of 4 (the projection, e.g. of compressed springs in a
//! falling cloth, makes the Jacobian inexact and Newton linear), the next iterations use the exact
//! stiffness (factorized by LDL^T when indefinite), and go back to the projected one for the rest of
//! the solve if an exact step finds no descent. This changes only how fast Newton converges, not
//! the solution; the linearized step always uses the stiffness it is given.
//!
//! It stops when `max_i |R_i / m_i| <= max(atol + rtol max |v|, floor)`
//! ([`super::Options::newton_tolerance`]; `rtol = atol = newton_tol` unless set apart, today's
//! `newton_tol (1 + max |v|)`), `floor` the round-off level of the residual
//! (`roundoff_floor`), or when the update is that small; otherwise it fails with
//! `NewtonNotConverged` after `max_iter` iterations. A failed solve counts one `newton_failures`,
//! and its work stays in the step's statistics (the step's error carries them).
//!
//! One loop (`iterate`) runs every solve; what differs between the unconstrained solve and the
//! constrained one (the KKT system of [`KktRows`]) is its `Strategy`: the merit function, the
//! convergence test and the linear solve of each iteration (`Plain`: the implicit matrix and its
//! [`LinearSolver`], merit `Phi` or `|M^-1/2 R|^2`; `Constrained`: the KKT matrix, merit on
//! `(R, C)`).

use super::{IntegratorStats, Options, StepError};
use crate::constraint::rows::{border_rows, row_weights};
use crate::constraint::RowValues;
use crate::linalg::{BorderRows, ImplicitMatrix, KktMatrix, LinearSolver, SolveCounts, SolverKind};
use crate::model::Stiffness;
use crate::system::System;

/// One Newton problem `R(v) = M (v - vb) - g f(t1, xb (+) g v, v) = 0`, the constraints (if kept)
/// imposed at `xb (+) gc v`.
#[derive(Clone, Copy)]
struct Problem<'a> {
    sys: &'a System,
    t1: f64,
    xb: &'a [f64],
    vb: &'a [f64],
    g: f64,
    gc: f64,
}

impl Problem<'_> {
    /// `r = M (v - vb) - g f(t1, xb (+) g v, v)` with `x` set to `xb (+) g v`; returns the merit
    /// `sum r_i^2 / m_i` and the scaled residual `max |r_i / m_i|`.
    fn residual(&self, v: &[f64], x: &mut [f64], f: &mut [f64], r: &mut [f64]) -> (f64, f64) {
        let sys = self.sys;
        x.copy_from_slice(self.xb);
        sys.layout.advance(x, v, self.g);
        sys.force(self.t1, x, v, f);
        let mut merit = 0.0;
        let mut scaled = 0.0f64;
        for i in 0..v.len() {
            let im = sys.mass.inv_m[i];
            r[i] = if im == 0.0 {
                0.0
            } else {
                sys.mass.m[i] * (v[i] - self.vb[i]) - self.g * f[i]
            };
            merit += r[i] * r[i] * im;
            scaled = scaled.max((r[i] * im).abs());
        }
        (merit, scaled)
    }

    /// The incremental potential `Phi(v) = 1/2 (v - vb)^T M (v - vb) + U(x) + g Psi(x, v)`.
    fn phi(&self, x: &[f64], v: &[f64]) -> f64 {
        let sys = self.sys;
        let mut kin = 0.0;
        for i in 0..v.len() {
            if sys.mass.inv_m[i] != 0.0 {
                kin += 0.5 * sys.mass.m[i] * (v[i] - self.vb[i]).powi(2);
            }
        }
        kin + sys.potential_and_dissipation(self.t1, x, v, self.g)
    }
}

/// `max_i |a_i|`
#[inline]
fn vmax(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, a| m.max(a.abs()))
}

/// Round-off floor of the scaled residual (m/s): `R_i = m_i (v_i - vb_i) - g f_i` is computed
/// with an error of about `eps g K_ii |x|`, `K_ii = (A_ii - m_i)/g^2` the stiffness on the
/// diagonal. Without this floor a very stiff system (ks = 1e10 N/m on 1 g) could never meet an
/// absolute tolerance of 1e-10 m/s, and Newton would report a failure that is only round-off.
fn roundoff_floor(matrix: &ImplicitMatrix, x: &[f64], sys: &System, g: f64) -> f64 {
    let xscale = 1.0 + vmax(x);
    let mut floor = 0.0f64;
    for (i, &d) in matrix.dof_of.iter().enumerate() {
        let m = sys.mass.m[d];
        let k_g = (matrix.diag(i) - m).abs() / g;
        floor = floor.max(64.0 * f64::EPSILON * k_g * xscale / m);
    }
    floor
}

/// The iterate's vectors, shared by every strategy: `x = xb (+) g v`, the force `f`, the
/// residual `r`, the update `dv` and the line search's trial point.
struct Work {
    x: Vec<f64>,
    f: Vec<f64>,
    r: Vec<f64>,
    dv: Vec<f64>,
    v_try: Vec<f64>,
    x_try: Vec<f64>,
    r_try: Vec<f64>,
}

/// What one kind of Newton solve brings to [`iterate`]: its merit function (and convergence
/// test) and its linear solve.
trait Strategy {
    /// The stiffness of the next assembly.
    fn mode(&self, opts: &Options) -> Stiffness;
    /// Takes `(x, v)` with residual `r` (merit and scaled residual `rm`) as the current iterate.
    fn evaluate(&mut self, p: &Problem, x: &[f64], v: &[f64], r: &[f64], rm: (f64, f64));
    /// The current merit (a non-finite one fails the solve).
    fn merit(&self) -> f64;
    /// Whether the current iterate meets the tolerance `tolv` (m/s) above the residual floor.
    fn converged(&self, tolv: f64, floor: f64) -> bool;
    /// The residual a failure reports.
    fn residual(&self) -> f64;
    /// With `m` assembled at the current iterate: factorizes and solves for the update `w.dv`;
    /// returns the round-off floor of the residual.
    fn direction(
        &mut self,
        p: &Problem,
        m: &ImplicitMatrix,
        w: &mut Work,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError>;
    /// The trial point `(w.x_try, w.v_try)` at step `alpha`, with residual `w.r_try` (`rm`): when
    /// it decreases the merit, takes it as current (the strategy's own state) and returns true.
    fn try_step(&mut self, p: &Problem, w: &Work, alpha: f64, rm: (f64, f64)) -> bool;
    /// No step decreased the merit: whether to retry the iteration (another Jacobian).
    fn retry(&mut self) -> bool;
    /// Whether an accepted step below the tolerance ends the solve.
    fn small_step_converged(&self, tolv: f64) -> bool;
    /// After an accepted step that did not end the solve.
    fn after_step(&mut self, m: &ImplicitMatrix, opts: &Options);
}

/// Newton's loop: assemble, solve (the strategy's), backtrack (halving, at most 12 times) until
/// the strategy's merit decreases, until its convergence test holds.
#[allow(clippy::too_many_arguments)]
fn iterate<S: Strategy>(
    s: &mut S,
    p: &Problem,
    opts: &Options,
    m: &mut ImplicitMatrix,
    w: &mut Work,
    v: &mut [f64],
    stats: &mut IntegratorStats,
    counts: &mut SolveCounts,
) -> Result<(), StepError> {
    let rm = p.residual(v, &mut w.x, &mut w.f, &mut w.r);
    stats.force_evals += 1;
    s.evaluate(p, &w.x, v, &w.r, rm);
    // the residual cannot be resolved below the round-off of the force evaluation
    let mut floor = 0.0f64;
    for it in 0..opts.newton_max_iter {
        if !s.merit().is_finite() {
            return Err(StepError::NonFinite);
        }
        if s.converged(opts.newton_tolerance(vmax(v)), floor) {
            return Ok(());
        }
        stats.newton_iterations += 1;
        stats.jacobian_evals += 1;
        m.assemble(p.sys, p.t1, &w.x, v, s.mode(opts), p.g, p.g * p.g, None);
        floor = s.direction(p, m, w, counts)?;
        let (accepted, alpha) = line_search(s, p, w, v, stats);
        let tolv = opts.newton_tolerance(vmax(v));
        let step_small = alpha * vmax(&w.dv) <= tolv;
        if !accepted {
            if step_small {
                // no further decrease is possible at this precision: converged to round-off
                return Ok(());
            }
            if s.retry() {
                continue;
            }
            return Err(StepError::NewtonNotConverged {
                iterations: it + 1,
                residual: s.residual(),
            });
        }
        if step_small && s.small_step_converged(tolv) {
            return Ok(());
        }
        s.after_step(m, opts);
    }
    if s.converged(opts.newton_tolerance(vmax(v)), floor) {
        return Ok(());
    }
    Err(StepError::NewtonNotConverged {
        iterations: opts.newton_max_iter,
        residual: s.residual(),
    })
}

/// Backtracking from `v` along `w.dv`: returns whether a step was accepted (then `v`, `w.x` and
/// `w.r` are the new iterate's) and the last step length.
fn line_search<S: Strategy>(
    s: &mut S,
    p: &Problem,
    w: &mut Work,
    v: &mut [f64],
    stats: &mut IntegratorStats,
) -> (bool, f64) {
    let mut alpha = 1.0;
    for _ in 0..12 {
        for i in 0..v.len() {
            w.v_try[i] = v[i] + alpha * w.dv[i];
        }
        let rm = p.residual(&w.v_try, &mut w.x_try, &mut w.f, &mut w.r_try);
        stats.force_evals += 1;
        if s.try_step(p, w, alpha, rm) {
            v.copy_from_slice(&w.v_try);
            std::mem::swap(&mut w.x, &mut w.x_try);
            std::mem::swap(&mut w.r, &mut w.r_try);
            return (true, alpha);
        }
        alpha *= 0.5;
    }
    (false, alpha)
}

/// The unconstrained solve: the implicit matrix and its [`LinearSolver`]; a step is accepted
/// when the incremental potential `Phi` (variational forces) or the residual merit decreases by
/// Armijo; with projected stiffness, slow convergence switches to the exact Jacobian (see the
/// module documentation).
struct Plain<'a> {
    solver: &'a mut LinearSolver,
    r_free: &'a mut [f64],
    variational: bool,
    merit: f64,
    scaled: f64,
    phi0: f64,
    slope: f64,
    scaled_before: f64,
    use_exact: bool,
    exact_failed: bool,
}

impl<'a> Plain<'a> {
    fn new(solver: &'a mut LinearSolver, r_free: &'a mut [f64], variational: bool) -> Self {
        Plain {
            solver,
            r_free,
            variational,
            merit: 0.0,
            scaled: 0.0,
            phi0: 0.0,
            slope: 0.0,
            scaled_before: 0.0,
            use_exact: false,
            exact_failed: false,
        }
    }
}

impl Strategy for Plain<'_> {
    fn mode(&self, opts: &Options) -> Stiffness {
        if self.use_exact {
            Stiffness::Exact
        } else {
            opts.stiffness
        }
    }
    fn evaluate(&mut self, p: &Problem, x: &[f64], v: &[f64], _r: &[f64], rm: (f64, f64)) {
        (self.merit, self.scaled) = rm;
        self.phi0 = if self.variational { p.phi(x, v) } else { 0.0 };
    }
    fn merit(&self) -> f64 {
        self.merit
    }
    fn converged(&self, tolv: f64, floor: f64) -> bool {
        self.scaled <= tolv.max(floor)
    }
    fn residual(&self) -> f64 {
        self.scaled
    }
    fn direction(
        &mut self,
        p: &Problem,
        m: &ImplicitMatrix,
        w: &mut Work,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        let floor = roundoff_floor(m, &w.x, p.sys, p.g);
        self.solver.factor(m, counts)?;
        self.scaled_before = self.scaled;
        for (o, &d) in self.r_free.iter_mut().zip(&m.dof_of) {
            *o = -w.r[d];
        }
        self.solver.solve(m, self.r_free, counts)?;
        m.scatter(self.r_free, &mut w.dv);
        // the line search is on the incremental potential Phi, or on |M^-1/2 R|^2
        self.slope = w.r.iter().zip(&w.dv).map(|(r, d)| r * d).sum();
        Ok(floor)
    }
    fn try_step(&mut self, p: &Problem, w: &Work, alpha: f64, rm: (f64, f64)) -> bool {
        let (m_try, s_try) = rm;
        let phi_try = if self.variational && self.slope < 0.0 {
            p.phi(&w.x_try, &w.v_try)
        } else {
            f64::NAN
        };
        let phi_ok = phi_try.is_finite() && phi_try <= self.phi0 + 1e-4 * alpha * self.slope;
        let res_ok = m_try.is_finite() && m_try <= (1.0 - 1e-4 * alpha) * self.merit;
        if !(phi_ok || res_ok) {
            return false;
        }
        self.phi0 = if !self.variational {
            0.0
        } else if phi_try.is_finite() {
            phi_try
        } else {
            p.phi(&w.x_try, &w.v_try)
        };
        (self.merit, self.scaled) = (m_try, s_try);
        true
    }
    fn retry(&mut self) -> bool {
        // the exact (possibly indefinite) Jacobian gave no descent: back to projected
        let retry = self.use_exact;
        if retry {
            self.use_exact = false;
            self.exact_failed = true;
        }
        retry
    }
    fn small_step_converged(&self, _tolv: f64) -> bool {
        true
    }
    fn after_step(&mut self, m: &ImplicitMatrix, opts: &Options) {
        if opts.stiffness == Stiffness::Projected
            && !self.use_exact
            && !self.exact_failed
            && m.symmetric
            && matches!(self.solver, LinearSolver::Direct(_))
            && self.scaled > 0.25 * self.scaled_before
        {
            self.use_exact = true;
        }
    }
}

/// The velocity-level constraint rows of a constrained Newton solve (the KKT system).
///
/// With hard constraints `C(x) = 0` kept inside the implicit step, the unknowns are the velocity
/// `v` and the constraint impulses `mu` (N s for a rod), the constraint is imposed at the
/// position `xc = xb (+) gc v` the step ends on (`gc = g` for backward Euler and BDF2, `gc = h`
/// for the midpoint rule, whose Newton unknown is the midpoint velocity), and its force acts
/// along the normals at the point `x = xb (+) g v` where the forces are evaluated:
///
/// ```text
/// R(v, mu) = M (v - vb) - g f(x, v) - J(x)^T mu = 0,       C(xc) = 0
/// ```
/// For backward Euler and BDF2 `x = xc`. For the midpoint rule the force along the midpoint
/// normals `J(xm)` keeps the scheme symmetric in time (a constraint force along the end normals
/// `J(x1)` dissipates energy at a rate O(h): it has a component against the motion).
/// Each iteration solves, with `R0 = M (v - vb) - g f` (the residual without constraint force),
/// `J` at `x` and `C` at `xc`,
///
/// ```text
/// [ A   J^T  ] [ dv     ]   [ -R0              ]    C(xc + gc dv) ~ C + gc J dv = 0,
/// [ J  -eps I] [ -mu_new] = [ -C / gc + eps mu ]    so J dv = -C/gc: the drift of C is corrected
/// ```
/// (the lower rows are `J dv + eps (mu_new - mu) = -C/gc`, in increments of `mu`, so that at the
/// fixed point `dv = 0, mu_new = mu` the condition holds exactly: with `-C/gc` alone the
/// compliance `eps` of [`KktMatrix`] biased the solution to `C = -gc eps mu`, about 1e-13 m on a
/// 1 kg pendulum at h = 0.01, a scaled residual of 1e-11 m/s that a tolerance below it never
/// reached)
/// (the linearization of the position-level condition, not `J v = 0`, so that constraint drift
/// does not accumulate; for the midpoint rule `J(xm)` stands in for `J(x1)` in the lower block,
/// which keeps the matrix symmetric and costs a linear rate `~ |v| h / (2 l)` of convergence, the
/// angle between the two normals, since the residuals are exact), then line-searches `(v, mu) += alpha (dv, mu_new - mu)` on the merit
/// `sum_i R_i^2 / m_i + sum_r (C_r / gc)^2 / (J_r W J_r^T)` (both in kg m^2/s^2). The derivative of
/// `J^T mu` with respect to `v` (the constraints' geometric stiffness, `gc sum mu_r H_r`) is left
/// out of `A`: it is of relative size `g^2 |lambda| / (m l)`, so Newton converges linearly at that
/// rate (two to four iterations at the steps of interest). It stops when both
/// `max |R_i / m_i|` and `max |C_r| / gc` are below `atol + rtol max |v|` or their round-off
/// floors: for `R`, the plain floor (`roundoff_floor`) plus the constraint force's
/// `64 eps max_i |(J^T mu)_i| / m_i` (`R = R0 - J^T mu` cancels near the solution); for `C`,
/// `64 eps (1 + max |xc|) / gc` (the evaluation of `C` at positions of size `|xc|`).
pub struct KktRows {
    /// the bordered matrix and its factorization
    pub kkt: KktMatrix,
    /// the rows as the KKT matrix's plain data
    border: BorderRows,
    /// the rows at the current iterate and at the line search's trial point
    now: RowPoint,
    trial: RowPoint,
    z: Vec<f64>,
    /// the impulses of the last step (N s); a warm start for the next
    pub mu: Vec<f64>,
    mu_new: Vec<f64>,
    mu_try: Vec<f64>,
    w: Vec<f64>,
    jt: Vec<f64>,
}

/// The constraint rows at one iterate: `J` (and `C`) at the force point `x`, `C` at `xc`.
struct RowPoint {
    vals: RowValues,
    cvals: RowValues,
    xc: Vec<f64>,
}

impl RowPoint {
    /// `J` at `x` and `C` at `xc = xb (+) gc v` (the same point unless `gc != g`).
    fn eval(&mut self, p: &Problem, x: &[f64], v: &[f64]) {
        let set = &p.sys.constraints;
        set.eval(x, None, &mut self.vals);
        if p.gc != p.g {
            self.xc.copy_from_slice(p.xb);
            p.sys.layout.advance(&mut self.xc, v, p.gc);
            set.eval(&self.xc, None, &mut self.cvals);
        } else {
            self.xc.copy_from_slice(x);
        }
    }
    /// `C` at `xc`.
    fn c(&self, p: &Problem) -> &[f64] {
        if p.gc != p.g {
            &self.cvals.c
        } else {
            &self.vals.c
        }
    }
}

impl KktRows {
    fn new(sys: &System, matrix: &ImplicitMatrix) -> Result<Self, StepError> {
        let set = &sys.constraints;
        let (m, nx, nv) = (set.n_rows(), sys.layout.nx(), sys.nv());
        let border = border_rows(set);
        let point = || RowPoint {
            vals: set.values(),
            cvals: set.values(),
            xc: vec![0.0; nx],
        };
        Ok(KktRows {
            kkt: KktMatrix::new(matrix, &border)?,
            border,
            now: point(),
            trial: point(),
            z: vec![0.0; matrix.n() + m],
            mu: vec![0.0; m],
            mu_new: vec![0.0; m],
            mu_try: vec![0.0; m],
            w: vec![0.0; m],
            jt: vec![0.0; nv],
        })
    }

    /// Round-off floor of the constraint force in the scaled residual (m/s):
    /// `64 eps max_i |(J^T mu)_i| / m_i` (`J` at the current iterate). Near the solution
    /// `R_i = R0_i - (J^T mu)_i` is the difference of two nearly equal terms, each computed to a
    /// relative `eps`.
    fn force_floor(&mut self, sys: &System) -> f64 {
        self.jt.iter_mut().for_each(|a| *a = 0.0);
        sys.constraints.add_jt(&self.now.vals, &self.mu, &mut self.jt);
        let inv_m = &sys.mass.inv_m;
        let max = self
            .jt
            .iter()
            .zip(inv_m)
            .fold(0.0f64, |m, (f, im)| m.max((f * im).abs()));
        64.0 * f64::EPSILON * max
    }

    /// The constrained merit at the current (`trial` false) or trial point: `(merit,
    /// max |R_i / m_i|, max |C_r| / gc)` with `R = r0 - J^T mu`.
    fn merit(&mut self, p: &Problem, r0: &[f64], trial: bool) -> (f64, f64, f64) {
        let (pt, mu) = if trial {
            (&self.trial, &self.mu_try)
        } else {
            (&self.now, &self.mu)
        };
        let inv_m = &p.sys.mass.inv_m;
        self.jt.iter_mut().for_each(|a| *a = 0.0);
        p.sys.constraints.add_jt(&pt.vals, mu, &mut self.jt);
        let (mut merit, mut sr, mut sc) = (0.0, 0.0f64, 0.0f64);
        for i in 0..r0.len() {
            let im = inv_m[i];
            if im != 0.0 {
                let r = r0[i] - self.jt[i];
                merit += r * r * im;
                sr = sr.max((r * im).abs());
            }
        }
        row_weights(&self.border, &pt.vals.jac, inv_m, &mut self.w);
        for (r, &c) in pt.c(p).iter().enumerate() {
            if self.w[r] > 0.0 {
                let e = c / p.gc;
                merit += e * e / self.w[r];
                sc = sc.max(e.abs());
            }
        }
        (merit, sr, sc)
    }
}

/// The constrained solve on `(v, mu)` with the KKT system (see [`KktRows`]).
struct Constrained<'a> {
    rows: &'a mut KktRows,
    gc: f64,
    merit: f64,
    sr: f64,
    sc: f64,
}

impl Constrained<'_> {
    /// Round-off floor of `max |C_r| / gc` at the current iterate.
    fn cfloor(&self) -> f64 {
        64.0 * f64::EPSILON * (1.0 + vmax(&self.rows.now.xc)) / self.gc
    }
}

impl Strategy for Constrained<'_> {
    fn mode(&self, opts: &Options) -> Stiffness {
        opts.stiffness
    }
    fn evaluate(&mut self, p: &Problem, x: &[f64], v: &[f64], r: &[f64], _rm: (f64, f64)) {
        self.rows.now.eval(p, x, v);
        (self.merit, self.sr, self.sc) = self.rows.merit(p, r, false);
    }
    fn merit(&self) -> f64 {
        self.merit
    }
    fn converged(&self, tolv: f64, floor: f64) -> bool {
        self.sr <= tolv.max(floor) && self.sc <= tolv.max(self.cfloor())
    }
    fn residual(&self) -> f64 {
        self.sr.max(self.sc)
    }
    fn direction(
        &mut self,
        p: &Problem,
        m: &ImplicitMatrix,
        w: &mut Work,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        let rows = &mut *self.rows;
        let floor = roundoff_floor(m, &w.x, p.sys, p.g) + rows.force_floor(p.sys);
        rows.kkt.fill(m, &rows.now.vals.jac, &p.sys.mass.inv_m);
        counts.factorizations += 1;
        rows.kkt.factor()?;
        let n = m.n();
        for (o, &d) in rows.z[..n].iter_mut().zip(&m.dof_of) {
            *o = -w.r[d];
        }
        // the lower rows in increments of mu: J dv + eps (mu_new - mu) = -C/gc, so that the
        // compliance eps of the matrix does not bias the solution (C = -gc eps mu)
        let eps = rows.kkt.eps;
        for (r, &c) in rows.now.c(p).iter().enumerate() {
            rows.z[n + r] = -c / p.gc + eps * rows.mu[r];
        }
        counts.solves += 1;
        rows.kkt.solve(&mut rows.z)?;
        m.scatter(&rows.z[..n], &mut w.dv);
        for (mu, z) in rows.mu_new.iter_mut().zip(&rows.z[n..]) {
            *mu = -z;
        }
        Ok(floor)
    }
    fn try_step(&mut self, p: &Problem, w: &Work, alpha: f64, _rm: (f64, f64)) -> bool {
        let rows = &mut *self.rows;
        for r in 0..rows.mu.len() {
            rows.mu_try[r] = rows.mu[r] + alpha * (rows.mu_new[r] - rows.mu[r]);
        }
        rows.trial.eval(p, &w.x_try, &w.v_try);
        let (m_try, sr_try, sc_try) = rows.merit(p, &w.r_try, true);
        if !(m_try.is_finite() && m_try <= (1.0 - 1e-4 * alpha) * self.merit) {
            return false;
        }
        std::mem::swap(&mut rows.now, &mut rows.trial);
        std::mem::swap(&mut rows.mu, &mut rows.mu_try);
        (self.merit, self.sr, self.sc) = (m_try, sr_try, sc_try);
        true
    }
    fn retry(&mut self) -> bool {
        false
    }
    fn small_step_converged(&self, tolv: f64) -> bool {
        self.sc <= tolv.max(self.cfloor())
    }
    fn after_step(&mut self, _m: &ImplicitMatrix, _opts: &Options) {}
}

/// Newton's method with its matrix, factorization and scratch vectors.
pub struct Newton {
    /// the system matrix `A` (pattern built once)
    pub matrix: ImplicitMatrix,
    /// the linear solver bound to its pattern
    pub solver: LinearSolver,
    opts: Options,
    work: Work,
    r_free: Vec<f64>,
    /// the constraint rows, when the hard constraints are kept inside the step (the KKT system)
    pub rows: Option<Box<KktRows>>,
}

impl Newton {
    /// Whether the linear solver runs on several threads (`SolverSettings::parallel`).
    pub fn parallel(&self) -> bool {
        self.opts.solver.parallel
    }

    /// Builds the matrix pattern and the solver for `sys`; with `kkt` (and hard constraints) also
    /// the bordered KKT matrix of the constraint rows, its ordering and symbolic factorization.
    pub fn new(sys: &System, opts: &Options, kkt: bool) -> Result<Self, StepError> {
        let kkt = kkt && !sys.constraints.is_empty();
        if kkt && opts.solver.kind == SolverKind::Cg {
            return Err(crate::constraint::ConstraintError::KktNeedsDirect.into());
        }
        let matrix = ImplicitMatrix::new(sys, opts.stiffness)?;
        let solver = LinearSolver::new(&matrix, opts.solver)?;
        let rows = if kkt {
            Some(Box::new(KktRows::new(sys, &matrix)?))
        } else {
            None
        };
        let (nx, nv, n) = (sys.layout.nx(), sys.nv(), matrix.n());
        Ok(Newton {
            matrix,
            solver,
            opts: *opts,
            work: Work {
                x: vec![0.0; nx],
                f: vec![0.0; nv],
                r: vec![0.0; nv],
                dv: vec![0.0; nv],
                v_try: vec![0.0; nv],
                x_try: vec![0.0; nx],
                r_try: vec![0.0; nv],
            },
            r_free: vec![0.0; n],
            rows,
        })
    }

    /// Whether the hard constraints are solved inside (the KKT system).
    pub fn constrained(&self) -> bool {
        self.rows.is_some()
    }

    /// Solves `R(v) = 0` starting from the guess in `v`; leaves the solution in `v` and the
    /// position `xb (+) g v` in `x_out`. With the constraint rows ([`KktRows`]) the constraints
    /// are imposed at `xb (+) gc v`.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        gc: f64,
        v: &mut [f64],
        x_out: &mut [f64],
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        let mut counts = SolveCounts::default();
        let p = Problem {
            sys,
            t1,
            xb,
            vb,
            g,
            gc,
        };
        let Newton {
            matrix,
            solver,
            opts,
            work,
            r_free,
            rows,
        } = self;
        let result = match rows.as_deref_mut() {
            Some(rows) => {
                let mut s = Constrained {
                    rows,
                    gc,
                    merit: 0.0,
                    sr: 0.0,
                    sc: 0.0,
                };
                iterate(&mut s, &p, opts, matrix, work, v, stats, &mut counts)
            }
            None => {
                let mut s = Plain::new(solver, r_free, sys.variational());
                iterate(&mut s, &p, opts, matrix, work, v, stats, &mut counts)
            }
        };
        stats.add_solves(&counts);
        if result.is_err() {
            stats.newton_failures += 1;
        }
        x_out.copy_from_slice(&work.x);
        result
    }

    /// One linear solve of the assembled system for the linearized step from `(x0, v0)` with step
    /// `h`: `rhs` (free coordinates) holds `h (f0 + h dfdx v0)` and becomes `dv`. With the
    /// constraint rows it solves the KKT system with the row targets
    /// `J dv = -(C0 / h + J v0 + h/2 Jdot v0)` (so that `C(x0 + h (v0 + dv)) = O(h^3)`; the
    /// curvature term `h/2 v0^T H v0` makes the linearized target second order).
    pub fn linear_solve(
        &mut self,
        sys: &System,
        x0: &[f64],
        v0: &[f64],
        h: f64,
        rhs: &mut [f64],
        counts: &mut SolveCounts,
    ) -> Result<(), StepError> {
        let Some(rows) = self.rows.as_deref_mut() else {
            self.solver.factor(&self.matrix, counts)?;
            self.solver.solve(&self.matrix, rhs, counts)?;
            return Ok(());
        };
        let vals = &mut rows.now.vals;
        sys.constraints.eval(x0, Some(v0), vals);
        rows.kkt.fill(&self.matrix, &vals.jac, &sys.mass.inv_m);
        counts.factorizations += 1;
        rows.kkt.factor()?;
        let n = self.matrix.n();
        rows.z[..n].copy_from_slice(rhs);
        for r in 0..rows.mu.len() {
            rows.z[n + r] = -(vals.c[r] / h + vals.cdot[r] + 0.5 * h * vals.jdot_v[r]);
        }
        counts.solves += 1;
        rows.kkt.solve(&mut rows.z)?;
        rhs.copy_from_slice(&rows.z[..n]);
        for r in 0..rows.mu.len() {
            rows.mu[r] = -rows.z[n + r];
        }
        Ok(())
    }
}
