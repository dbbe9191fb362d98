//! `run::simulate_with`: a user's own integrator gets the run loop's records, statistics and
//! divergence diagnostics. The reference is the built-in integrator the user's one re-implements
//! (the same arithmetic, so the same numbers bit for bit) and explicit Euler's closed-form
//! instability on a spring (`|1 + i w h| > 1`, the energy grows by `1 + (w h)^2` a step).

mod common;

use stiffbench::integrate::{Integrator, IntegratorKind, IntegratorStats, StepError};
use stiffbench::run::{simulate, simulate_with, DivergenceKind, RunConfig, RunStatus};
use stiffbench::state::State;
use stiffbench::system::System;

/// Explicit Euler written as a user would: `x += h v`, `v += h M^-1 f(t, x, v)` (old x, v).
struct UserEuler {
    f: Vec<f64>,
    a: Vec<f64>,
    steps: usize,
}

impl UserEuler {
    fn boxed(sys: &System) -> Box<dyn Integrator> {
        Box::new(UserEuler {
            f: vec![0.0; sys.nv()],
            a: vec![0.0; sys.nv()],
            steps: 0,
        })
    }
}

impl Integrator for UserEuler {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::ExplicitEuler
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        sys.acceleration(s.t, &s.x, &s.v, &mut self.f, &mut self.a);
        sys.layout.advance(&mut s.x, &s.v, h);
        for (v, a) in s.v.iter_mut().zip(&self.a) {
            *v += h * a;
        }
        s.t += h;
        self.steps += 1;
        Ok(IntegratorStats {
            force_evals: 1,
            accepted_steps: 1,
            ..Default::default()
        })
    }
}

#[test]
fn a_user_integrator_runs_like_the_built_in_one() {
    let (sys, state) = common::hanging_chain(4, 0.01, 0.1, 50.0, 0.01);
    let mut cfg = RunConfig::new("explicit-euler", 1e-3, 0.2);
    cfg.trajectory = true;
    let built_in = simulate(&sys, state.clone(), &cfg);
    cfg.integrator = "user-euler".into();
    let user = simulate_with(&sys, state.clone(), &cfg, UserEuler::boxed(&sys));
    assert_eq!(user.summary.status, RunStatus::Completed);
    assert_eq!(user.summary.integrator, "user-euler");
    assert_eq!(user.summary.steps, 200);
    assert_eq!(user.summary.stats.force_evals, 200);
    // the same records, bit for bit: states, energies, times
    assert_eq!(user.record.x, built_in.record.x);
    assert_eq!(user.record.v, built_in.record.v);
    assert_eq!(user.record.energy, built_in.record.energy);
    assert_eq!(user.record.times.len(), 201);
    // and the chain moved (under gravity the end falls)
    let nz = state.x.len() - 1;
    assert!(user.state.x[nz] < state.x[nz] - 1e-3);
}

#[test]
fn a_user_integrator_diverges_as_data() {
    // w = sqrt(ks / m) = 100 rad/s, h = 0.05: w h = 5, the energy grows 26-fold a step; the
    // energy watch ends the run within a few steps, as it does the built-in explicit Euler
    let sys = common::oscillator(1.0, 1e4, 0.0);
    let state = State {
        t: 0.0,
        x: vec![1.0, 0.0],
        v: vec![0.0, 0.0],
    };
    let cfg = RunConfig::new("user-euler", 0.05, 10.0);
    let user = simulate_with(&sys, state.clone(), &cfg, UserEuler::boxed(&sys));
    let built_in = simulate(&sys, state, &RunConfig::new("explicit-euler", 0.05, 10.0));
    assert_eq!(user.summary.status, RunStatus::Diverged);
    let (du, db) = (
        user.summary.divergence.unwrap(),
        built_in.summary.divergence.unwrap(),
    );
    assert_eq!(du.kind, DivergenceKind::Instability);
    assert_eq!((du.step, du.t), (db.step, db.t));
    assert!(du.step < 10, "{}", du.step);
    assert!(du.reason.contains("energy"), "{}", du.reason);
}
