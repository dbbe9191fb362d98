//! SHAKE on joints by Newton steps on the coupled rows (src/constraint/shake_newton.rs):
//! - the 20-capsule chain on ball joints runs 1 s under symplectic Euler at 1e-3 s (Gauss-Seidel
//!   sweeps alone stopped at step 5: 500 sweeps left max |C| = 1.3e-10 m > 1e-10), its joints
//!   within the tolerance after every step, in a few Newton steps a step;
//! - from one drift of the chain, the chord-Newton steps reach round-off (1e-14 m) in at most 6
//!   steps, and the error falls by at least 10x a step;
//! - particle rows keep the Gauss-Seidel sweeps; when they run out (`max_iter`), the Newton steps
//!   finish instead of failing, to the same tolerance.

mod common;

use stiffbench::constraint::projection::Projector;
use stiffbench::scene::Scene;

fn chain() -> Scene {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/capsule-chain-20.toml"
    ))
    .unwrap();
    common::load_scene(&text)
}

/// `max |C|` over the records.
fn max_violation(o: &stiffbench::run::Outcome, sc: &Scene) -> f64 {
    let cs = &sc.system.constraints;
    let (nx, nv) = (sc.system.layout.nx(), sc.system.layout.nv());
    let mut buf = cs.values();
    (0..o.record.times.len())
        .map(|r| {
            let x = &o.record.x[r * nx..(r + 1) * nx];
            let v = &o.record.v[r * nv..(r + 1) * nv];
            cs.violation(x, v, &mut buf).0
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_capsule_chain_runs_a_second_under_symplectic_euler() {
    let sc = chain();
    let tol = sc.system.constraints.settings.tol;
    assert_eq!(tol, 1e-10);
    let o = common::run_completed(&sc, "symplectic-euler", 1e-3, 1.0);
    assert_eq!(o.summary.steps, 1000);
    let d = max_violation(&o, &sc);
    assert!(d <= tol, "max |C| = {d:e} m");
    assert!(o.summary.max_constraint_violation <= tol);
    // a few Newton steps a step (measured 2.9), where the sweeps took more than 500
    let per_step = o.summary.stats.projection_sweeps as f64 / 1000.0;
    eprintln!("chain, symplectic Euler 1 s: max |C| = {d:e} m, {per_step} Newton steps a step");
    assert!(per_step > 1.0 && per_step <= 5.0, "{per_step} steps a step");
    // it swings: the free end has fallen, and the energy (0 at the start) stays near 0
    let xo = sc.system.layout.positions(19).start;
    assert!(
        o.state.x[xo + 2] < -0.5,
        "z of the last capsule {}",
        o.state.x[xo + 2]
    );
    let e1 = common::total_energy(&sc.system, &o.state);
    assert!(e1.abs() < 0.1, "energy {e1} J");
}

/// One drift of the chain, `x~ = x0 (+) h v` with a velocity that breaks every joint, projected
/// with the tolerance at round-off.
#[test]
fn the_newton_steps_reach_round_off_on_the_chain() {
    let sc = chain();
    let (layout, inv_m) = (&sc.system.layout, &sc.system.mass.inv_m);
    let mut set = sc.system.constraints.clone();
    set.settings.tol = 1e-14;
    let x0 = sc.state.x.clone();
    let h = 1e-3;
    // a velocity that does not keep the joints: every coordinate, up to 2 m/s or 2 rad/s
    let v: Vec<f64> = (0..layout.nv())
        .map(|i| 2.0 * (1.7 * i as f64 + 0.3).sin())
        .collect();
    let mut x = x0.clone();
    layout.advance(&mut x, &v, h);
    let mut c = vec![0.0; set.n_rows()];
    set.eval_c(&x, &mut c);
    let c0 = c.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    assert!(c0 > 1e-4, "the drift breaks the joints: {c0:e}");
    let mut p = Projector::new(&set, layout, inv_m).unwrap();
    p.begin(&set, &x0);
    let n = p.positions(&set, inv_m, &mut x, None).unwrap();
    set.eval_c(&x, &mut c);
    let c1 = c.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    eprintln!("chain drift: max |C| {c0:e} -> {c1:e} m in {n} Newton steps");
    assert!(c1 <= 1e-14, "max |C| = {c1:e}");
    assert_eq!(n, p.last_newton, "Newton steps alone, no sweep");
    // from 1e-3 m to 1e-14 m: at least 10x a step, in at most 6 steps
    assert!((3..=6).contains(&n), "{n} Newton steps");
    assert!(c0 * 0.1f64.powi(n as i32) >= c1);
    // the same projection converges to the same point with the default tolerance, to 1e-9 m
    let mut set10 = set.clone();
    set10.settings.tol = 1e-10;
    let mut y = x0.clone();
    layout.advance(&mut y, &v, h);
    let mut p10 = Projector::new(&set10, layout, inv_m).unwrap();
    p10.begin(&set10, &x0);
    let n10 = p10.positions(&set10, inv_m, &mut y, None).unwrap();
    assert!(n10 < n, "{n10} steps to 1e-10");
    let dx = x.iter().zip(&y).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("to 1e-10 m in {n10} steps; the two projections {dx:e} m apart");
    assert!(dx < 1e-9, "{dx:e}");
}

/// A 2D chain of 30 particle rods from an anchor, horizontal, swinging under symplectic Euler:
/// with `max_iter = 5` the sweeps run out every step (30 coupled rods converge at a rate near 1);
/// the Newton finish keeps the run going to the tolerance. The same scene with enough sweeps
/// (the default 500) gives the same motion within 1e-8 m.
#[test]
fn the_newton_steps_finish_particle_sweeps_that_run_out() {
    let n = 30;
    let scene = |max_iter: usize| {
        let mut s = format!(
            "dim = 2\ngravity = [0.0, -9.81]\n[constraints]\nmethod = \"projection\"\nmax_iter = {max_iter}\n"
        );
        for i in 0..n {
            s += &format!("[[particle]]\nx = [{}, 0.0]\nmass = 0.1\n", 0.1 * (i + 1) as f64);
        }
        s += "[[constraint]]\nkind = \"distance\"\na = 0\nanchor = [0.0, 0.0]\nlength = 0.1\n";
        for i in 1..n {
            s += &format!(
                "[[constraint]]\nkind = \"distance\"\na = {}\nb = {i}\nlength = 0.1\n",
                i - 1
            );
        }
        common::load_scene(&s)
    };
    let few = scene(5);
    let o5 = common::run_completed(&few, "symplectic-euler", 1e-3, 0.2);
    let d = max_violation(&o5, &few);
    assert!(d <= 1e-10, "max |C| = {d:e}");
    // more than the 5 sweeps a step: the Newton finish ran
    assert!(o5.summary.stats.projection_sweeps > 6 * 200);
    let many = scene(500);
    let o500 = common::run_completed(&many, "symplectic-euler", 1e-3, 0.2);
    let dx = o5
        .state
        .x
        .iter()
        .zip(&o500.state.x)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!(
        "30 particle rods, max_iter 5: max |C| {d:e}, {} sweeps + steps in 200 steps, {dx:e} m from max_iter 500",
        o5.summary.stats.projection_sweeps
    );
    assert!(dx < 1e-8, "{dx:e}");
    assert!(o5.state.x[2 * n - 1] < -0.1, "the chain has fallen");
}
