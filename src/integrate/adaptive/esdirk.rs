//! ESDIRK methods (explicit first stage, singly diagonally implicit, stiffly accurate) for the
//! second-order system `x' = v, M v' = f(t, x, v)`: `tr-bdf2` and `esdirk34`, one engine.
//!
//! A tableau `(A, b, bhat, c)` with `a_11 = 0`, `a_ii = gamma` (`i > 1`) and `b = A`'s last row.
//! A step of `h` from `(t0, x0, v0)` with `A_1 = M^-1 f(t0, x0, v0)` (FSAL: the previous step's
//! last stage) solves, for `i = 2..s`, the stage equation
//!
//! ```text
//! vb  = v0 + h sum_{j<i} a_ij A_j,         xb = x0 (+) h sum_{j<i} a_ij V_j,
//! V_i = vb + gamma h M^-1 f(t0 + c_i h, X_i, V_i),   X_i = xb (+) gamma h V_i,
//! A_i = (V_i - vb) / (gamma h)             (no further force evaluation)
//! ```
//! through [`StageSolver`] (the simplified Newton with a kept factorization of
//! `M - gamma h dfdv - (gamma h)^2 dfdx`; every stage has the same `gamma h`, so one
//! factorization serves all stages and usually several steps). The step's end is the last stage
//! (`x1 = X_s`, `v1 = V_s`, stiffly accurate: `b_i = a_si`), and `A_s` is the next step's `A_1`.
//! At a reset `A_1 = M^-1 (f + J^T lambda)`, with the hard constraints' force from the
//! acceleration-level multipliers ([`Dynamics`]) when they are kept by KKT, so that the first
//! stage is consistent with the constrained motion.
//!
//! The local error: `e = h sum (b_i - bhat_i) (V_i, A_i)` (position, velocity), filtered by
//! `(I - gamma h J)^-1` ([`StageSolver::filter`]: one force evaluation and one solve with the kept
//! factors; unfiltered with the KKT system) so that the stiff components the L-stable solution
//! damps do not inflate it (Hairer & Wanner, "Solving ODEs II", IV.8, eq. 8.20; OrdinaryDiffEq's
//! `smooth_est`), measured by [`ErrorWeights::norm`]. The first step after a start or a reset
//! is judged unfiltered: the filter presumes the stiff components on their slow manifold, which
//! a start does not give. With hard constraints in the stages (KKT)
//! the velocities are index-2 components of the DAE and their error is measured times `h`
//! (Hairer & Wanner II, VII.8, as RADAU5 does); the estimate is then unfiltered.
//!
//! Dense output over the last step `[t0, t1]`, `s = (t - t0)/h`: cubic Hermite on the positions
//! (in the tangent space, `x(s) = x0 (+) (h01 d + h h10 v0 + h h11 v1)`, `d = x1 (-) x0`) and on
//! the velocities (derivatives `A_1`, `A_s`): third-order accurate, `O(h^4)` locally.
//!
//! The methods:
//! - `tr-bdf2` (Bank, Coughran, Fichtner, Grosse, Rose & Smith 1985, "Transient simulation of
//!   silicon devices and circuits"; as a 3-stage ESDIRK: Hosea & Shampine 1996, "Analysis and
//!   implementation of TR-BDF2", Appl. Numer. Math. 20): the trapezoidal rule to `gamma_t h`,
//!   `gamma_t = 2 - sqrt 2`, then BDF2 to `h`: `c = (0, gamma_t, 1)`, `gamma = d = gamma_t / 2`,
//!   `a_2 = (d, d)`, `b = a_3 = (w, w, d)` with `w = sqrt 2 / 4`; order 2, L-stable. Hosea &
//!   Shampine's embedded third-order `bhat = ((1 - w)/3, (3 w + 1)/3, d/3)`; the estimate is of
//!   the second-order solution's error (`q = 2`).
//! - `esdirk34`: Kennedy & Carpenter's ESDIRK4(3)6L[2]SA (Kennedy & Carpenter 2016, "Diagonally
//!   implicit Runge-Kutta methods for ordinary differential equations. A review", NASA/TM-2016-
//!   219173, table 16): 6 stages, `gamma = 1/4`, stage order 2, order 4, L-stable and stiffly
//!   accurate, with an embedded third-order `bhat` (`q = 3`).
//!
//! The unit tests check every coefficient against the order conditions (to order 4 for `b`, 3
//! for `bhat`) and the L-stability of `R(z) = 1 + z b^T (I - z A)^-1 1`.

use super::chart;
use super::control::ErrorWeights;
use super::stage::StageSolver;
use super::{AdaptiveMethod, Tolerance};
use crate::integrate::dynamics::Dynamics;
use crate::integrate::{IntegratorInfo, IntegratorKind, IntegratorStats, Options, StepError};
use crate::system::System;

/// The most stages of a tableau here.
pub const MAX_STAGES: usize = 6;

/// `tr-bdf2`'s properties.
pub const TR_BDF2: IntegratorInfo = IntegratorInfo {
    name: "tr-bdf2",
    order: 2,
    implicit: true,
    symplectic: false,
    stability: "L-stable",
    adaptive: true,
    summary: "TR-BDF2 (Bank et al. 1985) as an ESDIRK, Hosea-Shampine error estimate; adaptive",
    position_weight: 0.5,
    projection_inside: false,
};

/// `esdirk34`'s properties.
pub const ESDIRK34: IntegratorInfo = IntegratorInfo {
    name: "esdirk34",
    order: 4,
    implicit: true,
    symplectic: false,
    stability: "L-stable",
    adaptive: true,
    summary: "Kennedy-Carpenter ESDIRK4(3)6L[2]SA, stiffly accurate; adaptive",
    position_weight: 0.5,
    projection_inside: false,
};

/// An ESDIRK tableau: `A` lower triangular with `a_11 = 0` and `a_ii = gamma` (`i > 1`), `b` its
/// last row (stiffly accurate), an embedded `bhat`, the nodes `c`.
#[derive(Clone, Copy, Debug)]
pub struct Tableau {
    /// the integrator it is
    pub kind: IntegratorKind,
    /// number of stages `s`
    pub stages: usize,
    /// the coefficients `a_ij` (row `i`, column `j <= i`)
    pub a: [[f64; MAX_STAGES]; MAX_STAGES],
    /// the weights (the last row of `A`)
    pub b: [f64; MAX_STAGES],
    /// the embedded weights
    pub bhat: [f64; MAX_STAGES],
    /// the nodes
    pub c: [f64; MAX_STAGES],
    /// the diagonal
    pub gamma: f64,
    /// the order of the local error estimate (the controller's `q`)
    pub error_order: u32,
}

impl Tableau {
    /// TR-BDF2 as an ESDIRK with Hosea & Shampine's embedded third-order weights.
    pub fn tr_bdf2() -> Self {
        let gt = 2.0 - 2f64.sqrt();
        let d = gt / 2.0;
        let w = 2f64.sqrt() / 4.0;
        let mut a = [[0.0; MAX_STAGES]; MAX_STAGES];
        a[1][..2].copy_from_slice(&[d, d]);
        a[2][..3].copy_from_slice(&[w, w, d]);
        let mut t = Tableau {
            kind: IntegratorKind::TrBdf2,
            stages: 3,
            a,
            b: [0.0; MAX_STAGES],
            bhat: [0.0; MAX_STAGES],
            c: [0.0; MAX_STAGES],
            gamma: d,
            error_order: 2,
        };
        t.b[..3].copy_from_slice(&[w, w, d]);
        t.bhat[..3].copy_from_slice(&[(1.0 - w) / 3.0, (3.0 * w + 1.0) / 3.0, d / 3.0]);
        t.c[..3].copy_from_slice(&[0.0, gt, 1.0]);
        t
    }

    /// Kennedy & Carpenter's ESDIRK4(3)6L[2]SA (NASA/TM-2016-219173, table 16).
    pub fn esdirk34() -> Self {
        let r2 = 2f64.sqrt();
        let g = 0.25;
        let c = [0.0, 0.5, (2.0 - r2) / 4.0, 5.0 / 8.0, 26.0 / 25.0, 1.0];
        let mut a = [[0.0; MAX_STAGES]; MAX_STAGES];
        a[1][..2].copy_from_slice(&[g, g]);
        let a32 = (1.0 - r2) / 8.0;
        a[2][..3].copy_from_slice(&[c[2] - a32 - g, a32, g]);
        let a42 = (5.0 - 7.0 * r2) / 64.0;
        let a43 = 7.0 * (1.0 + r2) / 32.0;
        a[3][..4].copy_from_slice(&[c[3] - a42 - a43 - g, a42, a43, g]);
        let a52 = (-13796.0 - 54539.0 * r2) / 125000.0;
        let a53 = (506605.0 + 132109.0 * r2) / 437500.0;
        let a54 = 166.0 * (-97.0 + 376.0 * r2) / 109375.0;
        a[4][..5].copy_from_slice(&[c[4] - a52 - a53 - a54 - g, a52, a53, a54, g]);
        let b2 = (1181.0 - 987.0 * r2) / 13782.0;
        let b3 = 47.0 * (-267.0 + 1783.0 * r2) / 273343.0;
        let b4 = -16.0 * (-22922.0 + 3525.0 * r2) / 571953.0;
        let b5 = -15625.0 * (97.0 + 376.0 * r2) / 90749876.0;
        let b = [1.0 - b2 - b3 - b4 - b5 - g, b2, b3, b4, b5, g];
        a[5] = b;
        let bh2 = -480923228411.0 / 4982971448372.0;
        let bh3 = 6709447293961.0 / 12833189095359.0;
        let bh4 = 3513175791894.0 / 6748737351361.0;
        let bh5 = -498863281070.0 / 6042575550617.0;
        let bh6 = 2077005547802.0 / 8945017530137.0;
        let bhat = [1.0 - bh2 - bh3 - bh4 - bh5 - bh6, bh2, bh3, bh4, bh5, bh6];
        Tableau {
            kind: IntegratorKind::Esdirk34,
            stages: 6,
            a,
            b,
            bhat,
            c,
            gamma: g,
            error_order: 3,
        }
    }
}

/// The step's vectors: the stages' velocities `V_i` and accelerations `A_i`, the stage's base
/// `(xb, vb)`, the end position and the error.
struct StageValues {
    v: Vec<Vec<f64>>,
    /// the stages' rates `K_i` (`V_i`, and `dexp^-1_{theta_i}(V_i)` on 3D rotations)
    k: Vec<Vec<f64>>,
    /// the stage's base tangent sum `h sum_j a_ij K_j` (the chart's `w`)
    th: Vec<f64>,
    a: Vec<Vec<f64>>,
    xb: Vec<f64>,
    vb: Vec<f64>,
    w: Vec<f64>,
    x1: Vec<f64>,
    ex: Vec<f64>,
    ev: Vec<f64>,
    f1: Vec<f64>,
}

/// A point `(t, x, v)` with its acceleration `a = M^-1 f` (the last stage's `A_s`).
struct StepEnd {
    t: f64,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

impl StepEnd {
    fn copy_from(&mut self, o: &StepEnd) {
        self.t = o.t;
        self.x.copy_from_slice(&o.x);
        self.v.copy_from_slice(&o.v);
        self.a.copy_from_slice(&o.a);
    }
}

/// An ESDIRK method on one system.
pub struct Esdirk {
    tab: Tableau,
    stage: StageSolver,
    weights: ErrorWeights,
    /// `M^-1 (f + J^T lambda)` at a reset (the hard constraints' force by the acceleration-level
    /// multipliers when they are kept by KKT: a consistent first stage)
    dynamics: Dynamics,
    /// hard constraints in the stages (KKT): the velocities are index-2 components
    index2: bool,
    /// the current point
    now: StepEnd,
    /// the start of the last accepted step (for the dense output); `None` before one
    prev: StepEnd,
    has_prev: bool,
    /// the tangent-space displacement `x_now (-) x_prev` of the last accepted step
    disp: Vec<f64>,
    /// the rate of that displacement at its end, `dexp^-1_disp(v_now)` (the dense output's end
    /// slope; `v_now` but on 3D rotations)
    rate_end: Vec<f64>,
    /// the velocity offsets of the 3D rotations
    rot: Vec<usize>,
    st: StageValues,
    /// the step of the last attempt
    h_try: f64,
    /// force evaluations done outside an attempt (at a reset), counted in the next attempt
    pending_fe: usize,
}

impl Esdirk {
    /// The method of `tab` for `sys` (hard constraints in the KKT system when `kkt`).
    pub fn new(sys: &System, opts: &Options, tab: Tableau, kkt: bool) -> Result<Self, StepError> {
        let (nx, nv) = (sys.layout.nx(), sys.nv());
        let point = || StepEnd {
            t: 0.0,
            x: vec![0.0; nx],
            v: vec![0.0; nv],
            a: vec![0.0; nv],
        };
        Ok(Esdirk {
            tab,
            stage: StageSolver::new(sys, opts, kkt)?,
            dynamics: Dynamics::new(sys, kkt)?,
            index2: kkt && !sys.constraints.is_empty(),
            weights: ErrorWeights::new(&sys.layout),
            now: point(),
            prev: point(),
            has_prev: false,
            disp: vec![0.0; nv],
            rate_end: vec![0.0; nv],
            rot: chart::rotations(&sys.layout),
            st: StageValues {
                v: vec![vec![0.0; nv]; tab.stages],
                k: vec![vec![0.0; nv]; tab.stages],
                th: vec![0.0; nv],
                a: vec![vec![0.0; nv]; tab.stages],
                xb: vec![0.0; nx],
                vb: vec![0.0; nv],
                w: vec![0.0; nv],
                x1: vec![0.0; nx],
                ex: vec![0.0; nv],
                ev: vec![0.0; nv],
                f1: vec![0.0; nv],
            },
            h_try: 0.0,
            pending_fe: 0,
        })
    }

    /// The tableau.
    pub fn tableau(&self) -> &Tableau {
        &self.tab
    }

    /// The stage solver (its statistics of reuse, for tests).
    pub fn stage_solver(&self) -> &StageSolver {
        &self.stage
    }

    /// The base of stage `i` of a step of `h`: `vb = v0 + h sum a_ij A_j`,
    /// `xb = x0 (+) h sum a_ij K_j`; on 3D rotations the stage's chart at `x0` with the tangent
    /// sum `h sum a_ij K_j` (Munthe-Kaas: the stage sits at `x0 exp(h sum a_ij K_j + g K_i)`).
    fn base(&mut self, sys: &System, i: usize, h: f64) {
        let st = &mut self.st;
        st.vb.copy_from_slice(&self.now.v);
        st.w.iter_mut().for_each(|w| *w = 0.0);
        for j in 0..i {
            let aij = self.tab.a[i][j];
            for k in 0..st.vb.len() {
                st.vb[k] += h * aij * st.a[j][k];
                st.w[k] += aij * st.k[j][k];
            }
        }
        st.xb.copy_from_slice(&self.now.x);
        sys.layout.advance(&mut st.xb, &st.w, h);
        if !self.rot.is_empty() {
            for (t, w) in st.th.iter_mut().zip(&st.w) {
                *t = h * w;
            }
            self.stage.set_chart(&self.now.x, &st.th);
        }
    }

    /// The stages `2..s` of a step of `h`.
    fn stages(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        let g = self.tab.gamma * h;
        self.st.v[0].copy_from_slice(&self.now.v);
        self.st.k[0].copy_from_slice(&self.now.v);
        self.st.a[0].copy_from_slice(&self.now.a);
        for i in 1..self.tab.stages {
            self.base(sys, i, h);
            let st = &mut self.st;
            let (done, rest) = st.v.split_at_mut(i);
            let vi = &mut rest[0];
            // the guess: the base plus the diagonal's share of the previous stage's acceleration,
            // `vb + gamma h A_(i-1)` (the stage equation with `A_i ~ A_(i-1)`)
            for k in 0..vi.len() {
                vi[k] = st.vb[k] + g * st.a[i - 1][k];
            }
            let _ = done;
            let t1 = self.now.t + self.tab.c[i] * h;
            self.stage
                .solve(sys, t1, &st.xb, &st.vb, g, vi, &mut st.x1, tol, stats)?;
            for k in 0..vi.len() {
                st.a[i][k] = (vi[k] - st.vb[k]) / g;
            }
            st.k[i].copy_from_slice(self.stage.rates());
        }
        Ok(())
    }

    /// The local error's weighted norm of the step of `h` just solved.
    fn error(&mut self, sys: &System, h: f64, tol: &Tolerance, stats: &mut IntegratorStats) -> f64 {
        let st = &mut self.st;
        let s = self.tab.stages;
        st.ex.iter_mut().for_each(|e| *e = 0.0);
        st.ev.iter_mut().for_each(|e| *e = 0.0);
        for i in 0..s {
            let e = h * (self.tab.b[i] - self.tab.bhat[i]);
            for k in 0..st.ev.len() {
                st.ex[k] += e * st.k[i][k];
                st.ev[k] += e * st.a[i][k];
            }
        }
        for (k, f) in st.f1.iter_mut().enumerate() {
            *f = sys.mass.m[k] * st.a[s - 1][k];
        }
        let t1 = self.now.t + h;
        let g = self.tab.gamma * h;
        // the first step after a reset is judged unfiltered: the filter presumes the stiff
        // components already on their slow manifold, which a start or an impact does not give
        if self.has_prev {
            self.stage.filter(
                sys,
                t1,
                &st.x1,
                &st.v[s - 1],
                &st.f1,
                g,
                &mut st.ex,
                &mut st.ev,
                stats,
            );
        }
        if self.index2 {
            // the velocities under position constraints are index-2 components: their error is
            // measured times h (Hairer & Wanner II, VII.8, as RADAU5 does)
            st.ev.iter_mut().for_each(|e| *e *= h.min(1.0));
        }
        self.weights.norm(
            tol,
            &st.ex,
            &st.ev,
            &self.now.x,
            &st.x1,
            &self.now.v,
            &st.v[s - 1],
        )
    }
}

/// The cubic Hermite basis at `s` in `[0, 1]`: `(h00, h10, h01, h11)`.
fn hermite(s: f64) -> (f64, f64, f64, f64) {
    let (s2, s3) = (s * s, s * s * s);
    (
        2.0 * s3 - 3.0 * s2 + 1.0,
        s3 - 2.0 * s2 + s,
        3.0 * s2 - 2.0 * s3,
        s3 - s2,
    )
}

impl AdaptiveMethod for Esdirk {
    fn kind(&self) -> IntegratorKind {
        self.tab.kind
    }

    fn error_order(&self) -> u32 {
        self.tab.error_order
    }

    fn reset(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64]) {
        self.now.t = t;
        self.now.x.copy_from_slice(x);
        self.now.v.copy_from_slice(v);
        if self.dynamics.acceleration(sys, t, x, v, &mut self.now.a).is_err() {
            // a singular constraint set: without its force (the error control copes)
            sys.force(t, x, v, &mut self.st.f1);
            sys.mass.solve(&self.st.f1, &mut self.now.a);
        }
        self.pending_fe += 1;
        self.has_prev = false;
        self.stage.invalidate();
    }

    fn time(&self) -> f64 {
        self.now.t
    }

    fn attempt(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        stats.force_evals += std::mem::take(&mut self.pending_fe);
        self.h_try = h;
        sys.between_steps(self.now.t, &self.now.x);
        self.stage.refresh(sys, stats)?;
        self.stage.begin_step();
        self.stages(sys, h, tol, stats)?;
        let err = self.error(sys, h, tol, stats);
        Ok(if err.is_finite() { err } else { f64::INFINITY })
    }

    fn accept(&mut self, sys: &System) {
        let s = self.tab.stages;
        self.prev.copy_from(&self.now);
        self.has_prev = true;
        self.now.t += self.h_try;
        self.now.x.copy_from_slice(&self.st.x1);
        self.now.v.copy_from_slice(&self.st.v[s - 1]);
        self.now.a.copy_from_slice(&self.st.a[s - 1]);
        sys.layout
            .difference(&self.now.x, &self.prev.x, 1.0, &mut self.disp);
        chart::rate(&self.rot, &self.disp, &self.now.v, &mut self.rate_end);
    }

    fn interpolate(&self, sys: &System, t: f64, x: &mut [f64], v: &mut [f64]) {
        let (p, n) = (&self.prev, &self.now);
        let h = n.t - p.t;
        if !self.has_prev || t >= n.t || h <= 0.0 {
            x.copy_from_slice(&n.x);
            v.copy_from_slice(&n.v);
            return;
        }
        let (h00, h10, h01, h11) = hermite(((t - p.t) / h).max(0.0));
        // the tangent-space displacement from the step's start, then the velocity
        for k in 0..v.len() {
            v[k] = h01 * self.disp[k] + h * (h10 * p.v[k] + h11 * self.rate_end[k]);
        }
        x.copy_from_slice(&p.x);
        sys.layout.advance(x, v, 1.0);
        for k in 0..v.len() {
            v[k] = if sys.mass.inv_m[k] == 0.0 {
                // fixed and prescribed coordinates keep their velocity exactly
                n.v[k]
            } else {
                h00 * p.v[k] + h01 * n.v[k] + h * (h10 * p.a[k] + h11 * n.a[k])
            };
        }
    }

    fn current(&self) -> (&[f64], &[f64]) {
        (&self.now.x, &self.now.v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sum_i b_i phi_i` for the weights `w`.
    fn dot(w: &[f64], p: &[f64]) -> f64 {
        w.iter().zip(p).map(|(a, b)| a * b).sum()
    }

    /// `A u` for the tableau's `A`.
    fn amul(t: &Tableau, u: &[f64]) -> Vec<f64> {
        (0..t.stages)
            .map(|i| (0..t.stages).map(|j| t.a[i][j] * u[j]).sum())
            .collect()
    }

    /// The residuals of the order conditions of orders `1..=p` for the weights `w`.
    fn order_residuals(t: &Tableau, w: &[f64], p: u32) -> Vec<f64> {
        let s = t.stages;
        let c = &t.c[..s];
        let one = vec![1.0; s];
        let c2: Vec<f64> = c.iter().map(|c| c * c).collect();
        let c3: Vec<f64> = c.iter().map(|c| c * c * c).collect();
        let ac = amul(t, c);
        let mut out = vec![dot(w, &one) - 1.0];
        if p >= 2 {
            out.push(dot(w, c) - 0.5);
        }
        if p >= 3 {
            out.push(dot(w, &c2) - 1.0 / 3.0);
            out.push(dot(w, &ac) - 1.0 / 6.0);
        }
        if p >= 4 {
            let cac: Vec<f64> = c.iter().zip(&ac).map(|(c, a)| c * a).collect();
            out.push(dot(w, &c3) - 0.25);
            out.push(dot(w, &cac) - 0.125);
            out.push(dot(w, &amul(t, &c2)) - 1.0 / 12.0);
            out.push(dot(w, &amul(t, &ac)) - 1.0 / 24.0);
        }
        out
    }

    /// The stability function `R(z) = 1 + z b^T (I - z A)^-1 1` (complex `z = (re, im)`), by
    /// forward substitution on the lower-triangular `I - z A`.
    fn stability(t: &Tableau, z: (f64, f64)) -> f64 {
        let s = t.stages;
        let mul = |a: (f64, f64), b: (f64, f64)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
        let div = |a: (f64, f64), b: (f64, f64)| {
            let d = b.0 * b.0 + b.1 * b.1;
            ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
        };
        let mut u = vec![(0.0, 0.0); s];
        for i in 0..s {
            let mut rhs = (1.0, 0.0);
            for j in 0..i {
                let p = mul(mul(z, (t.a[i][j], 0.0)), u[j]);
                rhs = (rhs.0 + p.0, rhs.1 + p.1);
            }
            let diag = (1.0 - z.0 * t.a[i][i], -z.1 * t.a[i][i]);
            u[i] = div(rhs, diag);
        }
        let mut r = (1.0, 0.0);
        for i in 0..s {
            let p = mul(mul(z, (t.b[i], 0.0)), u[i]);
            r = (r.0 + p.0, r.1 + p.1);
        }
        (r.0 * r.0 + r.1 * r.1).sqrt()
    }

    fn check(t: &Tableau, p: u32, phat: u32) {
        let s = t.stages;
        for i in 0..s {
            let row: f64 = t.a[i][..=i].iter().sum();
            assert!((row - t.c[i]).abs() < 1e-14, "row {i}: {row} vs c {}", t.c[i]);
            let diag = if i == 0 { 0.0 } else { t.gamma };
            assert!((t.a[i][i] - diag).abs() < 1e-15, "diagonal {i}");
            assert_eq!(t.a[i][i + 1..].iter().filter(|a| **a != 0.0).count(), 0);
        }
        assert_eq!(&t.a[s - 1][..s], &t.b[..s], "stiffly accurate");
        for (k, r) in order_residuals(t, &t.b, p).iter().enumerate() {
            assert!(r.abs() < 1e-12, "{:?} b: condition {k}: {r:e}", t.kind);
        }
        let hat = order_residuals(t, &t.bhat, phat);
        for (k, r) in hat.iter().enumerate() {
            assert!(r.abs() < 1e-11, "{:?} bhat: condition {k}: {r:e}", t.kind);
        }
        // b is not order p + 1 (the conditions are not all met by chance), bhat not phat + 1
        let next = order_residuals(t, &t.bhat, phat + 1);
        assert!(
            next.iter().any(|r| r.abs() > 1e-6),
            "{:?}: bhat of order {}",
            t.kind,
            phat + 1
        );
        // L-stable: R -> 0 at -inf, |R| <= 1 on the imaginary axis and the left half-plane
        let r_inf = stability(t, (-1e10, 0.0));
        assert!(r_inf < 1e-8, "{:?}: |R(-1e10)| = {r_inf:e}", t.kind);
        for k in 0..400 {
            let y = 10f64.powf(-3.0 + k as f64 * 0.02);
            for z in [(0.0, y), (-y, y), (-y, 0.0)] {
                let r = stability(t, z);
                assert!(r <= 1.0 + 1e-12, "{:?}: |R({z:?})| = {r}", t.kind);
            }
        }
    }

    #[test]
    fn tr_bdf2_tableau_meets_its_order_conditions_and_is_l_stable() {
        check(&Tableau::tr_bdf2(), 2, 3);
    }

    #[test]
    fn esdirk34_tableau_meets_its_order_conditions_and_is_l_stable() {
        check(&Tableau::esdirk34(), 4, 3);
    }

    #[test]
    fn hermite_basis_interpolates_ends() {
        assert_eq!(hermite(0.0), (1.0, 0.0, 0.0, 0.0));
        assert_eq!(hermite(1.0), (0.0, 0.0, 1.0, 0.0));
    }
}
