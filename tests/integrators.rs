//! Integration tests of every integrator: convergence orders, energy laws, stability, statistics
//! and fixed bodies, on systems with closed-form behaviour.

mod common;

use common::*;
use stiffbench::integrate::{Options, INTEGRATORS};
use stiffbench::state::State;

/// Max-norm error in positions and velocities at `t_end` for the 2D oscillator started at
/// `(x0, v0)`, with fixed steps `h`.
#[allow(clippy::too_many_arguments)]
fn oscillator_error(
    name: &str,
    m: f64,
    ks: f64,
    kd: f64,
    x0: [f64; 2],
    v0: [f64; 2],
    t_end: f64,
    h: f64,
    opts: &Options,
) -> f64 {
    let sys = oscillator(m, ks, kd);
    let n = (t_end / h).round() as usize;
    assert!(
        (n as f64 * h - t_end).abs() < 1e-12,
        "t_end must be a multiple of h"
    );
    let mut s = State {
        t: 0.0,
        x: x0.to_vec(),
        v: v0.to_vec(),
    };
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
    Options {
        adaptive: false,
        newton_tol: 1e-13,
        ..Options::default()
    }
}

/// Values of `h omega` over `t in [0, 2]` for a method of order `p`: errors well above round-off and
/// in the asymptotic range.
fn steps_for(name: &str, order: u32) -> [f64; 3] {
    match order {
        1 | 2 => [0.02, 0.01, 0.005],
        4 => [0.1, 0.05, 0.025],
        // bdf's fixed-step BDF5: its large error constant needs smaller steps to be asymptotic
        // (at 0.2, 0.1, 0.05 the observed orders are 4.2 and 4.8)
        5 if name == "bdf" => [0.05, 0.025, 0.0125],
        _ => [0.2, 0.1, 0.05],
    }
}

fn observed_orders(name: &str, order: u32, m: f64, ks: f64, kd: f64) -> (Vec<f64>, Vec<f64>) {
    let opts = order_opts();
    // the same h omega for every problem
    let omega = (ks / m).sqrt();
    let errs: Vec<f64> = steps_for(name, order)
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
        eprintln!(
            "undamped {:28} nominal {} errors {} observed {:.3?}",
            info.name,
            info.order,
            sci(&errs),
            orders
        );
        for (&e, &p) in errs.iter().zip(&orders) {
            assert!(e > 1e-11, "{}: error {e:e} too close to round-off", info.name);
            assert!(
                (p - info.order as f64).abs() < 0.2,
                "{}: observed order {p:.3}, nominal {}",
                info.name,
                info.order
            );
        }
    }
}

#[test]
fn convergence_order_damped() {
    for info in INTEGRATORS {
        // every integrator keeps its order with damping; velocity Verlet too, since its second
        // half kick is implicit in the damping (it was 1.01 with the kick at the half-step velocity)
        let expected = info.order;
        let (errs, orders) = observed_orders(info.name, info.order, 1.0, 4.0, 0.4);
        eprintln!(
            "damped   {:28} expected {} errors {} observed {:.3?}",
            info.name,
            expected,
            sci(&errs),
            orders
        );
        for (&e, &p) in errs.iter().zip(&orders) {
            assert!(e > 1e-11, "{}: error {e:e} too close to round-off", info.name);
            assert!(
                (p - expected as f64).abs() < 0.2,
                "{}: observed order {p:.3}, expected {expected}",
                info.name
            );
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
    let mut s = State {
        t: 0.0,
        x: vec![1.0, 0.2],
        v: vec![0.0, -0.4],
    };
    let mut integ = make(name, &sys, opts);
    for n in 0..N_E {
        let prev = s.clone();
        integ
            .step(&sys, &mut s, H_E)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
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
        assert!(
            dev <= tol,
            "{name}: step {n}: ratio {r:.17}, expected {ratio:.17}"
        );
    });
    eprintln!("{name:28} worst relative deviation of the per-step ratio {worst:.2e}");
}

fn check_invariant(name: &str, f: impl Fn(&State) -> f64, tol: f64, opts: &Options) {
    let mut q0 = None;
    let mut worst = 0.0f64;
    energy_run(name, opts, |n, a, b| {
        let q0 = *q0.get_or_insert(f(a));
        let dev = (f(b) / q0 - 1.0).abs();
        worst = worst.max(dev);
        assert!(
            dev <= tol,
            "{name}: step {n}: invariant drifted by {dev:.3e} (relative)"
        );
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
    check_invariant(
        "symplectic-euler",
        |s| energy(s) - 0.5 * H_E * dot(&s.x, &s.v),
        1e-12,
        &Options::default(),
    );
    // while E itself oscillates by O(h)
    let mut e_min = f64::INFINITY;
    let mut e_max = 0.0f64;
    energy_run("symplectic-euler", &Options::default(), |_, _, b| {
        e_min = e_min.min(energy(b));
        e_max = e_max.max(energy(b));
    });
    assert!(
        e_max / e_min - 1.0 > 0.05,
        "symplectic Euler's E should oscillate by O(h)"
    );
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
    let opts = Options {
        newton_tol: 1e-14,
        ..Options::default()
    };
    check_invariant("implicit-midpoint", energy, 1e-12, &opts);
    // also with the default Newton tolerance: one Newton step solves this linear problem
    check_invariant("implicit-midpoint", energy, 1e-12, &Options::default());
}

#[test]
fn linearized_equals_implicit_euler_on_a_linear_problem() {
    let mut states = Vec::new();
    let a = energy_run("implicit-euler", &Options::default(), |_, _, b| {
        states.push(b.clone())
    });
    let mut worst = 0.0f64;
    energy_run("implicit-euler-linearized", &Options::default(), |n, _, b| {
        let r = &states[n];
        assert_eq!(r.t, b.t);
        for (p, q) in r.x.iter().chain(&r.v).zip(b.x.iter().chain(&b.v)) {
            worst = worst.max((p - q).abs());
        }
    });
    eprintln!(
        "linearized vs implicit-euler: max difference {worst:.2e} (final |x| {:.2e})",
        dot(&a.x, &a.x).sqrt()
    );
    // on a linear force the single linearized step is the exact Newton solution: bit for bit
    assert_eq!(
        worst, 0.0,
        "linearized and Newton backward Euler differ by {worst:e}"
    );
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
    let e0 = energy(&State {
        t: 0.0,
        x: vec![1.0, 0.2],
        v: vec![0.0, -0.4],
    });
    energy_run("bdf2", &Options::default(), |n, a, b| {
        energies.push(energy(b));
        // the first step is an implicit-midpoint start
        if n >= 1 && energy(b) > energy(a) {
            increases += 1;
        }
    });
    assert_eq!(
        increases, 0,
        "bdf2's energy must decrease monotonically on the oscillator"
    );
    let e_end = *energies.last().unwrap();
    assert!(e_end < 0.99 * e0, "bdf2 should dissipate: E0 {e0}, E_end {e_end}");
    // the decay rate is that of the principal root, |r| = 1 - (h omega)^4 / 4 + ...
    let r = bdf2_principal_modulus(H_E);
    let (a, b) = (energies[N_E / 2 - 1], energies[N_E - 1]);
    let measured = (b / a).ln() / (N_E / 2) as f64;
    let predicted = 2.0 * r.ln();
    eprintln!("bdf2: E0 {e0:.6} E_end {e_end:.6}; log energy decay per step {measured:.6e}, predicted {predicted:.6e}");
    assert!(
        (measured / predicted - 1.0).abs() < 1e-4,
        "bdf2 decay {measured:e} per step, predicted {predicted:e}"
    );
}

// ---------------------------------------------------------------------------------------------
// Stability

/// Whether `name` keeps the oscillator (omega = 2) bounded, `|x| < 10` over 2000 steps, at `h omega`.
fn bounded(name: &str, hw: f64) -> bool {
    let omega = 2.0;
    let sys = oscillator(1.0, omega * omega, 0.0);
    let mut s = State {
        t: 0.0,
        x: vec![1.0, 0.0],
        v: vec![0.0, 0.0],
    };
    let mut integ = make(name, &sys, &Options::default());
    for _ in 0..2000 {
        if integ.step(&sys, &mut s, hw / omega).is_err() {
            return false;
        }
        if !s.is_finite() || s.x.iter().any(|q| q.abs() >= 10.0) {
            return false;
        }
    }
    true
}

/// The largest stable `h omega` by bisection in `[lo, hi]`.
fn stability_limit(name: &str, lo: f64, hi: f64) -> f64 {
    let (mut lo, mut hi) = (lo, hi);
    assert!(bounded(name, lo), "{name}: unstable at h omega = {lo}");
    assert!(!bounded(name, hi), "{name}: stable at h omega = {hi}");
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if bounded(name, mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[test]
fn symplectic_stability_limit_is_two() {
    for name in ["symplectic-euler", "velocity-verlet"] {
        let limit = stability_limit(name, 1.0, 3.0);
        eprintln!("{name:28} largest stable h omega {limit:.5}");
        assert!(
            (limit / 2.0 - 1.0).abs() < 0.01,
            "{name}: stability limit {limit}, expected 2"
        );
    }
    // classical RK4 reaches 2 sqrt(2) on the imaginary axis
    let limit = stability_limit("rk4", 1.0, 3.5);
    eprintln!("{:28} largest stable h omega {limit:.5}", "rk4");
    assert!(
        (limit / 8f64.sqrt() - 1.0).abs() < 0.01,
        "rk4: stability limit {limit}, expected 2 sqrt 2"
    );
}

const CHAIN_N: usize = 10;
const CHAIN_M: f64 = 1e-3;
const CHAIN_L: f64 = 0.1;
const CHAIN_H: f64 = 1.0 / 30.0;
const CHAIN_STEPS: usize = 30;

/// The hanging chain of 10 particles of 1 g with springs `ks`: at rest (`swing = false`), or
/// swinging sideways with speeds growing linearly down the chain to 1 m/s (`swing = true`).
fn chain(ks: f64, swing: bool) -> (stiffbench::system::System, State) {
    let (sys, mut s) = hanging_chain(CHAIN_N, CHAIN_M, CHAIN_L, ks, 0.0);
    if swing {
        for p in 1..=CHAIN_N {
            s.v[p * 3] = p as f64 / CHAIN_N as f64;
        }
    }
    (sys, s)
}

/// The chain cases: (ks, swing). The stiff one (ks = 1e8, h omega_max ~ 2e4) starts at rest; the
/// swinging one has ks = 1e4 (h omega_max ~ 2e2), where the motion is large enough that an energy
/// change is visible.
const CHAINS: [(f64, bool); 2] = [(1e8, false), (1e4, true)];

/// Runs `name` on the chain; returns the energies after each step (index 0: initial), the energy
/// scale, whether it stayed finite (every step succeeded with a finite state) and the last state.
fn chain_run(name: &str, ks: f64, swing: bool, opts: &Options) -> (Vec<f64>, f64, bool, State) {
    let (sys, mut s) = chain(ks, swing);
    let scale = sys.energy_scale(&s.x, &s.v);
    let mut integ = make(name, &sys, opts);
    let mut energies = vec![total_energy(&sys, &s)];
    for _ in 0..CHAIN_STEPS {
        if integ.step(&sys, &mut s, CHAIN_H).is_err() || !s.is_finite() {
            return (energies, scale, false, s);
        }
        energies.push(total_energy(&sys, &s));
    }
    (energies, scale, true, s)
}

#[test]
fn implicit_methods_survive_the_stiff_chain() {
    for (ks, swing) in CHAINS {
        for name in [
            "implicit-euler",
            "implicit-euler-linearized",
            "bdf2",
            "implicit-midpoint",
        ] {
            let (energies, scale, finite, s) = chain_run(name, ks, swing, &Options::default());
            assert!(
                finite,
                "{name} (swing {swing}): failed or went non-finite after {} steps",
                energies.len() - 1
            );
            // the chain stays about its length: nothing exploded
            let bottom_z = s.x[CHAIN_N * 3 + 2];
            assert!(
                bottom_z.abs() < 1.5 * CHAIN_N as f64 * CHAIN_L,
                "{name}: bottom at z = {bottom_z}"
            );
            // largest energy rise in one step, from step `from` on
            let rise_from = |from: usize| {
                energies
                    .windows(2)
                    .skip(from)
                    .map(|w| w[1] - w[0])
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let drift = energies
                .iter()
                .map(|e| (e - energies[0]).abs())
                .fold(0.0, f64::max);
            eprintln!(
                "chain ks {ks:.0e} swing {swing:5} {name:26} E0 {:.6e} E_end {:.6e} scale {scale:.3e} rise/scale {:.2e} (after step 1: {:.2e}) drift/scale {:.2e}",
                energies[0],
                energies[CHAIN_STEPS],
                rise_from(0) / scale,
                rise_from(1) / scale,
                drift / scale
            );
            let tol = 1e-9 * scale;
            match name {
                // backward Euler solved to tolerance dissipates from the first step on
                "implicit-euler" => {
                    assert!(
                        rise_from(0) <= tol,
                        "{name} (ks {ks:e}): energy rose by {:e} J",
                        rise_from(0)
                    );
                }
                // its single linearized step does not: started swinging, the chain's linearized first
                // step stretches the springs (a rotation to first order), and dissipates afterwards
                "implicit-euler-linearized" => {
                    assert!(
                        rise_from(1) <= tol,
                        "{name} (ks {ks:e}): energy rose by {:e} J",
                        rise_from(1)
                    );
                }
                // BDF2 starts with an implicit-midpoint step (which conserves rather than damps the
                // stiff modes it excites); it damps them afterwards. On the slowly swinging chain the
                // physical energy is not a Lyapunov function of BDF2 (only a G-norm is), so there it
                // must only never exceed the energy after the start step and end below E0.
                "bdf2" if !swing => {
                    assert!(
                        rise_from(1) <= tol,
                        "{name} (ks {ks:e}): energy rose by {:e} J",
                        rise_from(1)
                    );
                }
                "bdf2" => {
                    let peak = energies[1..].iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    assert!(
                        peak <= energies[1] + tol,
                        "{name}: energy rose above its value after the start step"
                    );
                    assert!(
                        energies[CHAIN_STEPS] < energies[0] - 1e-5 * scale,
                        "{name}: no net dissipation"
                    );
                }
                // the midpoint rule conserves energy to within its (bounded) error
                _ => {
                    let bound = if swing { 1e-3 } else { 1e-12 };
                    assert!(
                        drift <= bound * scale,
                        "{name} (ks {ks:e}): energy drifted by {drift:e} J"
                    );
                }
            }
        }
    }
}

#[test]
fn explicit_methods_blow_up_on_the_stiff_chain() {
    for (ks, swing) in CHAINS {
        for name in ["explicit-euler", "symplectic-euler", "velocity-verlet", "rk4"] {
            let (energies, scale, finite, _) = chain_run(name, ks, swing, &Options::default());
            let growth = energies
                .iter()
                .map(|e| (e - energies[0]).abs())
                .fold(0.0, f64::max)
                / scale;
            eprintln!(
                "chain ks {ks:.0e} {name:28} finite {finite} steps {} energy growth / scale {growth:.2e}",
                energies.len() - 1
            );
            assert!(
                !finite || growth > 1e6,
                "{name} should blow up: growth {growth:e}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Statistics

#[test]
fn linearized_factorizes_and_solves_once_per_step() {
    let check = |sys: &stiffbench::system::System, s: &mut State, h: f64, n: usize, what: &str| {
        let mut integ = make("implicit-euler-linearized", sys, &Options::default());
        for k in 0..n {
            let st = integ
                .step(sys, s, h)
                .unwrap_or_else(|e| panic!("{what}: step {k}: {e}"));
            assert_eq!(st.factorizations, 1, "{what}: step {k}: {st:?}");
            assert_eq!(st.linear_solves, 1, "{what}: step {k}: {st:?}");
            assert_eq!(st.newton_iterations, 1, "{what}: step {k}: {st:?}");
            assert_eq!(st.jacobian_evals, 1, "{what}: step {k}: {st:?}");
            assert_eq!(st.force_evals, 1, "{what}: step {k}: {st:?}");
            assert_eq!(st.accepted_steps, 1, "{what}: step {k}: {st:?}");
        }
    };
    let sys = oscillator(1.0, 1.0, 0.1);
    check(
        &sys,
        &mut State {
            t: 0.0,
            x: vec![1.0, 0.0],
            v: vec![0.0, 0.5],
        },
        0.1,
        20,
        "oscillator",
    );
    for (ks, swing) in CHAINS {
        let (sys, mut s) = chain(ks, swing);
        check(&sys, &mut s, CHAIN_H, CHAIN_STEPS, "chain");
    }
}

#[test]
fn rk45_counts_substeps_and_meets_its_tolerance() {
    let sys = oscillator(1.0, 1.0, 0.0);
    let opts = Options {
        rtol: 1e-8,
        ..Options::default()
    };
    let x0 = [1.0, 0.0];
    let v0 = [0.0, 0.0];
    let exact_err = |s: &State| {
        (0..2)
            .map(|k| {
                let (xe, ve) = oscillator_exact(1.0, 1.0, 0.0, x0[k], v0[k], s.t);
                (s.x[k] - xe).abs().max((s.v[k] - ve).abs())
            })
            .fold(0.0, f64::max)
    };
    // (a) 100 output intervals of 0.1 over [0, 10]; (b) one output interval of 10, whose first
    // attempted substep (the whole interval) must be rejected
    for (h, n) in [(0.1, 100usize), (10.0, 1)] {
        let mut s = State {
            t: 0.0,
            x: x0.to_vec(),
            v: v0.to_vec(),
        };
        let mut integ = make("rk45", &sys, &opts);
        let st = run(integ.as_mut(), &sys, &mut s, h, n).unwrap();
        let err = exact_err(&s);
        eprintln!(
            "rk45 rtol 1e-8, output step {h}: t {} error {err:.2e} stats {st:?}",
            s.t
        );
        assert!(
            (s.t - 10.0).abs() < 1e-12,
            "rk45 must land on the output time, t = {}",
            s.t
        );
        assert!(err < 1e-6, "rk45 error {err:e} at rtol 1e-8");
        assert!(st.accepted_steps > 0);
        if n == 1 {
            assert!(
                st.rejected_steps > 0,
                "rk45 accepted a substep of 10 s at rtol 1e-8: {st:?}"
            );
        }
        // Dormand-Prince with FSAL: 7 evaluations for the first attempt, 6 for each later one
        assert_eq!(
            st.force_evals,
            1 + 6 * (st.accepted_steps + st.rejected_steps),
            "{st:?}"
        );
    }
    // a looser tolerance takes fewer substeps and a larger error
    let loose = Options {
        rtol: 1e-4,
        ..Options::default()
    };
    let tight_steps = {
        let mut s = State {
            t: 0.0,
            x: x0.to_vec(),
            v: v0.to_vec(),
        };
        run(make("rk45", &sys, &opts).as_mut(), &sys, &mut s, 10.0, 1)
            .unwrap()
            .accepted_steps
    };
    let mut s = State {
        t: 0.0,
        x: x0.to_vec(),
        v: v0.to_vec(),
    };
    let st = run(make("rk45", &sys, &loose).as_mut(), &sys, &mut s, 10.0, 1).unwrap();
    assert!(
        st.accepted_steps < tight_steps,
        "rtol 1e-4: {} substeps, rtol 1e-8: {tight_steps}",
        st.accepted_steps
    );
    assert!(exact_err(&s) > 1e-7, "rtol 1e-4 should not be that accurate");
}

#[test]
fn cg_matches_the_direct_solver() {
    use stiffbench::linalg::{SolverKind, SolverSettings};
    let cg = Options {
        solver: SolverSettings {
            kind: SolverKind::Cg,
            ..SolverSettings::default()
        },
        ..Options::default()
    };
    for (ks, swing) in CHAINS {
        let (sys, s0) = chain(ks, swing);
        let mut a = s0.clone();
        let mut b = s0.clone();
        let sa = run(
            make("implicit-euler", &sys, &Options::default()).as_mut(),
            &sys,
            &mut a,
            CHAIN_H,
            CHAIN_STEPS,
        )
        .unwrap();
        let sb = run(
            make("implicit-euler", &sys, &cg).as_mut(),
            &sys,
            &mut b,
            CHAIN_H,
            CHAIN_STEPS,
        )
        .unwrap();
        let diff =
            a.x.iter()
                .chain(&a.v)
                .zip(b.x.iter().chain(&b.v))
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
        let vmax = a.v.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        eprintln!("chain ks {ks:.0e}: direct vs CG max difference {diff:.2e} (max |v| {vmax:.2e}); direct {sa:?}; cg {sb:?}");
        assert!(diff < 1e-8, "CG and direct differ by {diff:e}");
        assert!(sb.cg_iterations > 0 && sb.factorizations == 0 && sa.factorizations > 0);
    }
}

// ---------------------------------------------------------------------------------------------
// Fixed bodies, names, and convergence on a nonlinear system

#[test]
fn fixed_particle_never_moves() {
    for info in INTEGRATORS {
        let (sys, mut s) = with_fixed_particle();
        let s0 = s.clone();
        let mut integ = make(info.name, &sys, &Options::default());
        for k in 0..200 {
            integ
                .step(&sys, &mut s, 0.01)
                .unwrap_or_else(|e| panic!("{}: step {k}: {e}", info.name));
            assert_eq!(
                &s.x[..2],
                &s0.x[..2],
                "{}: fixed particle moved at step {k}",
                info.name
            );
            assert_eq!(
                &s.v[..2],
                &[0.0, 0.0],
                "{}: fixed particle has a velocity at step {k}",
                info.name
            );
        }
        assert!(s.is_finite());
        let moved = (2..6).map(|i| (s.x[i] - s0.x[i]).abs()).fold(0.0, f64::max);
        assert!(moved > 0.01, "{}: the free particles did not move", info.name);
    }
}

#[test]
fn make_knows_every_integrator() {
    let sys = oscillator(1.0, 1.0, 0.0);
    for info in INTEGRATORS {
        let integ = make(info.name, &sys, &Options::default());
        assert_eq!(integ.info().name, info.name);
        assert_eq!(integ.info().order, info.order);
        assert_eq!(
            stiffbench::integrate::info(info.name).map(|i| i.order),
            Some(info.order)
        );
    }
    assert!(stiffbench::integrate::make("no-such-method", &sys, &Options::default()).is_none());
}

/// Self-convergence on the nonlinear damped system with a fixed particle (spring of positive rest
/// length, zero-length spring, gravity, drag): orders from the differences of solutions at h, h/2,
/// h/4, h/8 at t = 1.
#[test]
fn convergence_order_nonlinear() {
    let opts = order_opts();
    for info in INTEGRATORS {
        // velocity Verlet too: its second half kick is implicit in the damping and the drag
        let expected = info.order;
        // the system's fastest frequency is about 10 rad/s; a little margin for the nonlinearity
        let h0 = match info.name {
            // bdf's fixed-step start is accurate to ~1e-11: at h0 = 0.05/15 the third difference
            // (3e-11) is at that floor; at 0.1/15 all three are well above it
            "bdf" => 0.1 / 15.0,
            _ => steps_for(info.name, info.order)[0] / 15.0,
        };
        let finals: Vec<State> = (0..4)
            .map(|k| {
                let h = h0 / f64::powi(2.0, k);
                let n = (1.0 / h).round() as usize;
                let (sys, mut s) = with_fixed_particle();
                run(make(info.name, &sys, &opts).as_mut(), &sys, &mut s, h, n)
                    .unwrap_or_else(|e| panic!("{}: {e}", info.name));
                assert!((s.t - 1.0).abs() < 1e-9);
                s
            })
            .collect();
        let diffs: Vec<f64> = finals
            .windows(2)
            .map(|w| {
                w[0].x
                    .iter()
                    .chain(&w[0].v)
                    .zip(w[1].x.iter().chain(&w[1].v))
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        let orders: Vec<f64> = diffs.windows(2).map(|d| (d[0] / d[1]).log2()).collect();
        eprintln!(
            "nonlinear {:26} expected {expected} differences {} observed {:.3?}",
            info.name,
            sci(&diffs),
            orders
        );
        for (&d, &p) in diffs.iter().zip(&orders) {
            assert!(
                d > 1e-11,
                "{}: difference {d:e} too close to round-off",
                info.name
            );
            assert!(
                (p - expected as f64).abs() < 0.2,
                "{}: observed order {p:.3}, expected {expected}",
                info.name
            );
        }
    }
}

/// Regression: Newton with a line search on the residual norm stalled (step fractions ~5e-4, residual
/// stuck at 1e-2) on the first step of a swinging stiff chain. The line search on the incremental
/// potential converges, and backward Euler then dissipates at every step.
#[test]
fn newton_converges_on_swinging_stiff_chains() {
    for ks in [1e5, 1e6, 1e8] {
        for name in ["implicit-euler", "bdf2", "implicit-midpoint"] {
            // the midpoint rule keeps the stiff modes it excites (it does not damp): at ks = 1e8
            // (h omega ~ 2e4) its Newton solves get hard and may fail, which a run records as data
            if name == "implicit-midpoint" && ks > 1e6 {
                continue;
            }
            let (sys, mut s) = chain(ks, true);
            let scale = sys.energy_scale(&s.x, &s.v);
            let mut integ = make(name, &sys, &Options::default());
            let mut e_prev = total_energy(&sys, &s);
            let mut iters = 0;
            for step in 0..CHAIN_STEPS {
                let st = integ
                    .step(&sys, &mut s, CHAIN_H)
                    .unwrap_or_else(|e| panic!("{name} ks {ks:e}: step {step} failed: {e}"));
                iters += st.newton_iterations;
                assert!(s.is_finite());
                let e = total_energy(&sys, &s);
                if name == "implicit-euler" {
                    assert!(
                        e <= e_prev + 1e-9 * scale,
                        "{name} ks {ks:e}: energy rose at step {step}"
                    );
                }
                e_prev = e;
            }
            // a few iterations a step on average, far from the limit
            assert!(
                iters < 20 * CHAIN_STEPS,
                "{name} ks {ks:e}: {iters} Newton iterations"
            );
        }
    }
}
