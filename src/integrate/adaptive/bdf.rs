//! `bdf`: variable-order (1-5), variable-step backward differentiation in the quasi-constant
//! step NDF form of Shampine & Reichelt 1997 ("The MATLAB ODE suite", SIAM J. Sci. Comput. 18,
//! ode15s), as scipy's `BDF` implements it (scipy/integrate/_ivp/bdf.py).
//!
//! The state is `y = (xi, v)` and `F(y) = (xi', M^-1 f(t, x, v))`, `xi` holding one position per
//! velocity coordinate ([`chart`]): a particle's, a centre's or a 2D angle's coordinate itself
//! (`xi' = v`), and on a 3D body's rotation the chart coordinate `theta` at the current
//! orientation `R_n` (`R = R_n exp([theta]x)`, `theta' = dexp^-1_theta(Omega)`). The history is
//! kept in the chart at the current point: after each accepted step the rotation columns of the
//! differences are carried to the new point's chart exactly (the grid values `(1 - nabla)^j
//! D_0`, `j = 0..k+1`, turned into orientations and taken back as `log(R_(n+1)^-1 R)`), so the
//! method is BDF on the chart's smooth ODE and keeps its order on bodies. The corrector's
//! rotation is `theta = theta_b + c dexp^-1_theta(Omega)` ([`chart::Chart::place`]).
//!
//! History: the modified divided differences `D_j = nabla^j y_n` (`j = 0..k`) at the constant
//! spacing `h` (rows `k+1`, `k+2` keep the last correction and its difference, for the order
//! selection). A step of `h` from `t_n` at order `k`, with the NDF constants
//! `gamma_k = sum_{j<=k} 1/j`, `alpha_k = (1 - kappa_k) gamma_k`,
//! `kappa = (-0.1850, -1/9, -0.0823, -0.0415, 0)` (order 5 is plain BDF5):
//! ```text
//! predictor   y_p = sum_{j=0..k} D_j
//! psi         = sum_{j=1..k} gamma_j D_j / alpha_k,   c = h / alpha_k
//! corrector   y_{n+1} = y_p - psi + c F(y_{n+1})
//!             i.e. x = xb + c v,  v = vb + c M^-1 f(t_{n+1}, x, v),  (xb, vb) = y_p - psi
//! ```
//! which is exactly the stage equation of [`StageSolver::solve`] with `g = c` (the position
//! moved by [`crate::state::Layout::advance`]). With `d = y_{n+1} - y_p` (`= nabla^{k+1}
//! y_{n+1}`), the local error is `(kappa_k gamma_k + 1/(k+1)) d` in the weighted RMS norm of
//! [`ErrorWeights`]. On acceptance `D_{k+2} = d - D_{k+1}`, `D_{k+1} = d`, then `D_j += D_{j+1}`
//! for `j = k..0`.
//!
//! Step change by a factor `r`: the differences are re-expressed at the new spacing by
//! `D <- (R(r) U)^T D` on rows `0..k`, with `R(r)_{ij} = prod_{m=1..i} (m - 1 - r j)/m`
//! (`U = R(1)`, `U^2 = I`): the same interpolating polynomial. The driver may ask any step
//! (a quarter after a failed solve); the method rescales `D` lazily when the step it is given
//! is not the one `D` is spaced for.
//!
//! Order and step policy (scipy's): after an accepted step, as long as fewer than `k+1` steps of
//! the same size were taken, the step stays; then the errors of orders `k-1` (`D_k`), `k`
//! (`d`) and `k+1` (`D_{k+2}`) give the factors `err_q^(-1/(q+1))`, the order with the largest
//! factor is taken and `h *= min(10, s max(factors))` with the safety `s = 0.9 (2 N + 1) / (2 N +
//! n_iter)` (`N = 4`, `n_iter` the step's Newton iterations). After an error-test failure
//! `h *= max(0.2, s err^(-1/(k+1)))`, and from the second failure in a row the order drops by
//! one (as CVODE does). A failed corrector solve is returned to the driver, which retries at a
//! quarter of the step. The PI controller is not used.
//!
//! Dense output (scipy's `BdfDenseOutput`): over the last step, the interpolating polynomial of
//! the history, `y(t_n + s h) = sum_{j=0..k} D_j prod_{m=0..j-1} (s + m)/(m + 1)`.
//!
//! Fixed step (`Options::adaptive = false`): constant-step BDF5 (NDF5 = BDF5). The history it
//! needs (`y` at the first five grid points after a start) is built by the variable-order method
//! itself at `rtol = atol = 1e-12` ([`START_TOL`]), landing on each grid point; then the
//! differences of the six grid points start the constant-step order-5 recursion. So the observed
//! order of a fixed-step study is 5 and not the start's.

use super::chart::{self, log_at};
use super::control::{ErrorWeights, PiController};
use super::stage::StageSolver;
use super::{AdaptiveMethod, Tolerance};
use crate::integrate::dynamics::Dynamics;
use crate::integrate::{IntegratorInfo, IntegratorKind, IntegratorStats, Options, StepError};
use crate::system::System;

/// The `bdf` integrator's properties.
pub const BDF: IntegratorInfo = IntegratorInfo {
    name: "bdf",
    order: 5,
    implicit: true,
    symplectic: false,
    stability: "A(alpha)",
    adaptive: true,
    summary:
        "variable-order (1-5) variable-step NDF/BDF (ode15s, scipy BDF); orders 1-2 A-stable, 5 A(51.8 deg)",
    // unused: adaptive implicit methods refuse contacts
    position_weight: 1.0,
    projection_inside: false,
};

/// The highest order.
pub const MAX_ORDER: usize = 5;
/// Rows of the difference array: orders `0..=MAX_ORDER` and two for the order selection.
const ROWS: usize = MAX_ORDER + 3;
/// The NDF coefficients `kappa_k` (Shampine & Reichelt 1997, table 1; 0 at order 5).
const KAPPA: [f64; MAX_ORDER + 1] = [0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0];
/// The smallest and largest step factors.
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// The Newton iteration count the safety factor is scaled by (scipy's `NEWTON_MAXITER`).
const NEWTON_ITERS: f64 = 4.0;
/// The tolerance of the start of a fixed-step run.
pub const START_TOL: Tolerance = Tolerance {
    rtol: 1e-12,
    atol: 1e-12,
};
/// Consecutive failed solves of the fixed-step start before it gives up.
const START_FAILURES: usize = 10;

/// `gamma_k = sum_{j=1..k} 1/j`.
fn gamma(k: usize) -> f64 {
    (1..=k).map(|j| 1.0 / j as f64).sum()
}

/// `alpha_k = (1 - kappa_k) gamma_k`.
fn alpha(k: usize) -> f64 {
    (1.0 - KAPPA[k]) * gamma(k)
}

/// The error constant `kappa_k gamma_k + 1/(k+1)`.
fn error_const(k: usize) -> f64 {
    KAPPA[k] * gamma(k) + 1.0 / (k + 1) as f64
}

/// `R(r)` of order `k` ((k+1) x (k+1)).
fn r_matrix(k: usize, r: f64, out: &mut [[f64; MAX_ORDER + 1]; MAX_ORDER + 1]) {
    for j in 0..=k {
        out[0][j] = 1.0;
    }
    for i in 1..=k {
        out[i][0] = 0.0;
        for j in 1..=k {
            out[i][j] = out[i - 1][j] * (i as f64 - 1.0 - r * j as f64) / i as f64;
        }
    }
}

/// The velocity error the norm measures: `e`, or `h e` (in `buf`) when the velocities are index-2
/// variables (hard constraints on the positions kept by the corrector's KKT rows: the velocity's
/// normal part is fixed by `C(xb + c v) = 0`, so its error estimate does not shrink with `h`;
/// Hairer & Wanner, "Solving ODEs II", VII.3, scale such components by `h`).
fn velocity_error<'a>(e: &'a [f64], h: Option<f64>, buf: &'a mut [f64]) -> &'a [f64] {
    match h {
        None => e,
        Some(h) => {
            for (b, &x) in buf.iter_mut().zip(e) {
                *b = h * x;
            }
            buf
        }
    }
}

/// The attempted step, kept until it is accepted or replaced.
#[derive(Clone, Copy, Debug, Default)]
struct Trial {
    /// its error (weighted RMS)
    err: f64,
    /// the Newton iterations of its corrector
    iters: usize,
}

/// The variable-order BDF method (see the module documentation).
pub struct Bdf {
    stage: StageSolver,
    /// the initial slope's acceleration (with the constraint force when they are kept by KKT)
    dynamics: Dynamics,
    weights: ErrorWeights,
    /// the length of `y`'s position part `xi` (one per velocity coordinate, `nv`)
    nx: usize,
    ny: usize,
    /// the current point's positions (the chart's base)
    base: Vec<f64>,
    /// the velocity offsets of the 3D rotations (their chart columns) and the position offsets
    /// of their quaternions
    rot: Vec<usize>,
    rot_q: Vec<usize>,
    /// the previous point's positions (scratch of the chart's move)
    old_base: Vec<f64>,
    /// the corrector's base in chart coordinates
    xib: Vec<f64>,
    /// the grid points' positions of the fixed-step start (rows of `layout.nx()`)
    start_x: Vec<f64>,
    /// the difference array, `ROWS` rows of `ny = 2 nv`
    d: Vec<f64>,
    /// the current order
    order: usize,
    /// the step the differences are spaced for
    h: f64,
    /// the current time `t_n`
    t: f64,
    /// accepted steps since the step size last changed
    n_equal: usize,
    /// error-test failures in a row
    fails: usize,
    /// the order and step of the last accepted step (its dense output)
    dense_order: usize,
    /// the last attempt
    trial: Trial,
    /// the errors of orders k-1 and k+1 after the last accepted step (infinite: not available)
    err_m: f64,
    err_p: f64,
    tol: Tolerance,
    // scratch: predictor, (xb, vb), the corrector's solution, the correction, forces
    y_pred: Vec<f64>,
    xb: Vec<f64>,
    vb: Vec<f64>,
    x_new: Vec<f64>,
    v_new: Vec<f64>,
    corr: Vec<f64>,
    /// the scaled velocity error (with `index2`)
    ev: Vec<f64>,
    /// the velocities are index-2 variables (hard constraints kept by KKT): their error is
    /// measured times `h`
    index2: bool,
    f: Vec<f64>,
    /// force evaluations of `reset` not yet counted
    pending_nfe: usize,
    /// accepted steps at each order (index 1..=5)
    order_steps: [usize; MAX_ORDER + 1],
    /// fixed-step mode: the grid points of the start (rows of `ny`) and how many are known
    fixed_step: bool,
    start: Vec<f64>,
    n_start: usize,
    /// the internal step of the fixed-step start
    start_h: Option<f64>,
    /// the time of the last grid point (the start of the current output step)
    t_grid: f64,
    /// the last attempt was a start step (already advanced)
    start_done: bool,
}

impl Bdf {
    /// Builds the stage solver for `sys` (with the hard constraints in the KKT system when
    /// `kkt`) and every buffer.
    pub fn new(sys: &System, opts: &Options, kkt: bool) -> Result<Self, StepError> {
        let layout = &sys.layout;
        let (nx, nv) = (layout.nv(), layout.nv());
        let ny = nx + nv;
        Ok(Bdf {
            base: vec![0.0; layout.nx()],
            rot: chart::rotations(layout),
            rot_q: (0..layout.n_bodies())
                .filter(|&b| layout.kind(b) == crate::state::BodyKind::Rigid)
                .map(|b| layout.x_offset(b) + 3)
                .collect(),
            old_base: vec![0.0; layout.nx()],
            xib: vec![0.0; nv],
            start_x: vec![0.0; (MAX_ORDER + 1) * layout.nx()],
            stage: StageSolver::new(sys, opts, kkt)?,
            dynamics: Dynamics::new(sys, kkt)?,
            weights: ErrorWeights::new(layout),
            nx,
            ny,
            d: vec![0.0; ROWS * ny],
            order: 1,
            h: 1.0,
            t: 0.0,
            n_equal: 0,
            fails: 0,
            dense_order: 1,
            trial: Trial::default(),
            err_m: f64::INFINITY,
            err_p: f64::INFINITY,
            tol: Tolerance {
                rtol: opts.rtol,
                atol: opts.atol,
            },
            y_pred: vec![0.0; ny],
            xb: vec![0.0; layout.nx()],
            vb: vec![0.0; nv],
            x_new: vec![0.0; layout.nx()],
            v_new: vec![0.0; nv],
            corr: vec![0.0; ny],
            ev: vec![0.0; nv],
            index2: kkt && !sys.constraints.is_empty(),
            f: vec![0.0; nv],
            pending_nfe: 0,
            order_steps: [0; MAX_ORDER + 1],
            fixed_step: !opts.adaptive,
            start: vec![0.0; (MAX_ORDER + 1) * ny],
            n_start: 0,
            start_h: None,
            t_grid: 0.0,
            start_done: false,
        })
    }

    /// The current order.
    pub fn order(&self) -> usize {
        self.order
    }

    /// How many accepted steps were taken at each order (index `k` for order `k`, 1 to 5; index
    /// 0 unused), since the method was built.
    pub fn order_steps(&self) -> [usize; MAX_ORDER + 1] {
        self.order_steps
    }

    /// The highest order an accepted step used (0 before the first).
    pub fn max_order_used(&self) -> usize {
        (1..=MAX_ORDER)
            .rev()
            .find(|&k| self.order_steps[k] > 0)
            .unwrap_or(0)
    }

    /// Re-expresses the differences of rows `0..=order` at the spacing `r h`.
    fn rescale(&mut self, r: f64) {
        let k = self.order;
        let mut rm = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
        let mut u = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
        r_matrix(k, r, &mut rm);
        r_matrix(k, 1.0, &mut u);
        // ru = R U
        let mut ru = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
        for i in 0..=k {
            for j in 0..=k {
                ru[i][j] = (0..=k).map(|m| rm[i][m] * u[m][j]).sum();
            }
        }
        let ny = self.ny;
        let mut col = [0.0; MAX_ORDER + 1];
        for c in 0..ny {
            for (j, e) in col.iter_mut().enumerate().take(k + 1) {
                *e = self.d[j * ny + c];
            }
            for i in 0..=k {
                self.d[i * ny + c] = (0..=k).map(|j| ru[j][i] * col[j]).sum();
            }
        }
    }

    /// Sets the step the differences are spaced for to `h`.
    fn set_step(&mut self, h: f64) {
        if h != self.h {
            self.rescale(h / self.h);
            self.h = h;
            self.n_equal = 0;
        }
    }

    /// The predictor `y_p`, the corrector's base `(xb, vb) = y_p - psi` and its guess `v = v_p`.
    fn predict(&mut self, sys: &System) {
        let (k, ny, nx) = (self.order, self.ny, self.nx);
        let a = alpha(k);
        let mut g = [0.0; MAX_ORDER + 1];
        for (j, e) in g.iter_mut().enumerate().take(k + 1).skip(1) {
            *e = gamma(j) / a;
        }
        for c in 0..ny {
            let (mut yp, mut psi) = (self.d[c], 0.0);
            for (j, gj) in g.iter().enumerate().take(k + 1).skip(1) {
                let dj = self.d[j * ny + c];
                yp += dj;
                psi += gj * dj;
            }
            self.y_pred[c] = yp;
            if c < nx {
                self.xib[c] = yp - psi;
            } else {
                self.vb[c - nx] = yp - psi;
                self.v_new[c - nx] = yp;
            }
        }
        let xib = &self.xib;
        chart::from_chart(&sys.layout, &self.base, |c| xib[c], &mut self.xb);
        if !self.rot.is_empty() {
            self.stage.set_chart(&self.base, &self.xib);
        }
    }

    /// One attempt of `h` at the current order: the corrector solve and its error.
    fn try_step(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        self.set_step(h);
        self.predict(sys);
        // the age of the kept matrix counts in attempted steps (CVODE's msbp)
        sys.between_steps(self.t, &self.d[..self.nx]);
        self.stage.refresh(sys, stats)?;
        self.stage.begin_step();
        let c = h / alpha(self.order);
        let before = stats.newton_iterations;
        let r = self.stage.solve(
            sys,
            self.t + h,
            &self.xb,
            &self.vb,
            c,
            &mut self.v_new,
            &mut self.x_new,
            tol,
            stats,
        );
        self.trial.iters = stats.newton_iterations - before;
        r?;
        let nx = self.nx;
        // `xi_new = xi_b + c K` (`x_new` itself but on the rotations, whose `K` is `dexp^-1`)
        let k = self.stage.rates();
        for i in 0..nx {
            self.corr[i] = (self.xib[i] + c * k[i]) - self.y_pred[i];
        }
        for i in 0..self.v_new.len() {
            self.corr[nx + i] = self.v_new[i] - self.y_pred[nx + i];
        }
        let (cx, cv) = self.corr.split_at(nx);
        let cv = velocity_error(cv, self.index2.then_some(h), &mut self.ev);
        let v0 = &self.d[nx..self.ny];
        let norm = self
            .weights
            .norm(tol, cx, cv, &self.base, &self.x_new, v0, &self.v_new);
        let err = error_const(self.order) * norm;
        self.trial.err = if err.is_finite() { err } else { f64::INFINITY };
        Ok(self.trial.err)
    }

    /// The weighted norm of row `j` at the current point (for the order selection).
    fn row_norm(&mut self, j: usize) -> f64 {
        let (nx, ny) = (self.nx, self.ny);
        let (ex, ev) = self.d[j * ny..(j + 1) * ny].split_at(nx);
        let ev = velocity_error(ev, self.index2.then_some(self.h), &mut self.ev);
        let v0 = &self.d[nx..ny];
        self.weights
            .norm(&self.tol, ex, ev, &self.base, &self.base, v0, v0)
    }

    /// Takes the attempted step: updates the differences with its correction, and moves the
    /// chart to the new point.
    fn take_step(&mut self, sys: &System) {
        let (k, ny) = (self.order, self.ny);
        for c in 0..ny {
            let dc = self.corr[c];
            self.d[(k + 2) * ny + c] = dc - self.d[(k + 1) * ny + c];
            self.d[(k + 1) * ny + c] = dc;
            for i in (0..=k).rev() {
                self.d[i * ny + c] += self.d[(i + 1) * ny + c];
            }
        }
        self.move_chart(sys, k + 1);
        self.t += self.h;
        self.n_equal += 1;
        self.fails = 0;
        self.dense_order = k;
        self.order_steps[k] += 1;
        self.err_m = f64::INFINITY;
        self.err_p = f64::INFINITY;
        if self.n_equal > k {
            if k > 1 {
                self.err_m = error_const(k - 1) * self.row_norm(k);
            }
            if k < MAX_ORDER {
                self.err_p = error_const(k + 1) * self.row_norm(k + 2);
            }
        }
    }

    /// The new point `x_(n+1)` from row 0, and the rotation columns of rows `0..=rows` carried
    /// from the chart at `x_n` to the chart at `x_(n+1)`: the grid values `y_(n+1-j) = (1 -
    /// nabla)^j D_0` become orientations `R_n exp(theta_j)` and come back as
    /// `log(R_(n+1)^-1 R_n exp(theta_j))`, whose differences are the new rows. Exact: the method
    /// uses the history only at its grid points.
    fn move_chart(&mut self, sys: &System, rows: usize) {
        let ny = self.ny;
        if self.rot.is_empty() {
            self.base.copy_from_slice(&self.d[..self.nx]);
            return;
        }
        let mut old_base = std::mem::take(&mut self.old_base);
        old_base.copy_from_slice(&self.base);
        let d0 = &self.d[..ny];
        chart::from_chart(&sys.layout, &old_base, |c| d0[c], &mut self.base);
        for (&o, &xq) in self.rot.iter().zip(&self.rot_q) {
            let (q_old, q_new) = (&old_base[xq..xq + 4], &self.base[xq..xq + 4]);
            let mut vals = [[0.0; 3]; ROWS];
            for (j, val) in vals.iter_mut().enumerate().take(rows + 1) {
                // y_(n+1-j) = sum_i (-1)^i C(j, i) D_i
                let mut binom = 1.0;
                let mut th = [0.0; 3];
                for i in 0..=j {
                    for (a, t) in th.iter_mut().enumerate() {
                        *t += binom * self.d[i * ny + o + a];
                    }
                    binom *= -((j - i) as f64) / (i + 1) as f64;
                }
                let q = rotate(q_old, &th);
                *val = if j == 0 { [0.0; 3] } else { log_at(q_new, &q) };
            }
            for i in 0..=rows {
                let mut binom = 1.0;
                let mut di = [0.0; 3];
                for (j, val) in vals.iter().enumerate().take(i + 1) {
                    for a in 0..3 {
                        di[a] += binom * val[a];
                    }
                    binom *= -((i - j) as f64) / (j + 1) as f64;
                }
                self.d[i * ny + o..i * ny + o + 3].copy_from_slice(&di);
            }
        }
        self.old_base = old_base;
    }

    /// The safety factor of the last attempt (fewer Newton iterations: closer to 0.9... 1).
    fn safety(&self) -> f64 {
        let n = self.trial.iters.max(1) as f64;
        0.9 * (2.0 * NEWTON_ITERS + 1.0) / (2.0 * NEWTON_ITERS + n)
    }

    /// Resets the history to `(t, y)` at order 1, `y` being in row 0 already (`D_1 = F(y)` at
    /// unit spacing).
    fn restart_here(&mut self, sys: &System, t: f64) {
        let (nx, ny) = (self.nx, self.ny);
        self.d[ny..].iter_mut().for_each(|e| *e = 0.0);
        let (y, rest) = self.d.split_at_mut(ny);
        let (x, v) = (&self.base[..], &y[nx..]);
        // D_1 = F(y): the rate of xi at the chart's base is the velocity itself
        rest[..nx].copy_from_slice(v);
        let a = &mut rest[nx..ny];
        // the constrained acceleration when the constraints are kept (KKT) by the corrector, so
        // that the first predictor does not leave the constraints; the free one if that fails
        if self.dynamics.acceleration(sys, t, x, v, a).is_err() {
            sys.acceleration(t, x, v, &mut self.f, a);
        }
        self.pending_nfe += 1;
        self.order = 1;
        self.dense_order = 1;
        self.h = 1.0;
        self.t = t;
        self.n_equal = 0;
        self.fails = 0;
        self.err_m = f64::INFINITY;
        self.err_p = f64::INFINITY;
    }

    /// Fixed-step mode, before the history is built: integrates to `t + h` with the variable
    /// order method at [`START_TOL`], landing on `t + h`, and records the grid point; the sixth
    /// point starts the constant-step order-5 recursion.
    fn start_step(&mut self, sys: &System, h: f64, stats: &mut IntegratorStats) -> Result<(), StepError> {
        let (t0, ny, nxw) = (self.t, self.ny, self.base.len());
        if self.n_start == 0 {
            let (y0, s0) = (&self.d[..ny], &mut self.start[..ny]);
            s0.copy_from_slice(y0);
            self.start_x[..nxw].copy_from_slice(&self.base);
            self.n_start = 1;
        }
        let t_end = t0 + h;
        let mut hs = self.start_h.unwrap_or(h).min(h);
        let (mut failures, mut steps) = (0, 0);
        let mut ctl = PiController::default();
        // the order selection's norms too
        self.tol = START_TOL;
        while self.t < t_end - 1e-13 * t_end.abs().max(h) {
            let hn = hs.min(t_end - self.t);
            if hn.is_nan() || hn <= 16.0 * f64::EPSILON * t_end.abs().max(h) {
                self.restart_from_start(sys, hn);
                return Err(StepError::StepSizeTooSmall(hn));
            }
            match self.try_step(sys, hn, &START_TOL, stats) {
                Ok(err) if err <= 1.0 => {
                    self.take_step(sys);
                    steps += 1;
                    failures = 0;
                    hs = self.propose(hn, err, true, &mut ctl);
                }
                Ok(err) => {
                    stats.rejected_steps += 1;
                    stats.error_test_failures += 1;
                    hs = self.propose(hn, err, false, &mut ctl);
                }
                Err(e) => {
                    stats.rejected_steps += 1;
                    failures += 1;
                    if failures >= START_FAILURES {
                        self.restart_from_start(sys, hn);
                        return Err(e);
                    }
                    hs = 0.25 * hn;
                }
            }
        }
        // the driver counts this attempt as one accepted step
        stats.accepted_steps += steps.max(1) - 1;
        self.start_h = Some(hs);
        let n = self.n_start;
        let (y, s) = (&self.d[..ny], &mut self.start[n * ny..(n + 1) * ny]);
        s.copy_from_slice(y);
        self.start_x[n * nxw..(n + 1) * nxw].copy_from_slice(&self.base);
        self.n_start += 1;
        if self.n_start == MAX_ORDER + 1 {
            self.constant_history(h);
        }
        Ok(())
    }

    /// After a failed start step: back to the last grid point (at order 1), with a smaller
    /// first step.
    fn restart_from_start(&mut self, sys: &System, hs: f64) {
        let (n, ny, nxw) = (self.n_start - 1, self.ny, self.base.len());
        self.d[..ny].copy_from_slice(&self.start[n * ny..(n + 1) * ny]);
        self.base.copy_from_slice(&self.start_x[n * nxw..(n + 1) * nxw]);
        self.restart_here(sys, self.t_grid);
        self.start_h = Some(0.25 * hs);
    }

    /// The constant-step history of order 5 from the six grid points of the start (spacing `h`):
    /// `D_j = nabla^j y_5`, the rotations in the chart at the last grid point (each grid point
    /// was recorded in its own chart).
    fn constant_history(&mut self, h: f64) {
        let (ny, k, nxw) = (self.ny, MAX_ORDER, self.base.len());
        for j in 0..=k {
            let src = (k - j) * ny;
            self.d[j * ny..(j + 1) * ny].copy_from_slice(&self.start[src..src + ny]);
            let xs = &self.start_x[(k - j) * nxw..(k - j + 1) * nxw];
            for (&o, &xq) in self.rot.iter().zip(&self.rot_q) {
                let th = log_at(&self.base[xq..xq + 4], &xs[xq..xq + 4]);
                self.d[j * ny + o..j * ny + o + 3].copy_from_slice(&th);
            }
        }
        self.d[(k + 1) * ny..].iter_mut().for_each(|e| *e = 0.0);
        for level in 1..=k {
            for j in (level..=k).rev() {
                for c in 0..ny {
                    self.d[j * ny + c] = self.d[(j - 1) * ny + c] - self.d[j * ny + c];
                }
            }
        }
        self.order = k;
        self.dense_order = k;
        self.h = h;
        self.n_equal = k;
    }
}

impl AdaptiveMethod for Bdf {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::Bdf
    }

    fn error_order(&self) -> u32 {
        self.order as u32
    }

    fn reset(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64]) {
        let nx = self.nx;
        self.base.copy_from_slice(x);
        chart::to_chart(&sys.layout, x, &mut self.d[..nx]);
        self.d[nx..self.ny].copy_from_slice(v);
        self.restart_here(sys, t);
        self.stage.invalidate();
        self.n_start = 0;
        self.t_grid = t;
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn attempt(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError> {
        stats.force_evals += std::mem::take(&mut self.pending_nfe);
        self.tol = *tol;
        if self.fixed_step && self.n_start <= MAX_ORDER {
            self.start_step(sys, h, stats)?;
            self.start_done = true;
            stats.force_evals += std::mem::take(&mut self.pending_nfe);
            return Ok(0.0);
        }
        self.try_step(sys, h, tol, stats)
    }

    fn accept(&mut self, sys: &System) {
        if self.start_done {
            // the start step advanced itself
            self.start_done = false;
        } else {
            self.take_step(sys);
        }
        self.t_grid = self.t;
    }

    /// The order and step policy of the module documentation (the PI controller is not used).
    fn propose(&mut self, h: f64, err: f64, accepted: bool, _ctl: &mut PiController) -> f64 {
        let k = self.order;
        if !accepted {
            self.fails += 1;
            let fac = if err.is_finite() {
                (self.safety() * err.powf(-1.0 / (k + 1) as f64)).clamp(MIN_FACTOR, 1.0)
            } else {
                MIN_FACTOR
            };
            if self.fails >= 2 && k > 1 {
                self.order -= 1;
            }
            return h * fac;
        }
        if self.n_equal <= k {
            return h;
        }
        let cand = [self.err_m, err, self.err_p];
        let mut best = (0.0, 1usize);
        for (i, &e) in cand.iter().enumerate() {
            let q = (k + i) as f64; // order k - 1 + i, exponent 1/(order + 1)
            let f = if e.is_finite() {
                e.max(1e-10).powf(-1.0 / q)
            } else {
                0.0
            };
            if f > best.0 {
                best = (f, i);
            }
        }
        self.order = k + best.1 - 1;
        h * (self.safety() * best.0).min(MAX_FACTOR)
    }

    fn interpolate(&self, sys: &System, t: f64, x: &mut [f64], v: &mut [f64]) {
        let (nx, ny, h) = (self.nx, self.ny, self.h);
        let mut p = [0.0; MAX_ORDER + 1];
        p[0] = 1.0;
        for j in 1..=self.dense_order {
            let m = (j - 1) as f64;
            p[j] = p[j - 1] * (t - (self.t - m * h)) / ((m + 1.0) * h);
        }
        let y = |c: usize| {
            (0..=self.dense_order)
                .map(|j| p[j] * self.d[j * ny + c])
                .sum::<f64>()
        };
        chart::from_chart(&sys.layout, &self.base, y, x);
        for c in nx..ny {
            v[c - nx] = y(c);
        }
    }

    fn current(&self) -> (&[f64], &[f64]) {
        (&self.base, &self.d[self.nx..self.ny])
    }
}

/// The quaternion `q exp(theta / 2)` (one body's orientation turned by `theta` in its axes).
fn rotate(q: &[f64], theta: &[f64; 3]) -> [f64; 4] {
    let r = crate::state::quaternion(q)
        * nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(*theta));
    [r.w, r.i, r.j, r.k]
}
