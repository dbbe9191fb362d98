//! Joints on rigid bodies in motion (issue 13), against closed forms:
//! - the compound pendulum (a hinged bar): its period at 0.5 rad is the small-amplitude
//!   `2 pi sqrt(I_pivot / (m g d))` times the amplitude factor `2 K(sin(theta0/2)) / pi`, under
//!   integrators that keep the hinge by multipliers (rk4), projection (velocity-verlet,
//!   symplectic-euler) and kkt (implicit-midpoint, bdf2);
//! - the heavy symmetric top on a ball joint at its tip, started in steady precession: it
//!   precesses at the exact rate of `m g d = Omega (I3 w3 - I1' Omega cos theta)` (not at the
//!   gyroscopic limit `m g d / (I3 w3)`, 7 % off here), its tilt constant;
//! - joint drift: multipliers drift (explicit Euler most), projection and kkt hold `C` to
//!   round-off;
//! - a fixed joint keeps two bodies' relative pose;
//! - the capsule's inertia against its closed form and a numerical volume integral;
//! - the scene keys of joints and their errors.

mod common;

use stiffbench::run::Outcome;
use stiffbench::scene::Scene;
use stiffbench::state::quaternion;

const G: f64 = 9.81;

fn bar_scene(extra: &str) -> Scene {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/hinged-bar.toml"
    ))
    .unwrap();
    common::load_scene(&format!("{text}\n{extra}"))
}

/// The records' `(x, v)` at record `r`.
fn at<'a>(o: &'a Outcome, sc: &Scene, r: usize) -> (&'a [f64], &'a [f64]) {
    let (nx, nv) = (sc.system.layout.nx(), sc.system.layout.nv());
    (
        &o.record.x[r * nx..(r + 1) * nx],
        &o.record.v[r * nv..(r + 1) * nv],
    )
}

/// The bar's swing angle `atan2(x, -z)` of its centre at each record.
fn swing(o: &Outcome, sc: &Scene) -> Vec<f64> {
    let xo = sc.system.layout.positions(0).start;
    (0..o.record.times.len())
        .map(|r| {
            let (x, _) = at(o, sc, r);
            x[xo].atan2(-x[xo + 2])
        })
        .collect()
}

/// The mean period from the upward zero crossings of `a(t)` (linear interpolation).
fn period(t: &[f64], a: &[f64]) -> f64 {
    let mut cross = Vec::new();
    for r in 1..t.len() {
        if a[r - 1] < 0.0 && a[r] >= 0.0 {
            cross.push(t[r - 1] + (t[r] - t[r - 1]) * a[r - 1] / (a[r - 1] - a[r]));
        }
    }
    assert!(cross.len() >= 3, "too few crossings: {cross:?}");
    (cross[cross.len() - 1] - cross[0]) / (cross.len() - 1) as f64
}

/// `max |C|` over the records.
fn max_violation(o: &Outcome, sc: &Scene) -> f64 {
    let cs = &sc.system.constraints;
    let mut buf = cs.values();
    (0..o.record.times.len())
        .map(|r| {
            let (x, v) = at(o, sc, r);
            cs.violation(x, v, &mut buf).0
        })
        .fold(0.0, f64::max)
}

/// The hinged bar's period at 0.5 rad, 1e-3 s steps over 10 s (6 swings), is the closed form
/// `T0 2 K(sin 0.25) / pi` (1.663995 s; `T0` = 1.638028 s) within 1e-5 relative under every way
/// of keeping the hinge (measured: 2e-9 rk4, about 1e-6 for the second-order methods); the
/// small-amplitude `T0` alone would be 1.6 % off.
#[test]
fn the_hinged_bar_swings_at_the_compound_pendulum_period() {
    let i_pivot = (1.0 + 0.02f64 * 0.02) / 12.0 + 0.25;
    let t0 = 2.0 * std::f64::consts::PI * (i_pivot / (G * 0.5)).sqrt();
    let t = t0 * 2.0 * common::elliptic_k(0.25f64.sin()) / std::f64::consts::PI;
    assert!(
        (t - t0) / t > 0.015,
        "the amplitude correction matters at this tolerance"
    );
    let sc = bar_scene("");
    let mut report = Vec::new();
    for name in [
        "rk4",
        "velocity-verlet",
        "symplectic-euler",
        "implicit-midpoint",
        "bdf2",
    ] {
        let o = common::run_completed(&sc, name, 1e-3, 10.0);
        let p = period(&o.record.times, &swing(&o, &sc));
        let e = (p - t).abs() / t;
        report.push(format!(
            "{name}: period {p:.6} against {t:.6} (rel {e:.2e}), max |C| {:.2e}",
            max_violation(&o, &sc)
        ));
        assert!(e < 1e-5, "{}", report.join("\n"));
    }
    eprintln!("{}", report.join("\n"));
}

/// Joint drift on the hinged bar over 10 s at 1e-3 s: multipliers alone (no Baumgarte feedback)
/// let `C` drift (explicit Euler above 1e-3 m, rk4 above 1e-8 m but below 1e-4 m); SHAKE/RATTLE
/// (symplectic Euler, velocity Verlet) hold it within 1e-9 m; the KKT rows of implicit Euler and
/// bdf2 within 1e-10 m.
#[test]
fn multipliers_drift_and_projection_and_kkt_do_not() {
    let sc = bar_scene("");
    let drift = |name: &str| max_violation(&common::run_completed(&sc, name, 1e-3, 10.0), &sc);
    let (ee, rk) = (drift("explicit-euler"), drift("rk4"));
    assert!(ee > 1e-3, "explicit Euler drifts: {ee:e}");
    assert!(rk > 1e-8 && rk < 1e-4, "rk4 drifts slowly: {rk:e}");
    for name in ["symplectic-euler", "velocity-verlet"] {
        let d = drift(name);
        assert!(d < 1e-9, "{name}: {d:e}");
    }
    for name in ["implicit-euler", "bdf2"] {
        let d = drift(name);
        assert!(d < 1e-10, "{name}: {d:e}");
    }
    // Baumgarte feedback pulls the multipliers' drift back
    let fb = bar_scene("[constraints]\nks = 400.0\nkd = 40.0\n");
    let d = max_violation(&common::run_completed(&fb, "explicit-euler", 1e-3, 10.0), &fb);
    assert!(d < 0.1 * ee, "with feedback {d:e}, without {ee:e}");
}

/// A symmetric top (a cylinder of radius 0.2 m, length 0.1 m, 1 kg) on a ball joint at the body
/// point 0.3 m below its centre along its axis, tilted 0.5 rad, spinning at 100 rad/s and started
/// in steady precession: its centre's azimuth turns at the exact rate `Omega` (1.5823 rad/s) within
/// 1e-3 relative over 2 s at 2.5e-4 s steps (rk4, velocity Verlet, implicit midpoint), and its
/// tilt stays within 1e-5 rad under rk4 (within 2e-2 under the second-order methods, whose phase
/// error at 100 rad/s starts a small nutation); the gyroscopic limit `m g d / (I3 w3)`
/// (1.4715 rad/s) is 7 % off.
#[test]
fn the_heavy_symmetric_top_precesses_at_its_closed_form_rate() {
    let (m, r, l, d, theta, w3) = (1.0, 0.2, 0.1, 0.3, 0.5f64, 100.0);
    let i1 = m * (3.0 * r * r + l * l) / 12.0 + m * d * d;
    let i3 = 0.5 * m * r * r;
    let (a, b, c) = (i1 * theta.cos(), -i3 * w3, m * G * d);
    let omega = (-b - (b * b - 4.0 * a * c).sqrt()) / (2.0 * a);
    let limit = m * G * d / (i3 * w3);
    assert!((omega - limit).abs() / omega > 0.05);
    let e3 = [theta.sin(), 0.0, theta.cos()];
    let w: Vec<f64> = (0..3)
        .map(|k| omega * [0.0, 0.0, 1.0][k] + (w3 - omega * theta.cos()) * e3[k])
        .collect();
    let c = e3.map(|e| d * e);
    let v = [
        w[1] * c[2] - w[2] * c[1],
        w[2] * c[0] - w[0] * c[2],
        w[0] * c[1] - w[1] * c[0],
    ];
    let text = format!(
        "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[[body]]\nshape = \"cylinder\"\nradius = {r}\nlength = {l}\nmass = {m}\n\
         x = {c:?}\nq = [{}, 0.0, {}, 0.0]\nv = {v:?}\nomega = {w:?}\n\
         [[joint]]\nkind = \"ball\"\na = {{ body = 0, at = [0.0, 0.0, {}] }}\nanchor = [0.0, 0.0, 0.0]\n",
        (theta / 2.0).cos(),
        (theta / 2.0).sin(),
        -d
    );
    let sc = common::load_scene(&text);
    let xo = sc.system.layout.positions(0).start;
    for (name, tilt_tol) in [
        ("rk4", 1e-5),
        ("velocity-verlet", 2e-2),
        ("implicit-midpoint", 2e-2),
    ] {
        let o = common::run_completed(&sc, name, 2.5e-4, 2.0);
        let n = o.record.times.len();
        let (mut turned, mut prev, mut tilt_err) = (0.0, 0.0, 0.0f64);
        for rec in 0..n {
            let (x, _) = at(&o, &sc, rec);
            let az = x[xo + 1].atan2(x[xo]);
            let mut da = az - prev;
            da -= 2.0 * std::f64::consts::PI * (da / (2.0 * std::f64::consts::PI)).round();
            turned += if rec == 0 { 0.0 } else { da };
            prev = az;
            let tilt = (x[xo + 2] / d).clamp(-1.0, 1.0).acos();
            tilt_err = tilt_err.max((tilt - theta).abs());
        }
        let rate = turned / o.record.times[n - 1];
        let e = (rate - omega).abs() / omega;
        eprintln!("{name}: precession {rate:.6} rad/s against {omega:.6} (rel {e:.2e}; limit {limit:.4}), tilt within {tilt_err:.2e}, max |C| {:.2e}", max_violation(&o, &sc));
        assert!(e < 1e-3, "{name}: precession {rate} against {omega}");
        assert!(tilt_err < tilt_tol, "{name}: tilt off by {tilt_err}");
    }
}

/// Two boxes welded by a fixed joint, the first hanging from a ball joint and started turning as
/// one rigid assembly (the same `omega`, velocities `omega x c`: `J v = 0`, which the multipliers
/// need, having no feedback):
/// over 2 s the second's pose in the first's frame (`R_0^T R_1` and `R_0^T (c_1 - c_0)`) stays
/// its start's within 1e-8 under projection and kkt, 1e-5 under rk4's multipliers.
#[test]
fn a_fixed_joint_keeps_the_relative_pose() {
    let text = "dim = 3\ngravity = [0.0, 0.0, -9.81]\n\
        [[body]]\nshape = \"box\"\nsize = [0.1, 0.2, 0.4]\nmass = 1.0\nx = [0.1, 0.0, -0.3]\nv = [-0.3, 0.12, -0.1]\nomega = [0.5, 1.0, -0.3]\n\
        [[body]]\nshape = \"box\"\nsize = [0.3, 0.1, 0.1]\nmass = 0.5\nx = [0.222631578947, 0.094210526316, -0.552631578947]\nq = [0.9, 0.1, 0.3, 0.2]\nv = [-0.524368421052, 0.209526315789, -0.175526315789]\nomega = [0.5, 1.0, -0.3]\n\
        [[joint]]\nkind = \"ball\"\na = { body = 0, at = [-0.1, 0.0, 0.3] }\nanchor = [0.0, 0.0, 0.0]\n\
        [[joint]]\nkind = \"fixed\"\na = { body = 0, at = [0.05, 0.05, -0.2] }\nb = { body = 1, at = [-0.1, 0.0, 0.0] }\n";
    let sc = common::load_scene(text);
    let lay = &sc.system.layout;
    let pose = |x: &[f64]| {
        let (a, b) = (lay.positions(0).start, lay.positions(1).start);
        let (qa, qb) = (quaternion(&x[a + 3..a + 7]), quaternion(&x[b + 3..b + 7]));
        let rel = qa.inverse() * qb;
        let d = qa.inverse() * nalgebra::Vector3::new(x[b] - x[a], x[b + 1] - x[a + 1], x[b + 2] - x[a + 2]);
        (rel, d)
    };
    let (rel0, d0) = pose(&sc.state.x);
    for (name, tol) in [
        ("symplectic-euler", 1e-8),
        ("implicit-euler", 1e-8),
        ("bdf2", 1e-8),
        ("rk4", 1e-5),
    ] {
        let o = common::run_completed(&sc, name, 1e-3, 2.0);
        let mut worst = 0.0f64;
        for r in 0..o.record.times.len() {
            let (rel, d) = pose(at(&o, &sc, r).0);
            worst = worst.max(rel.angle_to(&rel0)).max((d - d0).norm());
        }
        let (x, _) = at(&o, &sc, o.record.times.len() - 1);
        let (_, dl) = pose(x);
        let moved = (x[0] - sc.state.x[0]).abs() + (dl - d0).norm();
        assert!(moved > 1e-3, "{name}: the pair moved");
        eprintln!("{name}: relative pose within {worst:.2e}");
        assert!(worst < tol, "{name}: relative pose off by {worst:e}");
    }
}

/// The capsule's moments against the closed form written independently here, and against a
/// numerical volume integral (Simpson over 20 000 slices of disks along the axis) within 1e-9.
#[test]
fn the_capsule_inertia_is_the_cylinder_and_caps() {
    use stiffbench::rigid::inertia::BodyShape;
    for (r, l) in [(0.02, 0.1), (0.5, 0.3), (0.1, 2.0)] {
        let m = 0.7;
        let p = BodyShape::Capsule { radius: r, length: l }
            .mass_properties(m)
            .unwrap();
        let vol = BodyShape::Capsule { radius: r, length: l }.volume().unwrap();
        let rho = m / vol;
        // slices: radius s(z) on -l/2 - r .. l/2 + r
        let half = l / 2.0 + r;
        let s2 = |z: f64| {
            let e = (z.abs() - l / 2.0).max(0.0);
            (r * r - e * e).max(0.0)
        };
        let n = 20_000;
        let hstep = 2.0 * half / n as f64;
        let (mut iz, mut ix, mut mass) = (0.0, 0.0, 0.0);
        for i in 0..=n {
            let z = -half + i as f64 * hstep;
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            } * hstep
                / 3.0;
            let a = std::f64::consts::PI * s2(z);
            mass += w * rho * a;
            iz += w * rho * a * s2(z) / 2.0;
            ix += w * rho * (a * s2(z) / 4.0 + a * z * z);
        }
        assert!((mass - m).abs() < 1e-9 * m, "mass {mass}");
        assert!(
            (p.moments[2] - iz).abs() < 1e-9 * iz,
            "Iz {} against {iz}",
            p.moments[2]
        );
        assert!(
            (p.moments[0] - ix).abs() < 1e-9 * ix && p.moments[1] == p.moments[0],
            "Ix {} against {ix}",
            p.moments[0]
        );
        // the closed form, written out: cylinder + two hemispheres shifted by l/2 + 3r/8
        let mc = rho * std::f64::consts::PI * r * r * l;
        let mh = 0.5 * (m - mc);
        let hemi = mh * (0.4 * r * r - (3.0 * r / 8.0f64).powi(2)) + mh * (l / 2.0 + 3.0 * r / 8.0).powi(2);
        let ix2 = mc * (3.0 * r * r + l * l) / 12.0 + 2.0 * hemi;
        assert!((p.moments[0] - ix2).abs() < 1e-12 * ix2);
        assert!((p.moments[2] - (0.5 * mc * r * r + 2.0 * 0.4 * mh * r * r)).abs() < 1e-12 * iz);
    }
}

/// The capsule chain scene of the MuJoCo comparison loads as 20 capsules of 0.1 kg on 20 ball
/// joints whose points meet at the start, and swings under rk4 for 0.2 s keeping its energy within
/// 1e-4 J and its joints within 1e-6 m.
#[test]
fn the_capsule_chain_scene_loads_and_holds_together() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/capsule-chain-20.toml"
    ))
    .unwrap();
    let sc = common::load_scene(&text);
    assert_eq!(sc.bodies.len(), 20);
    assert_eq!(sc.system.constraints.bodies.len(), 20);
    assert_eq!(sc.system.constraints.n_rows(), 60);
    let mut buf = sc.system.constraints.values();
    assert!(
        sc.system
            .constraints
            .violation(&sc.state.x, &sc.state.v, &mut buf)
            .0
            < 1e-12
    );
    let o = common::run_completed(&sc, "rk4", 1e-4, 0.2);
    let e0 = common::total_energy(&sc.system, &sc.state);
    let e1 = common::total_energy(&sc.system, &o.state);
    assert!((e1 - e0).abs() < 1e-4, "energy {e0} -> {e1}");
    let d = max_violation(&o, &sc);
    assert!(d < 1e-6, "joints within {d:e}");
    // it swings: the free end has fallen
    let xo = sc.system.layout.positions(19).start;
    assert!(
        o.state.x[xo + 2] < -0.05,
        "z of the last capsule {}",
        o.state.x[xo + 2]
    );
}

/// Bad joint tables are refused with their key.
#[test]
fn bad_joints_name_their_key() {
    let body =
        "dim = 3\n[[body]]\nshape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\n";
    let cases = [
        ("[[joint]]\nkind = \"hinge\"\na = { body = 0 }\nanchor = [0.0, 0.0, 0.0]\n", "joint[0].axis"),
        ("[[joint]]\nkind = \"hinge\"\na = { body = 0 }\nanchor = [0.0, 0.0, 0.0]\naxis = [0.0, 0.0, 0.0]\n", "joint[0].axis"),
        ("[[joint]]\nkind = \"slider\"\na = { body = 0 }\nanchor = [0.0, 0.0, 0.0]\n", "joint[0].kind"),
        ("[[joint]]\nkind = \"ball\"\na = { body = 3 }\nanchor = [0.0, 0.0, 0.0]\n", "joint[0].a.body"),
        ("[[joint]]\nkind = \"ball\"\na = { body = 0 }\n", "joint[0]"),
        ("[[joint]]\nkind = \"ball\"\na = { body = 0 }\nanchor = [0.0, 0.0, 0.0]\naxis = [1.0, 0.0, 0.0]\n", "joint[0].axis"),
        ("[[joint]]\nkind = \"hinge\"\na = { body = 0 }\nanchor = [0.0, 0.0, 0.0]\naxis = [1.0, 0.0, 0.0]\nmax = -1.0\n", "joint[0].max"),
        ("[[joint]]\nkind = \"ball\"\na = { body = 0 }\nanchor = [0.0, 0.0, 0.0]\nstiff = 1\n", "joint[0]"),
        ("[[joint]]\nkind = \"ball\"\na = { body = 0, at = [0.5, 0.0, 0.0] }\nanchor = [0.0, 0.0, 0.0]\n", "joint[0].anchor"),
        ("[[constraint]]\nkind = \"circle\"\na = { body = 0 }\npoint = [0.0, 0.0, 0.0]\n", "constraint[0].kind"),
        ("[[constraint]]\nkind = \"distance\"\na = { body = 0, at = [0.5, 0.0, 0.0] }\nanchor = [0.5, 0.0, 0.0]\n", "constraint[0].length"),
    ];
    for (extra, key) in cases {
        let text = format!("{body}{extra}");
        let err = stiffbench::scene::load_str(&text, "j.toml", &[])
            .err()
            .unwrap_or_else(|| panic!("accepted:\n{text}"))
            .to_string();
        assert!(err.contains(&format!("j.toml: {key}")), "{key}: {err}");
    }
    let no_body = "dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n[[joint]]\nkind = \"ball\"\na = 0\nanchor = [0.0, 0.0, 1.0]\n";
    let err = stiffbench::scene::load_str(no_body, "j.toml", &[])
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("j.toml: joint"), "{err}");
}

/// A body-point rod and pin under the command line: the run writes its files and reports the
/// constraint columns; under penalty the term "joint-penalty" is listed.
#[test]
fn body_point_rods_and_pins_and_the_penalty_term() {
    let text = "dim = 3\ngravity = [0.0, 0.0, -9.81]\n\
        [[body]]\nshape = \"capsule\"\nradius = 0.05\nlength = 0.3\nmass = 1.0\nx = [0.4, 0.0, 0.0]\nq = [0.7071067811865476, 0.0, 0.7071067811865476, 0.0]\n\
        [[constraint]]\nkind = \"distance\"\na = { body = 0, at = [0.0, 0.0, -0.2] }\nanchor = [0.2, 0.0, 0.2]\n\
        [[constraint]]\nkind = \"pin\"\na = { body = 0, at = [0.0, 0.0, 0.2] }\n";
    let sc = common::load_scene(text);
    assert_eq!(sc.system.constraints.n_rows(), 4);
    // the pin holds the far tip in place: the capsule turns about it, its near tip 0.2 m from
    // the rod's anchor
    let o = common::run_completed(&sc, "velocity-verlet", 1e-3, 1.0);
    assert!(max_violation(&o, &sc) < 1e-9);
    let pen = common::load_scene(&format!(
        "{text}[constraints]\nmethod = \"penalty\"\npenalty_ks = 1e5\n"
    ));
    assert!(pen.system.forces.iter().any(|f| f.name() == "joint-penalty"));
    let o = common::run_completed(&pen, "implicit-euler", 1e-3, 1.0);
    let d = max_violation(&o, &pen);
    assert!(d > 1e-6 && d < 1e-3, "penalty violation {d:e}: soft, but small");
}

/// The 2D compound pendulum: a rectangle bar (1.0 x 0.02 m, 1 kg) on a ball joint (the planar
/// hinge) at its top end, started 0.5 rad from hanging: the same period as the 3D bar,
/// `T0 2 K(sin 0.25) / pi` = 1.663995 s, within 1e-5 under rk4 (multipliers), symplectic Euler
/// (projection) and implicit midpoint (kkt).
#[test]
fn the_planar_hinged_bar_has_the_same_period() {
    let (s, c) = 0.5f64.sin_cos();
    let text = format!(
        "dim = 2\ngravity = [0.0, -9.81]\n[[body]]\nshape = \"rectangle\"\nsize = [0.02, 1.0]\nmass = 1.0\n\
         x = [{}, {}]\nangle = 0.5\n[[joint]]\nkind = \"ball\"\na = {{ body = 0, at = [0.0, 0.5] }}\nanchor = [0.0, 0.0]\n",
        0.5 * s,
        -0.5 * c
    );
    let sc = common::load_scene(&text);
    let i_pivot = (1.0 + 0.02f64 * 0.02) / 12.0 + 0.25;
    let t0 = 2.0 * std::f64::consts::PI * (i_pivot / (G * 0.5)).sqrt();
    let t = t0 * 2.0 * common::elliptic_k(0.25f64.sin()) / std::f64::consts::PI;
    let xo = sc.system.layout.positions(0).start;
    for name in ["rk4", "symplectic-euler", "implicit-midpoint"] {
        let o = common::run_completed(&sc, name, 1e-3, 10.0);
        let a: Vec<f64> = (0..o.record.times.len())
            .map(|r| {
                let (x, _) = at(&o, &sc, r);
                x[xo].atan2(-x[xo + 1])
            })
            .collect();
        let p = period(&o.record.times, &a);
        let e = (p - t).abs() / t;
        eprintln!(
            "2D {name}: period {p:.6} against {t:.6} (rel {e:.2e}), max |C| {:.2e}",
            max_violation(&o, &sc)
        );
        assert!(e < 1e-5, "2D {name}: period {p} against {t}");
    }
}
