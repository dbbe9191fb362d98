//! Extending stiffbench from Rust: your own force term and your own integrator, run through the
//! same pipeline, diagnostics and records as the built-in ones (the examples below are doctests:
//! `cargo test --release --doc extend`).
//!
//! # A custom [`Force`](crate::model::Force)
//!
//! A harmonic trap on one particle, `U = k/2 |x_p|^2`, `f = -k x_p`, `dfdx = -k I` (a `d x d`
//! block on the particle's coordinates), `dfdv = 0`. Its Jacobian makes it usable by the implicit
//! integrators too (a term without one has `dfdx = dfdv = 0` there, right only for constant
//! forces). Push it onto a loaded scene's `system.forces`; it becomes a column of energy.csv.
//!
//! ```
//! use stiffbench::linalg::JacobianSink;
//! use stiffbench::model::{Force, ForceDecl, ForceJacobian, Stiffness};
//! use stiffbench::run::{simulate, RunConfig, RunStatus};
//!
//! /// `U = k/2 |x_p|^2` on particle `p` of a `d`-dimensional scene.
//! struct Trap { p: usize, d: usize, k: f64 }
//!
//! impl Trap {
//!     fn dofs(&self) -> [usize; 3] { [self.p * self.d, self.p * self.d + 1, self.p * self.d + 2] }
//! }
//! impl Force for Trap {
//!     fn name(&self) -> &str { "trap" }
//!     fn declared(&self) -> ForceDecl {
//!         ForceDecl { elements: 1, variational: true, velocity_dependent: false,
//!                     symmetric_exact: true, symmetric_projected: true }
//!     }
//!     fn add_force(&self, _t: f64, x: &[f64], _v: &[f64], f: &mut [f64]) {
//!         for &i in &self.dofs()[..self.d] { f[i] -= self.k * x[i]; }
//!     }
//!     fn potential(&self, x: &[f64]) -> Option<f64> {
//!         Some(self.dofs()[..self.d].iter().map(|&i| 0.5 * self.k * x[i] * x[i]).sum())
//!     }
//!     fn jacobian(&self) -> Option<&dyn ForceJacobian> { Some(self) }
//! }
//! impl ForceJacobian for Trap {
//!     fn pattern(&self, block: &mut dyn FnMut(&[usize])) { block(&self.dofs()[..self.d]) }
//!     fn add_blocks(&self, _t: f64, _x: &[f64], _v: &[f64], _mode: Stiffness,
//!                   sink: &mut dyn JacobianSink) {
//!         let d = self.d;
//!         let mut kx = [0.0; 9];
//!         for i in 0..d { kx[i * d + i] = -self.k; }
//!         sink.add_block(&self.dofs()[..d], Some(&kx[..d * d]), None);
//!     }
//! }
//!
//! // a free particle of 1 kg at (1, 0, 0); in the trap of k = 4 N/m it oscillates at 2 rad/s
//! let scene = "[[particle]]\nx = [1.0, 0.0, 0.0]\nmass = 1.0\n";
//! let mut sc = stiffbench::scene::load_str(scene, "trap.toml", &[]).unwrap();
//! sc.system.forces.push(Box::new(Trap { p: 0, d: 3, k: 4.0 }));
//! let quarter = std::f64::consts::FRAC_PI_2; // half a period: x = cos(2 t) = -1
//! for (name, tol) in [("velocity-verlet", 1e-4), ("implicit-midpoint", 1e-4), ("bdf2", 1e-3)] {
//!     let out = simulate(&sc.system, sc.state.clone(), &RunConfig::new(name, 1e-3, quarter));
//!     assert_eq!(out.summary.status, RunStatus::Completed);
//!     assert!((out.state.x[0] + 1.0).abs() < tol, "{name}: {}", out.state.x[0]);
//!     assert_eq!(out.record.terms, ["trap"]); // its energy column
//! }
//! ```
//!
//! # A custom [`Integrator`](crate::integrate::Integrator)
//!
//! [`run::simulate_with`](crate::run::simulate_with) runs a user's integrator with the run
//! loop's diagnostics (energy watch, divergence kinds), statistics and records; its
//! [`Integrator::kind`](crate::integrate::Integrator::kind) names the built-in kind whose
//! properties (constraint support, contacts) it shares, and the run's summary is named by
//! `RunConfig.integrator`. Here, the two-stage Heun method (explicit trapezoid, order 2):
//!
//! ```
//! use stiffbench::integrate::{Integrator, IntegratorKind, IntegratorStats, StepError};
//! use stiffbench::run::{simulate_with, RunConfig, RunStatus};
//! use stiffbench::state::State;
//! use stiffbench::system::System;
//!
//! struct Heun { f: Vec<f64>, a0: Vec<f64>, a1: Vec<f64>, x1: Vec<f64>, v1: Vec<f64> }
//!
//! impl Integrator for Heun {
//!     // explicit, one stage of force a step: as rk4 for constraints and contacts
//!     fn kind(&self) -> IntegratorKind { IntegratorKind::Rk4 }
//!     fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
//!         sys.acceleration(s.t, &s.x, &s.v, &mut self.f, &mut self.a0);
//!         self.x1.copy_from_slice(&s.x);
//!         sys.layout.advance(&mut self.x1, &s.v, h);
//!         for i in 0..s.v.len() { self.v1[i] = s.v[i] + h * self.a0[i]; }
//!         sys.acceleration(s.t + h, &self.x1, &self.v1, &mut self.f, &mut self.a1);
//!         // x += h/2 (v + v1), v += h/2 (a0 + a1)
//!         for i in 0..s.v.len() { self.f[i] = 0.5 * (s.v[i] + self.v1[i]); }
//!         sys.layout.advance(&mut s.x, &self.f, h);
//!         for i in 0..s.v.len() { s.v[i] += 0.5 * h * (self.a0[i] + self.a1[i]); }
//!         s.t += h;
//!         Ok(IntegratorStats { force_evals: 2, accepted_steps: 1, ..Default::default() })
//!     }
//! }
//!
//! let osc = "dim = 2\n[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n\
//!            [[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 1.0\nrest = 0.0\n";
//! let sc = stiffbench::scene::load_str(osc, "osc.toml", &[]).unwrap();
//! let (nx, nv) = (sc.state.x.len(), sc.state.v.len());
//! let heun = || Box::new(Heun { f: vec![0.0; nv], a0: vec![0.0; nv], a1: vec![0.0; nv],
//!                               x1: vec![0.0; nx], v1: vec![0.0; nv] });
//! let err = |dt: f64| {
//!     let cfg = RunConfig::new("heun", dt, 1.0);
//!     let out = simulate_with(&sc.system, sc.state.clone(), &cfg, heun());
//!     assert_eq!(out.summary.status, RunStatus::Completed);
//!     assert_eq!(out.summary.integrator, "heun");
//!     assert_eq!(out.summary.stats.force_evals, 2 * out.summary.steps);
//!     (out.state.x[0] - 1f64.cos()).abs()
//! };
//! // second order: halving the step divides the error by 4
//! let ratio = err(0.02) / err(0.01);
//! assert!((ratio - 4.0).abs() < 0.1, "{ratio}");
//! ```
