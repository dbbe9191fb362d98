//! `radau5` (Radau IIA of order 5, RADAU5's simplified Newton): its order at a fixed step, its
//! dense output and tolerance proportionality on the damped oscillator's closed form, the P2 stiff
//! chain against the stored scipy Radau reference (at the benchmark's tolerance and as a reference
//! integrator at `rtol = 1e-12`), rejection and recovery on the chain's stiff transient, the
//! consistency of its statistics, the KKT-free constraint path (projection) and its refusals.

mod common;

use common::*;
use stiffbench::integrate::{IntegratorStats, Options};
use stiffbench::run::{simulate, RunConfig};
use stiffbench::state::{Layout, State};
use stiffbench::system::{Mass, System};

const M: f64 = 1.0;
const KS: f64 = 4.0;
const KD: f64 = 0.4;
const X0: [f64; 2] = [1.0, -0.5];
const V0: [f64; 2] = [0.3, 1.0];

fn opts(rtol: f64, atol: f64, adaptive: bool) -> Options {
    Options {
        rtol,
        atol,
        adaptive,
        ..Options::default()
    }
}

/// Runs the damped oscillator with output interval `h` to `t_end`; returns the largest error of
/// every record (positions and velocities) against the closed form, and the statistics.
fn oscillator_run(h: f64, t_end: f64, o: &Options) -> (f64, IntegratorStats) {
    let sys = oscillator(M, KS, KD);
    let mut s = State {
        t: 0.0,
        x: X0.to_vec(),
        v: V0.to_vec(),
    };
    let mut integ = make("radau5", &sys, o);
    let n = (t_end / h).round() as usize;
    let (mut err, mut stats) = (0.0f64, IntegratorStats::default());
    for _ in 0..n {
        stats += integ.step(&sys, &mut s, h).unwrap();
        for k in 0..2 {
            let (xe, ve) = oscillator_exact(M, KS, KD, X0[k], V0[k], s.t);
            err = err.max((s.x[k] - xe).abs()).max((s.v[k] - ve).abs());
        }
    }
    (err, stats)
}

#[test]
fn fixed_step_order_is_five() {
    // one Radau step per output step (no error control), h omega = 0.4, 0.2, 0.1 over 4 s
    let o = opts(1e-13, 1e-13, false);
    let errs: Vec<f64> = [0.2, 0.1, 0.05]
        .iter()
        .map(|&h| oscillator_run(h, 4.0, &o).0)
        .collect();
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("radau5 fixed-step errors {errs:?} orders {orders:.3?}");
    for (&e, &p) in errs.iter().zip(&orders) {
        assert!(e > 1e-12, "error {e:e} at round-off");
        assert!((p - 5.0).abs() < 0.3, "observed order {p:.3}");
    }
}

#[test]
fn dense_output_matches_the_closed_form() {
    // records every 2 ms while the internal steps are several times longer: the records come
    // from the collocation polynomial
    let o = opts(1e-8, 1e-8, true);
    let (err, stats) = oscillator_run(0.002, 4.0, &o);
    eprintln!(
        "dense output: max error {err:.3e}, {} internal steps for 2000 records",
        stats.accepted_steps
    );
    assert!(
        stats.accepted_steps < 500,
        "{} internal steps",
        stats.accepted_steps
    );
    assert!(err < 2e-7, "dense output error {err:e}");
}

#[test]
fn error_is_proportional_to_the_tolerance() {
    let mut prev: Option<f64> = None;
    for tol in [1e-4, 1e-6, 1e-8] {
        let (err, stats) = oscillator_run(0.5, 4.0, &opts(tol, tol, true));
        eprintln!("tol {tol:.0e}: error {err:.3e}, nst {}", stats.accepted_steps);
        assert!(err < 20.0 * tol, "tol {tol:e}: error {err:e}");
        assert!(err > 1e-3 * tol, "tol {tol:e}: error {err:e} suspiciously small");
        if let Some(p) = prev {
            // a hundredfold tolerance buys at least a twentyfold error
            assert!(p / err > 20.0, "tol {tol:e}: error {err:e} after {p:e}");
        }
        prev = Some(err);
    }
}

/// The P2 stiff chain (../shared/peers/README.md): 20 moving particles of 0.05 kg in 2D, the
/// first fixed at the origin, springs of rest 0.05 m alternating 1e2 (odd, from the anchor) and
/// 1e6 N/m with dashpots along them of 1e-3 ks, released horizontally under gravity.
fn p2_scene() -> String {
    let mut s = String::from("dim = 2\ngravity = [0.0, -9.81]\n");
    for j in 0..=20 {
        let fixed = if j == 0 { "fixed = true\n" } else { "" };
        s += &format!(
            "[[particle]]\nx = [{}, 0.0]\nmass = 0.05\n{fixed}",
            0.05 * j as f64
        );
    }
    for j in 1..=20 {
        let ks = if j % 2 == 1 { 1e2 } else { 1e6 };
        s += &format!(
            "[[spring]]\na = {}\nb = {j}\nks = {ks:e}\nkd = {:e}\nrest = 0.05\n",
            j - 1,
            1e-3 * ks
        );
    }
    s
}

/// The stored reference state at t = 1 s (scipy Radau, rtol = atol = 1e-12).
fn p2_reference() -> Vec<f64> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/benches/peers/results/stiff_chain_reference.txt"
    ))
    .unwrap();
    let y: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.trim().parse().unwrap())
        .collect();
    assert_eq!(y.len(), 80);
    y
}

/// Runs P2 to 1 s with `integrator` at `rtol = atol = tol` and output step `dt`; returns the
/// largest position error at 1 s against the reference, and the outcome.
fn p2_run(integrator: &str, tol: f64, dt: f64) -> (f64, stiffbench::run::Outcome) {
    let sc = load_scene(&p2_scene());
    let mut cfg = RunConfig::new(integrator, dt, 1.0);
    cfg.opts.rtol = tol;
    cfg.opts.atol = tol;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(
        o.summary.status, "completed",
        "{integrator}: {:?}",
        o.summary.reason
    );
    assert!((o.state.t - 1.0).abs() < 1e-12);
    let reference = p2_reference();
    // the scene's particle 0 is the fixed anchor: the reference's x1 is the scene's x[2]
    let err = (0..40)
        .map(|k| (o.state.x[2 + k] - reference[k]).abs())
        .fold(0.0, f64::max);
    (err, o)
}

#[test]
fn p2_chain_reaches_the_benchmark_accuracy() {
    let (err, o) = p2_run("radau5", 1e-6, 1e-2);
    let s = &o.summary.stats;
    eprintln!(
        "P2 radau5 rtol=atol=1e-6: error {err:.3e} m, nst {} nfe {} nje {} nsetups {} nni {} netf {} ncfn {}",
        s.accepted_steps,
        s.force_evals,
        s.jacobian_evals,
        s.factorizations,
        s.newton_iterations,
        s.error_test_failures,
        s.newton_failures
    );
    assert!(err <= 1e-4, "error {err:e} m");
}

#[test]
fn p2_chain_reference_at_rtol_1e_12() {
    // radau5 as the reference integrator of a stiff scene: it matches scipy's Radau reference to
    // 1e-9 m, with fewer force evaluations than rk45 at the same tolerance
    let (err, o) = p2_run("radau5", 1e-12, 1e-2);
    let (err45, o45) = p2_run("rk45", 1e-12, 1e-2);
    let (nfe, nfe45) = (o.summary.stats.force_evals, o45.summary.stats.force_evals);
    eprintln!(
        "P2 rtol=atol=1e-12: radau5 error {err:.3e} m, nfe {nfe}; rk45 error {err45:.3e} m, nfe {nfe45}"
    );
    assert!(err < 1e-9, "radau5 error {err:e} m");
    assert!(nfe < nfe45, "radau5 nfe {nfe} against rk45 {nfe45}");
}

#[test]
fn rejects_and_recovers_on_the_stiff_transient() {
    // the first internal step is the output interval (0.5 s) on a chain whose fast modes decay
    // at 3.9e4 1/s and whose slow ones swing at 63 rad/s: the error test rejects it and the
    // controller recovers to the benchmark accuracy
    let (err, o) = p2_run("radau5", 1e-6, 0.5);
    let s = &o.summary.stats;
    eprintln!(
        "transient: error {err:.3e}, netf {}, rejected {}",
        s.error_test_failures, s.rejected_steps
    );
    assert!(s.error_test_failures >= 1, "no error-test failure");
    assert!(s.rejected_steps >= s.error_test_failures);
    assert!(err <= 1e-4, "error {err:e} m");
}

#[test]
fn stats_are_consistent_and_show_reuse() {
    let (_, o) = p2_run("radau5", 1e-6, 1e-2);
    let s = &o.summary.stats;
    let (nst, nfe, nje, nsetups, nni) = (
        s.accepted_steps,
        s.force_evals,
        s.jacobian_evals,
        s.factorizations,
        s.newton_iterations,
    );
    let attempts = nst + s.rejected_steps;
    assert!(nje >= 1 && nje <= nsetups, "nje {nje} nsetups {nsetups}");
    assert!(nsetups <= nni, "nsetups {nsetups} nni {nni}");
    assert!(nni >= attempts, "nni {nni} attempts {attempts}");
    // three stage evaluations a Newton iteration, one at each step start, one refinement of the
    // error estimate at most per attempt
    assert!(nfe >= 3 * nni + nst, "nfe {nfe}");
    assert!(nfe <= 3 * nni + 2 * attempts + 1, "nfe {nfe}");
    // two solves (real, complex) a Newton iteration and one or two for the error estimate
    eprintln!(
        "solves {} nni {nni} attempts {attempts} ncfn {}",
        s.linear_solves, s.newton_failures
    );
    assert!(s.linear_solves >= 2 * nni + nst && s.linear_solves <= 2 * nni + 2 * attempts);
    assert!(s.error_test_failures <= s.rejected_steps);
    assert!(s.newton_failures <= s.rejected_steps);
}

#[test]
fn jacobian_and_factorizations_are_reused_on_a_linear_problem() {
    // the damped oscillator's Jacobian is constant: Newton converges in two iterations, the
    // Jacobian is evaluated once, and the factorizations are kept while h changes little
    let (_, s) = oscillator_run(0.5, 4.0, &opts(1e-6, 1e-6, true));
    let attempts = s.accepted_steps + s.rejected_steps;
    eprintln!(
        "oscillator: nst {} nje {} nsetups {} nni {}",
        s.accepted_steps, s.jacobian_evals, s.factorizations, s.newton_iterations
    );
    assert_eq!(s.jacobian_evals, 1);
    assert!(
        s.factorizations < attempts,
        "nsetups {} for {attempts} attempts",
        s.factorizations
    );
    assert_eq!(s.newton_failures, 0);
}

/// The KKT path (the velocity-level rows `0 = J(x) v` as algebraic equations of the stages, with
/// the multipliers bordering both transformed systems): the rod pendulum of
/// experiments/scenes/rod-pendulum.toml (1 kg, 1 m, released at 1 rad) is back at its start after
/// one exact period `T = 4 sqrt(l/g) K(sin(theta0/2))`, on its rod; `auto` resolves to `kkt`.
#[test]
fn rod_pendulum_through_the_kkt_rows_returns_after_its_exact_period() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/rod-pendulum.toml"
    ))
    .unwrap();
    let sc = load_scene(&text);
    let period = 4.0 * (1.0 / 9.81f64).sqrt() * elliptic_k((0.5f64).sin());
    let mut integ = make("radau5", &sc.system, &opts(1e-8, 1e-8, true));
    let mut s = sc.state.clone();
    let n = 20;
    let mut stats = IntegratorStats::default();
    let (mut drift, mut vdrift) = (0.0f64, 0.0f64);
    for _ in 0..n {
        stats += integ.step(&sc.system, &mut s, period / n as f64).unwrap();
        drift = drift.max(((s.x[0].powi(2) + s.x[1].powi(2)).sqrt() - 1.0).abs());
        vdrift = vdrift.max((s.x[0] * s.v[0] + s.x[1] * s.v[1]).abs());
    }
    let err = (0..2)
        .map(|k| (s.x[k] - sc.state.x[k]).abs().max(s.v[k].abs()))
        .fold(0.0, f64::max);
    eprintln!("radau5 kkt: error after one period {err:.3e}, rod drift {drift:.3e}, radial velocity {vdrift:.3e}, {stats:?}");
    assert!(err < 1e-5, "error {err:e} after one period");
    assert!(drift < 1e-6, "rod length drift {drift:e}");
    assert!(vdrift < 1e-6, "radial velocity {vdrift:e}");
    assert!(stats.accepted_steps > n && stats.projection_sweeps == 0);
    assert!(stats.factorizations < stats.newton_iterations / 2, "{stats:?}");
}

#[test]
fn hard_constraints_are_kept_by_kkt_or_by_projection() {
    // a rod pendulum released horizontally: radau5 keeps it through its KKT rows for `auto` and
    // `kkt`, by the projection after its steps for `projection`, and swings as rk45 does
    let text = |method: &str| {
        format!(
            "dim = 2\ngravity = [0.0, -9.81]\n[constraints]\nmethod = \"{method}\"\n\
             [[particle]]\nx = [0.0, 0.0]\nmass = 1.0\nfixed = true\n\
             [[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n\
             [[constraint]]\nkind = \"distance\"\na = 0\nb = 1\n"
        )
    };
    let o45 = run_completed(&load_scene(&text("projection")), "rk45", 1e-3, 1.0);
    let (x45, y45) = (o45.state.x[2], o45.state.x[3]);
    for (method, reported, bound) in [
        ("auto", "kkt", 1e-6),
        ("kkt", "kkt", 1e-6),
        ("projection", "projection", 1e-9),
    ] {
        let o = run_completed(&load_scene(&text(method)), "radau5", 1e-3, 1.0);
        assert_eq!(o.summary.constraint_method.as_deref(), Some(reported));
        let viol = o.summary.max_constraint_violation;
        assert!(viol < bound, "{method}: violation {viol:e}");
        assert_eq!(o.summary.stats.projection_sweeps > 0, method == "projection");
        let (x, y) = (o.state.x[2], o.state.x[3]);
        eprintln!("{method}: pendulum at 1 s: radau5 ({x:.6}, {y:.6}), rk45 ({x45:.6}, {y45:.6}), violation {viol:.2e}");
        assert!((x - x45).abs() < 1e-3 && (y - y45).abs() < 1e-3);
        // past the bottom (a quarter period from horizontal is 0.59 s), on the other side
        assert!(x < -0.5 && y < 0.0, "({x}, {y})");
    }
}

#[test]
fn builds_on_rigid_bodies() {
    let mut layout = Layout::particles(3, vec![false]);
    layout.push_rigid(false);
    let mut mass = Mass::particles(3, &[1.0], &[false]);
    for m in [1.0, 1.0, 1.0, 0.1, 0.1, 0.1] {
        mass.m.push(m);
        mass.inv_m.push(1.0 / m);
    }
    let sys = System::new(layout, mass, vec![]);
    // rigid bodies are stepped in the chart of their rotations (tests/rigid_adaptive.rs)
    let e = stiffbench::integrate::make("radau5", &sys, &Options::default())
        .unwrap()
        .err();
    assert!(e.is_none(), "{e:?}");
}
