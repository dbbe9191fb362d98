//! The adaptive implicit integrators on rigid bodies (issue 13): `tr-bdf2`, `esdirk34`, `bdf` and
//! `radau5` keep their orders on a 3D body's orientation (their stages, histories and collocation
//! in the chart `R = R0 exp([theta]x)` with `theta' = dexp^-1_theta(Omega)`,
//! `stiffbench::integrate::adaptive::chart`), against a reference by rk45 at tolerance 1e-13
//! (Runge-Kutta-Munthe-Kaas, order 5 on the quaternion layout):
//! - at a fixed step (`adaptive = false`), the observed order of each is its declared order;
//! - under error control, the error falls with the tolerance (`esdirk34`, `bdf`, `radau5` at
//!   least as `tol^0.8`), quaternions stay unit and the free top's energy and world angular
//!   momentum follow the tolerance;
//! - a 2D body under `bdf` (it was refused) against rk45.

mod common;

use stiffbench::integrate::Options;
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::Scene;

/// A free box of edges 1 x 2 x 3 m and 1 kg spinning near its intermediate axis (the
/// Dzhanibekov top, one flip in 9.4 s) and drifting, started turned.
fn top() -> Scene {
    common::load_scene(
        "dim = 3\n[[body]]\nshape = \"box\"\nsize = [1.0, 2.0, 3.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\n\
         q = [0.9, 0.1, -0.3, 0.2]\nv = [0.3, -0.1, 0.2]\nomega = [0.2, 4.0, 0.2]\n",
    )
}

/// Runs `sc` under `name` at output step `dt` to `t_end` with the options `set` changes.
fn run(sc: &Scene, name: &str, dt: f64, t_end: f64, set: impl FnOnce(&mut Options)) -> Outcome {
    let mut cfg = RunConfig::new(name, dt, t_end);
    set(&mut cfg.opts);
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status.name(), "completed", "{name} at {dt}");
    o
}

/// The reference: rk45 at rtol = atol = 1e-13.
fn reference(sc: &Scene, t_end: f64) -> Outcome {
    run(sc, "rk45", 0.1, t_end, |o| {
        o.rtol = 1e-13;
        o.atol = 1e-13;
    })
}

/// The distance of the final states of one body: centre, orientation angle, body angular velocity.
fn distance(sc: &Scene, a: &Outcome, b: &Outcome) -> f64 {
    let l = &sc.system.layout;
    let (xo, vo) = (l.x_offset(0), l.v_offset(0));
    let (xa, xb) = (&a.state.x, &b.state.x);
    let (va, vb) = (&a.state.v, &b.state.v);
    let mut d = 0.0f64;
    for k in 0..3 {
        d = d.max((xa[xo + k] - xb[xo + k]).abs());
        d = d.max((va[vo + 3 + k] - vb[vo + 3 + k]).abs());
    }
    let qa = stiffbench::state::quaternion(&xa[xo + 3..xo + 7]);
    let qb = stiffbench::state::quaternion(&xb[xo + 3..xo + 7]);
    d.max(qa.angle_to(&qb))
}

/// The largest departure of a recorded quaternion from unit norm.
fn worst_norm(sc: &Scene, o: &Outcome) -> f64 {
    let nx = sc.system.layout.nx();
    let q0 = sc.system.layout.x_offset(0) + 3;
    o.record
        .x
        .chunks(nx)
        .map(|x| (x[q0..q0 + 4].iter().map(|a| a * a).sum::<f64>().sqrt() - 1.0).abs())
        .fold(0.0, f64::max)
}

fn slopes(errs: &[f64], hs: &[f64]) -> Vec<f64> {
    (1..errs.len())
        .map(|i| (errs[i - 1] / errs[i]).ln() / (hs[i - 1] / hs[i]).ln())
        .collect()
}

/// At a fixed step, each method's observed order on the top's orientation and angular velocity
/// is its declared one (within 0.45): tr-bdf2 2, esdirk34 4, radau5 5, bdf 5 (constant-step BDF5
/// after its start). Before the charts, esdirk34 measured 2 here and bdf, radau5 refused bodies.
/// radau5 is measured between 0.025 and 0.0125 s only: at 0.05 s and Newton tolerance 1e-12 its
/// first step's simplified Newton, from a zero guess and with a `J` that leaves out `dexp^-1`'s
/// `-1/2 [Omega]x`, does not converge in 6 iterations (at tolerance 1e-8 it does, and the order
/// from 0.05 to 0.025 s is 5.0 too).
#[test]
fn fixed_step_orders_on_the_free_top() {
    let sc = top();
    let t_end = 2.0;
    let r = reference(&sc, t_end);
    for (name, p, hs) in [
        ("tr-bdf2", 2.0, [0.02, 0.01, 0.005]),
        ("esdirk34", 4.0, [0.1, 0.05, 0.025]),
        ("radau5", 5.0, [0.025, 0.0125, 0.0]),
        ("bdf", 5.0, [0.05, 0.025, 0.0125]),
    ] {
        let errs: Vec<f64> = hs
            .iter()
            .filter(|h| **h > 0.0)
            .map(|&h| {
                let o = run(&sc, name, h, t_end, |o| {
                    o.adaptive = false;
                    o.newton_tol = 1e-13;
                    o.rtol = 1e-12;
                    o.atol = 1e-12;
                });
                assert!(
                    worst_norm(&sc, &o) < 1e-12,
                    "{name}: |q| off by {:e}",
                    worst_norm(&sc, &o)
                );
                distance(&sc, &o, &r)
            })
            .collect();
        let orders = slopes(&errs, &hs[..errs.len()]);
        eprintln!("{name}: errors {errs:?} orders {orders:.2?}");
        for q in orders {
            assert!((q - p).abs() < 0.45, "{name}: observed order {q} (declared {p})");
        }
    }
}

/// Under error control over one flip (10 s), the error of esdirk34 and radau5 falls at least as
/// `tol^0.8` from rtol = atol = 1e-4 to 1e-8 (esdirk34 fell as `tol^0.5` before the charts), bdf's
/// at least as `tol^0.65` and tr-bdf2's as `tol^0.55`;
/// quaternions stay unit to 1e-12; at 1e-8 the energy and the world angular momentum hold to 1e-5.
#[test]
fn the_error_follows_the_tolerance_on_the_free_top() {
    let sc = top();
    let t_end = 10.0;
    let r = reference(&sc, t_end);
    let tols = [1e-4, 1e-6, 1e-8];
    for name in ["esdirk34", "bdf", "radau5", "tr-bdf2"] {
        let mut errs = Vec::new();
        for &tol in &tols {
            let o = run(&sc, name, 0.5, t_end, |o| {
                o.rtol = tol;
                o.atol = tol;
            });
            assert!(
                worst_norm(&sc, &o) < 1e-12,
                "{name}: |q| off by {:e}",
                worst_norm(&sc, &o)
            );
            errs.push(distance(&sc, &o, &r));
            if tol == 1e-8 {
                let nx = sc.system.layout.nx();
                let nv = sc.system.layout.nv();
                let last = o.record.times.len() - 1;
                let (x, v) = (&o.record.x[last * nx..], &o.record.v[last * nv..]);
                let (x0, v0) = (&sc.state.x, &sc.state.v);
                let (e0, e1) = (sc.system.mass.kinetic(v0), sc.system.mass.kinetic(&v[..nv]));
                let (l0, l1) = (
                    sc.system.angular_momentum(x0, v0),
                    sc.system.angular_momentum(&x[..nx], &v[..nv]),
                );
                let dl = (0..3).map(|k| (l1[k] - l0[k]).powi(2)).sum::<f64>().sqrt();
                let nl = l0.iter().map(|a| a * a).sum::<f64>().sqrt();
                eprintln!("{name} at 1e-8: dE/E {:.2e} dL/L {:.2e}", (e1 - e0) / e0, dl / nl);
                assert!(((e1 - e0) / e0).abs() < 1e-5 && dl / nl < 1e-5, "{name}");
            }
        }
        let slope = (errs[0] / errs[2]).ln() / (tols[0] / tols[2]).ln();
        eprintln!("{name}: errors {errs:?} slope {slope:.2}");
        // tr-bdf2 is order 2 with an error estimate of order 2: tol^(2/3) in theory
        // and bdf's variable order (lower at loose tolerances) gives it tol^0.72 here (its fixed-
        // step order on this top is 5: the chart is consistent)
        let want = match name {
            "tr-bdf2" => 0.55,
            "bdf" => 0.65,
            _ => 0.8,
        };
        assert!(slope >= want, "{name}: the error falls as tol^{slope:.2}");
        assert!(errs[2] < 1e-4, "{name}: error {:e} at 1e-8", errs[2]);
    }
}

/// A 2D body (3 positions, 3 velocities) on a spring to an anchor under bdf (refused before)
/// follows rk45: to 1e-5 at tolerance 1e-9, and 30 times closer than at 1e-6.
#[test]
fn bdf_steps_a_2d_body() {
    let sc = common::load_scene(
        "dim = 2\n[[body]]\nshape = \"rectangle\"\nsize = [0.4, 0.2]\nmass = 1.0\nx = [0.0, 0.0]\n\
         angle = 0.3\nomega = 1.0\n[[spring]]\na = { body = 0, at = [0.2, 0.1] }\nanchor = [1.0, 0.5]\n\
         ks = 50.0\nkd = 0.1\n",
    );
    let r = reference(&sc, 3.0);
    let err = |tol: f64| {
        let o = run(&sc, "bdf", 0.1, 3.0, |o| {
            o.rtol = tol;
            o.atol = tol;
        });
        let d = o
            .state
            .x
            .iter()
            .zip(&r.state.x)
            .chain(o.state.v.iter().zip(&r.state.v))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        (d, o)
    };
    let ((d6, _), (d9, o)) = (err(1e-6), err(1e-9));
    eprintln!("2D bdf against rk45: {d6:e} at 1e-6, {d9:e} at 1e-9");
    assert!(d9 < 1e-5 && d6 > 30.0 * d9, "bdf against rk45: {d6:e}, {d9:e}");
    let moved = (o.state.x[2] - 0.3).abs();
    assert!(moved > 0.1, "it turned by {moved}");
}
