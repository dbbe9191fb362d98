//! Adaptive stiff integrators: tolerance-driven, variable-step implicit methods behind one driver.
//!
//! Files:
//! - `mod.rs` (this file): the [`AdaptiveMethod`] trait each adaptive method implements, and
//!   [`Tolerance`];
//! - [`control`]: the weighted RMS norm of the local error ([`control::ErrorWeights`]) and the PI
//!   step-size controller (Gustafsson 1991);
//! - [`stage`]: the stage solver ([`stage::StageSolver`]) every singly implicit stage equation
//!   `v = vb + g M^-1 f(t1, xb (+) g v, v)` goes through, reusing its Jacobian and factorization
//!   across stages and steps;
//! - [`driver`]: [`driver::Adaptive`], the [`crate::integrate::Integrator`] that walks a method's
//!   internal steps to each output time and lands the record there by dense output;
//! - the methods: [`esdirk`] (`tr-bdf2`, `esdirk34`), [`bdf`] (`bdf`, orders 1-5), [`radau`]
//!   (`radau5`).
//!
//! The run's step `h` (`--dt`) is the output interval and the first internal step: inside it the
//! method takes the steps its error control chooses, and may step past the output time, whose
//! record is then interpolated (CVODE's `CV_NORMAL` mode).

pub mod bdf;
pub mod chart;
pub mod control;
pub mod driver;
pub mod esdirk;
pub mod radau;
pub mod stage;

use super::{IntegratorKind, IntegratorStats, StepError};
use crate::system::System;

/// The error tolerances: a component `y_i` of the state (position or velocity) is on tolerance
/// when its local error is `atol + rtol |y_i|`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// relative tolerance
    pub rtol: f64,
    /// absolute tolerance (m and m/s)
    pub atol: f64,
}

/// One adaptive method, as the [`driver::Adaptive`] driver sees it: a current point `(t_n, x_n,
/// v_n)` (with whatever history the method keeps), attempted steps from it that are accepted or
/// rejected, and a dense output over the last accepted step.
pub trait AdaptiveMethod: Send {
    /// Which integrator it is.
    fn kind(&self) -> IntegratorKind;
    /// The order `q` of the local error estimate at the current step: the controller's exponent
    /// is `1/(q+1)`.
    fn error_order(&self) -> u32;
    /// Forgets the history and starts from `(t, x, v)` (the first step, or after the state was
    /// changed outside the method).
    fn reset(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64]);
    /// The current time `t_n`.
    fn time(&self) -> f64;
    /// Attempts a step of `h` from the current point; returns its local error in the weighted RMS
    /// norm of `tol` (`<= 1`: acceptable). An error is a failed stage solve: the driver retries
    /// with a smaller step. Work is counted into `stats`, also on failure.
    fn attempt(
        &mut self,
        sys: &System,
        h: f64,
        tol: &Tolerance,
        stats: &mut IntegratorStats,
    ) -> Result<f64, StepError>;
    /// Takes the attempted step: its end becomes the current point.
    fn accept(&mut self, sys: &System);
    /// The next step after an attempt of `h` with error `err` (accepted or not); by default the PI
    /// controller's. A method that changes its order (`bdf`) decides here.
    fn propose(&mut self, h: f64, err: f64, accepted: bool, ctl: &mut control::PiController) -> f64 {
        ctl.propose(h, err, self.error_order(), accepted)
    }
    /// Writes the dense output at `t` (within the last accepted step) into `x`, `v`.
    fn interpolate(&self, sys: &System, t: f64, x: &mut [f64], v: &mut [f64]);
    /// The current point's position and velocity.
    fn current(&self) -> (&[f64], &[f64]);
}
