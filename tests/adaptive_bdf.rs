//! `bdf`: the variable-order variable-step NDF/BDF integrator against closed forms and the P2
//! stiff chain's reference (scipy Radau at rtol = atol = 1e-12).

mod common;

use common::*;
use stiffbench::integrate::adaptive::bdf::Bdf;
use stiffbench::integrate::adaptive::driver::Adaptive;
use stiffbench::integrate::adaptive::{AdaptiveMethod, Tolerance};
use stiffbench::integrate::{Integrator, IntegratorStats, Options};
use stiffbench::state::State;
use stiffbench::system::System;

const M: f64 = 1.0;
const KS: f64 = 1.0;
const KD: f64 = 0.1;
const X0: [f64; 2] = [1.0, -0.5];
const V0: [f64; 2] = [0.3, 1.0];

fn opts_at(tol: f64, adaptive: bool) -> Options {
    Options {
        rtol: tol,
        atol: tol,
        adaptive,
        ..Options::default()
    }
}

fn driver(sys: &System, opts: &Options) -> Adaptive<Bdf> {
    let m = Bdf::new(sys, opts, false).expect("bdf set-up");
    let tol = Tolerance {
        rtol: opts.rtol,
        atol: opts.atol,
    };
    Adaptive::new(m, tol, opts.adaptive)
}

/// Largest error of positions and velocities against the damped oscillator's closed form.
fn osc_error(s: &State) -> f64 {
    let mut e = 0.0f64;
    for k in 0..2 {
        let (xe, ve) = oscillator_exact(M, KS, KD, X0[k], V0[k], s.t);
        e = e.max((s.x[k] - xe).abs()).max((s.v[k] - ve).abs());
    }
    e
}

fn start() -> State {
    State {
        t: 0.0,
        x: X0.to_vec(),
        v: V0.to_vec(),
    }
}

/// Runs the damped oscillator to `t_end` with output interval `dt` at `tol`: the largest error over
/// the records, the statistics and the method.
fn oscillator_run(tol: f64, dt: f64, t_end: f64) -> (f64, IntegratorStats, Adaptive<Bdf>) {
    let sys = oscillator(M, KS, KD);
    let mut d = driver(&sys, &opts_at(tol, true));
    let mut s = start();
    let mut stats = IntegratorStats::default();
    let mut err = 0.0f64;
    for _ in 0..(t_end / dt).round() as usize {
        stats += d.step(&sys, &mut s, dt).expect("bdf step");
        err = err.max(osc_error(&s));
    }
    assert!((s.t - t_end).abs() < 1e-9);
    (err, stats, d)
}

/// Tolerance proportionality: the error falls with the tolerance, by about the tolerance's ratio
/// (a slope of log err against log tol near 1), and stays within a small multiple of it.
#[test]
fn error_is_proportional_to_the_tolerance() {
    let tols = [1e-4, 1e-6, 1e-8, 1e-10];
    let errs: Vec<f64> = tols.iter().map(|&t| oscillator_run(t, 0.5, 20.0).0).collect();
    let slopes: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log10() / 2.0).collect();
    eprintln!("errors {errs:?} slopes {slopes:.3?}");
    for (&e, &t) in errs.iter().zip(&tols) {
        // a global error over three periods of local errors at tol
        assert!(e < 1000.0 * t && e > t, "error {e:e} at tol {t:e}");
    }
    for s in slopes {
        assert!((0.7..1.1).contains(&s), "slope {s}");
    }
}

/// Records every 0.01 s land inside internal steps several times longer: the dense output (the
/// history's interpolating polynomial) is as accurate as the internal steps' ends.
#[test]
fn dense_output_matches_the_closed_form_inside_steps() {
    let tol = 1e-8;
    let sys = oscillator(M, KS, KD);
    let mut d = driver(&sys, &opts_at(tol, true));
    let mut s = start();
    let mut stats = IntegratorStats::default();
    let (mut dense, mut ends) = (0.0f64, 0.0f64);
    let mut inside = 0;
    for _ in 0..1000 {
        stats += d.step(&sys, &mut s, 0.01).expect("bdf step");
        dense = dense.max(osc_error(&s));
        // the internal step's end, past the record
        let (x, v) = d.method().current();
        let t = d.method().time();
        if t > s.t + 1e-12 {
            inside += 1;
        }
        let end = State {
            t,
            x: x.to_vec(),
            v: v.to_vec(),
        };
        ends = ends.max(osc_error(&end));
    }
    eprintln!(
        "dense: error {dense:.3e} (step ends {ends:.3e}), {} accepted steps, {inside} of 1000 records inside a step, orders {:?}",
        stats.accepted_steps,
        d.method().order_steps()
    );
    assert!(stats.accepted_steps * 4 < 1000, "{} steps", stats.accepted_steps);
    assert!(inside > 900, "{inside} records inside steps");
    assert!(
        dense < 1.5 * ends + tol,
        "dense output error {dense:e}, step ends {ends:e}"
    );
    assert!(dense < 300.0 * tol, "dense output error {dense:e}");
}

/// On a smooth problem at tight tolerances the order rises to 5, and most steps are at order >= 3.
#[test]
fn order_rises_on_a_smooth_problem() {
    for (tol, want) in [(1e-6, 3), (1e-10, 5)] {
        let (_, stats, d) = oscillator_run(tol, 0.5, 20.0);
        let m = d.method();
        let o = m.order_steps();
        eprintln!("tol {tol:e}: steps per order {o:?}, max {}", m.max_order_used());
        assert!(
            m.max_order_used() >= want,
            "tol {tol:e}: max order {}",
            m.max_order_used()
        );
        let high: usize = o[3..].iter().sum();
        assert!(2 * high > stats.accepted_steps, "tol {tol:e}: {o:?}");
        assert_eq!(o.iter().sum::<usize>(), stats.accepted_steps);
    }
}

/// `m x'' + kd x' + ks x = 0` overdamped with roots -1 and -1e4: `(x, v)` at `t`.
fn overdamped_exact(x0: f64, v0: f64, t: f64) -> (f64, f64) {
    let (r1, r2) = (-1.0, -1e4);
    let b = (v0 - r1 * x0) / (r2 - r1);
    let a = x0 - b;
    let (e1, e2) = ((r1 * t).exp(), (r2 * t).exp());
    (a * e1 + b * e2, a * r1 * e1 + b * r2 * e2)
}

/// A stiff transient (time constants 1 s and 1e-4 s): the first step of 0.1 s is rejected until it
/// resolves the fast mode, the steps then grow by orders of magnitude (far fewer steps than an
/// explicit method's 2/|lambda| bound), and the solution follows the closed form.
#[test]
fn rejects_and_recovers_on_a_stiff_transient() {
    // roots -1, -1e4: kd = 10001, ks = 1e4 (m = 1)
    let sys = oscillator(1.0, 1e4, 10001.0);
    let tol = 1e-6;
    let mut d = driver(&sys, &opts_at(tol, true));
    let (x0, v0) = ([1.0, -0.5], [-2e3, 1e3]);
    let mut s = State {
        t: 0.0,
        x: x0.to_vec(),
        v: v0.to_vec(),
    };
    let mut stats = IntegratorStats::default();
    let mut err = 0.0f64;
    for _ in 0..20 {
        stats += d.step(&sys, &mut s, 0.1).expect("bdf step");
        for k in 0..2 {
            let (xe, _) = overdamped_exact(x0[k], v0[k], s.t);
            err = err.max((s.x[k] - xe).abs());
        }
    }
    eprintln!(
        "stiff transient: error {err:.3e}, nst {} netf {} rejected {} orders {:?}",
        stats.accepted_steps,
        stats.error_test_failures,
        stats.rejected_steps,
        d.method().order_steps()
    );
    assert!(stats.error_test_failures >= 1);
    assert!(stats.accepted_steps < 300, "{} steps", stats.accepted_steps);
    assert!(err < 100.0 * tol, "error {err:e}");
}

/// P2 as ../shared/peers/README.md defines it: 20 moving particles of 0.05 kg in a planar chain
/// from a fixed anchor, springs alternating 1e2 and 1e6 N/m with dashpots kd = 1e-3 ks.
fn p2_scene() -> String {
    let mut t = String::from("dim = 2\ngravity = [0.0, -9.81]\n");
    t += "[[particle]]\nx = [0.0, 0.0]\nmass = 0.05\nfixed = true\n";
    for j in 1..=20 {
        t += &format!("[[particle]]\nx = [{}, 0.0]\nmass = 0.05\n", 0.05 * j as f64);
    }
    for j in 1..=20 {
        let ks = if j % 2 == 1 { 1e2 } else { 1e6 };
        t += &format!(
            "[[spring]]\na = {}\nb = {j}\nks = {ks:e}\nkd = {:e}\nrest = 0.05\n",
            j - 1,
            1e-3 * ks
        );
    }
    t
}

/// The stored reference positions of P2 at t = 1 s (x1, z1, ..., x20, z20).
fn p2_reference() -> Vec<f64> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/benches/peers/results/stiff_chain_reference.txt"
    );
    let text = std::fs::read_to_string(path).expect("reference file");
    let vals: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.trim().parse().expect("number"))
        .collect();
    assert_eq!(vals.len(), 80);
    vals[..40].to_vec()
}

/// The target: at rtol = atol = 1e-6 to t = 1 s, the largest position error against the
/// reference is at most 1e-5 m; and the statistics are consistent.
#[test]
fn p2_stiff_chain_reaches_1e_5_m() {
    let sc = load_scene(&p2_scene());
    let sys = &sc.system;
    let mut d = driver(sys, &opts_at(1e-6, true));
    let mut s = sc.state.clone();
    let mut st = IntegratorStats::default();
    for _ in 0..1000 {
        st += d.step(sys, &mut s, 1e-3).expect("bdf step");
    }
    assert!((s.t - 1.0).abs() < 1e-9);
    let r = p2_reference();
    let err = (0..40).map(|i| (s.x[2 + i] - r[i]).abs()).fold(0.0, f64::max);
    eprintln!(
        "P2: max position error {err:.3e} m; nst {} nfe {} nje {} nsetups {} nni {} ncfn {} netf {}; orders {:?}",
        st.accepted_steps,
        st.force_evals,
        st.jacobian_evals,
        st.factorizations,
        st.newton_iterations,
        st.newton_failures,
        st.error_test_failures,
        d.method().order_steps()
    );
    assert!(err <= 1e-5, "max position error {err:e} m");
    assert!(d.method().max_order_used() >= 3);
    // the tip at t = 1 (README): (-0.50412385, -2.06858956) m
    assert!((s.x[40] + 0.50412385).abs() < 1e-5 && (s.x[41] + 2.06858956).abs() < 1e-5);
    // consistent statistics
    assert!(st.factorizations <= st.newton_iterations);
    assert!(st.jacobian_evals <= st.newton_iterations);
    assert!(st.newton_iterations >= st.accepted_steps);
    assert!(st.force_evals >= st.newton_iterations);
    assert!(st.error_test_failures + st.newton_failures <= st.rejected_steps);
    assert!(
        st.accepted_steps > 50 && st.accepted_steps < 2000,
        "{}",
        st.accepted_steps
    );
}

/// Fixed step (`adaptive = false`): constant-step BDF5 after its start; the observed order on the
/// damped oscillator is 5 (errors at h = 0.05, 0.025, 0.0125 to t = 2).
#[test]
fn fixed_step_is_order_5() {
    let sys = oscillator(M, KS, KD);
    let errs: Vec<f64> = [0.05, 0.025, 0.0125]
        .iter()
        .map(|&h| {
            let opts = Options {
                newton_tol: 1e-13,
                ..opts_at(1e-6, false)
            };
            let mut d = driver(&sys, &opts);
            let mut s = start();
            run(&mut d, &sys, &mut s, h, (2.0 / h).round() as usize).expect("bdf fixed step");
            assert_eq!(d.method().order(), 5);
            osc_error(&s)
        })
        .collect();
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("fixed step: errors {errs:?} orders {orders:.3?}");
    // measured 4.91 and 5.35 (the finest error, 7e-11, feels the start's and the simplified
    // Newton's residual errors): far from orders 4 and 6
    for p in orders {
        assert!((p - 5.0).abs() < 0.4, "observed order {p}");
    }
}

/// Rigid bodies are stepped (in the chart of their rotations, tests/rigid_adaptive.rs): a 3D
/// body builds, beside a particle.
#[test]
fn builds_on_rigid_bodies() {
    use stiffbench::integrate::StepError;
    use stiffbench::state::Layout;
    let mut layout = Layout::particles(3, vec![false]);
    layout.push_rigid(false);
    let mut mass = stiffbench::system::Mass::particles(3, &[1.0], &[false]);
    for _ in 0..6 {
        mass.m.push(1.0);
        mass.inv_m.push(1.0);
    }
    let sys = System::new(layout, mass, vec![]);
    let e = Bdf::new(&sys, &Options::default(), false).err();
    assert_eq!(e, None::<StepError>);
}

/// The KKT path: a rod pendulum (1 m, released at 0.1 rad) kept by the corrector's KKT rows stays on
/// its rod, and its period is the closed form's `2 pi sqrt(L/g) (1 + theta0^2/16 + 11 theta0^4/3072)`.
#[test]
fn rod_pendulum_through_the_kkt_rows_keeps_its_rod_and_period() {
    use stiffbench::run::{simulate, RunConfig};
    let (l, th0, g) = (1.0f64, 0.1f64, 9.81);
    let text = format!(
        "dim = 2\ngravity = [0.0, -{g}]\n[constraints]\nmethod = \"kkt\"\n[[particle]]\nx = [{}, {}]\nmass = 1.0\n\
         [[constraint]]\nkind = \"distance\"\na = 0\nanchor = [0.0, 0.0]\nlength = {l}\n",
        l * th0.sin(),
        -l * th0.cos()
    );
    let sc = load_scene(&text);
    let mut cfg = RunConfig::new("bdf", 0.01, 6.0);
    cfg.opts.rtol = 1e-9;
    cfg.opts.atol = 1e-9;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status, "completed", "{:?}", o.summary.reason);
    assert_eq!(o.summary.constraint_method.as_deref(), Some("kkt"));
    let (t, nx) = (&o.record.times, o.state.x.len());
    let (x, y) = (|r: usize| o.record.x[r * nx], |r: usize| o.record.x[r * nx + 1]);
    let mut drift = 0.0f64;
    let mut up = Vec::new();
    for r in 0..t.len() {
        drift = drift.max(((x(r).powi(2) + y(r).powi(2)).sqrt() - l).abs());
        if r > 0 && x(r - 1) < 0.0 && x(r) >= 0.0 {
            up.push(t[r - 1] + (t[r] - t[r - 1]) * x(r - 1) / (x(r - 1) - x(r)));
        }
    }
    let period = 2.0
        * std::f64::consts::PI
        * (l / g).sqrt()
        * (1.0 + th0.powi(2) / 16.0 + 11.0 * th0.powi(4) / 3072.0);
    let measured = (up[up.len() - 1] - up[0]) / (up.len() - 1) as f64;
    eprintln!(
        "rod pendulum: period {measured:.6} (closed form {period:.6}), rod drift {drift:.2e}, nst {}",
        o.summary.stats.accepted_steps
    );
    assert!(up.len() >= 2);
    // the records' linear interpolation of the crossing is good to ~ (dt)^2 x''/x' ~ 1e-5 s
    assert!(
        (measured - period).abs() < 1e-4,
        "period {measured} against {period}"
    );
    assert!(drift < 1e-7, "rod length drift {drift:e}");
}
