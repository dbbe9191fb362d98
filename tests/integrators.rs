//! Integration tests of the nine integrators: convergence orders, energy laws, stability, statistics
//! and fixed bodies, on systems with closed-form behaviour.

mod common;

use common::*;
use stiffbench::integrate::{Options, INTEGRATORS};
use stiffbench::state::State;

/// Max-norm error in positions and velocities at `t_end` for the 2D oscillator started at
/// `(x0, v0)`, with fixed steps `h`.
#[allow(clippy::too_many_arguments)]
fn oscillator_error(name: &str, m: f64, ks: f64, kd: f64, x0: [f64; 2], v0: [f64; 2], t_end: f64, h: f64, opts: &Options) -> f64 {
    let sys = oscillator(m, ks, kd);
    let n = (t_end / h).round() as usize;
    assert!((n as f64 * h - t_end).abs() < 1e-12, "t_end must be a multiple of h");
    let mut s = State { t: 0.0, x: x0.to_vec(), v: v0.to_vec() };
    let mut integ = make(name, &sys, opts);
    run(integ.as_mut(), &sys, &mut s, h, n).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut err = 0.0f64;
    for k in 0..2 {
        let (xe, ve) = oscillator_exact(m, ks, kd, x0[k], v0[k], s.t);
        err = err.max((s.x[k] - xe).abs()).max((s.v[k] - ve).abs());
    }
    err
}

fn sci(v: &[f64]) -> String {
    v.iter().map(|e| format!("{e:.3e}")).collect::<Vec<_>>().join(" ")
}

fn order_opts() -> Options {
    Options { adaptive: false, newton_tol: 1e-13, ..Options::default() }
}

/// Values of `h omega` over `t in [0, 2]` for a method of order `p`: errors well above round-off and
/// in the asymptotic range.
fn steps_for(order: u32) -> [f64; 3] {
    match order {
        1 | 2 => [0.02, 0.01, 0.005],
        4 => [0.1, 0.05, 0.025],
        _ => [0.2, 0.1, 0.05],
    }
}

fn observed_orders(name: &str, order: u32, m: f64, ks: f64, kd: f64) -> (Vec<f64>, Vec<f64>) {
    let opts = order_opts();
    // the same h omega for every problem
    let omega = (ks / m).sqrt();
    let errs: Vec<f64> = steps_for(order)
        .iter()
        .map(|&hw| hw / omega)
        .map(|h| oscillator_error(name, m, ks, kd, [1.0, -0.5], [0.3, 1.0], 2.0, h, &opts))
        .collect();
    let orders = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    (errs, orders)
}

#[test]
fn convergence_order_undamped() {
    for info in INTEGRATORS {
        let (errs, orders) = observed_orders(info.name, info.order, 1.0, 1.0, 0.0);
        eprintln!("undamped {:28} nominal {} errors {} observed {:.3?}", info.name, info.order, sci(&errs), orders);
        for (&e, &p) in errs.iter().zip(&orders) {
            assert!(e > 1e-11, "{}: error {e:e} too close to round-off", info.name);
            assert!((p - info.order as f64).abs() < 0.2, "{}: observed order {p:.3}, nominal {}", info.name, info.order);
        }
    }
}

#[test]
fn convergence_order_damped() {
    for info in INTEGRATORS {
        // velocity Verlet's second half-kick uses the half-step velocity: order 1 with damping
        let expected = if info.name == "velocity-verlet" { 1 } else { info.order };
        let (errs, orders) = observed_orders(info.name, info.order, 1.0, 4.0, 0.4);
        eprintln!("damped   {:28} expected {} errors {} observed {:.3?}", info.name, expected, sci(&errs), orders);
        for (&e, &p) in errs.iter().zip(&orders) {
            assert!(e > 1e-11, "{}: error {e:e} too close to round-off", info.name);
            assert!((p - expected as f64).abs() < 0.2, "{}: observed order {p:.3}, expected {expected}", info.name);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Energy laws on the harmonic oscillator m = k = 1, h = 0.1

const H_E: f64 = 0.1;
const N_E: usize = 1000;

fn energy_run(name: &str, opts: &Options, mut per_step: impl FnMut(usize, &State, &State)) -> State {
    let sys = oscillator(1.0, 1.0, 0.0);
    // x0 = 1, v0 = 0 in the first coordinate; the second moves too, so the orbit is an ellipse
    let mut s = State { t: 0.0, x: vec![1.0, 0.2], v: vec![0.0, -0.4] };
    let mut integ = make(name, &sys, opts);
    for n in 0..N_E {
        let prev = s.clone();
        integ.step(&sys, &mut s, H_E).unwrap_or_else(|e| panic!("{name}: {e}"));
        per_step(n, &prev, &s);
    }
    s
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}
/// E = |v|^2/2 + |x|^2/2
fn energy(s: &State) -> f64 {
    0.5 * dot(&s.v, &s.v) + 0.5 * dot(&s.x, &s.x)
}

fn check_ratio(name: &str, f: impl Fn(&State) -> f64, ratio: f64, tol: f64) {
    let mut worst = 0.0f64;
    energy_run(name, &Options::default(), |n, a, b| {
        let r = f(b) / f(a);
        let dev = (r / ratio - 1.0).abs();
        worst = worst.max(dev);
        assert!(dev <= tol, "{name}: step {n}: ratio {r:.17}, expected {ratio:.17}");
    });
    eprintln!("{name:28} worst relative deviation of the per-step ratio {worst:.2e}");
}

fn check_invariant(name: &str, f: impl Fn(&State) -> f64, tol: f64, opts: &Options) {
    let sys = oscillator(1.0, 1.0, 0.0);
    let _ = sys;
    let mut q0 = None;
    let mut worst = 0.0f64;
    energy_run(name, opts, |n, a, b| {
        let q0 = *q0.get_or_insert(f(a));
        let dev = (f(b) / q0 - 1.0).abs();
        worst = worst.max(dev);
        assert!(dev <= tol, "{name}: step {n}: invariant drifted by {dev:.3e} (relative)");
    });
    eprintln!("{name:28} worst relative drift of the invariant {worst:.2e}");
}

#[test]
fn explicit_euler_gains_exactly_one_plus_h2() {
    check_ratio("explicit-euler", energy, 1.0 + H_E * H_E, 1e-12);
}

#[test]
fn implicit_euler_loses_exactly_one_over_one_plus_h2() {
    check_ratio("implicit-euler", energy, 1.0 / (1.0 + H_E * H_E), 1e-12);
}

#[test]
fn symplectic_euler_conserves_modified_energy() {
    // E - h x.v / 2
    check_invariant("symplectic-euler", |s| energy(s) - 0.5 * H_E * dot(&s.x, &s.v), 1e-12, &Options::default());
    // while E itself oscillates by O(h)
    let mut e_min = f64::INFINITY;
    let mut e_max = 0.0f64;
    energy_run("symplectic-euler", &Options::default(), |_, _, b| {
        e_min = e_min.min(energy(b));
        e_max = e_max.max(energy(b));
    });
    assert!(e_max / e_min - 1.0 > 0.05, "symplectic Euler's E should oscillate by O(h)");
}

#[test]
fn velocity_verlet_conserves_modified_energy() {
    check_invariant(
        "velocity-verlet",
        |s| 0.5 * dot(&s.v, &s.v) + (1.0 - H_E * H_E / 4.0) * 0.5 * dot(&s.x, &s.x),
        1e-12,
        &Options::default(),
    );
}

#[test]
fn implicit_midpoint_conserves_energy() {
    let opts = Options { newton_tol: 1e-14, ..Options::default() };
    check_invariant("implicit-midpoint", energy, 1e-12, &opts);
    // also with the default Newton tolerance: one Newton step solves this linear problem
    check_invariant("implicit-midpoint", energy, 1e-12, &Options::default());
}

#[test]
fn linearized_equals_implicit_euler_on_a_linear_problem() {
    let a = energy_run("implicit-euler", &Options::default(), |_, _, _| {});
    let mut states = Vec::new();
    energy_run("implicit-euler", &Options::default(), |_, _, b| states.push(b.clone()));
    let mut worst = 0.0f64;
    energy_run("implicit-euler-linearized", &Options::default(), |n, _, b| {
        let r = &states[n];
        assert_eq!(r.t, b.t);
        for (p, q) in r.x.iter().chain(&r.v).zip(b.x.iter().chain(&b.v)) {
            worst = worst.max((p - q).abs());
        }
    });
    eprintln!("linearized vs implicit-euler: max difference {worst:.2e} (final |x| {:.2e})", dot(&a.x, &a.x).sqrt());
    // on a linear force the single linearized step is the exact Newton solution: bit for bit
    assert_eq!(worst, 0.0, "linearized and Newton backward Euler differ by {worst:e}");
}

/// The principal root of BDF2's characteristic polynomial `(3/2 - z) r^2 - 2 r + 1/2 = 0` at
/// `z = i h omega`: its modulus is the asymptotic amplitude factor per step.
fn bdf2_principal_modulus(hw: f64) -> f64 {
    // complex arithmetic on (re, im) pairs
    let mul = |a: (f64, f64), b: (f64, f64)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
    let div = |a: (f64, f64), b: (f64, f64)| {
        let d = b.0 * b.0 + b.1 * b.1;
        ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
    };
    let sqrt = |a: (f64, f64)| {
        let r = (a.0 * a.0 + a.1 * a.1).sqrt();
        let re = ((r + a.0) / 2.0).sqrt();
        let im = ((r - a.0) / 2.0).sqrt().copysign(a.1);
        (re, im)
    };
    let a = (1.5, -hw);
    // r = (2 +- sqrt(4 - 2 a)) / (2 a)
    let disc = sqrt((4.0 - 2.0 * a.0, -2.0 * a.1));
    let two_a = mul((2.0, 0.0), a);
    let r1 = div((2.0 + disc.0, disc.1), two_a);
    let r2 = div((2.0 - disc.0, -disc.1), two_a);
    let m1 = (r1.0 * r1.0 + r1.1 * r1.1).sqrt();
    let m2 = (r2.0 * r2.0 + r2.1 * r2.1).sqrt();
    m1.max(m2)
}

#[test]
fn bdf2_dissipates() {
    let mut energies = Vec::new();
    let mut increases = 0;
    let e0 = energy(&State { t: 0.0, x: vec![1.0, 0.2], v: vec![0.0, -0.4] });
    energy_run("bdf2", &Options::default(), |n, a, b| {
        energies.push(energy(b));
        // the first step is an implicit-midpoint start
        if n >= 1 && energy(b) > energy(a) {
            increases += 1;
        }
    });
    assert_eq!(increases, 0, "bdf2's energy must decrease monotonically on the oscillator");
    let e_end = *energies.last().unwrap();
    assert!(e_end < 0.99 * e0, "bdf2 should dissipate: E0 {e0}, E_end {e_end}");
    // the decay rate is that of the principal root, |r| = 1 - (h omega)^4 / 4 + ...
    let r = bdf2_principal_modulus(H_E);
    let (a, b) = (energies[N_E / 2 - 1], energies[N_E - 1]);
    let measured = (b / a).ln() / (N_E / 2) as f64;
    let predicted = 2.0 * r.ln();
    eprintln!("bdf2: E0 {e0:.6} E_end {e_end:.6}; log energy decay per step {measured:.6e}, predicted {predicted:.6e}");
    assert!((measured / predicted - 1.0).abs() < 1e-3, "bdf2 decay {measured:e} per step, predicted {predicted:e}");
}
