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
//! ([`Newton::roundoff_floor`]), or when the update is that small; otherwise it fails with
//! `NewtonNotConverged` after `max_iter` iterations. A failed solve counts one `newton_failures`,
//! and its work stays in the step's statistics (the step's error carries them).

use super::{IntegratorStats as StepStats, Options, StepError}; // MERGE: linalg's file; rename to IntegratorStats
use crate::constraint::{ConstraintSet, RowValues, JAC_STRIDE};
use crate::linalg::{ImplicitMatrix, KktMatrix, LinearSolver, SolveCounts, SolverKind};
use crate::model::soft::Condition;
use crate::model::Stiffness;
use crate::system::System;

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
/// floors: for `R`, the plain floor ([`Newton::roundoff_floor`]) plus the constraint force's
/// `64 eps max_i |(J^T mu)_i| / m_i` (`R = R0 - J^T mu` cancels near the solution); for `C`,
/// `64 eps (1 + max |xc|) / gc` (the evaluation of `C` at positions of size `|xc|`).
pub struct KktRows {
    /// the bordered matrix and its factorization
    pub kkt: KktMatrix,
    vals: RowValues,
    vals_try: RowValues,
    cvals: RowValues,
    cvals_try: RowValues,
    xc: Vec<f64>,
    xc_try: Vec<f64>,
    z: Vec<f64>,
    /// the impulses of the last step (N s); a warm start for the next
    pub mu: Vec<f64>,
    mu_new: Vec<f64>,
    mu_try: Vec<f64>,
    w: Vec<f64>,
    jt: Vec<f64>,
}

impl KktRows {
    fn new(sys: &System, matrix: &ImplicitMatrix) -> Result<Self, StepError> {
        let set = &sys.constraints;
        let (m, nx, nv) = (set.n_rows(), sys.layout.nx(), sys.nv());
        Ok(KktRows {
            kkt: KktMatrix::new(matrix, set)?,
            vals: set.values(),
            vals_try: set.values(),
            cvals: set.values(),
            cvals_try: set.values(),
            xc: vec![0.0; nx],
            xc_try: vec![0.0; nx],
            z: vec![0.0; matrix.n() + m],
            mu: vec![0.0; m],
            mu_new: vec![0.0; m],
            mu_try: vec![0.0; m],
            w: vec![0.0; m],
            jt: vec![0.0; nv],
        })
    }
}

/// `w_r = J_r W J_r^T` for every row of `vals`.
fn row_weights(set: &ConstraintSet, vals: &RowValues, inv_m: &[f64], w: &mut [f64]) {
    let d = set.dim;
    for (e, it) in set.items.iter().enumerate() {
        let k = it.particles().len() * d;
        let jac = &vals.jac[e * JAC_STRIDE..];
        for r in 0..it.rows() {
            let mut s = 0.0;
            for (lp, &p) in it.particles().iter().enumerate() {
                for a in 0..d {
                    s += jac[r * k + lp * d + a].powi(2) * inv_m[p * d + a];
                }
            }
            w[set.offset(e) + r] = s;
        }
    }
}

/// Round-off floor of the constraint force in the scaled residual (m/s):
/// `64 eps max_i |(J^T mu)_i| / m_i`. Near the solution `R_i = R0_i - (J^T mu)_i` is the difference
/// of two nearly equal terms, each computed to a relative `eps`; `jt` is scratch.
fn force_floor(sys: &System, vals: &RowValues, mu: &[f64], jt: &mut [f64]) -> f64 {
    jt.iter_mut().for_each(|a| *a = 0.0);
    sys.constraints.add_jt(vals, mu, jt);
    let inv_m = &sys.mass.inv_m;
    let max = jt
        .iter()
        .zip(inv_m)
        .fold(0.0f64, |m, (f, im)| m.max((f * im).abs()));
    64.0 * f64::EPSILON * max
}

/// The constrained merit at one iterate: `(merit, max |R_i / m_i|, max |C_r| / gc)` with
/// `R = r0 - J^T mu` (`J` from `vals`, `jt` scratch) and the values `c` of the conditions.
#[allow(clippy::too_many_arguments)]
fn kkt_merit(
    sys: &System,
    r0: &[f64],
    vals: &RowValues,
    c: &[f64],
    mu: &[f64],
    gc: f64,
    w: &mut [f64],
    jt: &mut [f64],
) -> (f64, f64, f64) {
    let set = &sys.constraints;
    let inv_m = &sys.mass.inv_m;
    jt.iter_mut().for_each(|a| *a = 0.0);
    set.add_jt(vals, mu, jt);
    let (mut merit, mut sr, mut sc) = (0.0, 0.0f64, 0.0f64);
    for i in 0..r0.len() {
        let im = inv_m[i];
        if im != 0.0 {
            let r = r0[i] - jt[i];
            merit += r * r * im;
            sr = sr.max((r * im).abs());
        }
    }
    row_weights(set, vals, inv_m, w);
    for (r, &c) in c.iter().enumerate() {
        if w[r] > 0.0 {
            let e = c / gc;
            merit += e * e / w[r];
            sc = sc.max(e.abs());
        }
    }
    (merit, sr, sc)
}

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
            x: vec![0.0; nx],
            f: vec![0.0; nv],
            r: vec![0.0; nv],
            r_free: vec![0.0; n],
            dv: vec![0.0; nv],
            v_try: vec![0.0; nv],
            x_try: vec![0.0; nx],
            r_try: vec![0.0; nv],
            rows,
        })
    }

    /// Whether the hard constraints are solved inside (the KKT system).
    pub fn constrained(&self) -> bool {
        self.rows.is_some()
    }

    /// `r = M (v - vb) - g f(t1, xb (+) g v, v)` with `x` set to `xb (+) g v`; returns the merit
    /// `sum r_i^2 / m_i` and the scaled residual `max |r_i / m_i|`.
    #[allow(clippy::too_many_arguments)]
    fn residual(
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        v: &[f64],
        x: &mut [f64],
        f: &mut [f64],
        r: &mut [f64],
    ) -> (f64, f64) {
        x.copy_from_slice(xb);
        sys.layout.advance(x, v, g);
        sys.force(t1, x, v, f);
        let mut merit = 0.0;
        let mut scaled = 0.0f64;
        for i in 0..v.len() {
            let im = sys.mass.inv_m[i];
            r[i] = if im == 0.0 {
                0.0
            } else {
                sys.mass.m[i] * (v[i] - vb[i]) - g * f[i]
            };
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
        Self::floor_of(&self.matrix, &self.x, sys, g)
    }

    fn floor_of(matrix: &ImplicitMatrix, x: &[f64], sys: &System, g: f64) -> f64 {
        let xscale = 1.0 + x.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        let mut floor = 0.0f64;
        for (i, &d) in matrix.dof_of.iter().enumerate() {
            let m = sys.mass.m[d];
            let k_g = (matrix.diag(i) - m).abs() / g;
            floor = floor.max(64.0 * f64::EPSILON * k_g * xscale / m);
        }
        floor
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
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        let mut counts = SolveCounts::default();
        let result = if self.rows.is_some() {
            self.iterate_kkt(sys, t1, xb, vb, g, gc, v, stats, &mut counts)
        } else {
            self.iterate(sys, t1, xb, vb, g, v, stats, &mut counts)
        };
        stats.add_solves(&counts);
        if result.is_err() {
            stats.newton_failures += 1;
        }
        x_out.copy_from_slice(&self.x);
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
        let set = &sys.constraints;
        set.eval(x0, Some(v0), &mut rows.vals);
        rows.kkt.fill(&self.matrix, &rows.vals, &sys.mass.inv_m);
        counts.factorizations += 1;
        rows.kkt.factor()?;
        let n = self.matrix.n();
        rows.z[..n].copy_from_slice(rhs);
        for r in 0..set.n_rows() {
            rows.z[n + r] = -(rows.vals.c[r] / h + rows.vals.cdot[r] + 0.5 * h * rows.vals.jdot_v[r]);
        }
        counts.solves += 1;
        rows.kkt.solve(&mut rows.z)?;
        rhs.copy_from_slice(&rows.z[..n]);
        for r in 0..set.n_rows() {
            rows.mu[r] = -rows.z[n + r];
        }
        Ok(())
    }

    /// Newton on `(v, mu)` with the KKT system (see [`KktRows`]).
    #[allow(clippy::too_many_arguments)]
    fn iterate_kkt(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        gc: f64,
        v: &mut [f64],
        stats: &mut StepStats,
        counts: &mut SolveCounts,
    ) -> Result<(), StepError> {
        let rows = self.rows.as_deref_mut().expect("constrained");
        let set = &sys.constraints;
        let inv_m = &sys.mass.inv_m;
        let n = self.matrix.n();
        let m = set.n_rows();
        let vmax = |v: &[f64]| v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        let xc_at = |xc: &mut [f64], v: &[f64]| {
            xc.copy_from_slice(xb);
            sys.layout.advance(xc, v, gc);
        };
        let cfloor = |xc: &[f64]| 64.0 * f64::EPSILON * (1.0 + vmax(xc)) / gc;
        // J at x (the force point), C at xc (the step's end; the same point unless gc != g)
        let split = gc != g;
        Self::residual(sys, t1, xb, vb, g, v, &mut self.x, &mut self.f, &mut self.r);
        stats.force_evals += 1;
        set.eval(&self.x, None, &mut rows.vals);
        if split {
            xc_at(&mut rows.xc, v);
            set.eval(&rows.xc, None, &mut rows.cvals);
        } else {
            rows.xc.copy_from_slice(&self.x);
        }
        let c_now = if split { &rows.cvals.c } else { &rows.vals.c };
        let (mut merit, mut sr, mut sc) = kkt_merit(
            sys,
            &self.r,
            &rows.vals,
            c_now,
            &rows.mu,
            gc,
            &mut rows.w,
            &mut rows.jt,
        );
        let mut floor = 0.0f64;
        for it in 0..self.opts.newton_max_iter {
            if !merit.is_finite() {
                return Err(StepError::NonFinite);
            }
            let tolv = self.opts.newton_tolerance(vmax(v));
            if sr <= tolv.max(floor) && sc <= tolv.max(cfloor(&rows.xc)) {
                return Ok(());
            }
            stats.newton_iterations += 1;
            stats.jacobian_evals += 1;
            self.matrix
                .assemble(sys, t1, &self.x, v, self.opts.stiffness, g, g * g, None);
            floor = Self::floor_of(&self.matrix, &self.x, sys, g)
                + force_floor(sys, &rows.vals, &rows.mu, &mut rows.jt);
            rows.kkt.fill(&self.matrix, &rows.vals, inv_m);
            counts.factorizations += 1;
            rows.kkt.factor()?;
            for (o, &d) in rows.z[..n].iter_mut().zip(&self.matrix.dof_of) {
                *o = -self.r[d];
            }
            // the lower rows in increments of mu: J dv + eps (mu_new - mu) = -C/gc, so that the
            // compliance eps of the matrix does not bias the solution (C = -gc eps mu)
            let eps = rows.kkt.eps;
            for r in 0..m {
                let c = if split { rows.cvals.c[r] } else { rows.vals.c[r] };
                rows.z[n + r] = -c / gc + eps * rows.mu[r];
            }
            counts.solves += 1;
            rows.kkt.solve(&mut rows.z)?;
            self.matrix.scatter(&rows.z[..n], &mut self.dv);
            for r in 0..m {
                rows.mu_new[r] = -rows.z[n + r];
            }
            // backtracking on the constrained residual merit
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..12 {
                for i in 0..v.len() {
                    self.v_try[i] = v[i] + alpha * self.dv[i];
                }
                for r in 0..m {
                    rows.mu_try[r] = rows.mu[r] + alpha * (rows.mu_new[r] - rows.mu[r]);
                }
                Self::residual(
                    sys,
                    t1,
                    xb,
                    vb,
                    g,
                    &self.v_try,
                    &mut self.x_try,
                    &mut self.f,
                    &mut self.r_try,
                );
                stats.force_evals += 1;
                set.eval(&self.x_try, None, &mut rows.vals_try);
                if split {
                    xc_at(&mut rows.xc_try, &self.v_try);
                    set.eval(&rows.xc_try, None, &mut rows.cvals_try);
                } else {
                    rows.xc_try.copy_from_slice(&self.x_try);
                }
                let c_try = if split {
                    &rows.cvals_try.c
                } else {
                    &rows.vals_try.c
                };
                let (m_try, sr_try, sc_try) = kkt_merit(
                    sys,
                    &self.r_try,
                    &rows.vals_try,
                    c_try,
                    &rows.mu_try,
                    gc,
                    &mut rows.w,
                    &mut rows.jt,
                );
                if m_try.is_finite() && m_try <= (1.0 - 1e-4 * alpha) * merit {
                    v.copy_from_slice(&self.v_try);
                    std::mem::swap(&mut self.x, &mut self.x_try);
                    std::mem::swap(&mut self.r, &mut self.r_try);
                    std::mem::swap(&mut rows.xc, &mut rows.xc_try);
                    std::mem::swap(&mut rows.vals, &mut rows.vals_try);
                    std::mem::swap(&mut rows.cvals, &mut rows.cvals_try);
                    std::mem::swap(&mut rows.mu, &mut rows.mu_try);
                    (merit, sr, sc) = (m_try, sr_try, sc_try);
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            let step_small = alpha * vmax(&self.dv) <= self.opts.newton_tolerance(vmax(v));
            if !accepted {
                if step_small {
                    return Ok(());
                }
                return Err(StepError::NewtonNotConverged {
                    iterations: it + 1,
                    residual: sr.max(sc),
                });
            }
            if step_small && sc <= (self.opts.newton_tolerance(vmax(v))).max(cfloor(&rows.xc)) {
                return Ok(());
            }
        }
        let tolv = self.opts.newton_tolerance(vmax(v));
        if sr <= tolv.max(floor) && sc <= tolv.max(cfloor(&rows.xc)) {
            return Ok(());
        }
        Err(StepError::NewtonNotConverged {
            iterations: self.opts.newton_max_iter,
            residual: sr.max(sc),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn iterate(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        v: &mut [f64],
        stats: &mut StepStats,
        counts: &mut SolveCounts,
    ) -> Result<(), StepError> {
        let (mut merit, mut scaled) =
            Self::residual(sys, t1, xb, vb, g, v, &mut self.x, &mut self.f, &mut self.r);
        stats.force_evals += 1;
        let vmax = |v: &[f64]| v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        let variational = sys.variational();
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
        // with projected stiffness, switch to the exact Jacobian when convergence is slow and the
        // exact matrix is positive definite (see the module documentation)
        let mut use_exact = false;
        let mut exact_failed = false;
        for it in 0..self.opts.newton_max_iter {
            if !merit.is_finite() {
                return Err(StepError::NonFinite);
            }
            if scaled <= (self.opts.newton_tolerance(vmax(v))).max(floor) {
                return Ok(());
            }
            stats.newton_iterations += 1;
            stats.jacobian_evals += 1;
            let mode = if use_exact {
                Stiffness::Exact
            } else {
                self.opts.stiffness
            };
            self.matrix.assemble(sys, t1, &self.x, v, mode, g, g * g, None);
            floor = self.roundoff_floor(sys, g);
            self.solver.factor(&self.matrix, counts)?;
            let scaled_before = scaled;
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
                let (m_try, s_try) = Self::residual(
                    sys,
                    t1,
                    xb,
                    vb,
                    g,
                    &self.v_try,
                    &mut self.x_try,
                    &mut self.f,
                    &mut self.r_try,
                );
                stats.force_evals += 1;
                let phi_try = if variational && slope < 0.0 {
                    phi(sys, &self.x_try, &self.v_try)
                } else {
                    f64::NAN
                };
                let phi_ok = phi_try.is_finite() && phi_try <= phi0 + 1e-4 * alpha * slope;
                let res_ok = m_try.is_finite() && m_try <= (1.0 - 1e-4 * alpha) * merit;
                if phi_ok || res_ok {
                    phi0 = if variational {
                        if phi_try.is_finite() {
                            phi_try
                        } else {
                            phi(sys, &self.x_try, &self.v_try)
                        }
                    } else {
                        0.0
                    };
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
            let step_small = alpha * vmax(&self.dv) <= self.opts.newton_tolerance(vmax(v));
            if !accepted {
                if step_small {
                    // no further decrease is possible at this precision: converged to round-off
                    return Ok(());
                }
                if use_exact {
                    // the exact (possibly indefinite) Jacobian gave no descent: back to projected
                    use_exact = false;
                    exact_failed = true;
                    continue;
                }
                return Err(StepError::NewtonNotConverged {
                    iterations: it + 1,
                    residual: scaled,
                });
            }
            if step_small {
                return Ok(());
            }
            if self.opts.stiffness == Stiffness::Projected
                && !use_exact
                && !exact_failed
                && self.matrix.symmetric
                && matches!(self.solver, crate::linalg::LinearSolver::Direct(_))
                && scaled > 0.25 * scaled_before
            {
                use_exact = true;
            }
        }
        if scaled <= (self.opts.newton_tolerance(vmax(v))).max(floor) {
            return Ok(());
        }
        Err(StepError::NewtonNotConverged {
            iterations: self.opts.newton_max_iter,
            residual: scaled,
        })
    }
}
