//! The stage solver: every singly implicit stage equation of the adaptive methods,
//!
//! ```text
//! v = vb + g M^-1 f(t1, xb (+) g v, v),   x = xb (+) g v,
//! ```
//! goes through [`StageSolver::solve`] (BDF's corrector, each implicit ESDIRK stage).
//!
//! **Simplified Newton** (as CVODE's, Hindmarsh et al. 2005, "SUNDIALS: Suite of nonlinear and
//! differential/algebraic equation solvers", section 2.1; Hairer & Wanner, "Solving ODEs II",
//! IV.8): the iteration matrix `A = M - g_J dfdv - g_J^2 dfdx` is assembled and factorized at
//! some `g_J` and kept across Newton iterations, stages and steps; each iteration costs one force
//! evaluation and one solve with the kept factors,
//!
//! ```text
//! r = M (vb - v) + g f(t1, xb (+) g v, v),   A dv = r,   v <- v + dv.
//! ```
//! The matrix is assembled afresh (at the iteration's first guess) and refactorized when
//! - there is none (the first solve, or after [`StageSolver::invalidate`]);
//! - `|g / g_J - 1| > `[`DGMAX`] (CVODE's `dgmax`: the step or the method's `gamma h` changed);
//! - [`MSBP`] steps ([`StageSolver::begin_step`]) passed since the last assembly (CVODE's `msbp`),
//!   or `MSBP` times the most stages a step has solved (for callers that do not count steps);
//! - a solve with a stale matrix (not assembled in this solve) does not converge: it is retried
//!   once from its first guess with a fresh one before it is reported as failed.
//!
//! Convergence (CVODE's test): `del` is the weighted RMS norm of the update
//! ([`ErrorWeights::norm`] with the integrator's tolerances; the velocity update `dv` and the
//! position update `g dv`), the rate `crate = max(0.3 crate, del / del_prev)` (kept across solves,
//! reset to 1 with each new matrix); the solve has converged when
//! `del min(1, crate) <= `[`NEWTON_COEF`]; it fails when `del > 2 del_prev` (divergence), when
//! the rate exceeds 0.9, or after [`MAX_ITERS`] iterations. A failed solve counts one
//! `newton_failures` (CVODE's `ncfn`); the caller shrinks its step. In the fixed-step mode
//! (`Options::adaptive = false`) the weights are Newton's own tolerance (`newton_tol`), the run
//! having no error tolerance.
//!
//! Counters: `newton_iterations` (`nni`, one a solve with the matrix), `force_evals` (`nfe`),
//! `jacobian_evals` (`nje`, one an assembly), `factorizations` (`nsetups`).
//!
//! **Constraints**: when the hard constraints are kept by the velocity-level KKT system or soft
//! terms are stepped compliant ([`Newton::constrained`]), every solve is the full line-search
//! Newton of [`crate::integrate::newton`] ([`Newton::solve`], the bordered system, its matrix
//! assembled each iteration), the constraints holding at the stage's position `xb (+) g v`.
//! The `auto` formulation of the soft terms is primal here (the run's `dt` is the output
//! interval, not the internal step); `compliant` terms and `ks = inf` take the full Newton.
//!
//! [`StageSolver::filter`] gives the methods the error filter `(I - g J)^-1` with the kept
//! factorization (Shampine; Hairer & Wanner IV.8, eq. 8.20).

use super::chart::Chart;
use super::control::ErrorWeights;
use super::Tolerance;
use crate::integrate::newton::Newton;
use crate::integrate::{IntegratorStats, Options, StepError};
use crate::linalg::SolveCounts;
use crate::system::System;

/// Largest relative change of `g` before the matrix is refactorized (CVODE's `dgmax`).
pub const DGMAX: f64 = 0.3;
/// Steps between two Jacobian assemblies at most (CVODE's `msbp`).
pub const MSBP: usize = 20;
/// The convergence threshold on `del min(1, crate)` in the weighted norm (a tenth of CVODE's
/// 0.33 scaled by a third: the Newton error stays well inside the error test).
pub const NEWTON_COEF: f64 = 0.03;
/// Iterations of one solve at most (CVODE's `maxcor` is 3 for BDF; ESDIRK stages from a stale
/// matrix need a few more).
pub const MAX_ITERS: usize = 6;
/// Rate above which the iteration is declared divergent.
const MAX_RATE: f64 = 0.9;

/// The kept matrix: at which `g` and how old.
#[derive(Clone, Copy, Debug, Default)]
struct Kept {
    /// `g_J`; `None`: no valid factorization
    g: Option<f64>,
    /// steps since the assembly
    steps: usize,
    /// solves since the assembly
    solves: usize,
    /// the most solves of one step seen
    per_step: usize,
    /// solves in the current step
    this_step: usize,
    /// convergence rate estimate
    rate: f64,
}

/// How one Newton pass ended.
enum Pass {
    Converged,
    Failed(StepError),
}

/// Solves the stage equations of one system.
pub struct StageSolver {
    newton: Newton,
    weights: ErrorWeights,
    opts: Options,
    kept: Kept,
    x: Vec<f64>,
    f: Vec<f64>,
    dv: Vec<f64>,
    dx: Vec<f64>,
    r: Vec<f64>,
    guess: Vec<f64>,
    /// the stage's chart on the 3D rotations ([`Chart`]: `x0 exp(w + g K)`), when set
    chart: Chart,
    /// the solved stage's rate `K` (the velocity, and `dexp^-1` of it on the chart's rotations)
    k: Vec<f64>,
}

impl StageSolver {
    /// Builds the matrix pattern and the solver for `sys` (with the hard constraints in the KKT
    /// system when `kkt`).
    pub fn new(sys: &System, opts: &Options, kkt: bool) -> Result<Self, StepError> {
        // the run's step is the output interval, not the internal step: `auto` is primal here
        // (unless `ks = inf`)
        let newton = Newton::new(sys, &Options { step: None, ..*opts }, kkt, true)?;
        let (nx, nv, n) = (sys.layout.nx(), sys.nv(), newton.matrix.n());
        Ok(StageSolver {
            newton,
            weights: ErrorWeights::new(&sys.layout),
            opts: *opts,
            kept: Kept::default(),
            x: vec![0.0; nx],
            f: vec![0.0; nv],
            dv: vec![0.0; nv],
            dx: vec![0.0; nv],
            r: vec![0.0; n],
            guess: vec![0.0; nv],
            chart: Chart::new(&sys.layout),
            k: vec![0.0; nv],
        })
    }

    /// Whether the solves go through the full Newton (hard constraints by KKT, compliant rows).
    pub fn constrained(&self) -> bool {
        self.newton.constrained()
    }

    /// Rebuilds the pattern and symbolic factorization when the coupled set of `sys` changed
    /// ([`Newton::refresh`]); a kept factorization of the old pattern is dropped.
    pub fn refresh(&mut self, sys: &System, stats: &mut IntegratorStats) -> Result<(), StepError> {
        if self.newton.refresh(sys, stats)? {
            self.kept = Kept::default();
            self.r.resize(self.newton.matrix.n(), 0.0);
        }
        Ok(())
    }

    /// The next solves place the 3D rotations in the chart at `x0` with base tangent sum `w`
    /// (`theta = w + g dexp^-1_theta(V)`, [`Chart::place`]) instead of at `xb (+) g v`; nothing
    /// without 3D bodies, and ignored by the constrained (full Newton) solves.
    pub fn set_chart(&mut self, x0: &[f64], w: &[f64]) {
        if !self.newton.constrained() {
            self.chart.set(x0, w);
        }
    }

    /// The rate `K` of the last solved stage: its velocity, and `(theta - w)/g` on the chart's
    /// rotations.
    pub fn rates(&self) -> &[f64] {
        &self.k
    }

    /// A new step begins (counts the age of the matrix, CVODE's `msbp`).
    pub fn begin_step(&mut self) {
        let k = &mut self.kept;
        k.steps += 1;
        k.per_step = k.per_step.max(k.this_step);
        k.this_step = 0;
    }

    /// Solves `v = vb + g M^-1 f(t1, xb (+) g v, v)` from the guess in `v`; leaves the solution
    /// in `v` and `xb (+) g v` in `x_out`. `tol` is the integrator's: the solve stops well inside
    /// it. An error means the stage did not converge: the caller shrinks its step.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        v: &mut [f64],
        x_out: &mut [f64],
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        if self.newton.constrained() {
            let r = self.newton.solve(sys, t1, xb, vb, g, g, v, x_out, stats);
            self.k.copy_from_slice(v);
            return r;
        }
        let tol = if self.opts.adaptive {
            *tol
        } else {
            Tolerance {
                rtol: self.opts.newton_rtol.unwrap_or(self.opts.newton_tol),
                atol: self.opts.newton_tol,
            }
        };
        self.kept.this_step += 1;
        self.kept.solves += 1;
        self.guess.copy_from_slice(v);
        let mut fresh = false;
        if self.needs_setup(g) {
            if let Err(e) = self.setup(sys, t1, xb, g, v, stats) {
                stats.newton_failures += 1;
                return Err(e);
            }
            fresh = true;
        }
        let mut pass = self.pass(sys, t1, xb, vb, g, v, &tol, stats);
        if matches!(pass, Pass::Failed(_)) && !fresh {
            // a stale matrix: once more from the first guess with a fresh one
            v.copy_from_slice(&self.guess);
            pass = match self.setup(sys, t1, xb, g, v, stats) {
                Ok(()) => self.pass(sys, t1, xb, vb, g, v, &tol, stats),
                Err(e) => Pass::Failed(e),
            };
        }
        self.chart.place(&sys.layout, xb, g, v, x_out, &mut self.k);
        match pass {
            Pass::Converged => Ok(()),
            Pass::Failed(e) => {
                stats.newton_failures += 1;
                Err(e)
            }
        }
    }

    /// Whether the kept matrix must be rebuilt for a solve at `g`.
    fn needs_setup(&self, g: f64) -> bool {
        let k = &self.kept;
        match k.g {
            None => true,
            Some(gj) => {
                (g / gj - 1.0).abs() > DGMAX
                    || k.steps >= MSBP
                    || k.solves > MSBP * k.per_step.max(k.this_step).max(1)
            }
        }
    }

    /// Assembles `A = M - g dfdv - g^2 dfdx` at `(t1, xb (+) g v, v)` and factorizes it.
    fn setup(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        g: f64,
        v: &[f64],
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        self.chart.place(&sys.layout, xb, g, v, &mut self.x, &mut self.k);
        let mut counts = SolveCounts::default();
        let nw = &mut self.newton;
        nw.matrix
            .assemble(sys, t1, &self.x, v, self.opts.stiffness, g, g * g, None);
        stats.jacobian_evals += 1;
        let r = nw.solver.factor(&nw.matrix, &mut counts);
        stats.add_solves(&counts);
        self.kept = Kept {
            g: None,
            steps: 0,
            solves: 0,
            per_step: self.kept.per_step,
            this_step: self.kept.this_step,
            rate: 1.0,
        };
        r?;
        self.kept.g = Some(g);
        Ok(())
    }

    /// One pass of the simplified Newton iteration from `v` with the kept factorization.
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        v: &mut [f64],
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Pass {
        let mut del_prev = 0.0;
        let mut counts = SolveCounts::default();
        let mut out = Pass::Failed(StepError::NewtonNotConverged {
            iterations: MAX_ITERS,
            residual: f64::NAN,
        });
        for m in 0..MAX_ITERS {
            let del = match self.update(sys, t1, xb, vb, g, v, tol, stats, &mut counts) {
                Ok(d) => d,
                Err(e) => {
                    out = Pass::Failed(e);
                    break;
                }
            };
            if m > 0 {
                self.kept.rate = (0.3 * self.kept.rate).max(del / del_prev);
            }
            if del * self.kept.rate.min(1.0) <= NEWTON_COEF || del <= 1e-3 * NEWTON_COEF {
                out = Pass::Converged;
                break;
            }
            if m > 0 && (del > 2.0 * del_prev || self.kept.rate > MAX_RATE) {
                out = Pass::Failed(StepError::NewtonNotConverged {
                    iterations: m + 1,
                    residual: del,
                });
                break;
            }
            del_prev = del;
        }
        stats.add_solves(&counts);
        out
    }

    /// One iteration: the residual at `v`, the update with the kept factors, `v += dv`; returns
    /// the update's weighted norm.
    #[allow(clippy::too_many_arguments)]
    fn update(
        &mut self,
        sys: &System,
        t1: f64,
        xb: &[f64],
        vb: &[f64],
        g: f64,
        v: &mut [f64],
        tol: &Tolerance,
        stats: &mut IntegratorStats,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        self.chart.place(&sys.layout, xb, g, v, &mut self.x, &mut self.k);
        sys.force(t1, &self.x, v, &mut self.f);
        stats.force_evals += 1;
        stats.newton_iterations += 1;
        let nw = &mut self.newton;
        for (o, &d) in self.r.iter_mut().zip(&nw.matrix.dof_of) {
            *o = sys.mass.m[d] * (vb[d] - v[d]) + g * self.f[d];
        }
        if !self.r.iter().all(|r| r.is_finite()) {
            return Err(StepError::NonFinite);
        }
        nw.solver.solve(&nw.matrix, &mut self.r, counts)?;
        nw.matrix.scatter(&self.r, &mut self.dv);
        for ((vi, dvi), dxi) in v.iter_mut().zip(&self.dv).zip(&mut self.dx) {
            *vi += dvi;
            *dxi = g * dvi;
        }
        let del = self.weights.norm(tol, &self.dx, &self.dv, xb, &self.x, vb, v);
        if del.is_finite() {
            Ok(del)
        } else {
            Err(StepError::NonFinite)
        }
    }

    /// The error filter: `(ex, ev) <- (I - g J)^-1 (ex, ev)` for the first-order form
    /// `x' = v, v' = M^-1 f(x, v)` at the step's end `(t1, x1, v1)`, whose force is `f1`, with
    /// the kept factorization (`A = M - g_J dfdv - g_J^2 dfdx`, `g_J ~ g`):
    /// `A zv = M ev + g dfdx ex`, `zx = ex + g zv`; `dfdx ex` by the difference
    /// `f(x1 (+) ex, v1) - f1` (one force evaluation). Nothing when the solves are constrained or
    /// no matrix is kept. Returns whether it filtered.
    #[allow(clippy::too_many_arguments)]
    pub fn filter(
        &mut self,
        sys: &System,
        t1: f64,
        x1: &[f64],
        v1: &[f64],
        f1: &[f64],
        g: f64,
        ex: &mut [f64],
        ev: &mut [f64],
        stats: &mut IntegratorStats,
    ) -> bool {
        if self.newton.constrained() || self.kept.g.is_none() {
            return false;
        }
        self.x.copy_from_slice(x1);
        sys.layout.advance(&mut self.x, ex, 1.0);
        sys.force(t1, &self.x, v1, &mut self.f);
        stats.force_evals += 1;
        let nw = &mut self.newton;
        for (o, &d) in self.r.iter_mut().zip(&nw.matrix.dof_of) {
            *o = sys.mass.m[d] * ev[d] + g * (self.f[d] - f1[d]);
        }
        let mut counts = SolveCounts::default();
        let ok = nw.solver.solve(&nw.matrix, &mut self.r, &mut counts).is_ok();
        stats.add_solves(&counts);
        if !ok {
            return false;
        }
        nw.matrix.scatter(&self.r, ev);
        for (e, z) in ex.iter_mut().zip(ev.iter()) {
            *e += g * z;
        }
        true
    }

    /// Forgets the Jacobian and factorization: the next solve assembles and factorizes afresh.
    pub fn invalidate(&mut self) {
        self.kept.g = None;
    }
}
