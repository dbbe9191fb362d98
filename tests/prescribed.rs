//! Prescribed particles (`prescribed_velocity`): they move at their constant velocity under every
//! integrator whatever the forces, stay out of the linear systems, and drag what is attached to
//! them as the closed form says (a particle on a spring to a moving handle).

mod common;

use stiffbench::integrate::{Options, INTEGRATORS};
use stiffbench::scene::{load_str, Scene};

fn scene(text: &str) -> Scene {
    load_str(text, "prescribed.toml", &[]).unwrap()
}

#[test]
fn a_prescribed_particle_moves_at_its_velocity_under_every_integrator() {
    // a handle moving at u, a particle hanging from it by a stiff damped spring, gravity
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[particle]]
x = [0.0, 0.0, 0.0]
mass = 0.1
prescribed_velocity = [0.3, -0.2, 0.1]
[[particle]]
x = [0.0, 0.0, -0.5]
mass = 0.1
[[spring]]
a = 0
b = 1
ks = 200.0
kd = 0.5
"#;
    let sc = scene(text);
    let u = [0.3, -0.2, 0.1];
    for info in INTEGRATORS {
        let mut it = common::make(info.name, &sc.system, &Options::default());
        let mut s = sc.state.clone();
        common::run(it.as_mut(), &sc.system, &mut s, 1e-3, 500).unwrap();
        for (k, &uk) in u.iter().enumerate() {
            let want = uk * s.t;
            assert!(
                (s.x[k] - want).abs() < 1e-12,
                "{}: handle at {} instead of {want}",
                info.name,
                s.x[k]
            );
            assert_eq!(s.v[k], uk, "{}: the handle's velocity changed", info.name);
        }
        // and the hanging particle followed it (it moved along x)
        assert!(
            s.x[3] > 0.05,
            "{}: the particle did not follow ({})",
            info.name,
            s.x[3]
        );
    }
}

/// `x(t)` of a particle of mass `m` on a zero-rest-length spring `ks` to a handle moving at `u`
/// from the origin, starting at rest at `a` from it: `y = x - u t` obeys `m y'' = -ks y`, so
/// `y = a cos(w t) - (u / w) sin(w t)`.
fn dragged(a: f64, u: f64, w: f64, t: f64) -> f64 {
    u * t + a * (w * t).cos() - u / w * (w * t).sin()
}

#[test]
fn a_particle_dragged_by_a_moving_handle_converges_to_the_closed_form_at_each_order() {
    let (m, ks, a, u): (f64, f64, f64, f64) = (0.5, 8.0, 0.2, 1.5);
    let w = (ks / m).sqrt();
    let text = format!(
        r#"
dim = 2
[[particle]]
x = [0.0, 0.0]
mass = 1.0
prescribed_velocity = [{u}, 0.0]
[[particle]]
x = [{a}, 0.0]
mass = {m}
[[spring]]
a = 1
b = 0
ks = {ks}
rest = 0.0
"#
    );
    let sc = scene(&text);
    let t_end = 2.0;
    let error = |name: &str, h: f64| -> f64 {
        let mut it = common::make(name, &sc.system, &Options::default());
        let mut s = sc.state.clone();
        let n = (t_end / h).round() as usize;
        common::run(it.as_mut(), &sc.system, &mut s, h, n).unwrap();
        (s.x[2] - dragged(a, u, w, s.t)).abs() + s.x[3].abs()
    };
    for (name, order) in [
        ("explicit-euler", 1.0),
        ("symplectic-euler", 1.0),
        ("velocity-verlet", 2.0),
        ("rk4", 4.0),
        ("implicit-euler", 1.0),
        ("implicit-euler-linearized", 1.0),
        ("implicit-midpoint", 2.0),
        ("bdf2", 2.0),
    ] {
        let h = if order >= 4.0 { 0.02 } else { 0.002 };
        let (e1, e2) = (error(name, h), error(name, h / 2.0));
        let measured = (e1 / e2).log2();
        println!("{name}: error {e1:.3e} at h = {h}, {e2:.3e} at h/2: order {measured:.2}");
        assert!(
            (measured - order).abs() < 0.2,
            "{name}: measured order {measured:.2}, nominal {order}"
        );
        assert!(e2 < 0.05 * a, "{name}: error {e2:e}");
    }
}

#[test]
fn prescribed_velocity_input_errors_name_the_key() {
    let base = |extra: &str| {
        format!(
            "dim = 2\n[[particle]]\nx = [0.0, 0.0]\nmass = 1.0\n{extra}\n[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n"
        )
    };
    for (extra, key, says) in [
        (
            "fixed = true\nprescribed_velocity = [1.0, 0.0]",
            "particle[0].prescribed_velocity",
            "not both",
        ),
        (
            "v = [1.0, 0.0]\nprescribed_velocity = [1.0, 0.0]",
            "particle[0].prescribed_velocity",
            "once",
        ),
        (
            "prescribed_velocity = [1.0, 0.0, 0.0]",
            "particle[0].prescribed_velocity",
            "",
        ),
    ] {
        let err = load_str(&base(extra), "bad.toml", &[])
            .err()
            .unwrap_or_else(|| panic!("accepted: {extra}"))
            .to_string();
        assert!(err.contains("bad.toml"), "{err}");
        assert!(err.contains(key), "{err}");
        assert!(err.contains(says), "{err}");
    }
}

#[test]
fn a_cloth_pulled_by_its_moving_pins_follows_them() {
    // a 12 x 12 cloth hanging from its two top corners, which move sideways at 0.5 m/s
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[cloth]]
width = 1.0
height = 1.0
nx = 12
ny = 12
mass = 0.2
plane = "xz"
pin = ["top-left", "top-right"]
pin_velocity = [0.5, 0.0, 0.0]
structural = { ks = 500.0, kd = 0.5 }
shear = { ks = 100.0, kd = 0.1 }
bend = { ks = 5.0, kd = 0.01 }
"#;
    let sc = scene(text);
    assert_eq!(sc.counts.fixed, 2);
    let pins: Vec<usize> = (0..144).filter(|&p| sc.system.layout.is_fixed(p)).collect();
    assert_eq!(pins.len(), 2);
    let com = |x: &[f64]| (0..144).map(|p| x[3 * p]).sum::<f64>() / 144.0;
    let com0 = com(&sc.state.x);
    let h = 1.0 / 60.0;
    for name in ["implicit-euler", "implicit-euler-linearized", "bdf2"] {
        let mut it = common::make(name, &sc.system, &Options::default());
        let mut s = sc.state.clone();
        common::run(it.as_mut(), &sc.system, &mut s, h, 120).unwrap();
        for &p in &pins {
            let want = sc.state.x[3 * p] + 0.5 * s.t;
            assert!(
                (s.x[3 * p] - want).abs() < 1e-12,
                "{name}: pin {p} at {}",
                s.x[3 * p]
            );
        }
        // after 2 s the cloth has been carried about 1 m along x (its centre within 15 %)
        let moved = com(&s.x) - com0;
        println!("{name}: centre of mass moved {moved:.3} m in {:.1} s", s.t);
        assert!(
            (moved - 0.5 * s.t).abs() < 0.15 * 0.5 * s.t,
            "{name}: moved {moved}"
        );
    }
    // the generator's key is named when the vector is wrong
    let bad = text.replace("pin_velocity = [0.5, 0.0, 0.0]", "pin_velocity = [0.5, 0.0]");
    let err = load_str(&bad, "bad.toml", &[]).err().unwrap().to_string();
    assert!(err.contains("cloth[0].pin_velocity"), "{err}");
}

#[test]
fn a_rod_hanging_from_a_moving_handle_keeps_its_length() {
    // the particle starts with the handle's velocity (consistent: Cdot(0) = 0); the
    // acceleration-level multipliers keep Cdot, they do not correct an inconsistent start
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[particle]]
x = [0.0, 0.0, 0.0]
mass = 0.1
prescribed_velocity = [0.5, 0.0, 0.2]
[[particle]]
x = [0.3, 0.0, -0.4]
v = [0.5, 0.0, 0.2]
mass = 0.1
[[constraint]]
kind = "distance"
a = 0
b = 1
"#;
    for (method, integrator) in [
        ("multipliers", "rk4"),
        ("projection", "velocity-verlet"),
        ("projection", "symplectic-euler"),
        ("kkt", "implicit-euler"),
        ("kkt", "bdf2"),
    ] {
        let sc = scene(text);
        let mut sys = sc.system;
        sys.constraints.settings.method = stiffbench::constraint::Method::from_name(method).unwrap();
        let mut it = common::make(integrator, &sys, &Options::default());
        let mut s = sc.state.clone();
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            it.step(&sys, &mut s, 1e-3).unwrap();
            let l: f64 = (0..3).map(|k| (s.x[3 + k] - s.x[k]).powi(2)).sum::<f64>().sqrt();
            worst = worst.max((l - 0.5).abs());
        }
        println!("{method} in {integrator}: max |C| = {worst:.2e}");
        assert!(worst < 1e-8, "{method} in {integrator}: |C| reached {worst:e}");
        assert!((s.x[0] - 1.0).abs() < 1e-12, "the handle moved to {}", s.x[0]);
    }
}

#[test]
fn every_shipped_scene_loads_and_the_cloth_pull_has_two_moving_pins() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/scenes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            stiffbench::scene::load(&p, &[]).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 11, "{n} scenes");
    let sc = stiffbench::scene::load(&dir.join("cloth-pull.toml"), &[]).unwrap();
    let moving_pins: Vec<usize> = (0..sc.system.layout.n_bodies())
        .filter(|&b| sc.system.layout.is_fixed(b) && sc.state.v[3 * b + 1] == 1.0)
        .collect();
    assert_eq!(
        moving_pins,
        vec![380, 399],
        "the two top corners of the 20 x 20 grid"
    );
}
