//! The ESDIRK methods `tr-bdf2` and `esdirk34`: observed order at a fixed step, tolerance
//! proportionality, dense output and rejection on the damped oscillator's closed form; the KKT
//! path on the rod pendulum against its exact period; the CVODE statistics' consistency and the
//! reuse of the Jacobian.

mod common;

use common::*;
use stiffbench::integrate::{IntegratorStats, Options};
use stiffbench::state::State;

const METHODS: [(&str, u32); 2] = [("tr-bdf2", 2), ("esdirk34", 4)];

/// Runs the 2D oscillator `(m, ks, kd)` from `(x0, v0)` with records every `dt` to `t_end`;
/// returns the largest position and velocity errors of the records against `exact(k, t)`
/// (coordinate `k`) and the statistics.
#[allow(clippy::too_many_arguments)]
fn run_against(
    name: &str,
    (m, ks, kd): (f64, f64, f64),
    x0: [f64; 2],
    v0: [f64; 2],
    dt: f64,
    t_end: f64,
    opts: &Options,
    exact: impl Fn(usize, f64) -> (f64, f64),
) -> ((f64, f64), IntegratorStats) {
    let sys = oscillator(m, ks, kd);
    let mut s = State {
        t: 0.0,
        x: x0.to_vec(),
        v: v0.to_vec(),
    };
    let mut integ = make(name, &sys, opts);
    let n = (t_end / dt).round() as usize;
    let (mut ex, mut ev, mut total) = (0.0f64, 0.0f64, IntegratorStats::default());
    for step in 0..n {
        total += integ
            .step(&sys, &mut s, dt)
            .unwrap_or_else(|e| panic!("{name}: step {step}: {e}"));
        assert!(
            (s.t - (step + 1) as f64 * dt).abs() < 1e-12,
            "{name}: record at {}",
            s.t
        );
        for k in 0..2 {
            let (xe, ve) = exact(k, s.t);
            ex = ex.max((s.x[k] - xe).abs());
            ev = ev.max((s.v[k] - ve).abs());
        }
    }
    ((ex, ev), total)
}

/// [`run_against`] the underdamped closed form.
fn oscillator_run(
    name: &str,
    p: (f64, f64, f64),
    x0: [f64; 2],
    v0: [f64; 2],
    dt: f64,
    t_end: f64,
    opts: &Options,
) -> (f64, IntegratorStats) {
    let exact = |k: usize, t: f64| oscillator_exact(p.0, p.1, p.2, x0[k], v0[k], t);
    let ((ex, ev), stats) = run_against(name, p, x0, v0, dt, t_end, opts, exact);
    (ex.max(ev), stats)
}

#[test]
fn observed_order_at_a_fixed_step() {
    let opts = Options {
        adaptive: false,
        newton_tol: 1e-13,
        ..Options::default()
    };
    for (name, p) in METHODS {
        let hs: [f64; 3] = if p == 2 {
            [0.02, 0.01, 0.005]
        } else {
            [0.1, 0.05, 0.025]
        };
        // omega = 2, sigma = 0.2: h omega from 0.01 to 0.2
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| oscillator_run(name, (1.0, 4.0, 0.4), [1.0, -0.5], [0.3, 1.0], h, 2.0, &opts).0)
            .collect();
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!("{name}: errors {errs:?} orders {orders:.3?}");
        for o in orders {
            assert!(
                (o - p as f64).abs() < 0.2,
                "{name}: observed order {o:.3}, nominal {p}"
            );
        }
    }
}

#[test]
fn error_is_proportional_to_the_tolerance() {
    for (name, p) in METHODS {
        let tols = [1e-4, 1e-6, 1e-8];
        let runs: Vec<(f64, IntegratorStats)> = tols
            .iter()
            .map(|&tol| {
                oscillator_run(
                    name,
                    (1.0, 4.0, 0.4),
                    [1.0, -0.5],
                    [0.3, 1.0],
                    0.1,
                    5.0,
                    &tol_opts(tol),
                )
            })
            .collect();
        let errs: Vec<f64> = runs.iter().map(|r| r.0).collect();
        let steps: Vec<usize> = runs.iter().map(|r| r.1.accepted_steps).collect();
        eprintln!("{name}: tol {tols:?} errors {errs:?} steps {steps:?}");
        for (&tol, &e) in tols.iter().zip(&errs) {
            // the global error over 5 s (3 oscillations)
            assert!(e < tolerance_bound(p, tol), "{name}: tol {tol:e}: error {e:e}");
        }
        for w in errs.windows(2) {
            // 100x tighter: smaller by at least a third of 100^(p/(p+1))
            let ratio = 100f64.powf(p as f64 / (p as f64 + 1.0)) / 3.0;
            assert!(w[1] < w[0] / ratio, "{name}: errors {errs:?} not proportional");
        }
        // the steps grow like tol^(-1/(p+1)) or slower: at most 100^(1/p) x 2 more steps
        let bound = 2.0 * 100f64.powf(1.0 / p as f64);
        for w in steps.windows(2) {
            assert!((w[1] as f64) < bound * w[0] as f64, "{name}: steps {steps:?}");
        }
    }
}

/// The records land on output times that are not step ends (the output interval 0.37 s is not a
/// multiple of any internal step) and match the closed form to the tolerance.
#[test]
fn dense_output_matches_the_closed_form() {
    for (name, p) in METHODS {
        let tol = 1e-7;
        let (err, stats) = oscillator_run(
            name,
            (1.0, 400.0, 2.0),
            [0.1, 0.0],
            [0.0, 1.0],
            0.37,
            3.7,
            &tol_opts(tol),
        );
        eprintln!(
            "{name}: dense output error {err:.3e}, {} steps",
            stats.accepted_steps
        );
        // many internal steps per record: the records are interpolated
        assert!(
            stats.accepted_steps > 40,
            "{name}: {} steps",
            stats.accepted_steps
        );
        assert!(err < tolerance_bound(p, tol), "{name}: error {err:e}");
    }
}

/// A stiff transient: the overdamped oscillator `x'' + 10001 x' + 1e4 x = 0` (eigenvalues -1 and
/// -1e4), released at rest, with a first step of 0.1 s: the error test rejects, the step shrinks
/// to the fast mode's time scale (1e-4 s), then grows on the slow mode once the transient has
/// decayed; the records follow the closed form `x = c1 e^-t + c2 e^-1e4 t`. Measured at tol 1e-6:
/// tr-bdf2 rejects 6 steps (errors x 2.2e-6, v 2.2e-6); esdirk34 rejects 10 (x 2.7e-7,
/// v 1.8e-7), because its first step after a start is judged by the unfiltered estimate (the
/// filter presumes the stiff modes on their slow manifold; with it, the first 0.1 s step was
/// accepted and left a velocity error of 9e-5).
#[test]
fn rejection_and_recovery_on_a_stiff_transient() {
    let (l1, l2) = (-1.0, -1e4);
    let (x0, v0) = ([0.01, -0.02], [0.0, 0.0]);
    let exact = |k: usize, t: f64| {
        let c2 = (v0[k] - l1 * x0[k]) / (l2 - l1);
        let c1 = x0[k] - c2;
        let (e1, e2) = ((l1 * t).exp(), (l2 * t).exp());
        (c1 * e1 + c2 * e2, c1 * l1 * e1 + c2 * l2 * e2)
    };
    let mut failures = Vec::new();
    for (name, order) in METHODS {
        let tol = 1e-6;
        let p = (1.0, l1 * l2, -(l1 + l2));
        let ((ex, ev), stats) = run_against(name, p, x0, v0, 0.1, 2.0, &tol_opts(tol), exact);
        eprintln!("{name}: errors x {ex:.3e} v {ev:.3e} stats {stats:?}");
        // both must reject the first step across the transient and meet the bound in x and v
        let rejected = stats.error_test_failures > 0;
        let err = ex.max(ev);
        if !rejected || err > tolerance_bound(order, tol) || stats.accepted_steps > 300 {
            failures.push(name);
        }
        assert!(stats.rejected_steps >= stats.error_test_failures);
    }
    assert!(failures.is_empty(), "{failures:?}: see the figures above");
}

/// The rod pendulum (experiments/scenes/rod-pendulum.toml: 1 kg, 1 m, released at 1 rad) through
/// the velocity-level KKT system: after one exact period `T = 4 sqrt(l/g) K(sin(theta0/2))` it is
/// back at its start, on the rod's length.
#[test]
fn rod_pendulum_returns_after_its_exact_period() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/rod-pendulum.toml"
    ))
    .unwrap();
    let sc = load_scene(&text);
    let period = 4.0 * (1.0 / 9.81f64).sqrt() * elliptic_k((0.5f64).sin());
    for (name, _) in METHODS {
        let tol = 1e-8;
        let mut integ = make(name, &sc.system, &tol_opts(tol));
        let mut s = sc.state.clone();
        let n = 20;
        let mut stats = IntegratorStats::default();
        let mut drift = 0.0f64;
        for _ in 0..n {
            stats += integ
                .step(&sc.system, &mut s, period / n as f64)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            drift = drift.max(((s.x[0].powi(2) + s.x[1].powi(2)).sqrt() - 1.0).abs());
        }
        let err = (0..2)
            .map(|k| (s.x[k] - sc.state.x[k]).abs().max(s.v[k].abs()))
            .fold(0.0, f64::max);
        eprintln!("{name}: error after one period {err:.3e}, rod drift {drift:.3e}, {stats:?}");
        assert!(err < 1e-4, "{name}: error {err:e} after one period");
        // the constraint holds at every stage's position (records interpolated: to the tolerance)
        assert!(drift < 1e-5, "{name}: rod length drift {drift:e}");
        assert!(stats.accepted_steps > n, "{name}: the steps did not adapt");
    }
}

/// The CVODE counters are consistent: a factorization follows a Jacobian, each Newton iteration
/// is one force evaluation and one solve, rejections are error-test or stage failures.
#[test]
fn statistics_are_consistent() {
    for (name, _) in METHODS {
        for (ks, kd) in [(4.0, 0.4), (1e6, 400.0)] {
            let (_, st) = oscillator_run(
                name,
                (1.0, ks, kd),
                [0.01, 0.0],
                [0.0, 0.1],
                0.1,
                1.0,
                &tol_opts(1e-6),
            );
            eprintln!("{name} ks {ks:e}: {st:?}");
            assert!(st.accepted_steps > 0);
            assert!(st.factorizations <= st.newton_iterations, "{name}: nsetups > nni");
            assert!(st.jacobian_evals <= st.newton_iterations, "{name}: nje > nni");
            assert_eq!(st.jacobian_evals, st.factorizations, "{name}: nje != nsetups");
            assert!(st.force_evals >= st.newton_iterations, "{name}: nfe < nni");
            assert!(st.linear_solves >= st.newton_iterations, "{name}: solves < nni");
            assert!(st.error_test_failures <= st.rejected_steps);
            assert!(st.newton_failures <= st.rejected_steps);
            assert_eq!(st.rejected_steps, st.error_test_failures + st.newton_failures);
        }
    }
}

/// On a smooth run the factorization is reused across stages and steps: far fewer factorizations
/// than Newton iterations and than steps.
#[test]
fn jacobian_is_reused_on_a_smooth_run() {
    for (name, _) in METHODS {
        let (sys, state0) = hanging_chain(8, 0.01, 0.1, 1e3, 0.05);
        let mut integ = make(name, &sys, &tol_opts(1e-6));
        let mut s = state0.clone();
        let st = run(integ.as_mut(), &sys, &mut s, 0.01, 200).unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!("{name}: {st:?}");
        assert!(s.is_finite());
        assert!(
            5 * st.factorizations < st.newton_iterations,
            "{name}: {} factorizations for {} iterations",
            st.factorizations,
            st.newton_iterations
        );
        assert!(
            2 * st.jacobian_evals < st.accepted_steps,
            "{name}: {} Jacobians for {} steps",
            st.jacobian_evals,
            st.accepted_steps
        );
    }
}
