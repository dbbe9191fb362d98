//! The body-aware error norms of experiments (issue 13): `final-pose`, `max-sampled-pose` and
//! `final-rotation` (src/experiment/exec/pose.rs).
//! - the geodesic angle of `q_ref^-1 q` is the angle of a known turn about a known axis, for any
//!   base orientation; `q` and `-q` are 0 apart; 2D angles wrap;
//! - the pose distance of a turned body is `r_g theta` with the box's radius of gyration written
//!   out, and of particles alone the `final-rms` distance;
//! - on the free top (`final-rms` is 0 there: the centre never moves) explicit Euler's pose error
//!   falls at order 1 and rk4's at order 4, and explicit Euler's is far larger;
//! - dropping the gyroscopic term misses the flip: an O(1) pose error with an energy error of 0;
//! - the norms are refused where they cannot apply, naming the file and the key (exit 2).

use std::path::{Path, PathBuf};
use stiffbench::experiment::exec::pose::{
    angle_difference, gyration_radius, pose_sums, rotation_angle, same_pairs,
};
use stiffbench::experiment::{self, ExperimentError, RunOptions};

mod common;

/// `(cos a/2, sin a/2 n)` for a unit axis `n`.
fn turn(a: f64, n: [f64; 3]) -> [f64; 4] {
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    let (s, c) = (0.5 * a).sin_cos();
    [c, s * n[0] / l, s * n[1] / l, s * n[2] / l]
}

/// The Hamilton product `a b` of quaternions `(w, x, y, z)`.
fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// A small deterministic generator in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

#[test]
fn the_angle_of_a_known_turn_is_that_angle_and_q_equals_minus_q() {
    let mut r = Lcg(7);
    for k in 0..200 {
        let axis = [r.next(), r.next(), r.next()];
        let base = turn(3.0 * r.next(), [r.next(), r.next(), r.next() + 0.1]);
        // angles over (0, pi], the end included
        let a = if k == 0 {
            std::f64::consts::PI
        } else {
            std::f64::consts::PI * (0.5 + 0.5 * r.next())
        };
        // the turn in body axes (q = q_ref exp) and in world axes (q = exp q_ref): both are a
        let body = mul(base, turn(a, axis));
        let world = mul(turn(a, axis), base);
        for q in [body, world] {
            let got = rotation_angle(&q, &base);
            assert!((got - a).abs() < 1e-9, "turn {a} about {axis:?}: {got}");
            let neg = [-q[0], -q[1], -q[2], -q[3]];
            assert!((rotation_angle(&neg, &base) - a).abs() < 1e-9);
        }
        // q against -q, and unnormalized copies: the same rotation
        let neg = [-base[0], -base[1], -base[2], -base[3]];
        assert!(
            rotation_angle(&neg, &base) < 1e-7,
            "{}",
            rotation_angle(&neg, &base)
        );
        let scaled = [2.0 * base[0], 2.0 * base[1], 2.0 * base[2], 2.0 * base[3]];
        assert!(rotation_angle(&scaled, &base) < 1e-7);
    }
    // a turn by 2 pi - b is a turn by b the other way
    let q = turn(2.0 * std::f64::consts::PI - 0.3, [0.0, 0.0, 1.0]);
    assert!((rotation_angle(&q, &[1.0, 0.0, 0.0, 0.0]) - 0.3).abs() < 1e-12);
    // small angles keep their precision (atan2, not acos)
    let q = turn(1e-9, [1.0, 2.0, 3.0]);
    assert!((rotation_angle(&q, &[1.0, 0.0, 0.0, 0.0]) - 1e-9).abs() < 1e-20);
    // 2D: wrapped to [0, pi]
    assert!((angle_difference(0.1, 2.0 * std::f64::consts::PI - 0.1) - 0.2).abs() < 1e-12);
    assert!((angle_difference(7.0, 0.5) - (6.5 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
    assert!((angle_difference(-3.0, 3.0) - (2.0 * std::f64::consts::PI - 6.0)).abs() < 1e-12);
}

const BOX_AND_PARTICLE: &str = r#"
dim = 3
[[particle]]
x = [5.0, 0.0, 0.0]
mass = 2.0
[[body]]
shape = "box"
size = [1.0, 2.0, 3.0]
mass = 1.0
x = [0.0, 0.0, 0.0]
q = [0.9, 0.1, 0.3, 0.2]
"#;

#[test]
fn the_pose_distance_of_a_turned_body_is_the_angle_times_the_gyration_radius() {
    let sc = common::load_scene(BOX_AND_PARTICLE);
    let lay = &sc.system.layout;
    let b = 1;
    // box of 1 x 2 x 3 m, 1 kg: J = (13, 10, 5)/12 kg m^2, r_g^2 = tr J / (3 m) = 7/9 m^2
    let rg = gyration_radius(lay, &sc.system.mass, b);
    assert!((rg - (7.0f64 / 9.0).sqrt()).abs() < 1e-12, "{rg}");
    let x0 = sc.state.x.clone();
    let o = lay.x_offset(b);
    let q0 = [x0[o + 3], x0[o + 4], x0[o + 5], x0[o + 6]];
    let pairs = same_pairs(lay);
    for (a, axis) in [
        (0.4, [0.0, 1.0, 0.0]),
        (2.5, [1.0, -1.0, 0.5]),
        (3.1, [0.0, 0.0, 1.0]),
    ] {
        let mut x = x0.clone();
        let q = mul(q0, turn(a, axis));
        x[o + 3..o + 7].copy_from_slice(&q);
        let s = pose_sums(lay, &sc.system.mass, &x, &x0, &pairs);
        // two moving entities (the particle, untouched, and the body)
        assert_eq!((s.n, s.n_bodies), (2, 1));
        assert!((s.rotation().unwrap() - a).abs() < 1e-9);
        assert!((s.pose() - rg * a / 2f64.sqrt()).abs() < 1e-9, "{}", s.pose());
        // moving the centre and the particle too: every term adds in squares
        x[o] += 0.3;
        x[0] -= 0.4;
        let s = pose_sums(lay, &sc.system.mass, &x, &x0, &pairs);
        let want = ((0.09 + rg * rg * a * a + 0.16) / 2.0).sqrt();
        assert!((s.pose() - want).abs() < 1e-9, "{} against {want}", s.pose());
    }
    // the same orientation stored as -q: no error
    let mut x = x0.clone();
    for k in 3..7 {
        x[o + k] = -x0[o + k];
    }
    let s = pose_sums(lay, &sc.system.mass, &x, &x0, &pairs);
    assert!(s.pose() < 1e-7 && s.rotation().unwrap() < 1e-7);
}

const TOP: &str = r#"
dim = 3
[rigid]
gyroscopic = "implicit"
[[body]]
shape = "box"
size = [1.0, 2.0, 3.0]
mass = 1.0
x = [0.0, 0.0, 0.0]
omega = [0.2, 4.0, 0.2]
"#;

/// Writes the top and an experiment into a fresh folder and runs it: results.csv's rows as maps.
fn run_top(experiment: &str) -> Vec<std::collections::HashMap<String, String>> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("scenes")).unwrap();
    std::fs::write(dir.path().join("scenes/top.toml"), TOP).unwrap();
    let file = dir.path().join("exp.toml");
    std::fs::write(&file, experiment).unwrap();
    let out = experiment::run_text(experiment, &file, &quiet(&dir.path().join("out"))).unwrap();
    let mut r = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(|s| s.to_string()).collect();
    r.records()
        .map(|rec| {
            h.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(|s| s.to_string()))
                .collect()
        })
        .collect()
}

fn quiet(out: &Path) -> RunOptions {
    RunOptions {
        out: Some(out.to_path_buf()),
        jobs: None,
        shard: None,
        quiet: true,
    }
}

fn num(row: &std::collections::HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?}", row[key]))
}

fn error_of(rows: &[std::collections::HashMap<String, String>], integrator: &str, dt: f64) -> f64 {
    let r = rows
        .iter()
        .find(|r| r["integrator"] == integrator && (num(r, "dt") - dt).abs() < 1e-12)
        .unwrap();
    assert_eq!(r["status"], "completed");
    num(r, "error")
}

fn top_experiment(norm: &str) -> String {
    format!(
        "scene = \"scenes/top.toml\"\nintegrators = [\"explicit-euler\", \"rk4\"]\ndt = [0.01, 0.005]\nt_end = 1.0\nerror_norm = \"{norm}\"\n[reference]\nintegrator = \"rk45\"\nrtol = 1e-12\n"
    )
}

/// Explicit Euler's pose error on the free top over 1 s falls at order 1 and rk4's at order 4 (at
/// 0.01 and 0.005 s, against rk45 at 1e-12); `final-rms` sees neither (the centre stays at 0).
#[test]
fn the_free_tops_pose_error_falls_at_each_integrators_order() {
    let rows = run_top(&top_experiment("final-pose"));
    let order = |i: &str| (error_of(&rows, i, 0.01) / error_of(&rows, i, 0.005)).log2();
    let (p1, p4) = (order("explicit-euler"), order("rk4"));
    eprintln!(
        "explicit-euler {:e} {:e} order {p1:.3}; rk4 {:e} {:e} order {p4:.3}",
        error_of(&rows, "explicit-euler", 0.01),
        error_of(&rows, "explicit-euler", 0.005),
        error_of(&rows, "rk4", 0.01),
        error_of(&rows, "rk4", 0.005)
    );
    assert!((p1 - 1.0).abs() < 0.15, "explicit Euler's order {p1}");
    assert!((p4 - 4.0).abs() < 0.3, "rk4's order {p4}");
    assert!(error_of(&rows, "explicit-euler", 0.005) > 1e3 * error_of(&rows, "rk4", 0.01));
    assert!(error_of(&rows, "explicit-euler", 0.01) > 1e-3);
    // final-rotation on one body is final-pose / r_g (the centre never moves): the same orders
    let rot = run_top(&top_experiment("final-rotation"));
    let rg = (7.0f64 / 9.0).sqrt();
    for r in &rows {
        let i = &r["integrator"];
        let d = num(r, "dt");
        let e = error_of(&rot, i, d);
        assert!(
            (e * rg - num(r, "error")).abs() <= 1e-9 * num(r, "error").max(1e-12),
            "{i} {d}: {e}"
        );
    }
    // the largest over the records is at least the end's, and for rk4 of its size
    let max = run_top(&top_experiment("max-sampled-pose"));
    for r in &rows {
        let (i, d) = (&r["integrator"], num(r, "dt"));
        let m = error_of(&max, i, d);
        assert!(
            m >= num(r, "error") * (1.0 - 1e-9),
            "{i} {d}: {m} < {}",
            num(r, "error")
        );
        assert!(
            m < 3.0 * num(r, "error") + 1e-9 || i == "explicit-euler",
            "{i} {d}: {m}"
        );
    }
    // the contract's norm reads positions: the top spins in place
    let rms = run_top(&top_experiment("final-rms"));
    for r in &rms {
        assert!(num(r, "error") < 1e-12, "{r:?}");
    }
}

/// Without the gyroscopic term the top keeps its energy exactly and misses its flip: at half a
/// flip period its pose error against the true dynamics is O(1) while its energy error is 0; with
/// the term kept it is small.
#[test]
fn dropping_the_gyroscopic_term_is_an_order_one_pose_error_at_zero_energy_error() {
    let exp = |norm: &str| {
        format!(
            "scene = \"scenes/top.toml\"\nintegrators = [\"rk4\"]\ndt = [0.01]\nt_end = 4.7\nerror_norm = \"{norm}\"\n[sweep]\n\"rigid.gyroscopic\" = [\"implicit\", \"off\"]\n[reference]\nscene = \"scenes/top.toml\"\nset = {{ \"rigid.gyroscopic\" = \"implicit\" }}\nintegrator = \"rk45\"\nrtol = 1e-12\n"
        )
    };
    let pose = run_top(&exp("final-pose"));
    let energy = run_top(&exp("energy"));
    let get = |rows: &[std::collections::HashMap<String, String>], g: &str| {
        num(rows.iter().find(|r| r["rigid.gyroscopic"] == g).unwrap(), "error")
    };
    eprintln!(
        "pose: implicit {:e}, off {:e}; energy: implicit {:e}, off {:e}",
        get(&pose, "implicit"),
        get(&pose, "off"),
        get(&energy, "implicit"),
        get(&energy, "off")
    );
    assert!(get(&pose, "off") > 1.0, "{}", get(&pose, "off"));
    assert!(get(&pose, "implicit") < 1e-5, "{}", get(&pose, "implicit"));
    assert!(get(&energy, "off") < 1e-10, "{}", get(&energy, "off"));
}

fn input_error(dir: &Path, exp: &str, want: &[&str]) {
    let file = dir.join("exp.toml");
    std::fs::write(&file, exp).unwrap();
    let out = dir.join("out");
    let e = experiment::run_text(exp, &file, &quiet(&out)).unwrap_err();
    let msg = match &e {
        ExperimentError::Input(m) => m.clone(),
        other => panic!("expected bad input, got {other:?}"),
    };
    assert!(msg.contains("exp.toml"), "message does not name the file: {msg}");
    for w in want {
        assert!(msg.contains(w), "message does not name {w}: {msg}");
    }
    assert!(!out.exists(), "bad input wrote {}", out.display());
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn the_pose_norms_are_refused_where_they_cannot_apply() {
    let dir = tempfile::tempdir().unwrap();
    let d: PathBuf = dir.path().to_path_buf();
    std::fs::create_dir_all(d.join("scenes")).unwrap();
    std::fs::write(d.join("scenes/top.toml"), TOP).unwrap();
    std::fs::write(
        d.join("scenes/osc.toml"),
        "dim = 2\n[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n[[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 1.0\nrest = 0.0\n",
    )
    .unwrap();
    std::fs::write(d.join("state.txt"), "1.0\n0.0\n").unwrap();
    std::fs::write(
        d.join("scenes/p3.toml"),
        "dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n",
    )
    .unwrap();
    let base = "integrators = [\"rk4\"]\ndt = [0.01]\nt_end = 0.1\n";
    // no rigid body for the rotation norm
    input_error(
        &d,
        &format!("scene = \"scenes/osc.toml\"\n{base}error_norm = \"final-rotation\"\n[reference]\nintegrator = \"rk45\"\n"),
        &["error_norm", "final-rotation", "rigid body"],
    );
    // a stored state holds no orientations
    for norm in ["final-pose", "final-rotation", "max-sampled-pose"] {
        input_error(
            &d,
            &format!("scene = \"scenes/osc.toml\"\n{base}error_norm = \"{norm}\"\n[reference]\nfile = \"state.txt\"\n"),
            &["error_norm", norm, "orientations"],
        );
    }
    // a reference scene whose moving bodies are not of the same kinds
    input_error(
        &d,
        &format!("scene = \"scenes/top.toml\"\n{base}error_norm = \"final-pose\"\n[reference]\nscene = \"scenes/p3.toml\"\nintegrator = \"rk45\"\n"),
        &["reference.scene", "same kinds"],
    );
    // the pose norm on particles alone runs, and equals final-rms there
    let exp = |norm: &str| {
        format!("scene = \"scenes/osc.toml\"\nintegrators = [\"explicit-euler\"]\ndt = [0.01]\nt_end = 1.0\nerror_norm = \"{norm}\"\n[reference]\nclosed_form = \"harmonic-oscillator\"\n")
    };
    let run = |norm: &str| {
        let file = d.join("exp.toml");
        let text = exp(norm);
        std::fs::write(&file, &text).unwrap();
        let out = experiment::run_text(&text, &file, &quiet(&d.join(format!("out-{norm}")))).unwrap();
        let mut r = csv::Reader::from_path(out.join("results.csv")).unwrap();
        let h = r.headers().unwrap().clone();
        let col = h.iter().position(|c| c == "error").unwrap();
        let rec = r.records().next().unwrap().unwrap();
        rec[col].parse::<f64>().unwrap()
    };
    let (a, b) = (run("final-pose"), run("final-rms"));
    assert!(a > 1e-3 && a == b, "{a} {b}");
}

/// A 2D body: the angle difference wraps, and the pose distance is `sqrt(J/m) theta` with the
/// course's rectangle moment `J = 1/3 m (l^2 + w^2)` (half-lengths l, w).
#[test]
fn a_planar_body_turned_past_a_full_turn_has_the_wrapped_pose_error() {
    let sc = common::load_scene(
        "dim = 2\n[[body]]\nshape = \"rectangle\"\nsize = [0.4, 0.2]\nmass = 2.0\nx = [1.0, 0.5]\n",
    );
    let lay = &sc.system.layout;
    let rg = gyration_radius(lay, &sc.system.mass, 0);
    let want = ((0.2f64 * 0.2 + 0.1 * 0.1) / 3.0).sqrt();
    assert!((rg - want).abs() < 1e-12, "{rg} against {want}");
    let x0 = sc.state.x.clone();
    let o = lay.x_offset(0);
    for (turn, theta) in [
        (0.3, 0.3),
        (2.0 * std::f64::consts::PI + 0.3, 0.3),
        (-4.0, 2.0 * std::f64::consts::PI - 4.0),
    ] {
        let mut x = x0.clone();
        x[o + 2] += turn;
        x[o + 1] += 0.05;
        let s = pose_sums(lay, &sc.system.mass, &x, &x0, &same_pairs(lay));
        assert_eq!((s.n, s.n_bodies), (1, 1));
        assert!(
            (s.rotation().unwrap() - theta).abs() < 1e-12,
            "{turn}: {:?}",
            s.rotation()
        );
        let pose = (0.05f64 * 0.05 + (rg * theta).powi(2)).sqrt();
        assert!(
            (s.pose() - pose).abs() < 1e-12,
            "{turn}: {} against {pose}",
            s.pose()
        );
    }
}
