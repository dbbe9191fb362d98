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
//! the solve if an exact step finds no descent; the recovery iteration after a watchdog step (see
//! [`iterate`]) assembles [`Stiffness::GaussNewton`], an explicit mode of the assembly call. This
//! changes only how fast Newton converges, not the solution; the linearized step always uses the
//! stiffness it is given.
//!
//! It stops when `max_i |R_i / m_i| <= max(atol + rtol max |v|, floor)`
//! ([`super::Options::newton_tolerance`]; `rtol = atol = newton_tol` unless set apart, today's
//! `newton_tol (1 + max |v|)`), `floor` the round-off level of the residual
//! (`roundoff_floor`; below the floor but above the tolerance only when the Newton step from the
//! iterate is within the tolerance too, see `at_floor`), or when the update is that small; otherwise it fails with
//! `NewtonNotConverged` after `max_iter` iterations. A failed solve counts one `newton_failures`,
//! and its work stays in the step's statistics (the step's error carries them).
//!
//! One loop (`iterate`) runs every solve; what differs between the unconstrained solve and the
//! constrained one (the KKT system of [`KktRows`]) is its `Strategy`: the merit function, the
//! convergence test and the linear solve of each iteration (`Plain`: the implicit matrix and its
//! [`LinearSolver`], merit `Phi` or `|M^-1/2 R|^2`; `Constrained`: the KKT matrix, merit on
//! `(R, C)`).

mod kkt;
mod plain;

pub use kkt::KktRows;

use super::{IntegratorStats, Options, StepError};
use crate::linalg::{ImplicitMatrix, LinearSolver, SolveCounts, SolverKind};
use crate::model::Stiffness;
use crate::system::System;
use kkt::Constrained;
use plain::Plain;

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
    /// the soft elements stepped as compliant rows (one list per term; left out of the force)
    skip: &'a [Vec<bool>],
}

impl Problem<'_> {
    /// `r = M (v - vb) - g f(t1, xb (+) g v, v)` with `x` set to `xb (+) g v`; returns the merit
    /// `sum r_i^2 / m_i` and the scaled residual `max |r_i / m_i|`.
    fn residual(&self, v: &[f64], x: &mut [f64], f: &mut [f64], r: &mut [f64]) -> (f64, f64) {
        let sys = self.sys;
        x.copy_from_slice(self.xb);
        sys.layout.advance(x, v, self.g);
        sys.force_except(self.t1, x, v, self.skip, f);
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

/// The round-off floor's safety factor. Measured on the swinging chain at ks = 1e12: with 64 (the
/// value before issue 11) Newton stopped 0.9 m/s from the solution and implicit-euler gained up to
/// 1.8e-3 J a step; 8 still gains 8e-4 J; 2 and 4 never gain; 0 fails (Newton cannot reach it).
const FLOOR_FACTOR: f64 = 4.0;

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
        floor = floor.max(FLOOR_FACTOR * f64::EPSILON * k_g * xscale / m);
    }
    floor
}

/// Round-off of the Newton update a residual at [`roundoff_floor`] gives (m/s): the floor's noise
/// `4 eps g K_ii |x| / m_i` maps through `A^-1 ~ 1/A_ii` to `4 eps |x| (A_ii - m_i) / (g A_ii)`.
/// Where the springs dominate (`A_ii >> m_i`: the chain at ks = 1e14, h = 0.1) it is
/// `4 eps |x| / g`, far below the tolerance, so a floor-level residual must still give a small
/// update; where the mass dominates (ks = 1e10 on 1 g at h = 4.5e-8, the stability frontier's
/// trials) it is the floor itself, noise that no Newton step can remove.
fn update_floor(matrix: &ImplicitMatrix, x: &[f64], sys: &System, g: f64) -> f64 {
    let xscale = 1.0 + vmax(x);
    let mut floor = 0.0f64;
    for (i, &d) in matrix.dof_of.iter().enumerate() {
        let a = matrix.diag(i);
        if a > 0.0 {
            let spring = (a - sys.mass.m[d]).abs() / a;
            floor = floor.max(FLOOR_FACTOR * f64::EPSILON * xscale * spring / g);
        }
    }
    floor
}

/// The switch both strategies share from the projected to the exact stiffness: on when an
/// iteration reduces the residual by less than a factor of 4, off for the rest of the solve once
/// an exact step found no descent.
#[derive(Default)]
struct ExactSwitch {
    on: bool,
    failed: bool,
}

impl ExactSwitch {
    /// The stiffness of the next assembly.
    fn mode(&self, opts: &Options) -> Stiffness {
        if self.on {
            Stiffness::Exact
        } else {
            opts.stiffness
        }
    }
    /// No step decreased the merit: back to projected, and whether to retry the iteration.
    fn retry(&mut self) -> bool {
        let retry = self.on;
        if retry {
            self.on = false;
            self.failed = true;
        }
        retry
    }
    /// After an accepted step: switch on when `eligible` and the residual went from `before` to
    /// `now`, less than a factor of 4 down.
    fn after_step(&mut self, eligible: bool, now: f64, before: f64) {
        if eligible && !self.on && !self.failed && now > 0.25 * before {
            self.on = true;
        }
    }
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
    /// Whether a refused full step may be taken anyway (a watchdog step; none by default).
    fn watchdog(&self) -> bool {
        false
    }
    /// Takes the trial point `(w.x_try, w.v_try)` (residual `w.r_try`, `rm`) as current without
    /// the merit test: the watchdog step (only called when [`Strategy::watchdog`] is true).
    fn take(&mut self, _p: &Problem, _w: &Work, _rm: (f64, f64)) {}
    /// At the residual's round-off floor but above the tolerance: the largest update
    /// `max |dv_i|` a solve with the last factorization gives from the current residual (the
    /// Newton step the next iteration would take, to the accuracy of a Jacobian one iterate
    /// old); 0 (stop at the floor) by default.
    fn floor_update(
        &mut self,
        _m: &ImplicitMatrix,
        _w: &mut Work,
        _counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        Ok(0.0)
    }
    /// No step decreased the merit: whether to retry the iteration (another Jacobian).
    fn retry(&mut self) -> bool;
    /// Whether an accepted step below the tolerance ends the solve.
    fn small_step_converged(&self, tolv: f64) -> bool;
    /// After an accepted step that did not end the solve.
    fn after_step(&mut self, m: &ImplicitMatrix, opts: &Options);
}

/// How many watchdog steps one solve may take. Measured on the swinging chain
/// (experiments/scenes/swing-chain.toml, ks = 1e2 .. 1e12): with 1 implicit-euler fails from ks = 1e7 on; 3 and
/// 10 complete every ks, 10 with fewer iterations under bdf2 (see docs/integrators.md).
const WATCHDOG_STEPS: usize = 10;

/// What the line search did.
#[derive(Clone, Copy, PartialEq)]
enum Search {
    /// a step of this length decreased the merit
    Accepted(f64),
    /// the full step was refused and taken anyway (a watchdog step)
    Watchdog,
    /// no step decreased the merit; the last length tried
    Refused(f64),
}

/// Newton's loop: assemble, solve (the strategy's), backtrack (halving, at most 12 times) until
/// the strategy's merit decreases, until its convergence test holds.
///
/// The watchdog (Chamberlain, Powell, Lemarechal & Pedersen 1982; Nocedal & Wright, "Numerical
/// Optimization", 15.6): when the strategy allows it and the full Newton step is refused, the step
/// is taken anyway (at most [`WATCHDOG_STEPS`] times a solve, never twice in a row), and the next
/// Jacobian is the Gauss-Newton one ([`Stiffness::GaussNewton`] from the projected mode: springs'
/// transverse stiffness left out; the exact mode stays exact), asked of the assembly explicitly. On a stiff chain the full step moves the beads
/// along the tangent of the springs' length constraint and overstretches them by
/// `|dx_perp|^2 / (2 l)`; backtracking then crawls (each accepted step a fraction of what the
/// curvature of the constraint allows), and the exact stiffness at the overstretched point carries
/// a tension `ks (l - L)` orders above the solution's. The Gauss-Newton step from there projects
/// the beads back onto the constraint along the new directions, as the mixed formulation does.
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
    let (mut watchdogs, mut recovering) = (WATCHDOG_STEPS, false);
    for it in 0..opts.newton_max_iter {
        if !s.merit().is_finite() {
            return Err(StepError::NonFinite);
        }
        if at_floor(s, p, opts.newton_tolerance(vmax(v)), floor, m, w, counts)? {
            return Ok(());
        }
        stats.newton_iterations += 1;
        stats.jacobian_evals += 1;
        // the recovery iteration after a watchdog step assembles the Gauss-Newton Jacobian
        let mode = if recovering {
            s.mode(opts).gauss_newton()
        } else {
            s.mode(opts)
        };
        m.assemble(p.sys, p.t1, &w.x, v, mode, p.g, p.g * p.g, None);
        floor = s.direction(p, m, w, counts)?;
        let watchdog = !recovering && watchdogs > 0 && s.watchdog();
        recovering = false;
        let (accepted, alpha) = match line_search(s, p, w, v, stats, watchdog) {
            Search::Watchdog => {
                watchdogs -= 1;
                recovering = true;
                continue;
            }
            Search::Accepted(alpha) => (true, alpha),
            Search::Refused(alpha) => (false, alpha),
        };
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
    if at_floor(s, p, opts.newton_tolerance(vmax(v)), floor, m, w, counts)? {
        return Ok(());
    }
    Err(StepError::NewtonNotConverged {
        iterations: opts.newton_max_iter,
        residual: s.residual(),
    })
}

/// The stopping test: the residual meets the tolerance `tolv`, or it is at its round-off `floor`
/// and the Newton step from it ([`Strategy::floor_update`]) is within `tolv` too, or within the
/// round-off such a step carries ([`update_floor`]).
///
/// The floor bounds the round-off of the residual's stiff components (`eps g K |x| / m` along
/// the springs), which the Jacobian maps to updates of `eps |x| / g`; a residual below it in the
/// soft directions, where `A ~ M`, is a velocity error of the same size. On the chain swung
/// sideways at ks = 1e14 and h = 0.1 (primal) the floor is 24 m/s: without the update test
/// Newton stopped after one iteration a step, and bdf2 "completed" with a final energy of
/// -4.3e-5 J where the compliant solve (and the limit of the ladder) gives -0.067 J.
#[allow(clippy::too_many_arguments)]
fn at_floor<S: Strategy>(
    s: &mut S,
    p: &Problem,
    tolv: f64,
    floor: f64,
    m: &ImplicitMatrix,
    w: &mut Work,
    counts: &mut SolveCounts,
) -> Result<bool, StepError> {
    if !s.converged(tolv, floor) {
        return Ok(false);
    }
    if floor <= tolv || s.converged(tolv, 0.0) {
        return Ok(true);
    }
    // the update's own round-off (`update_floor`) is as far as Newton can get
    let reachable = tolv.max(update_floor(m, &w.x, p.sys, p.g));
    Ok(s.floor_update(m, w, counts)? <= reachable)
}

/// Backtracking from `v` along `w.dv`: on an accepted or watchdog step `v`, `w.x` and `w.r` are
/// the new iterate's. With `watchdog`, a refused full step with a finite merit is taken anyway.
fn line_search<S: Strategy>(
    s: &mut S,
    p: &Problem,
    w: &mut Work,
    v: &mut [f64],
    stats: &mut IntegratorStats,
    watchdog: bool,
) -> Search {
    let mut alpha = 1.0;
    for k in 0..12 {
        for i in 0..v.len() {
            w.v_try[i] = v[i] + alpha * w.dv[i];
        }
        let rm = p.residual(&w.v_try, &mut w.x_try, &mut w.f, &mut w.r_try);
        stats.force_evals += 1;
        let accepted = s.try_step(p, w, alpha, rm);
        let take = !accepted && watchdog && k == 0 && rm.0.is_finite();
        if take {
            s.take(p, w, rm);
        }
        if accepted || take {
            v.copy_from_slice(&w.v_try);
            std::mem::swap(&mut w.x, &mut w.x_try);
            std::mem::swap(&mut w.r, &mut w.r_try);
            return if take {
                Search::Watchdog
            } else {
                Search::Accepted(alpha)
            };
        }
        alpha *= 0.5;
    }
    Search::Refused(alpha)
}

/// Whether a stalled unconstrained solve with the projected stiffness is retried with the exact
/// one: on systems with rigid bodies, whose springs' levers give `dfdx` an indefinite symmetric
/// part (tension times lever) that the projection clamps, so that Newton converges linearly and
/// can stall short of the tolerance (two boxes on a 1e5 N/m spring at 0.01 s: scaled residual
/// 8.7e-10 after 50 iterations). The projected attempt gets [`STALL_ITERS`] iterations; the
/// retry counts one `newton_failures` and goes on from the stalled iterate with the full budget. Particle systems keep the plain behaviour.
fn projected_stall_fallback(sys: &System, opts: &Options) -> bool {
    // (the projected attempt gets at most STALL_ITERS iterations)
    opts.stiffness == Stiffness::Projected && sys.layout.has_rigid()
}

/// Iterations a projected solve on a system of rigid bodies gets before the exact retry
/// ([`projected_stall_fallback`]).
const STALL_ITERS: usize = 12;

/// The slot ranges of `A`'s blocks (in declared order) of the soft elements `mask` marks: one
/// block of `k^2` slots per element of a soft term.
fn compliant_slots(sys: &System, mask: &[Vec<bool>]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    let mut cursor = 0;
    for (t, term) in sys.forces.iter().enumerate() {
        let mut e = 0;
        term.jacobian_pattern(&mut |dofs: &[usize]| {
            let len = dofs.len() * dofs.len();
            if mask.get(t).is_some_and(|m| m.get(e) == Some(&true)) {
                match out.last_mut() {
                    Some(last) if last.1 == cursor => last.1 += len,
                    _ => out.push((cursor, cursor + len)),
                }
            }
            cursor += len;
            e += 1;
        });
    }
    out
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
    /// the constraint rows, when the hard constraints are kept inside the step or soft terms
    /// are stepped compliant (the KKT system)
    pub rows: Option<Box<KktRows>>,
    /// the soft elements stepped as compliant rows (one list per term; empty: primal)
    compliant: Vec<Vec<bool>>,
    /// how it was built (`kkt`, `formulation` of [`Newton::new`]) and the system's
    /// [`System::pattern_epoch`] then, for [`Newton::refresh`]
    built: (bool, bool, u64),
}

impl Newton {
    /// Whether the linear solver runs on several threads (`SolverSettings::parallel`).
    pub fn parallel(&self) -> bool {
        self.opts.solver.parallel
    }

    /// Builds the matrix pattern and the solver for `sys`; with `kkt` (and hard constraints), or
    /// soft terms stepped compliant (`formulation`: the system's plans apply, with the step
    /// `opts.step`; see [`System::compliant_mask`]), also the bordered KKT matrix of the rows, its
    /// ordering and symbolic factorization.
    pub fn new(sys: &System, opts: &Options, kkt: bool, formulation: bool) -> Result<Self, StepError> {
        let hard = kkt && !sys.constraints.is_empty();
        let cg = opts.solver.kind == SolverKind::Cg;
        let compliant = if formulation {
            // CG cannot solve the KKT system: `auto` stays primal with it
            sys.compliant_mask(if cg { None } else { opts.step })
        } else {
            Vec::new()
        };
        let soft = compliant.iter().any(|m| !m.is_empty());
        if (hard || soft) && cg {
            return Err(crate::constraint::ConstraintError::KktNeedsDirect.into());
        }
        let mut matrix = ImplicitMatrix::new(sys, opts.stiffness)?;
        if soft {
            matrix.mute(&compliant_slots(sys, &compliant));
        }
        let solver = LinearSolver::new(&matrix, opts.solver)?;
        let rows = if hard || soft {
            Some(Box::new(KktRows::new(sys, &matrix, hard, &compliant)?))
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
            compliant,
            built: (kkt, formulation, sys.pattern_epoch()),
        })
    }

    /// Rebuilds the matrix pattern, the ordering and symbolic factorization (and the KKT rows)
    /// when the coupled set of `sys` changed since they were built (its
    /// [`System::pattern_epoch`]); counts the rebuild in `stats` and returns whether there was
    /// one. Only a rebuild allocates; otherwise this is one pass over the terms' epochs.
    pub fn refresh(&mut self, sys: &System, stats: &mut IntegratorStats) -> Result<bool, StepError> {
        let (kkt, formulation, epoch) = self.built;
        if sys.pattern_epoch() == epoch {
            return Ok(false);
        }
        *self = Newton::new(sys, &self.opts, kkt, formulation)?;
        stats.pattern_rebuilds += 1;
        Ok(true)
    }

    /// The soft elements stepped as compliant rows (one list per term; empty: primal).
    pub fn compliant(&self) -> &[Vec<bool>] {
        &self.compliant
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
            skip: &self.compliant,
        };
        let Newton {
            matrix,
            solver,
            opts,
            work,
            r_free,
            rows,
            ..
        } = self;
        let result = match rows.as_deref_mut() {
            Some(rows) => {
                let mut s = Constrained::new(rows, gc, opts.stiffness);
                iterate(&mut s, &p, opts, matrix, work, v, stats, &mut counts)
            }
            None => {
                let mut s = Plain::new(solver, r_free, sys.variational());
                let fallback = projected_stall_fallback(sys, opts);
                let first = Options {
                    newton_max_iter: if fallback {
                        opts.newton_max_iter.min(STALL_ITERS)
                    } else {
                        opts.newton_max_iter
                    },
                    ..*opts
                };
                match iterate(&mut s, &p, &first, matrix, work, v, stats, &mut counts) {
                    Err(StepError::NewtonNotConverged { .. }) if fallback => {
                        // the projected body blocks stalled (linear convergence, docs/rigid.md):
                        // one failure counted, then on from the stalled iterate with the exact ones
                        stats.newton_failures += 1;
                        let exact = Options {
                            stiffness: Stiffness::Exact,
                            ..*opts
                        };
                        let mut s = Plain::new(solver, r_free, sys.variational());
                        iterate(&mut s, &p, &exact, matrix, work, v, stats, &mut counts)
                    }
                    r => r,
                }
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
        rows.linear_solve(&self.matrix, sys, x0, v0, h, rhs, counts)
    }
}
