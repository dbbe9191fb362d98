//! The implicit integrators on jointed bodies with the joints kept by the KKT rows inside their
//! stages (issue 13): fixed-step orders on the bodies' orientations, centres and velocities
//! against a reference by rk45 at tolerance 1e-13 (acceleration-level multipliers), on
//! - a ball-jointed chain of two boxes swinging and spinning in 3D (the orientations leave any
//!   one-parameter subgroup: the scene where a chart would show);
//! - the hinged bar of `experiments/scenes/hinged-bar.toml` (one rotation axis: rotations commute,
//!   so the chart cannot matter there; a control).
//!
//! Also radau5 on a hinged body at rest (a Newton increment at round-off is converged), and
//! bdf2's energy law on the free top (its history kept across steps whose times differ by an ulp).

mod common;

use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::Scene;
use stiffbench::state::quaternion;

/// Two boxes on ball joints (world - body 0 - body 1), hanging straight down, started with
/// angular velocities on three axes each and the centre velocities the joints ask (`J v = 0`).
fn chain() -> Scene {
    // body 0: top end (0,0,0.5) at the origin; body 1: top end (0,0,0.4) at body 0's bottom end
    // (0,0,-1). World omega w0 = (1, 0.5, 2), w1 = (-0.7, 1.2, -1.5):
    // v0 = w0 x (0,0,-0.5) = (-0.25, 0.5, 0); v1 = w0 x (0,0,-1) + w1 x (0,0,-0.4) = (-0.98, 0.72, 0)
    common::load_scene(
        "dim = 3\ngravity = [0.0, 0.0, -9.81]\n\
         [[body]]\nshape = \"box\"\nsize = [0.1, 0.2, 1.0]\nmass = 1.0\nx = [0.0, 0.0, -0.5]\n\
         v = [-0.25, 0.5, 0.0]\nomega = [1.0, 0.5, 2.0]\n\
         [[body]]\nshape = \"box\"\nsize = [0.3, 0.15, 0.8]\nmass = 0.7\nx = [0.0, 0.0, -1.4]\n\
         v = [-0.98, 0.72, 0.0]\nomega = [-0.7, 1.2, -1.5]\n\
         [[joint]]\nkind = \"ball\"\na = { body = 0, at = [0.0, 0.0, 0.5] }\nanchor = [0.0, 0.0, 0.0]\n\
         [[joint]]\nkind = \"ball\"\na = { body = 0, at = [0.0, 0.0, -0.5] }\n\
         b = { body = 1, at = [0.0, 0.0, 0.4] }\n",
    )
}

fn bar() -> Scene {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/hinged-bar.toml"
    ))
    .unwrap();
    common::load_scene(&text)
}

fn run(
    sc: &Scene,
    name: &str,
    dt: f64,
    t_end: f64,
    set: impl FnOnce(&mut stiffbench::integrate::Options),
) -> Outcome {
    let mut cfg = RunConfig::new(name, dt, t_end);
    set(&mut cfg.opts);
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(
        o.summary.status.name(),
        "completed",
        "{name} at {dt}: {:?}",
        o.summary.reason
    );
    o
}

/// The largest distance of the final states over the bodies: centres, orientation angles, body
/// angular velocities and centre velocities.
fn distance(sc: &Scene, a: &Outcome, b: &Outcome) -> (f64, f64) {
    let l = &sc.system.layout;
    let (mut d, mut dv) = (0.0f64, 0.0f64);
    for body in 0..l.n_bodies() {
        let (xo, vo) = (l.x_offset(body), l.v_offset(body));
        let (xa, xb) = (&a.state.x, &b.state.x);
        let (va, vb) = (&a.state.v, &b.state.v);
        for k in 0..3 {
            d = d.max((xa[xo + k] - xb[xo + k]).abs());
            dv = dv.max((va[vo + k] - vb[vo + k]).abs());
            dv = dv.max((va[vo + 3 + k] - vb[vo + 3 + k]).abs());
        }
        let qa = quaternion(&xa[xo + 3..xo + 7]);
        let qb = quaternion(&xb[xo + 3..xo + 7]);
        d = d.max(qa.angle_to(&qb));
    }
    (d, dv)
}

const NEWTON_TOL: f64 = 1e-11;

fn slopes(errs: &[f64], hs: &[f64]) -> Vec<f64> {
    (1..errs.len())
        .map(|i| (errs[i - 1] / errs[i]).ln() / (hs[i - 1] / hs[i]).ln())
        .collect()
}

fn orders(
    sc: &Scene,
    name: &str,
    hs: &[f64],
    t_end: f64,
    r: &Outcome,
) -> (Vec<(f64, f64)>, Vec<f64>, Vec<f64>) {
    let errs: Vec<(f64, f64)> = hs
        .iter()
        .map(|&h| {
            let o = run(sc, name, h, t_end, |o| {
                o.adaptive = false;
                o.newton_tol = NEWTON_TOL;
                o.rtol = 1e-12;
                o.atol = 1e-12;
            });
            distance(sc, &o, r)
        })
        .collect();
    let ex: Vec<f64> = errs.iter().map(|e| e.0).collect();
    let ev: Vec<f64> = errs.iter().map(|e| e.1).collect();
    (errs, slopes(&ex, hs), slopes(&ev, hs))
}

/// Observed orders (positions: centres and orientation angles; velocities: centre velocities and
/// body `Omega`) from `hs` and `hs/2`, `hs/4`, and the bands each must fall in.
fn check(sc: &Scene, what: &str, r: &Outcome, t_end: f64, cases: &[(&str, [f64; 3], f64, f64)]) {
    for &(name, hs, lo, hi) in cases {
        let (e, qx, qv) = orders(sc, name, &hs, t_end, r);
        eprintln!("{what} {name}: errors {e:?} orders x {qx:.2?} v {qv:.2?}");
        for q in qx.iter().chain(&qv) {
            assert!(
                *q > lo && *q < hi,
                "{what} {name}: observed order {q} outside ({lo}, {hi})"
            );
        }
    }
}

/// The second-order methods keep order 2 on the jointed chain and the hinged bar (measured
/// 1.94 .. 2.01), and esdirk34 (order 4, stage order 2) is order 2 on both: the stages impose the
/// joints at the position level, `C(X_i) = 0` (an index-3 DAE), where a stiffly accurate
/// DIRK's velocities converge with its stage order only (Hairer & Wanner II, VII.4). The bar's
/// rotations all turn about the hinge axis and commute, so there the chart `R0 exp(theta)`
/// cannot matter: the order 2 on the bar (1.91 .. 2.21 measured) is the DAE's order reduction,
/// not the orientation's. (If a formulation of the stages lifts it, raise the band.)
#[test]
fn second_order_and_esdirk34_orders_on_jointed_bodies() {
    let second = |h: f64| [h, h / 2.0, h / 4.0];
    for (what, sc) in [("chain", chain()), ("bar", bar())] {
        let t_end = 1.0;
        let r = run(&sc, "rk45", 0.1, t_end, |o| {
            o.rtol = 1e-13;
            o.atol = 1e-13;
        });
        let mut cases = vec![
            ("implicit-midpoint", second(0.02), 1.8, 2.2),
            ("tr-bdf2", second(0.02), 1.8, 2.2),
            ("esdirk34", second(0.04), 1.8, 2.6),
        ];
        if what == "chain" {
            cases.push(("bdf2", second(0.02), 1.8, 2.2));
        }
        check(&sc, what, &r, t_end, &cases);
    }
}

/// radau5 on a body hanging at rest from a hinge: every Newton increment is at round-off
/// (4e-19 then 6e-19 of the tolerance), whose ratio the divergence test took for a rate above 1,
/// so every step failed; an increment below a thousandth of Newton's tolerance now ends the
/// iteration as converged. It completes (measured 15 accepted steps over 1 s) and stays at rest.
#[test]
fn radau5_keeps_a_hinged_body_at_rest() {
    let sc = common::load_scene(
        "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[[body]]\nshape = \"box\"\nsize = [0.1, 0.2, 1.0]\n\
         mass = 1.0\nx = [0.0, 0.0, -0.5]\n[[joint]]\nkind = \"hinge\"\naxis = [0.0, 1.0, 0.0]\n\
         a = { body = 0, at = [0.0, 0.0, 0.5] }\nanchor = [0.0, 0.0, 0.0]\n",
    );
    let o = run(&sc, "radau5", 0.01, 1.0, |o| {
        o.rtol = 1e-6;
        o.atol = 1e-6;
    });
    let s = &o.summary.stats;
    assert!(s.accepted_steps < 40, "{} steps", s.accepted_steps);
    let vmax = o.state.v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    let dz = (o.state.x[2] + 0.5).abs();
    assert!(vmax < 1e-9 && dz < 1e-9, "moved: |v| {vmax:e}, z off by {dz:e}");
}

/// bdf2 on the free top of `experiments/scenes/rigid-top.toml` over 30 s (three flips): the
/// energy error falls as the step halves, as order 2 asks (measured -9.85e-5, -2.39e-5, -5.89e-6
/// of E(0) at 0.005, 0.0025, 0.00125 s: ratios 4.12, 4.06). Before, the history was dropped
/// whenever the run's step `t0 + (i + 1) dt - t` differed from the last by more than 1e-12 of it
/// (ulps of t past 16 s at 0.0025 s), and each such step restarted with backward Euler:
/// -9.9e-5 at 0.005 s, -2.2e-2 at 0.0025 s, -1.7e-2 at 0.00125 s.
#[test]
fn bdf2_energy_error_on_the_free_top_is_second_order() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/rigid-top.toml"
    ))
    .unwrap();
    let sc = common::load_scene(&text);
    let drift = |dt: f64| {
        let o = run(&sc, "bdf2", dt, 30.0, |_| {});
        (o.summary.energy.final_ - o.summary.energy.initial) / o.summary.energy.initial
    };
    let d: Vec<f64> = [0.005, 0.0025, 0.00125].iter().map(|&h| drift(h)).collect();
    eprintln!("bdf2 free top relative energy error at 0.005, 0.0025, 0.00125 s: {d:?}");
    for w in d.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            ratio > 3.0 && ratio < 5.5,
            "energy error ratio {ratio} as the step halves: {d:?}"
        );
    }
    assert!(d[0].abs() < 2e-4, "{d:?}");
}
