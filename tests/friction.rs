//! Coulomb friction under every integrator: a particle on a 30 degree incline sticks exactly for
//! `mu > tan 30`, and slides the closed-form distance `s = 1/2 g (sin a - mu cos a) t^2` otherwise.
//!
//! The contact stage moves positions by the integrator's position weight `w` times `h` times the
//! friction impulse's velocity change (docs/constraints.md, contact). Before that (issue 10) it
//! moved them by `h dv` whatever the integrator, and a sticking particle climbed the slope
//! (4.9 mm in 1 s at h = 1e-3 under explicit Euler, 2.5 mm under Verlet, RK4, RK45 and the
//! midpoint rule, 1.6 mm under BDF2), and a sliding one fell short (0.65 % at mu = 0.5 under
//! Verlet).
//!
//! What each integrator reaches, for a constant acceleration `a` along the slope:
//! - velocity-verlet, rk4, rk45, implicit-midpoint, bdf2 are exact for constant acceleration:
//!   `s_n = a (n h)^2 / 2`;
//! - explicit-euler (`x1 = x0 + h v0`): `s_n = a h^2 n (n - 1) / 2`, short by `h / t`;
//! - symplectic-euler, implicit-euler, implicit-euler-linearized (`x1 = x0 + h v1`):
//!   `s_n = a h^2 n (n + 1) / 2`, long by `h / t`.
//!
//! Each is checked against its own discrete closed form to `1e-8` relative, the interior-point
//! tolerance of the contact QP (clarabel at 1e-12 leaves about 2e-10), and so the continuous one
//! to `h / t = 1e-3` for the Euler methods and `1e-8` for the others. Sticking is held to
//! `1e-9` m over 1000 steps (4e-12 m reached, 3e-11 m under BDF2).

mod common;

use common::{load_scene as load, run_completed as run};
use stiffbench::integrate::INTEGRATORS;

const G: f64 = 9.81;
const DT: f64 = 1e-3;

/// A particle of 1 kg at rest at the origin on a plane through it inclined at `theta`, in `dim`
/// dimensions (the slope rises towards -x; "up" is z in 3D, y in 2D).
fn incline(dim: usize, theta: f64, mu: f64) -> String {
    let (s, c) = theta.sin_cos();
    if dim == 2 {
        format!(
            "dim = 2\ngravity = [0.0, -{G}]\n[[particle]]\nx = [0.0, 0.0]\nmass = 1.0\n\
             [[plane]]\nnormal = [{}, {c}]\nfriction = {mu}\n",
            -s
        )
    } else {
        format!(
            "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n\
             [[plane]]\nnormal = [{}, 0.0, {c}]\nfriction = {mu}\n",
            -s
        )
    }
}

/// Down the slope and off the plane: (distance along the slope, gap, out-of-plane) of a point.
fn along(dim: usize, theta: f64, p: &[f64]) -> (f64, f64, f64) {
    let (s, c) = theta.sin_cos();
    let up = p[dim - 1];
    let side = if dim == 3 { p[1] } else { 0.0 };
    (-c * p[0] - s * up, -s * p[0] + c * up, side)
}

/// The distance slid after `n` steps of `h` at constant acceleration `a`, as each integrator
/// computes it.
fn discrete_distance(integrator: &str, a: f64, h: f64, n: usize) -> f64 {
    let n = n as f64;
    match integrator {
        "explicit-euler" => a * h * h * n * (n - 1.0) / 2.0,
        // xpbd at one substep: symplectic Euler's kick, drift, then the contact projection;
        // projective dynamics: backward Euler (a constant force)
        "symplectic-euler"
        | "implicit-euler"
        | "implicit-euler-linearized"
        | "xpbd"
        | "projective-dynamics" => a * h * h * n * (n + 1.0) / 2.0,
        // started by one backward Euler step (x1 = a h^2, v exact from there on): the start's
        // position error a h^2 / 2 propagates through BDF2's roots 1 and 1/3
        "bdf2" => a * (n * h).powi(2) / 2.0 + 0.75 * a * h * h * (1.0 - 3f64.powf(-n)),
        _ => a * (n * h).powi(2) / 2.0,
    }
}

fn assert_sticks(dim: usize, integrator: &str, dt: f64, t_end: f64) {
    let theta = 30f64.to_radians();
    let sc = load(&incline(dim, theta, 0.8));
    let o = run(&sc, integrator, dt, t_end);
    let nx = o.state.x.len();
    let mut worst = 0.0f64;
    for r in 0..o.record.times.len() {
        let (s, gap, side) = along(dim, theta, &o.record.x[r * nx..r * nx + dim]);
        worst = worst.max(s.abs()).max(gap.abs()).max(side.abs());
    }
    assert!(
        worst < 1e-9,
        "{dim}D {integrator} (dt {dt}, t_end {t_end}): the stuck particle moved {worst:.3e} m"
    );
    let speed = o.state.v.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(speed < 1e-9, "{dim}D {integrator}: speed {speed:.3e} m/s");
}

#[test]
fn stuck_particle_does_not_climb_the_incline_under_any_integrator() {
    for info in INTEGRATORS.iter().filter(|i| i.steps_contacts()) {
        assert_sticks(3, info.name, DT, 1.0);
    }
}

#[test]
fn stuck_particle_stays_in_2d_and_across_a_bdf2_restart() {
    for info in INTEGRATORS.iter().filter(|i| i.steps_contacts()) {
        assert_sticks(2, info.name, DT, 1.0);
    }
    // a last step shorter than dt: BDF2 restarts with a backward Euler step (position weight 1)
    assert_sticks(3, "bdf2", DT, 0.2505);
    assert_sticks(3, "bdf2", 2e-3, 0.5);
}

fn assert_slides(dim: usize, integrator: &str, mu: f64) {
    let theta = 30f64.to_radians();
    let a = G * (theta.sin() - mu * theta.cos());
    let (t, n) = (1.0, 1000);
    let sc = load(&incline(dim, theta, mu));
    let o = run(&sc, integrator, DT, t);
    let (s, gap, side) = along(dim, theta, &o.state.x[..dim]);
    let discrete = discrete_distance(integrator, a, DT, n);
    let rel = (s - discrete) / discrete;
    assert!(
        rel.abs() < 1e-8,
        "{dim}D {integrator} mu = {mu}: slid {s}, its discrete closed form {discrete} (rel {rel:.3e})"
    );
    let closed = 0.5 * a * t * t;
    let rel_closed = ((s - closed) / closed).abs();
    let bound = if discrete == closed { 1e-8 } else { DT / t + 1e-8 };
    assert!(
        rel_closed <= bound,
        "{dim}D {integrator} mu = {mu}: slid {s}, closed form {closed} (rel {rel_closed:.3e})"
    );
    assert!(
        gap.abs() < 1e-12 && side.abs() < 1e-12,
        "{integrator}: off the plane {gap:.3e} {side:.3e}"
    );
    // the speed a t is exact for every integrator
    let (vs, _, _) = along(dim, theta, &o.state.v[..dim]);
    assert!(
        ((vs - a * t) / (a * t)).abs() < 1e-8,
        "{dim}D {integrator} mu = {mu}: speed {vs}, closed form {}",
        a * t
    );
}

#[test]
fn sliding_distance_matches_the_closed_form_under_every_integrator() {
    for info in INTEGRATORS.iter().filter(|i| i.steps_contacts()) {
        for mu in [0.3, 0.5] {
            assert_slides(3, info.name, mu);
        }
    }
}

#[test]
fn sliding_distance_matches_the_closed_form_in_2d() {
    for info in INTEGRATORS.iter().filter(|i| i.steps_contacts()) {
        assert_slides(2, info.name, 0.3);
    }
}

#[test]
fn sliding_particle_stops_where_friction_stops_it() {
    // launched at v0 along a horizontal floor with mu g deceleration: it stops after
    // v0 / (mu g) at v0^2 / (2 mu g) and stays there
    let (v0, mu) = (1.0, 0.3);
    let text = format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[[particle]]\nx = [0.0, 0.0, 0.0]\nv = [{v0}, 0.0, 0.0]\nmass = 1.0\n\
         [[plane]]\nnormal = [0.0, 0.0, 1.0]\nfriction = {mu}\n"
    );
    let sc = load(&text);
    let stop = v0 * v0 / (2.0 * mu * G);
    for info in INTEGRATORS.iter().filter(|i| i.steps_contacts()) {
        let o = run(&sc, info.name, DT, 1.0);
        let x = &o.state.x;
        // the step in which it stops is the one inexact step: the Euler methods err by v0 h / 2
        // (5.0e-4 m), the others by O(mu g h^2) (2.4e-7 m, BDF2 9.8e-7 m)
        let order = stiffbench::integrate::info(info.name).unwrap().order;
        let bound = if order == 1 {
            0.51 * v0 * DT
        } else {
            mu * G * DT * DT
        };
        assert!(
            (x[0] - stop).abs() <= bound,
            "{}: stopped at {}, closed form {stop}",
            info.name,
            x[0]
        );
        assert!(x[1].abs() < 1e-12 && x[2].abs() < 1e-12, "{}: {x:?}", info.name);
        let speed = o.state.v.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(speed < 1e-9, "{}: still moving at {speed:.3e} m/s", info.name);
    }
}
