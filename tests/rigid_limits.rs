//! Hinge angle limits (issue 13) and joints kept through the contact QP:
//! - the hinged bar (experiments/scenes/hinged-bar.toml, released 0.5 rad from hanging) with
//!   `min = -0.3` (0.2 rad from hanging, on the release side): the angle never passes the limit
//!   by more than 1e-3 rad, reaches it and rests there, and the energy never rises beyond the
//!   integrator's own error on the free bar (restitution 0), under an explicit (rk4), a
//!   symplectic (symplectic-euler, projection) and an implicit (implicit-euler, kkt) integrator;
//! - limits wider than the swing change nothing (the same records to 1e-12);
//! - two boxes on a ball joint dropped on a plane keep the joint to 1e-8 m through the impacts;
//! - bad `min`/`max` name their key.

mod common;

use stiffbench::run::Outcome;
use stiffbench::scene::Scene;

const C_BOUND: f64 = 1e-8;
const INTEGRATORS: [&str; 3] = ["rk4", "symplectic-euler", "implicit-euler"];

fn bar_text(extra: &str) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/hinged-bar.toml"
    ))
    .unwrap();
    format!("{text}\n{extra}")
}

fn bar_scene(extra: &str) -> Scene {
    common::load_scene(&bar_text(extra))
}

fn state_at(o: &Outcome, sc: &Scene, r: usize) -> stiffbench::state::State {
    let (nx, nv) = (sc.system.layout.nx(), sc.system.layout.nv());
    stiffbench::state::State {
        t: o.record.times[r],
        x: o.record.x[r * nx..(r + 1) * nx].to_vec(),
        v: o.record.v[r * nv..(r + 1) * nv].to_vec(),
    }
}

/// The hinge angle of the scene's first limited hinge at each record.
fn angles(o: &Outcome, sc: &Scene) -> Vec<f64> {
    let l = &sc.system.contacts.bodies.hinge_limits[0];
    let mut jac = [0.0; 12];
    (0..o.record.times.len())
        .map(|r| {
            l.hinge
                .angle(&sc.system.layout, &state_at(o, sc, r).x, &mut jac)
                .0
        })
        .collect()
}

fn energies(o: &Outcome, sc: &Scene) -> Vec<f64> {
    (0..o.record.times.len())
        .map(|r| common::total_energy(&sc.system, &state_at(o, sc, r)))
        .collect()
}

fn max_violation(o: &Outcome, sc: &Scene) -> f64 {
    let cs = &sc.system.constraints;
    let mut buf = cs.values();
    (0..o.record.times.len())
        .map(|r| {
            let s = state_at(o, sc, r);
            cs.violation(&s.x, &s.v, &mut buf).0
        })
        .fold(0.0, f64::max)
}

fn max_rate(o: &Outcome, sc: &Scene) -> f64 {
    let cs = &sc.system.constraints;
    let mut buf = cs.values();
    (0..o.record.times.len())
        .map(|r| {
            let s = state_at(o, sc, r);
            cs.violation(&s.x, &s.v, &mut buf).1
        })
        .fold(0.0, f64::max)
}

/// The bar swings towards hanging (its hinge angle falls from 0): `min = -0.3` stops it 0.2 rad
/// from hanging, where gravity keeps it. Over 3 s at 1e-3 s: `theta >= -0.3 - 1e-3` at every
/// record, `theta < -0.299` is reached, the last second rests within 1e-3 rad of the limit with
/// `|omega| < 1e-2`, the energy never exceeds `E(0)` by more than the free bar's own energy error
/// (plus 1e-9 J), and the joint holds as well as on the free bar (10x, plus 1e-9 m).
#[test]
fn a_hinge_limit_stops_the_bar_without_passing_it() {
    let free = bar_scene("");
    let sc = bar_scene("min = -0.3\n");
    assert_eq!(sc.system.contacts.bodies.hinge_limits.len(), 1);
    let mut report = Vec::new();
    for name in INTEGRATORS {
        let (of, o) = (
            common::run_completed(&free, name, 1e-3, 3.0),
            common::run_completed(&sc, name, 1e-3, 3.0),
        );
        let th = angles(&o, &sc);
        let lowest = th.iter().cloned().fold(f64::INFINITY, f64::min);
        let ef = energies(&of, &free);
        let e = energies(&o, &sc);
        let own = ef.iter().map(|x| (x - ef[0]).abs()).fold(0.0, f64::max);
        let rise = e.iter().map(|x| x - e[0]).fold(f64::NEG_INFINITY, f64::max);
        let n = th.len();
        let last = &th[n - n / 3..];
        let rest = last.iter().map(|t| (t + 0.3).abs()).fold(0.0, f64::max);
        let wy = o.record.v[(n - 1) * sc.system.layout.nv() + 4].abs();
        let (cf, c) = (max_violation(&of, &free), max_violation(&o, &sc));
        report.push(format!(
            "{name}: lowest {lowest:.6}, rest {rest:.2e}, |omega| {wy:.2e}, rise {rise:.2e} (own {own:.2e}), |C| {c:.2e} (free {cf:.2e})"
        ));
        let msg = report.join("\n");
        assert!(lowest > -0.3 - 1e-3, "{msg}");
        assert!(lowest < -0.299, "{msg}");
        assert!(rest < 1e-3 && wy < 1e-2, "{msg}");
        assert!(rise <= own + 1e-9, "{msg}");
        assert!(c <= 10.0 * cf + 1e-9, "{msg}");
    }
    eprintln!("{}", report.join("\n"));
}

/// The bar's hinge angle spans [-1.0, 0] in its swing: limits at -1.2 and 0.5 make no row, so
/// every record is the free bar's to 1e-12.
#[test]
fn limits_wider_than_the_swing_change_nothing() {
    let free = bar_scene("");
    let sc = bar_scene("min = -1.2\nmax = 0.5\n");
    for name in INTEGRATORS {
        let (of, o) = (
            common::run_completed(&free, name, 1e-3, 3.0),
            common::run_completed(&sc, name, 1e-3, 3.0),
        );
        let th = angles(&o, &sc);
        let lowest = th.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(lowest < -0.95, "{name}: the bar swings through: {lowest}");
        let d = of
            .record
            .x
            .iter()
            .zip(&o.record.x)
            .chain(of.record.v.iter().zip(&o.record.v))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert_eq!(of.record.x.len(), o.record.x.len());
        assert!(d < 1e-12, "{name}: {d:e}");
    }
}

/// Two 0.2 m cubes of 1 kg side by side, joined by a ball joint at their common edge's midpoint,
/// one 2 cm above the other, dropped at 1 m/s onto the plane z = 0: the corners hit, the contact QP's impulses
/// act with the joint's rows as equality rows (and no position push-out), and `max |C|` stays
/// below 1e-8 m over 1 s (measured 1.0e-9 rk4, 4e-12 symplectic Euler, 7e-15 implicit Euler);
/// the bodies rest on the plane, no corner below -1e-4 m at the end (measured 5e-6 and 1e-5 m:
/// the gap of a resting step, `g h^2`, closed by the next step's velocity).
#[test]
fn a_ball_joint_holds_through_impacts_on_a_plane() {
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 1.0
x = [-0.1, 0.0, 0.3]
v = [0.0, 0.0, -1.0]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 1.0
x = [0.1, 0.0, 0.32]
v = [0.0, 0.0, -1.0]
[[joint]]
kind = "ball"
a = { body = 0, at = [0.1, 0.0, 0.01] }
b = { body = 1, at = [-0.1, 0.0, -0.01] }
[[plane]]
normal = [0.0, 0.0, 1.0]
"#;
    let sc = common::load_scene(text);
    for name in INTEGRATORS {
        let o = common::run_completed(&sc, name, 1e-3, 1.0);
        let c = max_violation(&o, &sc);
        let cd = max_rate(&o, &sc);
        eprintln!("{name}: max |C| {c:e}, max |Cdot| {cd:e}");
        let n = o.record.times.len();
        let zs: Vec<f64> = (0..2)
            .map(|b| o.record.x[(n - 1) * sc.system.layout.nx() + sc.system.layout.positions(b).start + 2])
            .collect();
        assert!(c < C_BOUND, "{name}: max |C| {c:e}");
        assert!(
            zs.iter().all(|&z| z < 0.2 && z > 0.05),
            "{name}: centres at {zs:?}"
        );
        let pen = sc
            .system
            .contacts
            .body_max_penetration(&sc.system.layout, &state_at(&o, &sc, n - 1).x);
        eprintln!("{name}: penetration {pen:e}");
        assert!(pen < 1e-4, "{name}: penetration {pen:e}");
    }
}

/// Bad `min`/`max` name their key.
#[test]
fn bad_hinge_limits_name_their_key() {
    for (extra, key) in [
        ("min = 0.1\n", "joint[0].min"),
        ("max = -0.1\n", "joint[0].max"),
        ("min = -4.0\n", "joint[0].min"),
        ("max = 3.2\n", "joint[0].max"),
        ("max = inf\n", "joint[0].max"),
        ("min = nan\n", "joint[0].min"),
        ("min = 0.0\nmax = 0.0\n", "joint[0].max"),
        ("min = -0.3\n[contact]\nmethod = \"simple\"\n", "joint[0].min"),
    ] {
        let text = bar_text(extra);
        let e = stiffbench::scene::load_str(&text, "t.toml", &[])
            .err()
            .unwrap_or_else(|| panic!("accepted: {extra}"));
        let s = e.to_string();
        assert!(s.contains(key), "{extra}: {s}");
    }
}
