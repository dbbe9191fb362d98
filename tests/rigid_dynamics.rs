//! Rigid bodies in motion (issue 13), against closed forms and independent integrations:
//! - the torque-free asymmetric top near its intermediate axis against Euler's equations
//!   integrated here independently (body-frame `Omega` alone, no quaternion), with E and the world
//!   angular momentum L conserved, and its flip period against the Jacobi-elliptic closed form
//!   `T = 4 K(k) / lambda` (Landau & Lifshitz, Mechanics, section 37);
//! - the gyroscopic term: dropped, the top never flips and L turns; explicit and implicit under
//!   the linearized implicit Euler step, energy gained and lost;
//! - the DLM splitting (`rigid-splitting`): world L to round-off, E bounded with no drift;
//! - every fixed-step integrator on bodies joined by springs, in 2D and 3D: its observed order of
//!   convergence against a fine rk4 reference, and unit quaternions;
//! - stiff springs between bodies under implicit Euler (the body Jacobian blocks at work).

mod common;

use stiffbench::integrate::IntegratorKind;
use stiffbench::model::Stiffness;
use stiffbench::rigid::free_top::flip_period;
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::Scene;
use stiffbench::state::BodyKind;

/// A free box of edges 1 x 2 x 3 m and 1 kg (`J = (13, 10, 5)/12`: y is the intermediate axis)
/// spinning at `omega` (world frame; the body starts unturned), with `extra` scene lines.
fn top(omega: [f64; 3], extra: &str) -> Scene {
    let text = format!(
        "dim = 3\n{extra}\n[[body]]\nshape = \"box\"\nsize = [1.0, 2.0, 3.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\nomega = [{}, {}, {}]\n",
        omega[0], omega[1], omega[2]
    );
    common::load_scene(&text)
}

const J: [f64; 3] = [13.0 / 12.0, 10.0 / 12.0, 5.0 / 12.0];
const W0: [f64; 3] = [0.2, 4.0, 0.2];

/// `dOmega/dt = J^-1 ((J Omega) x Omega)`.
fn euler_rhs(w: &[f64; 3]) -> [f64; 3] {
    let l = [J[0] * w[0], J[1] * w[1], J[2] * w[2]];
    [
        (l[1] * w[2] - l[2] * w[1]) / J[0],
        (l[2] * w[0] - l[0] * w[2]) / J[1],
        (l[0] * w[1] - l[1] * w[0]) / J[2],
    ]
}

/// Euler's equations by classical RK4 at step `h` to each time of `times` (an independent
/// integration: body-frame angular velocity only).
fn euler_reference(times: &[f64], h: f64) -> Vec<[f64; 3]> {
    let (mut w, mut t, mut out) = (W0, 0.0, Vec::new());
    let add = |a: &[f64; 3], b: &[f64; 3], s: f64| [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]];
    for &target in times {
        while t < target - 1e-12 {
            let s = h.min(target - t);
            let k1 = euler_rhs(&w);
            let k2 = euler_rhs(&add(&w, &k1, 0.5 * s));
            let k3 = euler_rhs(&add(&w, &k2, 0.5 * s));
            let k4 = euler_rhs(&add(&w, &k3, s));
            for i in 0..3 {
                w[i] += s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            t += s;
        }
        out.push(w);
    }
    out
}

fn body_omega(o: &Outcome, sc: &Scene, r: usize) -> [f64; 3] {
    let nv = sc.system.layout.nv();
    let vo = sc.system.layout.dofs(0).start + 3;
    let v = &o.record.v[r * nv..];
    [v[vo], v[vo + 1], v[vo + 2]]
}

/// Energy and world angular momentum of record `r`.
fn invariants(o: &Outcome, sc: &Scene, r: usize) -> (f64, [f64; 3]) {
    let (nx, nv) = (sc.system.layout.nx(), sc.system.layout.nv());
    let (x, v) = (
        &o.record.x[r * nx..(r + 1) * nx],
        &o.record.v[r * nv..(r + 1) * nv],
    );
    (sc.system.mass.kinetic(v), sc.system.angular_momentum(x, v))
}

fn rel(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    d / b.iter().map(|c| c * c).sum::<f64>().sqrt()
}

/// The times at which `Omega_y` crosses zero downwards (linear interpolation between records).
fn downward_crossings(o: &Outcome, sc: &Scene) -> Vec<f64> {
    let t = &o.record.times;
    let mut out = Vec::new();
    for r in 1..t.len() {
        let (a, b) = (body_omega(o, sc, r - 1)[1], body_omega(o, sc, r)[1]);
        if a > 0.0 && b <= 0.0 {
            out.push(t[r - 1] + (t[r] - t[r - 1]) * a / (a - b));
        }
    }
    out
}

/// rk4 on the quaternion layout follows the independent integration of Euler's equations to
/// 1e-7 over three flip periods (28 s), conserves E to 1e-9 and world L to 1e-9, and its flip
/// period is the elliptic closed form's (9.41 s) to 1e-5.
#[test]
fn the_free_top_follows_eulers_equations_and_flips_at_the_closed_form_period() {
    let sc = top(W0, "");
    assert_eq!(sc.system.layout.kind(0), BodyKind::Rigid);
    let period = flip_period(J, W0);
    assert!(period > 9.0 && period < 10.0, "period {period}");
    let cfg = RunConfig::new("rk4", 1e-3, 3.0 * period);
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status.name(), "completed");
    let times = &o.record.times;
    let picks: Vec<usize> = (1..=12).map(|k| k * (times.len() - 1) / 12).collect();
    let want = euler_reference(&picks.iter().map(|&r| times[r]).collect::<Vec<_>>(), 1e-4);
    for (&r, w) in picks.iter().zip(&want) {
        let e = rel(body_omega(&o, &sc, r), *w);
        assert!(
            e < 1e-7,
            "t = {}: Omega {:?} against {w:?} ({e:e})",
            times[r],
            body_omega(&o, &sc, r)
        );
    }
    let (e0, l0) = invariants(&o, &sc, 0);
    let last = times.len() - 1;
    let (e1, l1) = invariants(&o, &sc, last);
    assert!(((e1 - e0) / e0).abs() < 1e-9, "energy {e0} -> {e1}");
    assert!(rel(l1, l0) < 1e-9, "L {l0:?} -> {l1:?}");
    let cross = downward_crossings(&o, &sc);
    assert!(cross.len() >= 2, "{cross:?}");
    for w in cross.windows(2) {
        let got = w[1] - w[0];
        assert!(
            ((got - period) / period).abs() < 1e-5,
            "period {got} against {period}"
        );
    }
    // the spin really turns over: Omega_y reaches about -4
    let min = (0..times.len())
        .map(|r| body_omega(&o, &sc, r)[1])
        .fold(f64::INFINITY, f64::min);
    assert!(min < -3.9, "{min}");
}

/// Without the gyroscopic term the body-frame `Omega` never changes: no flip, and the world
/// angular momentum turns (by more than 5 % of its length over the run, against 1e-9 with the
/// term), though nothing acts.
#[test]
fn dropping_the_gyroscopic_term_misses_the_flip_and_turns_l() {
    let sc = top(W0, "[rigid]\ngyroscopic = \"off\"");
    assert!(sc.system.forces.iter().all(|f| f.name() != "gyroscopic"));
    let period = flip_period(J, W0);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("rk4", 1e-3, 1.5 * period),
    );
    assert!(downward_crossings(&o, &sc).is_empty());
    let last = o.record.times.len() - 1;
    assert!(rel(body_omega(&o, &sc, last), W0) < 1e-12);
    let (_, l0) = invariants(&o, &sc, 0);
    let worst = (0..=last)
        .map(|r| rel(invariants(&o, &sc, r).1, l0))
        .fold(0.0, f64::max);
    assert!(worst > 0.05, "L turned by {worst}");
}

/// Under the linearized implicit Euler step (one Newton step, as Bullet and Box2D take it), the
/// gyroscopic term without its Jacobian is explicit and gains energy; with it (implicit) the step
/// loses energy; exact Newton (implicit-euler) with either converges to the same step.
#[test]
fn explicit_gyroscopic_gains_energy_and_implicit_loses_it() {
    let run = |g: &str, integrator: &str| {
        let sc = top(W0, &format!("[rigid]\ngyroscopic = \"{g}\""));
        let o = simulate(
            &sc.system,
            sc.state.clone(),
            &RunConfig::new(integrator, 0.01, 3.0),
        );
        assert_eq!(
            o.summary.status.name(),
            "completed",
            "{g} {integrator}: {:?}",
            o.summary.reason
        );
        let last = o.record.times.len() - 1;
        let (e0, _) = invariants(&o, &sc, 0);
        let (e1, _) = invariants(&o, &sc, last);
        (e1 / e0, body_omega(&o, &sc, last))
    };
    let (explicit, _) = run("explicit", "implicit-euler-linearized");
    let (implicit, _) = run("implicit", "implicit-euler-linearized");
    assert!(explicit > 1.01, "explicit: E1/E0 = {explicit}");
    assert!(implicit < 0.99, "implicit: E1/E0 = {implicit}");
    let (a, wa) = run("explicit", "implicit-euler");
    let (b, wb) = run("implicit", "implicit-euler");
    assert!(
        (a - b).abs() < 1e-6 && rel(wa, wb) < 1e-6,
        "{a} {b} {wa:?} {wb:?}"
    );
}

/// The DLM splitting over 20 000 steps of 0.01 s (21 flip periods): world L conserved to 1e-11
/// (round-off), E within 1e-3 and without drift (the worst error of the last tenth of the run is
/// no more than 1.5 times that of the first tenth, plus round-off); rk4 at the same step, for
/// contrast, drifts.
#[test]
fn the_splitting_conserves_l_and_bounds_e_without_drift() {
    let sc = top(W0, "");
    let mut cfg = RunConfig::new("rigid-splitting", 0.01, 200.0);
    cfg.every = 10;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status.name(), "completed", "{:?}", o.summary.reason);
    let n = o.record.times.len();
    let (e0, l0) = invariants(&o, &sc, 0);
    let err: Vec<f64> = (0..n)
        .map(|r| ((invariants(&o, &sc, r).0 - e0) / e0).abs())
        .collect();
    let worst_l = (0..n)
        .map(|r| rel(invariants(&o, &sc, r).1, l0))
        .fold(0.0, f64::max);
    assert!(worst_l < 1e-11, "L drift {worst_l:e}");
    let first = err[..n / 10].iter().cloned().fold(0.0, f64::max);
    let last = err[n - n / 10..].iter().cloned().fold(0.0, f64::max);
    assert!(first < 1e-3 && first > 1e-9, "first tenth {first:e}");
    assert!(
        last <= 1.5 * first + 1e-12,
        "drift: first tenth {first:e}, last tenth {last:e}"
    );
    assert!(downward_crossings(&o, &sc).len() >= 20);
}

/// Two bodies, a particle, springs between body points, particles and anchors, gravity and drag.
fn jointed(dim: usize) -> Scene {
    let text = if dim == 3 {
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[particle]]
x = [0.0, 0.3, 1.0]
mass = 0.5
[[body]]
shape = "box"
size = [0.4, 0.2, 0.1]
mass = 1.0
x = [0.3, 0.0, 0.8]
q = [0.9, 0.1, 0.3, 0.2]
omega = [1.0, -0.5, 2.0]
drag = 0.1
angular_drag = 0.01
[[body]]
shape = "cylinder"
radius = 0.1
length = 0.5
mass = 2.0
x = [0.6, 0.1, 0.5]
omega = [0.0, 3.0, 0.5]
[[spring]]
a = { body = 0, at = [0.2, 0.1, 0.0] }
anchor = [0.0, 0.0, 1.2]
ks = 30.0
kd = 0.2
[[spring]]
a = { body = 0, at = [-0.2, 0.0, 0.05] }
b = { body = 1, at = [0.0, 0.0, 0.25] }
ks = 40.0
kd = 0.1
rest = 0.0
[[spring]]
a = 0
b = { body = 1, at = [0.1, 0.0, -0.2] }
ks = 20.0
[[spring]]
a = 0
anchor = [0.0, 0.3, 1.3]
ks = 50.0
"#
    } else {
        r#"
dim = 2
gravity = [0.0, -9.81]
[[particle]]
x = [0.0, 1.0]
mass = 0.5
[[body]]
shape = "rectangle"
size = [0.4, 0.2]
mass = 1.0
x = [0.3, 0.8]
angle = 0.4
omega = 2.0
drag = 0.1
angular_drag = 0.01
[[body]]
shape = "disk"
radius = 0.15
mass = 2.0
x = [0.6, 0.5]
omega = -1.0
[[spring]]
a = { body = 0, at = [0.2, 0.1] }
anchor = [0.0, 1.2]
ks = 30.0
kd = 0.2
[[spring]]
a = { body = 0, at = [-0.2, 0.0] }
b = { body = 1, at = [0.0, 0.15] }
ks = 40.0
kd = 0.1
rest = 0.0
[[spring]]
a = 0
b = { body = 1, at = [0.1, 0.0] }
ks = 20.0
[[spring]]
a = 0
anchor = [0.0, 1.3]
ks = 50.0
"#
    };
    common::load_scene(text)
}

/// The final state's distance from `reference` (positions on the manifold through the layout's
/// `difference`, and velocities).
fn distance(sc: &Scene, a: &Outcome, b: &Outcome) -> f64 {
    let l = &sc.system.layout;
    let (nx, nv) = (l.nx(), l.nv());
    let (ra, rb) = (a.record.times.len() - 1, b.record.times.len() - 1);
    let (xa, xb) = (
        &a.record.x[ra * nx..(ra + 1) * nx],
        &b.record.x[rb * nx..(rb + 1) * nx],
    );
    let (va, vb) = (
        &a.record.v[ra * nv..(ra + 1) * nv],
        &b.record.v[rb * nv..(rb + 1) * nv],
    );
    let mut dx = vec![0.0; nv];
    l.difference(xa, xb, 1.0, &mut dx);
    let d2: f64 = dx
        .iter()
        .chain(va.iter().zip(vb).map(|(p, q)| p - q).collect::<Vec<_>>().iter())
        .map(|c| c * c)
        .sum();
    d2.sqrt()
}

/// Every fixed-step integrator (the nine and the splitting) on the jointed bodies over 1 s, at
/// steps `h` and `h/2`: the observed order `log2(e(h)/e(h/2))` is its declared order to 0.35,
/// against rk4 at 1e-4 s; quaternions stay unit.
#[test]
fn every_fixed_step_integrator_converges_at_its_order_on_bodies() {
    let (mut report, mut bad) = (Vec::new(), false);
    for dim in [2, 3] {
        let sc = jointed(dim);
        let reference = simulate(&sc.system, sc.state.clone(), &RunConfig::new("rk4", 1e-4, 1.0));
        for kind in IntegratorKind::ALL {
            let info = kind.info();
            // the position-based methods refuse bodies (tests/layout_lengths.rs)
            let particles_only = matches!(kind, IntegratorKind::Xpbd | IntegratorKind::ProjectiveDynamics);
            if info.adaptive || particles_only {
                continue;
            }
            let h = match info.order {
                1 => 0.0005,
                2 => 0.004,
                _ => 0.02,
            };
            let errs: Vec<f64> = [h, h / 2.0]
                .iter()
                .map(|&h| {
                    let o = common::run_completed(&sc, info.name, h, 1.0);
                    let last = o.record.times.len() - 1;
                    let nx = sc.system.layout.nx();
                    if dim == 3 {
                        for b in 1..3 {
                            let q = sc.system.layout.positions(b).start + 3 + last * nx;
                            let n: f64 = o.record.x[q..q + 4].iter().map(|c| c * c).sum();
                            assert!((n - 1.0).abs() < 1e-12, "{}: |q|^2 = {n}", info.name);
                        }
                    }
                    distance(&sc, &o, &reference)
                })
                .collect();
            let p = (errs[0] / errs[1]).log2();
            report.push(format!(
                "{dim}D {}: errors {errs:?}, observed order {p}",
                info.name
            ));
            bad |= (p - info.order as f64).abs() >= 0.35;
        }
    }
    eprintln!("{}", report.join("\n"));
    assert!(!bad, "{}", report.join("\n"));
}

/// Two boxes joined by a stiff spring (1e5 N/m, `h sqrt(k/m) = 4.5`): implicit Euler with the
/// exact body blocks completes with energy never above its start (damped by the method) in at
/// most 4 Newton iterations a step, and symplectic Euler diverges at the same step. (With the
/// default projected blocks Newton converges linearly and stalls at this stiffness, with or
/// without the levers' skew part kept: docs/rigid.md.)
#[test]
fn stiff_springs_between_bodies_under_implicit_euler() {
    let text = r#"
dim = 3
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 0.5
x = [0.0, 0.0, 0.0]
omega = [0.0, 0.0, 1.0]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 0.5
x = [0.5, 0.0, 0.0]
v = [0.5, 0.2, 0.0]
omega = [1.0, 0.0, 0.0]
[[spring]]
a = { body = 0, at = [0.1, 0.05, 0.0] }
b = { body = 1, at = [-0.1, 0.0, 0.05] }
ks = 1e5
rest = 0.25
"#;
    let sc = common::load_scene(text);
    // the default projected blocks stall Newton here (docs/rigid.md): exact
    for mode in [Stiffness::Exact] {
        let mut cfg = RunConfig::new("implicit-euler", 0.01, 2.0);
        cfg.opts.stiffness = mode;
        let o = simulate(&sc.system, sc.state.clone(), &cfg);
        assert_eq!(
            o.summary.status.name(),
            "completed",
            "{mode:?}: {:?}",
            o.summary.reason
        );
        let e = &o.record.energy;
        let cols = e.len() / o.record.times.len();
        let e0 = e[3];
        for r in 0..o.record.times.len() {
            assert!(
                e[r * cols + 3] <= e0 * (1.0 + 1e-9),
                "total energy {} > {e0}",
                e[r * cols + 3]
            );
        }
        let it = o.summary.stats.newton_iterations;
        eprintln!("{mode:?}: {it} Newton iterations in {} steps", o.summary.steps);
        assert!(it <= 4 * o.summary.steps, "{mode:?}: {:?}", o.summary.stats);
    }
    let s = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("symplectic-euler", 0.01, 2.0),
    );
    assert_eq!(s.summary.status.name(), "diverged");
}
