//! The primal (unconstrained) Newton solve on the stiff swinging chain (issue 11): iteration
//! budgets per stiffness, energy, the watchdog step and its Gauss-Newton recovery, the residual
//! floor, BDF2's backward Euler start and the order of implicit-euler and bdf2 on the oscillator.
//!
//! The chain: 10 particles of 1 g, 0.1 m apart on a horizontal line, the first fixed, 9 springs,
//! gravity, 2D, h = 1/30 s, 60 steps (the scene experiments/scenes/swing-chain.toml). Before issue 11
//! implicit-euler failed at step 1 from ks = 1e7 on and took 17 iterations a step at ks = 1e6.

mod common;

use common::{make, particles, run, total_energy};
use stiffbench::integrate::Options;
use stiffbench::model::gravity::Gravity;
use stiffbench::model::soft::Element;
use stiffbench::model::spring::Spring;
use stiffbench::model::{Condition, SoftCondition, Stiffness};
use stiffbench::state::State;
use stiffbench::system::System;

const H: f64 = 1.0 / 30.0;
const N: usize = 60;

fn swing_chain(ks: f64) -> (System, State) {
    let (dim, np, m) = (2, 10, 1e-3);
    let masses = vec![m; np];
    let mut fixed = vec![false; np];
    fixed[0] = true;
    let springs = (0..np - 1)
        .map(|i| Element {
            cond: Spring::between(dim, i, i + 1, 0.1),
            ks,
            kd: 0.0,
        })
        .collect();
    let forces: Vec<Box<dyn stiffbench::model::Force>> = vec![
        Box::new(SoftCondition::new("spring", dim, springs)),
        Box::new(Gravity::new(dim, &[0.0, -9.81], &masses, &fixed)),
    ];
    let sys = particles(dim, &masses, &fixed, forces);
    let mut x = vec![0.0; dim * np];
    for i in 0..np {
        x[dim * i] = 0.1 * i as f64;
    }
    let s = State {
        t: 0.0,
        x,
        v: vec![0.0; dim * np],
    };
    (sys, s)
}

/// Runs the chain: (Newton iterations, energies after each step, including the initial one).
fn swing(name: &str, ks: f64, opts: &Options) -> (usize, Vec<f64>) {
    let (sys, mut s) = swing_chain(ks);
    let mut integ = make(name, &sys, opts);
    let mut energies = vec![total_energy(&sys, &s)];
    let mut its = 0;
    for step in 0..N {
        let st = integ
            .step(&sys, &mut s, H)
            .unwrap_or_else(|e| panic!("{name} at ks = {ks:e}: step {} failed: {e}", step + 1));
        its += st.newton_iterations;
        energies.push(total_energy(&sys, &s));
    }
    (its, energies)
}

/// The largest energy gain of one step (J).
fn max_gain(e: &[f64]) -> f64 {
    e.windows(2).map(|w| w[1] - w[0]).fold(f64::MIN, f64::max)
}

const KS: [f64; 7] = [1e2, 1e4, 1e6, 1e7, 1e8, 1e10, 1e12];

#[test]
fn implicit_euler_swings_the_stiff_chain_within_budget_and_never_gains_energy() {
    // measured (iterations over 60 steps): 259 372 461 492 488 505 269 before the floor's update
    // test (a residual at its round-off floor ends the solve only when the Newton step from it is
    // within the tolerance), 259 373 463 495 499 534 511 with it (from the scene file)
    // (before issue 11: 259 415 1037, then failures at step 1)
    let budget = [270, 390, 480, 520, 520, 560, 560];
    for (&ks, &b) in KS.iter().zip(&budget) {
        let (its, e) = swing("implicit-euler", ks, &Options::default());
        let gain = max_gain(&e);
        eprintln!(
            "implicit-euler ks {ks:e}: {its} iterations ({:.2}/step), largest gain {gain:.3e} J",
            its as f64 / N as f64
        );
        assert!(its <= b, "ks {ks:e}: {its} iterations > budget {b}");
        assert!(its as f64 / N as f64 <= 9.5);
        // backward Euler dissipates: no step may gain energy (1e-9 J of round-off at most)
        assert!(gain <= 1e-9, "ks {ks:e}: a step gained {gain:e} J");
    }
}

#[test]
fn bdf2_swings_the_stiff_chain_within_budget() {
    // measured: 276 428 601 663 706 733 620 (562 from the scene file: at ks = 1e12 the count
    // follows round-off) before the floor's update test, 276 428 603 672 719 768 808 (scene
    // file) with it (before: 276 452 959, failure at step 15 from 1e7 on)
    let budget = [290, 450, 630, 700, 750, 800, 870];
    for (&ks, &b) in KS.iter().zip(&budget) {
        let (its, e) = swing("bdf2", ks, &Options::default());
        let gain = max_gain(&e);
        eprintln!(
            "bdf2 ks {ks:e}: {its} iterations ({:.2}/step), largest gain {gain:.3e} J",
            its as f64 / N as f64
        );
        assert!(its <= b, "ks {ks:e}: {its} iterations > budget {b}");
        assert!(its as f64 / N as f64 <= 14.5);
        // BDF2 is a two-step method: its energy is not monotone (the G-norm is). The gain of a
        // step stays that of the soft chain (7.0e-4 J at ks = 1e2, 4.9e-4 J above), independent
        // of ks (the midpoint start gained 2.7e-3 J at 1e6, 27 J at 1e10), and the energy never
        // climbs back to its initial value
        assert!(gain < 1e-3, "ks {ks:e}: a step gained {gain:e} J");
        assert!(
            e[1..].iter().all(|&x| x < e[0]),
            "ks {ks:e}: energy above its initial value"
        );
    }
}

#[test]
fn the_watchdog_step_rescues_a_stalled_line_search() {
    // the first step from rest at ks = 1e7: before the watchdog Newton crawled at line-search
    // steps of 1/16 and failed after 50 iterations (scaled residual 25); now 9 iterations
    let (sys, mut s) = swing_chain(1e7);
    let mut integ = make("implicit-euler", &sys, &Options::default());
    let st = run(&mut *integ, &sys, &mut s, H, 1).expect("the first step converges");
    eprintln!("first step at ks = 1e7: {} iterations", st.newton_iterations);
    assert!(st.newton_iterations <= 10, "{} iterations", st.newton_iterations);
    // and it is the backward Euler solution: every spring nearly at rest length, the chain fallen
    for i in 1..10 {
        let (dx, dy) = (s.x[2 * i] - s.x[2 * i - 2], s.x[2 * i + 1] - s.x[2 * i - 1]);
        let c = (dx * dx + dy * dy).sqrt() - 0.1;
        assert!(c.abs() < 1e-8, "spring {i} stretched by {c:e}");
    }
    assert!(s.x[19] < -0.01, "the free end fell: y = {}", s.x[19]);
}

#[test]
fn gauss_newton_mode_drops_the_transverse_stiffness_only() {
    let spring = Spring::between(2, 0, 1, 1.0);
    // stretched along x by 0.5: T = ks (l - L) = 50, T / l = 33.3 transverse
    let xl = [1.5, 0.0, 0.0, 0.0];
    let (ks, tension) = (100.0, [50.0]);
    let block = |mode| {
        let mut out = [0.0; 9];
        assert!(spring.pair_stiffness(&xl, &tension, &[], ks, mode, &mut out));
        out
    };
    let projected = block(Stiffness::Projected);
    assert!(
        (projected[0] - ks).abs() < 1e-12 && (projected[4] - 50.0 / 1.5).abs() < 1e-12,
        "{projected:?}"
    );
    let gn = block(Stiffness::GaussNewton);
    assert!((gn[0] - ks).abs() < 1e-12 && gn[4] == 0.0, "{gn:?}");
    // the exact stiffness keeps the transverse term, and Gauss-Newton has no exact variant
    let exact = block(Stiffness::Exact);
    assert!((exact[4] - 50.0 / 1.5).abs() < 1e-12);
    assert_eq!(Stiffness::Exact.gauss_newton(), Stiffness::Exact);
    assert_eq!(Stiffness::Projected.gauss_newton(), Stiffness::GaussNewton);
    // compressed (T < 0): projected clamps the transverse term to 0, as Gauss-Newton drops it
    let compressed = [-25.0];
    let mut a = [0.0; 9];
    let mut b = [0.0; 9];
    assert!(spring.pair_stiffness(
        &[0.5, 0.0, 0.0, 0.0],
        &compressed,
        &[],
        ks,
        Stiffness::Projected,
        &mut a
    ));
    assert!(spring.pair_stiffness(
        &[0.5, 0.0, 0.0, 0.0],
        &compressed,
        &[],
        ks,
        Stiffness::GaussNewton,
        &mut b
    ));
    assert_eq!(a, b);
    // an internal mode: the command line's list does not offer it
    assert!(!Stiffness::ALL.contains(&Stiffness::GaussNewton));
}

#[test]
fn the_residual_floor_lets_no_energy_in_at_ks_1e12() {
    // with the floor's old factor 64 Newton stopped 0.9 m/s from the solution at ks = 1e12 and
    // steps gained up to 1.8e-3 J; with 4 no step gains
    let (_, e) = swing("implicit-euler", 1e12, &Options::default());
    assert!(max_gain(&e) <= 1e-9, "largest gain {:e} J", max_gain(&e));
}

#[test]
fn the_linearized_step_gains_the_first_springs_energy_at_ks_1e8() {
    // one linearized step from rest: no transverse stiffness at rest length, so every free bead
    // falls by g h^2 = 1.09e-2 m; the free beads translate together, and only the first spring
    // (to the fixed bead) stretches, by sqrt(L^2 + (g h^2)^2) - L = 5.92e-4 m: ks/2 C^2 = 17.54 J
    let (sys, mut s) = swing_chain(1e8);
    let mut integ = make("implicit-euler-linearized", &sys, &Options::default());
    run(&mut *integ, &sys, &mut s, H, 1).unwrap();
    let d = 9.81 * H * H;
    let c = (0.01 + d * d).sqrt() - 0.1;
    let expected = 0.5 * 1e8 * c * c - 9.0 * 1e-3 * 9.81 * d + 9.0 * 0.5 * 1e-3 * (9.81 * H).powi(2);
    let e1 = total_energy(&sys, &s);
    eprintln!("linearized first step: E = {e1} J, predicted {expected} J");
    assert!(
        (e1 - expected).abs() < 1e-6 * expected,
        "E = {e1}, predicted {expected}"
    );
    assert!((e1 - 17.54).abs() < 0.01);
    for i in 1..10 {
        assert!(
            (s.x[2 * i + 1] + d).abs() < 1e-12,
            "bead {i} fell by {}",
            -s.x[2 * i + 1]
        );
    }
}

/// The error at t = 2 of `name` on the undamped oscillator m = ks = 1 from (1, 0.3), step `h`.
fn oscillator_error(name: &str, h: f64) -> f64 {
    let sys = common::oscillator(1.0, 1.0, 0.0);
    let opts = Options {
        adaptive: false,
        newton_tol: 1e-13,
        ..Options::default()
    };
    let mut s = State {
        t: 0.0,
        x: vec![1.0, -0.5],
        v: vec![0.3, 1.0],
    };
    let n = (2.0 / h).round() as usize;
    let mut integ = make(name, &sys, &opts);
    run(&mut *integ, &sys, &mut s, h, n).unwrap();
    let t = n as f64 * h;
    let mut err = 0.0f64;
    for k in 0..2 {
        let (xe, ve) = common::oscillator_exact(1.0, 1.0, 0.0, [1.0, -0.5][k], [0.3, 1.0][k], t);
        err = err.max((s.x[k] - xe).abs()).max((s.v[k] - ve).abs());
    }
    err
}

#[test]
fn the_orders_of_implicit_euler_and_bdf2_are_unchanged() {
    // bdf2 now starts with one backward Euler step (local error O(h^2)): still order 2
    for (name, order) in [("implicit-euler", 1.0), ("bdf2", 2.0)] {
        let errs: Vec<f64> = [0.02, 0.01, 0.005]
            .iter()
            .map(|&h| oscillator_error(name, h))
            .collect();
        for w in errs.windows(2) {
            let p = (w[0] / w[1]).log2();
            eprintln!("{name}: errors {errs:?} observed order {p:.3}");
            assert!(
                (p - order).abs() < 0.1,
                "{name}: observed order {p:.3}, nominal {order}"
            );
        }
    }
}
