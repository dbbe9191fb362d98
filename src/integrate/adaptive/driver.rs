//! The driver of every adaptive method: [`Adaptive`] walks the method's internal steps to each
//! output time and lands the record there by the method's dense output.
//!
//! A step of the run (`h`, the output interval) from `t` asks the method for steps until its time
//! reaches `t + h`: an attempt whose error is at most 1 is accepted, a larger error is rejected
//! (an error-test failure, CVODE's `netf`) and a failed stage solve (CVODE's `ncfn`) retries with
//! a quarter of the step, at most [`MAX_STAGE_FAILURES`] times in a row. The next step is the
//! method's proposal (the PI controller's by default). The record at `t + h` is interpolated over
//! the step that crossed it; the method keeps going from its own point. When the state handed in
//! is not the record the driver wrote last (the first step, a restart, an impact or any stage of
//! the run that changed it), the method starts afresh from it.

use super::control::PiController;
use super::{AdaptiveMethod, Tolerance};
use crate::integrate::{Integrator, IntegratorKind, IntegratorStats, StepError};
use crate::state::State;
use crate::system::System;

/// Consecutive failed stage solves (each retried at a quarter of the step) before a step fails.
pub const MAX_STAGE_FAILURES: usize = 10;

/// Internal attempts in one output step before the step fails as a step-size underflow: a step
/// size that collapsed and stays collapsed (accepted steps far below the output step, each one
/// capped by the failed Newton solves before it) would otherwise run for hours. The most any
/// shipped run takes is about 360 (rk45 on P2), so the bound leaves a factor of 280; rk45 has
/// the same guard at 1e7 cheaper attempts.
pub const MAX_ATTEMPTS_PER_STEP: usize = 100_000;

/// An adaptive method behind the [`Integrator`] interface.
pub struct Adaptive<M: AdaptiveMethod> {
    method: M,
    tol: Tolerance,
    ctl: PiController,
    /// the next internal step (s); `None` before the first
    h_next: Option<f64>,
    /// the record the driver wrote last, to tell whether the state was changed outside
    last: Option<State>,
    /// error control on; off (`Options::adaptive = false`): one step of the output interval,
    /// always accepted (for order studies at a fixed step)
    adaptive: bool,
}

impl<M: AdaptiveMethod> Adaptive<M> {
    /// Drives `method` to the tolerances `tol`; without `adaptive`, at the fixed step of the run.
    pub fn new(method: M, tol: Tolerance, adaptive: bool) -> Self {
        Adaptive {
            method,
            tol,
            ctl: PiController::default(),
            h_next: None,
            last: None,
            adaptive,
        }
    }

    /// The method.
    pub fn method(&self) -> &M {
        &self.method
    }

    /// Whether `s` is the record written last.
    fn continues(&self, s: &State) -> bool {
        self.last
            .as_ref()
            .is_some_and(|l| l.t == s.t && l.x == s.x && l.v == s.v)
    }

    /// One internal attempt of `hs`: accepted, rejected, or a failed stage solve (`Err` once
    /// `failures` reaches [`MAX_STAGE_FAILURES`]).
    fn attempt(
        &mut self,
        sys: &System,
        hs: f64,
        failures: &mut usize,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        match self.method.attempt(sys, hs, &self.tol, stats) {
            Ok(_) if !self.adaptive => {
                self.method.accept(sys);
                stats.accepted_steps += 1;
            }
            Ok(err) if err <= 1.0 => {
                self.method.accept(sys);
                stats.accepted_steps += 1;
                *failures = 0;
                self.h_next = Some(self.method.propose(hs, err, true, &mut self.ctl));
            }
            Ok(err) => {
                stats.rejected_steps += 1;
                stats.error_test_failures += 1;
                self.h_next = Some(self.method.propose(hs, err, false, &mut self.ctl));
            }
            Err(e) => {
                stats.rejected_steps += 1;
                *failures += 1;
                if *failures >= MAX_STAGE_FAILURES {
                    return Err(e);
                }
                self.h_next = Some(0.25 * hs);
            }
        }
        Ok(())
    }

    fn advance(
        &mut self,
        sys: &System,
        s: &mut State,
        h: f64,
        stats: &mut IntegratorStats,
    ) -> Result<(), StepError> {
        if !self.continues(s) {
            self.method.reset(sys, s.t, &s.x, &s.v);
            self.ctl.reset();
            self.h_next = Some(self.h_next.map_or(h, |hn| hn.min(h)));
        }
        let t_out = s.t + h;
        let mut failures = 0;
        let mut attempts = 0usize;
        while self.method.time() < t_out - 1e-13 * t_out.abs().max(h) {
            let tn = self.method.time();
            attempts += 1;
            if attempts > MAX_ATTEMPTS_PER_STEP {
                return Err(StepError::StepSizeTooSmall(self.h_next.unwrap_or(h)));
            }
            let hs = if self.adaptive {
                self.h_next.unwrap_or(h)
            } else {
                t_out - tn
            };
            if hs.is_nan() || hs <= 16.0 * f64::EPSILON * tn.abs().max(h) {
                return Err(StepError::StepSizeTooSmall(hs));
            }
            self.attempt(sys, hs, &mut failures, stats)?;
        }
        self.method.interpolate(sys, t_out, &mut s.x, &mut s.v);
        s.t = t_out;
        if !s.is_finite() {
            return Err(StepError::NonFinite);
        }
        match &mut self.last {
            Some(l) => {
                l.t = s.t;
                l.x.copy_from_slice(&s.x);
                l.v.copy_from_slice(&s.v);
            }
            None => self.last = Some(s.clone()),
        }
        Ok(())
    }
}

impl<M: AdaptiveMethod> Integrator for Adaptive<M> {
    fn kind(&self) -> IntegratorKind {
        self.method.kind()
    }

    /// A failed step's error carries the work it did ([`StepError::with_work`]).
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        let mut stats = IntegratorStats::default();
        match self.advance(sys, s, h, &mut stats) {
            Ok(()) => Ok(stats),
            Err(e) => {
                self.last = None;
                Err(e.with_work(stats))
            }
        }
    }

    fn restart(&mut self) {
        // the record's buffer is kept (births and deaths restart every few steps: no allocation
        // at the next record); a NaN time matches no state
        if let Some(l) = &mut self.last {
            l.t = f64::NAN;
        }
    }
}
