//! Explicit Runge-Kutta methods on the first-order system `x' = v, v' = a(t, x, v)`.
//!
//! Stage `i` has velocity `V_i = v0 + h sum_j a_ij A_j` and position `X_i = x0 (+) h sum_j a_ij V_j`
//! (through [`crate::state::Layout::advance`]), and `A_i = a(t + c_i h, X_i, V_i)`. The step is
//! `v1 = v0 + h sum_i b_i A_i`, `x1 = x0 (+) h sum_i b_i V_i`.
//!
//! On a 3D rigid body's rotation the sums run over the rates of the tangent coordinates instead,
//! `K_i = dexp^-1_{theta_i}(V_i)` with `theta_i = h sum_j a_ij K_j` ([`crate::state::Layout::tangent_rate`]):
//! the Runge-Kutta-Munthe-Kaas method (Munthe-Kaas 1998). Summing the body velocities `V_i`
//! themselves would leave the orientation second order (tests/rigid_dynamics.rs measures both).
//!
//! - `rk4`: the classical fourth-order method (Kutta 1901).
//! - `rk45`: Dormand & Prince (1980) 5(4) with the FSAL property. The run's step `h` is an output
//!   interval: inside it the method takes adaptive substeps with error control
//!   `err = rms_i(e_i / (atol + rtol max(|y0_i|, |y1_i|)))` over positions and velocities, a substep
//!   being accepted when `err <= 1`, and the next size `h * min(5, max(0.2, 0.9 err^(-1/5)))`.
//!   Accepted and rejected substeps are counted. With `adaptive = false` it takes one fifth-order
//!   step of `h`.

use super::adaptive::control::{position_of, NO_POSITION};
use super::dynamics::Dynamics;
use super::{Integrator, IntegratorInfo, IntegratorKind, IntegratorStats, Options, StepError};
use crate::state::State;
use crate::system::System;

/// Classical RK4.
pub const RK4: IntegratorInfo = IntegratorInfo {
    name: "rk4",
    order: 4,
    implicit: false,
    symplectic: false,
    stability: "conditional",
    adaptive: false,
    summary: "classical fourth-order Runge-Kutta; slowly dissipates oscillators",
    position_weight: 0.5,
    projection_inside: false,
};
/// Dormand-Prince 5(4).
pub const RK45: IntegratorInfo = IntegratorInfo {
    name: "rk45",
    order: 5,
    implicit: false,
    symplectic: false,
    stability: "conditional",
    adaptive: true,
    summary: "adaptive Dormand-Prince 5(4) with error control (--rtol, --atol)",
    position_weight: 0.5,
    projection_inside: false,
};

const RK4_A: [&[f64]; 4] = [&[], &[0.5], &[0.0, 0.5], &[0.0, 0.0, 1.0]];
const RK4_B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
const RK4_C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];

const DP_A: [&[f64]; 7] = [
    &[],
    &[1.0 / 5.0],
    &[3.0 / 40.0, 9.0 / 40.0],
    &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
    &[
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
    ],
    &[
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
    ],
    &[
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
const DP_B: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];
/// fifth- minus fourth-order weights
const DP_E: [f64; 7] = [
    35.0 / 384.0 - 5179.0 / 57600.0,
    0.0,
    500.0 / 1113.0 - 7571.0 / 16695.0,
    125.0 / 192.0 - 393.0 / 640.0,
    -2187.0 / 6784.0 + 92097.0 / 339200.0,
    11.0 / 84.0 - 187.0 / 2100.0,
    -1.0 / 40.0,
];
const DP_C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];

/// An explicit Runge-Kutta method (fixed step, or adaptive with an embedded pair).
pub struct ExplicitRk {
    kind: IntegratorKind,
    a: &'static [&'static [f64]],
    b: &'static [f64],
    c: &'static [f64],
    e: Option<&'static [f64]>,
    rtol: f64,
    atol: f64,
    adaptive: bool,
    /// stage velocities and accelerations
    vs: Vec<Vec<f64>>,
    /// stage rates of the tangent coordinates `K_i = dexp^-1_{theta_i}(V_i)` (3D rigid bodies:
    /// Runge-Kutta-Munthe-Kaas); empty when the layout has none (then `K_i = V_i`)
    rates: Vec<Vec<f64>>,
    acc: Vec<Vec<f64>>,
    dynamics: Dynamics,
    xs: Vec<f64>,
    incr: Vec<f64>,
    /// the velocity error `sum e_i A_i` of the last attempt (its position error goes in `incr`)
    err_v: Vec<f64>,
    x1: Vec<f64>,
    v1: Vec<f64>,
    /// for each velocity coordinate, the position coordinate whose size scales its position error
    /// (a particle's, a rigid body's centre), or [`NO_POSITION`] (a rigid body's rotation, whose
    /// quaternion has unit size)
    position_of: Vec<usize>,
    /// last accepted substep size (rk45)
    h_sub: Option<f64>,
    /// FSAL: the last stage's acceleration is valid at this time
    fsal: Option<f64>,
}

/// `y += a x` and `z += b w` in one pass (the stage sums of [`ExplicitRk::attempt`]; zipped
/// slices, so the loop carries no bounds checks).
#[inline]
fn axpy_pair(a: f64, x: &[f64], y: &mut [f64], b: f64, w: &[f64], z: &mut [f64]) {
    for ((yk, xk), (zk, wk)) in y.iter_mut().zip(x).zip(z.iter_mut().zip(w)) {
        *yk += a * xk;
        *zk += b * wk;
    }
}

impl ExplicitRk {
    #[allow(clippy::too_many_arguments)]
    fn with(
        sys: &System,
        kind: IntegratorKind,
        a: &'static [&'static [f64]],
        b: &'static [f64],
        c: &'static [f64],
        e: Option<&'static [f64]>,
        opts: Option<&Options>,
        multipliers: bool,
    ) -> Result<Self, StepError> {
        let s = b.len();
        let (nx, nv) = (sys.layout.nx(), sys.nv());
        Ok(ExplicitRk {
            kind,
            a,
            b,
            c,
            e,
            rtol: opts.map_or(1e-6, |o| o.rtol),
            atol: opts.map_or(1e-9, |o| o.atol),
            adaptive: opts.is_some_and(|o| o.adaptive) && e.is_some(),
            vs: vec![vec![0.0; nv]; s],
            rates: if sys.layout.has_rotations() {
                vec![vec![0.0; nv]; s]
            } else {
                Vec::new()
            },
            acc: vec![vec![0.0; nv]; s],
            dynamics: Dynamics::new(sys, multipliers)?,
            xs: vec![0.0; nx],
            incr: vec![0.0; nv],
            err_v: vec![0.0; nv],
            x1: vec![0.0; nx],
            v1: vec![0.0; nv],
            position_of: if e.is_some() {
                position_of(&sys.layout)
            } else {
                Vec::new()
            },
            h_sub: None,
            fsal: None,
        })
    }
    /// Classical RK4; with `multipliers` the hard constraints add their multiplier force.
    pub fn rk4(sys: &System, multipliers: bool) -> Result<Self, StepError> {
        Self::with(
            sys,
            IntegratorKind::Rk4,
            &RK4_A,
            &RK4_B,
            &RK4_C,
            None,
            None,
            multipliers,
        )
    }
    /// Dormand-Prince 5(4); with `multipliers` the hard constraints add their multiplier force.
    pub fn dopri5(sys: &System, opts: &Options, multipliers: bool) -> Result<Self, StepError> {
        Self::with(
            sys,
            IntegratorKind::Rk45,
            &DP_A,
            &DP_B,
            &DP_C,
            Some(&DP_E),
            Some(opts),
            multipliers,
        )
    }

    /// One RK step of size `h` from `(t, x, v)` into `x1`, `v1`; returns the number of force
    /// evaluations. When `first_known`, `acc[0]` already holds `a(t, x, v)` (FSAL).
    fn attempt(
        &mut self,
        sys: &System,
        t: f64,
        x: &[f64],
        v: &[f64],
        h: f64,
        first_known: bool,
    ) -> Result<usize, StepError> {
        let s = self.b.len();
        let mut evals = 0;
        for i in 0..s {
            if i == 0 {
                self.vs[0].copy_from_slice(v);
                if let Some(k0) = self.rates.first_mut() {
                    k0.copy_from_slice(v);
                }
                if !first_known {
                    self.dynamics.acceleration(sys, t, x, v, &mut self.acc[0])?;
                    evals += 1;
                }
                continue;
            }
            let ai = self.a[i];
            // V_i = v + h sum a_ij A_j ; incr = sum a_ij V_j
            {
                let (done, rest) = self.vs.split_at_mut(i);
                let vi = &mut rest[0];
                vi.copy_from_slice(v);
                self.incr.iter_mut().for_each(|q| *q = 0.0);
                for (j, &aij) in ai.iter().enumerate() {
                    if aij != 0.0 {
                        let kj = if self.rates.is_empty() {
                            &done[j]
                        } else {
                            &self.rates[j]
                        };
                        axpy_pair(h * aij, &self.acc[j], vi, aij, kj, &mut self.incr);
                    }
                }
            }
            self.xs.copy_from_slice(x);
            sys.layout.advance(&mut self.xs, &self.incr, h);
            let (acc_i, vi) = (&mut self.acc[i], &self.vs[i]);
            self.dynamics
                .acceleration(sys, t + self.c[i] * h, &self.xs, vi, acc_i)?;
            evals += 1;
            if !self.rates.is_empty() {
                sys.layout
                    .tangent_rate(&self.incr, h, &self.vs[i], &mut self.rates[i]);
            }
        }
        // combine
        self.v1.copy_from_slice(v);
        self.incr.iter_mut().for_each(|q| *q = 0.0);
        for i in 0..s {
            let bi = self.b[i];
            if bi != 0.0 {
                let ki = if self.rates.is_empty() {
                    &self.vs[i]
                } else {
                    &self.rates[i]
                };
                axpy_pair(h * bi, &self.acc[i], &mut self.v1, bi, ki, &mut self.incr);
            }
        }
        self.x1.copy_from_slice(x);
        sys.layout.advance(&mut self.x1, &self.incr, h);
        Ok(evals)
    }

    /// Scaled RMS error estimate of the last attempt: over every velocity coordinate `k`, the
    /// velocity error `h sum e_i A_i` and the position error `h sum e_i V_i` (in the tangent
    /// space, one per velocity coordinate), the latter scaled by the position coordinate it moves
    /// ([`position_of`]; a rotation by the unit size of its quaternion).
    fn error(&mut self, x: &[f64], v: &[f64], h: f64) -> f64 {
        let e = self.e.expect("embedded pair");
        let nv = v.len();
        self.err_v.iter_mut().for_each(|q| *q = 0.0);
        self.incr.iter_mut().for_each(|q| *q = 0.0);
        for (i, &ei) in e.iter().enumerate() {
            if ei != 0.0 {
                axpy_pair(
                    h * ei,
                    &self.acc[i],
                    &mut self.err_v,
                    h * ei,
                    &self.vs[i],
                    &mut self.incr,
                );
            }
        }
        let mut sum = 0.0;
        for k in 0..nv {
            let (ev, ex) = (self.err_v[k], self.incr[k]);
            let sv = self.atol + self.rtol * v[k].abs().max(self.v1[k].abs());
            sum += (ev / sv).powi(2);
            let j = self.position_of[k];
            let size = if j == NO_POSITION {
                1.0
            } else {
                x[j].abs().max(self.x1[j].abs())
            };
            let sx = self.atol + self.rtol * size;
            sum += (ex / sx).powi(2);
        }
        (sum / (2 * nv) as f64).sqrt()
    }
}

impl Integrator for ExplicitRk {
    fn kind(&self) -> IntegratorKind {
        self.kind
    }

    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let mut stats = IntegratorStats::default();
        if !self.adaptive {
            let x = std::mem::take(&mut s.x);
            let v = std::mem::take(&mut s.v);
            let r = self.attempt(sys, s.t, &x, &v, h, false);
            s.x = x;
            s.v = v;
            stats.force_evals += r?;
            s.x.copy_from_slice(&self.x1);
            s.v.copy_from_slice(&self.v1);
            s.t += h;
            stats.accepted_steps = 1;
            return Ok(stats);
        }
        let t_end = s.t + h;
        let mut hs = self.h_sub.unwrap_or(h).min(h);
        let last = self.b.len() - 1;
        let mut guard = 0usize;
        while s.t < t_end {
            guard += 1;
            if guard > 10_000_000 {
                return Err(StepError::StepSizeTooSmall(hs).with_work(stats));
            }
            let remaining = t_end - s.t;
            // take the rest of the interval when it fits, or when stopping short would leave a
            // sliver below 1% of a substep (that sliver would underflow the step size check)
            let final_sub = hs >= remaining * (1.0 - 1e-12) || remaining - hs < 0.01 * hs;
            let hh = if final_sub { remaining } else { hs };
            if hh <= 1e-14 * s.t.abs().max(1.0) {
                return Err(StepError::StepSizeTooSmall(hh).with_work(stats));
            }
            let first_known = self.fsal == Some(s.t);
            let x = std::mem::take(&mut s.x);
            let v = std::mem::take(&mut s.v);
            let r = self.attempt(sys, s.t, &x, &v, hh, first_known);
            let err = self.error(&x, &v, hh);
            s.x = x;
            s.v = v;
            stats.force_evals += r?;
            if !err.is_finite() {
                stats.rejected_steps += 1;
                hs = hh * 0.2;
                self.fsal = Some(s.t);
                continue;
            }
            let fac = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 {
                s.x.copy_from_slice(&self.x1);
                s.v.copy_from_slice(&self.v1);
                s.t = if final_sub { t_end } else { s.t + hh };
                stats.accepted_steps += 1;
                // FSAL: the last stage is a(t + h, x1, v1)
                let (first, rest) = self.acc.split_at_mut(1);
                first[0].copy_from_slice(&rest[last - 1]);
                self.fsal = Some(s.t);
                if !final_sub || fac < 1.0 {
                    hs = hh * fac.min(if final_sub { 1.0 } else { 5.0 });
                }
                if final_sub && fac >= 1.0 {
                    hs = hs.max(hh);
                }
            } else {
                stats.rejected_steps += 1;
                stats.error_test_failures += 1;
                hs = hh * fac.min(1.0);
                self.fsal = Some(s.t);
            }
        }
        self.h_sub = Some(hs);
        Ok(stats)
    }
}
