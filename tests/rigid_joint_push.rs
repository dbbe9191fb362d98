//! The body push-out with joints held (src/contact/body_joint_push.rs): jointed bodies resting on
//! a plane neither sink nor open their joints, under projection, multipliers and KKT.

mod common;

use stiffbench::integrate::{IntegratorKind, Options};
use stiffbench::scene::Scene;
use stiffbench::step::Stepper;

/// Two 0.2 m boxes side by side on `z = 0`, on a ball joint at the middle of their shared face
/// (`dz` lifts the second box's joint point: a hinge-like pair resting on 8 corners).
fn boxes_on_a_joint(extra: &str) -> Scene {
    common::load_scene(&format!(
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 1.0
x = [-0.1, 0.0, 0.1]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 2.0
x = [0.1, 0.0, 0.1]
[[joint]]
kind = "ball"
a = {{ body = 0, at = [0.1, 0.0, 0.0] }}
b = {{ body = 1, at = [-0.1, 0.0, 0.0] }}
[[plane]]
normal = [0.0, 0.0, 1.0]
restitution = 0.3
{extra}
"#
    ))
}

/// Steps `sc` for `t_end` at `h` under `name`; returns (the deepest penetration after any step
/// past the first `settle` steps, the largest |C|, the largest centre displacement).
fn run(sc: &Scene, name: &str, h: f64, t_end: f64, settle: usize) -> (f64, f64, f64) {
    let kind = IntegratorKind::from_name(name).unwrap();
    let mut st =
        Stepper::new(kind, &sc.system, &Options::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut s = sc.state.clone();
    let mut buf = sc.system.constraints.values();
    let (mut pen, mut c, mut moved) = (0.0f64, 0.0f64, 0.0f64);
    let layout = &sc.system.layout;
    for i in 0..(t_end / h).round() as usize {
        st.step(&sc.system, &mut s, h)
            .unwrap_or_else(|e| panic!("{name} step {i}: {e}"));
        if i >= settle {
            pen = pen.max(sc.system.contacts.body_max_penetration(layout, &s.x));
        }
        c = c.max(sc.system.constraints.violation(&s.x, &s.v, &mut buf).0);
        for b in 0..layout.n_bodies() {
            let o = layout.positions(b).start;
            for k in 0..3 {
                moved = moved.max((s.x[o + k] - sc.state.x[o + k]).abs());
            }
        }
    }
    (pen, c, moved)
}

#[test]
fn jointed_boxes_resting_on_a_plane_neither_sink_nor_open_the_joint() {
    for (extra, names) in [
        ("", &["symplectic-euler", "rk4", "implicit-euler"][..]),
        ("friction = 0.5", &["symplectic-euler"][..]),
    ] {
        let sc = boxes_on_a_joint(extra);
        for &name in names {
            let (pen, c, moved) = run(&sc, name, 2e-3, 5.0, 0);
            println!("{name} {extra}: sink {pen:.2e} m, |C| {c:.2e} m, moved {moved:.2e} m");
            assert!(pen < 1e-6, "{name} {extra}: sank {pen:e} m");
            assert!(c < 1e-8, "{name} {extra}: |C| {c:e}");
            assert!(moved < 1e-9, "{name} {extra}: moved {moved:e} m");
        }
    }
}

/// The same pair dropped from 0.1 m, tilted by the joint's offset: after it settles, the
/// deepest penetration of a step stays below 1e-6 m and the joint holds.
#[test]
fn a_dropped_jointed_pair_settles_without_sinking() {
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 1.0
x = [-0.1, 0.0, 0.2]
[[body]]
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 1.0
x = [0.1, 0.0, 0.22]
[[joint]]
kind = "ball"
a = { body = 0, at = [0.1, 0.0, 0.01] }
b = { body = 1, at = [-0.1, 0.0, -0.01] }
[[plane]]
normal = [0.0, 0.0, 1.0]
friction = 0.5
"#;
    let sc = common::load_scene(text);
    let name = "symplectic-euler";
    // the last second of 3 s at 1e-3 s: steps 2000..3000
    let (pen, c, _) = run(&sc, name, 1e-3, 3.0, 2000);
    println!("{name}: last second's deepest penetration {pen:.2e} m, max |C| {c:.2e}");
    assert!(pen < 1e-6, "{name}: penetration {pen:e}");
    assert!(c < 1e-8, "{name}: |C| {c:e}");
}
