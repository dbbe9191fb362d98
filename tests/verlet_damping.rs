//! Velocity Verlet with velocity-dependent forces: its second half kick is implicit in the damping
//! (`(M - h/2 dfdv) dv = h/2 f(x1, v_half)`), which makes it second order with drag and spring
//! damping. With the kick evaluated at the half-step velocity the observed order was 1.01 (issue 10).

mod common;

use common::{make, oscillator, oscillator_exact, particles, run};
use std::path::Path;
use stiffbench::integrate::{Integrator, Options};
use stiffbench::model::drag::Drag;
use stiffbench::model::soft::Element;
use stiffbench::model::spring::Spring;
use stiffbench::model::{Force, SoftCondition};
use stiffbench::state::State;
use stiffbench::system::System;

/// `m x'' + kd x' + ks x = 0` per coordinate in 2D: an undamped zero-length spring to the origin and
/// a drag term.
fn oscillator_with_drag(m: f64, ks: f64, kd: f64) -> System {
    let dim = 2;
    let spring = SoftCondition::new(
        "spring",
        dim,
        vec![Element {
            cond: Spring::anchored(dim, 0, &[0.0, 0.0], 0.0),
            ks,
            kd: 0.0,
        }],
    );
    let forces: Vec<Box<dyn Force>> = vec![Box::new(spring), Box::new(Drag::new(dim, kd, &[false]))];
    particles(dim, &[m], &[false], forces)
}

/// Max error in `x` and `v` at `t = 2` against the closed form, velocity Verlet at steps `h`.
fn error(sys: &System, m: f64, ks: f64, kd: f64, x0: [f64; 2], v0: [f64; 2], h: f64) -> f64 {
    let n = (2.0 / h).round() as usize;
    let mut s = State {
        t: 0.0,
        x: x0.to_vec(),
        v: v0.to_vec(),
    };
    let mut integ = make("velocity-verlet", sys, &Options::default());
    run(integ.as_mut(), sys, &mut s, h, n).unwrap();
    (0..2)
        .map(|k| {
            let (xe, ve) = oscillator_exact(m, ks, kd, x0[k], v0[k], s.t);
            (s.x[k] - xe).abs().max((s.v[k] - ve).abs())
        })
        .fold(0.0, f64::max)
}

/// Observed orders from errors at `h omega = 0.02, 0.01, 0.005`.
fn orders(errs: &[f64]) -> Vec<f64> {
    errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

fn assert_second_order(what: &str, errs: &[f64]) {
    let p = orders(errs);
    eprintln!(
        "{what}: errors {errs:?} observed orders {p:.3?}",
        errs = errs.iter().map(|e| format!("{e:.3e}")).collect::<Vec<_>>()
    );
    for (&e, &q) in errs.iter().zip(&p) {
        assert!(e > 1e-11, "{what}: error {e:e} at round-off");
        assert!(
            q > 1.9 && q < 2.1,
            "{what}: observed order {q:.3} (second order expected)"
        );
    }
}

/// Regression of issue 10: the order of velocity Verlet on a damped oscillator was 1.01.
#[test]
fn velocity_verlet_is_second_order_with_drag_and_spring_damping() {
    let (m, ks, kd): (f64, f64, f64) = (1.0, 4.0, 0.4);
    let (x0, v0) = ([1.0, -0.5], [0.3, 1.0]);
    let omega = (ks / m).sqrt();
    let steps: Vec<f64> = [0.02, 0.01, 0.005].iter().map(|hw| hw / omega).collect();
    let drag = oscillator_with_drag(m, ks, kd);
    let errs: Vec<f64> = steps
        .iter()
        .map(|&h| error(&drag, m, ks, kd, x0, v0, h))
        .collect();
    assert_second_order("drag", &errs);
    // the zero-length spring damped isotropically: f = -ks x - kd v
    let spring = oscillator(m, ks, kd);
    let errs: Vec<f64> = steps
        .iter()
        .map(|&h| error(&spring, m, ks, kd, x0, v0, h))
        .collect();
    assert_second_order("isotropic spring damping", &errs);
}

/// The shipped damped oscillator (damping along the spring, motion on a line through the anchor):
/// `x(t) = e^(-gamma t) (cos w t + gamma/w sin w t)`.
#[test]
fn velocity_verlet_is_second_order_on_the_shipped_damped_oscillator() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/scenes/damped-oscillator.toml");
    let sc0 = stiffbench::scene::load(&path, &["spring.0.kd=0.4".to_string()]).unwrap();
    let (gamma, w) = (0.2, (1.0f64 - 0.04).sqrt());
    let errs: Vec<f64> = [0.02f64, 0.01, 0.005]
        .iter()
        .map(|&h| {
            let mut s = sc0.state.clone();
            let n = (4.0 / h).round() as usize;
            let mut integ = make("velocity-verlet", &sc0.system, &Options::default());
            run(integ.as_mut(), &sc0.system, &mut s, h, n).unwrap();
            let t = s.t;
            let x = (-gamma * t).exp() * ((w * t).cos() + gamma / w * (w * t).sin());
            assert_eq!(s.x[1], 0.0);
            (s.x[0] - x).abs()
        })
        .collect();
    assert_second_order("damped-oscillator.toml (along)", &errs);
}

/// The implicit kick is one linear solve a step (one CG iteration for diagonal drag), and none
/// without velocity-dependent forces.
#[test]
fn velocity_verlet_implicit_kick_costs_one_solve() {
    let mut s = State {
        t: 0.0,
        x: vec![1.0, 0.0],
        v: vec![0.0, 1.0],
    };
    let drag = oscillator_with_drag(1.0, 1.0, 0.3);
    let mut integ = make("velocity-verlet", &drag, &Options::default());
    let st = integ.step(&drag, &mut s, 0.01).unwrap();
    assert_eq!(
        (
            st.force_evals,
            st.jacobian_evals,
            st.linear_solves,
            st.cg_iterations
        ),
        (2, 1, 1, 1)
    );
    let undamped = oscillator(1.0, 1.0, 0.0);
    let mut integ = make("velocity-verlet", &undamped, &Options::default());
    integ.step(&undamped, &mut s, 0.01).unwrap();
    let st = integ.step(&undamped, &mut s, 0.01).unwrap();
    assert_eq!((st.force_evals, st.jacobian_evals, st.linear_solves), (1, 0, 0));
}

/// Without velocity-dependent forces the step is the textbook one, bit for bit: on the oscillator
/// `m = ks = 1` (`a = -x`) against a loop written here.
#[test]
fn velocity_verlet_undamped_is_unchanged_bit_for_bit() {
    let sys = oscillator(1.0, 1.0, 0.0);
    let mut s = State {
        t: 0.0,
        x: vec![1.0, -0.5],
        v: vec![0.3, 1.0],
    };
    let (mut x, mut v) = (s.x.clone(), s.v.clone());
    let h = 0.05;
    let mut integ: Box<dyn Integrator> = make("velocity-verlet", &sys, &Options::default());
    for _ in 0..400 {
        integ.step(&sys, &mut s, h).unwrap();
        for k in 0..2 {
            v[k] += 0.5 * h * -x[k];
            x[k] += h * v[k];
            v[k] += 0.5 * h * -x[k];
        }
    }
    for k in 0..2 {
        assert_eq!(s.x[k].to_bits(), x[k].to_bits(), "x[{k}]");
        assert_eq!(s.v[k].to_bits(), v[k].to_bits(), "v[{k}]");
    }
}
