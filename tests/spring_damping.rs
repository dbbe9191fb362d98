//! The damping of a spring: along the spring (Witkin 2001, the default, for every rest length) or
//! isotropic (the whole relative velocity, `[[spring]] damping = "isotropic"`), checked on a
//! particle in circular orbit around an anchor on a zero-length spring, where the two differ most.
//!
//! On a circular orbit of radius `R` (`|v| = R sqrt(ks/m)`) the relative velocity is perpendicular
//! to `u`: damping along the spring does nothing and the orbit keeps its energy; isotropic damping
//! makes each coordinate a damped oscillator, and `E(T) / E(0)` is about `e^(-kd T / m)` after one
//! turn.

mod common;

use common::{make, oscillator_exact, run, total_energy};
use std::process::Command;
use stiffbench::integrate::Options;
use stiffbench::scene::{self, Scene};

const FILE: &str = "orbit.toml";

/// A particle of 1 kg at `(1, 0)` moving at `(0, 1)` on a zero-length spring of 1 N/m to the
/// origin, damped with kd = 0.2, and `extra` lines in the spring table.
fn orbit(extra: &str) -> String {
    format!(
        "dim = 2\n\n[[particle]]\nx = [1.0, 0.0]\nv = [0.0, 1.0]\nmass = 1.0\n\n\
         [[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 1.0\nkd = 0.2\nrest = 0.0\n{extra}\n"
    )
}

fn load(text: &str, sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    scene::load_str(text, FILE, &sets).unwrap_or_else(|e| panic!("rejected: {e}\n{text}"))
}

/// One turn (T = 2 pi) of rk4 with 1000 steps; returns E(T) / E(0) and the final state.
fn one_turn_rk4(sc: &mut Scene) -> f64 {
    let e0 = total_energy(&sc.system, &sc.state);
    let n = 1000;
    let h = 2.0 * std::f64::consts::PI / n as f64;
    let mut integ = make("rk4", &sc.system, &Options::default());
    run(integ.as_mut(), &sc.system, &mut sc.state, h, n).unwrap();
    total_energy(&sc.system, &sc.state) / e0
}

/// The regression of issue 10: with `rest = 0` the damping acted on the whole relative velocity,
/// and the orbit kept 28 % of its energy after one turn.
#[test]
fn zero_rest_orbit_keeps_its_energy_under_rk4() {
    for extra in ["", "damping = \"along\""] {
        let mut sc = load(&orbit(extra), &[]);
        let ratio = one_turn_rk4(&mut sc);
        eprintln!("along ({extra:?}): E(T)/E(0) = {ratio:.15}");
        assert!(
            (ratio - 1.0).abs() < 1e-6,
            "the circular orbit lost energy to damping along the spring: E(T)/E(0) = {ratio}"
        );
        // and it is still the circle of radius 1
        let r = (sc.state.x[0].powi(2) + sc.state.x[1].powi(2)).sqrt();
        assert!((r - 1.0).abs() < 1e-6, "radius {r}");
    }
}

/// Isotropic damping is the old zero-length spring: `f = -ks x - kd v` componentwise, whose
/// closed form gives the decay (e^(-0.2 * 2 pi) = 0.285 of the energy after one turn).
#[test]
fn isotropic_damping_reproduces_the_old_decay() {
    let (m, ks, kd) = (1.0, 1.0, 0.2);
    let t = 2.0 * std::f64::consts::PI;
    let (x0, v0) = ([1.0, 0.0], [0.0, 1.0]);
    let mut e_exact = 0.0;
    for k in 0..2 {
        let (x, v) = oscillator_exact(m, ks, kd, x0[k], v0[k], t);
        e_exact += 0.5 * m * v * v + 0.5 * ks * x * x;
    }
    let ratio_exact = e_exact; // E(0) = 1
                               // about e^(-kd t / m) = 0.2846 (the orbit is not quite a circle: w = sqrt(ks/m - sigma^2))
    assert!(
        (ratio_exact / (-kd * t / m).exp() - 1.0).abs() < 1e-3,
        "{ratio_exact}"
    );
    for (extra, sets) in [
        ("damping = \"isotropic\"", &[][..]),
        ("", &["spring.0.damping=isotropic"][..]),
        ("damping = \"along\"", &["spring.*.damping=\"isotropic\""][..]),
    ] {
        let mut sc = load(&orbit(extra), sets);
        let ratio = one_turn_rk4(&mut sc);
        eprintln!("isotropic ({extra:?} {sets:?}): E(T)/E(0) = {ratio:.12}, closed form {ratio_exact:.12}");
        assert!(
            (ratio - ratio_exact).abs() < 1e-9 * ratio_exact,
            "isotropic decay {ratio} vs closed form {ratio_exact}"
        );
        assert!((ratio - 0.2846).abs() < 1e-4);
    }
}

/// Along the spring, a zero-length spring damps the radial motion exactly as before: on a line
/// through the anchor the two modes agree (here a damped oscillator on the x axis, against its
/// closed form).
#[test]
fn zero_rest_along_damps_radial_motion_like_a_damped_oscillator() {
    let text = "dim = 2\n\n[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n\n\
                [[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 4.0\nkd = 0.4\nrest = 0.0\n";
    let mut sc = load(text, &[]);
    let (n, h) = (2000, 1e-3);
    let mut integ = make("rk4", &sc.system, &Options::default());
    run(integ.as_mut(), &sc.system, &mut sc.state, h, n).unwrap();
    let (xe, ve) = oscillator_exact(1.0, 4.0, 0.4, 1.0, 0.0, sc.state.t);
    assert!((sc.state.x[0] - xe).abs() < 1e-10, "{} vs {xe}", sc.state.x[0]);
    assert!((sc.state.v[0] - ve).abs() < 1e-10, "{} vs {ve}", sc.state.v[0]);
    assert_eq!(sc.state.x[1], 0.0);
}

/// `damping` takes "along" or "isotropic"; anything else is refused naming the key.
#[test]
fn spring_damping_key_is_checked() {
    for (extra, sets, message) in [
        ("damping = \"radial\"", &[][..], "unknown damping"),
        ("damping = 3", &[][..], "expected a string"),
        ("", &["spring.0.damping=radial"][..], "unknown damping"),
    ] {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let e = scene::load_str(&orbit(extra), FILE, &sets).expect_err("accepted a bad damping");
        assert_eq!(e.file, FILE, "{e}");
        assert_eq!(e.key, "spring[0].damping", "{e}");
        assert!(e.message.contains(message), "{e}");
    }
}

/// The command line: a bad `--set spring.0.damping` exits 2 naming the key; a good one runs.
#[test]
fn spring_damping_on_the_command_line() {
    let dir = std::env::temp_dir().join(format!("stiffbench-spring-damping-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("orbit.toml");
    std::fs::write(&path, orbit("")).unwrap();
    let bin = || Command::new(env!("CARGO_BIN_EXE_stiffbench"));
    let out = bin()
        .arg("check")
        .arg(&path)
        .args(["--set", "spring.0.damping=sideways"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("orbit.toml") && err.contains("damping"), "{err}");
    let out = bin()
        .arg("check")
        .arg(&path)
        .args(["--set", "spring.0.damping=isotropic"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}
