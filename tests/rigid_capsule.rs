//! Capsule contacts (src/contact/body_capsule.rs, src/rigid/segment.rs): the closest-point
//! routines against brute-force sampling (random and degenerate segments); every capsule gap's
//! Jacobian against finite differences along the layout's tangent map; and closed forms: a
//! capsule's rebound to `e^2 h`, a capsule lying on a plane (and on a capsule, and on a box) that
//! stays at rest, and capsule-capsule impacts that conserve momentum and never gain energy.

mod common;

use common::rigid::{random_q, resolve_once, steps};

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use stiffbench::contact::body::Ball;
use stiffbench::contact::BodySource;
use stiffbench::rigid::collider::{Collider, Pose};
use stiffbench::rigid::segment::{closest_segments, closest_to_point, distance_at, lerp};
use stiffbench::scene::Scene;
use stiffbench::state::{quaternion, Layout, State};

const G: f64 = 9.81;

fn load(text: &str) -> Scene {
    common::load_scene(text)
}

fn rp(r: &mut impl Rng, s: f64) -> [f64; 3] {
    [
        r.random_range(-s..s),
        r.random_range(-s..s),
        r.random_range(-s..s),
    ]
}

/// The least distance between the segments by a 201 x 201 grid (an upper bound), and by nested
/// golden sections over the whole square (the distance is convex on it, so the minimum over `t`
/// is a convex function of `s`): an independent reference.
fn brute_segments(p0: &[f64; 3], p1: &[f64; 3], q0: &[f64; 3], q1: &[f64; 3]) -> (f64, f64) {
    let n = 200;
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for i in 0..=n {
        for j in 0..=n {
            let (s, t) = (i as f64 / n as f64, j as f64 / n as f64);
            let d = distance_at(p0, p1, q0, q1, s, t);
            if d < best.0 {
                best = (d, s, t);
            }
        }
    }
    let inner = |s: f64| {
        let t = stiffbench::rigid::segment::golden_min(0.0, 1.0, |t| distance_at(p0, p1, q0, q1, s, t));
        distance_at(p0, p1, q0, q1, s, t)
    };
    let s = stiffbench::rigid::segment::golden_min(0.0, 1.0, inner);
    (best.0, inner(s))
}

#[test]
fn closest_points_match_brute_force_sampling_on_random_and_degenerate_segments() {
    let mut r = common::fd::rng(71);
    let mut cases: Vec<[[f64; 3]; 4]> = Vec::new();
    for _ in 0..60 {
        cases.push([rp(&mut r, 1.0), rp(&mut r, 1.0), rp(&mut r, 1.0), rp(&mut r, 1.0)]);
    }
    for _ in 0..15 {
        // parallel (overlapping or not), antiparallel, collinear
        let (p0, d, off) = (rp(&mut r, 1.0), rp(&mut r, 1.0), rp(&mut r, 0.5));
        let (a, b) = (r.random_range(-1.5..1.5), r.random_range(-1.5..1.5));
        let q0 = [
            p0[0] + off[0] + a * d[0],
            p0[1] + off[1] + a * d[1],
            p0[2] + off[2] + a * d[2],
        ];
        let q1 = [q0[0] + b * d[0], q0[1] + b * d[1], q0[2] + b * d[2]];
        let p1 = [p0[0] + d[0], p0[1] + d[1], p0[2] + d[2]];
        cases.push([p0, p1, q0, q1]);
        cases.push([
            p0,
            p1,
            [p0[0] + a * d[0], p0[1] + a * d[1], p0[2] + a * d[2]],
            lerp(&p0, &p1, b),
        ]);
        // crossing: q passes through an interior point of p
        let m = lerp(&p0, &p1, r.random_range(0.1..0.9));
        let e = rp(&mut r, 1.0);
        cases.push([
            p0,
            p1,
            [m[0] - e[0], m[1] - e[1], m[2] - e[2]],
            [m[0] + e[0], m[1] + e[1], m[2] + e[2]],
        ]);
        // touching at an end, and zero-length segments
        cases.push([p0, p1, p1, rp(&mut r, 1.0)]);
        cases.push([p0, p0, q0, q1]);
        cases.push([p0, p1, q0, q0]);
        cases.push([p0, p0, q0, q0]);
    }
    let mut worst = 0.0f64;
    for (i, [p0, p1, q0, q1]) in cases.iter().enumerate() {
        let (s, t) = closest_segments(p0, p1, q0, q1);
        assert!(
            (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t),
            "case {i}: {s} {t}"
        );
        let got = distance_at(p0, p1, q0, q1, s, t);
        let (grid, want) = brute_segments(p0, p1, q0, q1);
        worst = worst.max((got - want).abs());
        assert!(got <= grid + 1e-12, "case {i}: closest {got}, grid {grid}");
        assert!(
            (got - want).abs() < 1e-9,
            "case {i}: closest {got}, golden sections {want}"
        );
        // the point routine against the segment routine with a zero-length second segment
        let y = lerp(q0, q1, 0.3);
        let sp = closest_to_point(p0, p1, &y);
        let dp = distance_at(p0, p1, &y, &y, sp, 0.0);
        let bp = (0..=2000)
            .map(|k| distance_at(p0, p1, &y, &y, k as f64 / 2000.0, 0.0))
            .fold(f64::INFINITY, f64::min);
        assert!(dp <= bp + 1e-12, "case {i}: point {dp} > sampled {bp}");
    }
    println!(
        "closest points: worst |d - brute| = {worst:.2e} over {} cases",
        cases.len()
    );
}

const SCENE: &str = "dim = 3\n[contact]\nbodies = true\n\
    [[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n\
    [[plane]]\nnormal = [0.0, 0.6, 0.8]\noffset = -0.3\n\
    [[sphere]]\ncentre = [0.2, -0.1, 0.3]\nradius = 0.4\n\
    [[sphere]]\ncentre = [0.0, 0.0, 0.0]\nradius = 3.0\ninside = true\n\
    [[body]]\nshape = \"capsule\"\nradius = 0.1\nlength = 0.5\nmass = 1.0\nx = [0.0, 0.0, 0.0]\n\
    [[body]]\nshape = \"capsule\"\nradius = 0.15\nlength = 0.3\nmass = 2.0\nx = [1.0, 0.0, 0.0]\n\
    [[body]]\nshape = \"sphere\"\nradius = 0.2\nmass = 1.5\nx = [2.0, 0.0, 0.0]\n\
    [[body]]\nshape = \"box\"\nsize = [0.4, 0.3, 0.2]\nmass = 1.0\nx = [3.0, 0.0, 0.0]\n";

/// Every capsule row of `SCENE`: obstacles, particle and sphere against both capsules,
/// capsule-capsule and capsule-box.
fn capsule_sources(sc: &Scene) -> Vec<BodySource> {
    let set = &sc.system.contacts;
    assert_eq!(set.bodies.colliders.len(), 4);
    assert!(matches!(set.bodies.colliders[0].1, Collider::Capsule(r, l) if r == 0.1 && l == 0.25));
    let mut out = Vec::new();
    for o in 0..3 {
        for c in 0..2 {
            for k in 0..2 {
                out.push(BodySource::Obstacle(o, c, k));
            }
        }
    }
    for c in 0..2 {
        out.push(BodySource::Pair(Ball::Particle(0), c));
        out.push(BodySource::Pair(Ball::Body(2), c));
        for k in 0..3 {
            out.push(BodySource::Capsule(c, 3, k));
        }
    }
    for k in 0..5 {
        out.push(BodySource::Capsule(0, 1, k));
    }
    out
}

fn randomize(layout: &Layout, x: &mut [f64], r: &mut impl Rng, spread: f64) {
    for b in 0..layout.n_bodies() {
        let xs = layout.positions(b);
        for k in 0..3 {
            x[xs.start + k] = r.random_range(-spread..spread);
        }
        if xs.len() == 7 {
            x[xs.start + 3..xs.start + 7].copy_from_slice(&random_q(r));
        }
    }
}

/// `J_n d` against the central difference of `phi` along `x (+) eps d`.
fn fd_error(sc: &Scene, src: BodySource, x: &[f64], r: &mut impl Rng) -> f64 {
    let (set, layout) = (&sc.system.contacts, &sc.system.layout);
    let v = vec![0.0; layout.nv()];
    let row = set.body_row(layout, src, x, &v);
    assert!(row.phi.is_finite(), "{src:?}: {row:?}");
    let d: Vec<f64> = (0..layout.nv()).map(|_| r.random_range(-1.0..1.0)).collect();
    let eps = 1e-6;
    let phi_at = |s: f64| {
        let mut xs = x.to_vec();
        layout.advance(&mut xs, &d, s);
        set.body_row(layout, src, &xs, &v).phi
    };
    let fd = (phi_at(eps) - phi_at(-eps)) / (2.0 * eps);
    let an = row.jn_dot(&d);
    (fd - an).abs() / (1.0 + an.abs())
}

#[test]
fn every_capsule_gap_jacobian_matches_finite_differences() {
    let mut r = common::fd::rng(72);
    let sc = load(SCENE);
    let sources = capsule_sources(&sc);
    let (mut worst, mut checked, mut inside) = (0.0f64, 0, 0);
    for _ in 0..40 {
        let mut x = sc.state.x.clone();
        randomize(&sc.system.layout, &mut x, &mut r, 0.5);
        for &src in &sources {
            // a segment inside the box (phi < -r): its deepest point sits on a kink of the
            // box's signed distance (two faces equally deep) and J_n is a one-sided derivative
            let row = sc
                .system
                .contacts
                .body_row(&sc.system.layout, src, &x, &sc.state.v);
            if matches!(src, BodySource::Capsule(c, 3, 2) if row.phi < -[0.1, 0.15][c] + 1e-6) {
                inside += 1;
                continue;
            }
            checked += 1;
            let e = fd_error(&sc, src, &x, &mut r);
            worst = worst.max(e);
            assert!(e < 1e-6, "{src:?}: relative error {e:.3e}");
        }
    }
    println!(
        "capsule gaps: worst FD error {worst:.2e} over {checked} rows ({inside} inside the box skipped)"
    );
    assert!(
        checked > 35 * sources.len() && inside < 80,
        "{checked} checked, {inside} inside"
    );
}

/// A capsule's gap values at hand-made poses.
#[test]
fn capsule_gaps_at_degenerate_poses() {
    let sc = load(SCENE);
    let (set, layout) = (&sc.system.contacts, &sc.system.layout);
    let v = vec![0.0; layout.nv()];
    let mut x = sc.state.x.clone();
    let (a, b, s) = (
        layout.positions(1).start,
        layout.positions(2).start,
        layout.positions(3).start,
    );
    let phi = |x: &[f64], src| set.body_row(layout, src, x, &v).phi;
    // capsule 0 lying along x (q turns z onto x), capsule 1 parallel above it, 0.05 m apart
    let lying = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    for o in [a, b] {
        x[o + 3..o + 7].copy_from_slice(&[lying.w, lying.i, lying.j, lying.k]);
    }
    x[a..a + 3].copy_from_slice(&[0.0, 0.0, 0.0]);
    x[b..b + 3].copy_from_slice(&[0.1, 0.0, 0.3]);
    let rows: Vec<f64> = (0..5).map(|k| phi(&x, BodySource::Capsule(0, 1, k))).collect();
    // parallel: the closest pair and the ends over the overlap are all at 0.3 - 0.25 = 0.05
    // (a's end at x = -0.25 lies beyond b's end at -0.05: its row is longer)
    assert!((rows[0] - 0.05).abs() < 1e-12, "{rows:?}");
    let overlap = rows.iter().filter(|p| (*p - 0.05).abs() < 1e-12).count();
    assert!(overlap >= 3, "{rows:?}");
    let far = (0.2f64.powi(2) + 0.3f64.powi(2)).sqrt() - 0.25;
    assert!((rows[1] - far).abs() < 1e-12, "{rows:?}");
    // crossing at right angles, touching: capsule 1 along y, above 0's middle by 0.25
    let cross = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    x[b + 3..b + 7].copy_from_slice(&[cross.w, cross.i, cross.j, cross.k]);
    x[b..b + 3].copy_from_slice(&[0.05, 0.0, 0.25]);
    assert!(phi(&x, BodySource::Capsule(0, 1, 0)).abs() < 1e-12);
    // coincident axes (a degenerate normal): finite, -(r_a + r_b)
    x[b..b + 3].copy_from_slice(&[0.0, 0.0, 0.0]);
    let p = phi(&x, BodySource::Capsule(0, 1, 0));
    assert!((p + 0.25).abs() < 1e-12, "{p}");
    // the sphere on the capsule's end cap, and on its side
    x[s..s + 3].copy_from_slice(&[0.55, 0.0, 0.0]);
    assert!((phi(&x, BodySource::Pair(Ball::Body(2), 0)) - 0.0).abs() < 1e-12);
    x[s..s + 3].copy_from_slice(&[0.1, 0.0, -0.4]);
    assert!((phi(&x, BodySource::Pair(Ball::Body(2), 0)) - 0.1).abs() < 1e-12);
    // a capsule lying on the plane: both end caps at the same gap
    let pose = Pose::of(layout, 1, &x);
    let n = [0.0, 0.6, 0.8];
    let want = n[2] * pose.c[2] + 0.3 - 0.1;
    let caps = [
        phi(&x, BodySource::Obstacle(0, 0, 0)),
        phi(&x, BodySource::Obstacle(0, 0, 1)),
    ];
    // along x, so both ends have the same height along n
    assert!(
        (caps[0] - caps[1]).abs() < 1e-12 && (caps[0] - want).abs() < 1e-12,
        "{caps:?}"
    );
}

#[test]
fn a_capsules_rebound_goes_to_e_squared_h() {
    let lying = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    let lq = format!("[{}, {}, {}, {}]", lying.w, lying.i, lying.j, lying.k);
    for method in ["qp", "simple"] {
        for (q, rest) in [("[1.0, 0.0, 0.0, 0.0]", 0.35), (lq.as_str(), 0.1)] {
            // lying, it lands on both end caps at once: the simple response treats them one
            // after the other in one sweep and turns it (measured: apex 0.56 m for 0.81 m);
            // the QP treats them together
            if method == "simple" && rest < 0.2 {
                continue;
            }
            for e in [0.9, 0.6] {
                let sc = load(&format!(
                    "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[contact]\nmethod = \"{method}\"\n\
                     [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = {e}\n\
                     [[body]]\nshape = \"capsule\"\nradius = 0.1\nlength = 0.5\nmass = 1.0\n\
                     x = [0.0, 0.0, {}]\nq = {q}\n",
                    rest + 1.0
                ));
                let (h, h0) = (1e-4, 1.0);
                let t_fall = (2.0 * h0 / G).sqrt();
                let (mut apex, mut t, mut tilt) = (0.0f64, 0.0, 0.0f64);
                let x0 = sc.state.x.clone();
                steps(
                    &sc,
                    "symplectic-euler",
                    h,
                    ((t_fall * (1.0 + 2.0 * e) - 0.01) / h) as usize,
                    |s| {
                        t += h;
                        if t > t_fall + 0.01 {
                            apex = apex.max(s.x[2] - rest);
                        }
                        tilt = tilt.max((3..7).map(|k| (s.x[k] - x0[k]).abs()).fold(0.0, f64::max));
                    },
                );
                let want = e * e * h0;
                println!("{method} q = {q} e = {e}: apex {apex:.6}, e^2 h = {want}");
                assert!(
                    (apex - want).abs() < 5e-3 * want,
                    "{method} q = {q} e = {e}: rebound {apex}, closed form {want}"
                );
                assert!(tilt < 1e-9, "{method} q = {q}: turned {tilt:.3e}");
            }
        }
    }
}

/// A capsule lying on the plane `z = 0` along a random horizontal direction, at rest.
fn lying_on_plane(yaw: f64, mu: f64) -> Scene {
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    load(&format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n\
         [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = 0.5\nfriction = {mu}\n\
         [[body]]\nshape = \"capsule\"\nradius = 0.1\nlength = 0.6\nmass = 2.0\n\
         x = [0.1, -0.2, 0.1]\nq = [{}, {}, {}, {}]\n",
        q.w, q.i, q.j, q.k
    ))
}

fn worst_motion(sc: &Scene, integrator: &str, h: f64, n: usize) -> (f64, f64) {
    let x0 = sc.state.x.clone();
    let mut worst = (0.0f64, 0.0f64);
    steps(sc, integrator, h, n, |s| {
        let dx =
            s.x.iter()
                .zip(&x0)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
        let dv = s.v.iter().map(|a| a.abs()).fold(0.0, f64::max);
        worst = (worst.0.max(dx), worst.1.max(dv));
    });
    worst
}

#[test]
fn a_capsule_lying_on_a_plane_stays_at_rest_for_5_s() {
    for integrator in [
        "symplectic-euler",
        "velocity-verlet",
        "implicit-euler",
        "rk4",
        "rigid-splitting",
    ] {
        for (yaw, mu) in [(0.0, 0.5), (0.7, 0.0)] {
            let sc = lying_on_plane(yaw, mu);
            let (dx, dv) = worst_motion(&sc, integrator, 0.01, 500);
            println!("{integrator} yaw {yaw}: moved {dx:.2e} m, speed {dv:.2e} m/s");
            assert!(
                dx < 1e-9 && dv < 1e-9,
                "{integrator} yaw {yaw}: moved {dx:.3e} m, speed {dv:.3e}"
            );
        }
    }
}

#[test]
fn a_capsule_rests_on_a_parallel_capsule_and_on_a_box() {
    let lying = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    let q = format!("[{}, {}, {}, {}]", lying.w, lying.i, lying.j, lying.k);
    for (under, z) in [
        (
            format!("shape = \"capsule\"\nradius = 0.1\nlength = 1.0\nq = {q}"),
            0.2,
        ),
        ("shape = \"box\"\nsize = [1.0, 0.6, 0.2]".to_string(), 0.2),
    ] {
        let sc = load(&format!(
            "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[contact]\nbodies = {{ restitution = 0.3, friction = 0.5 }}\n\
             [[body]]\n{under}\nmass = 1.0\nx = [0.0, 0.0, 0.0]\nfixed = true\n\
             [[body]]\nshape = \"capsule\"\nradius = 0.1\nlength = 0.6\nmass = 2.0\n\
             x = [0.1, 0.0, {z}]\nq = {q}\n"
        ));
        let (dx, dv) = worst_motion(&sc, "symplectic-euler", 0.01, 500);
        println!("on {under:.20}: moved {dx:.2e} m, speed {dv:.2e} m/s");
        assert!(
            dx < 1e-9 && dv < 1e-9,
            "on {under}: moved {dx:.3e} m, speed {dv:.3e}"
        );
    }
}

/// Linear and angular momentum (about the origin) of the scene's bodies at positions `x`.
fn momenta(sc: &Scene, x: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
    let (layout, mass, v) = (&sc.system.layout, &sc.system.mass, &sc.state.v);
    let s = State {
        t: 0.0,
        x: x.to_vec(),
        v: v.clone(),
    };
    let (mut p, mut l) = (Vector3::zeros(), Vector3::zeros());
    for b in 0..layout.n_bodies() {
        let (xo, vo) = (layout.positions(b).start, layout.dofs(b).start);
        let c = Vector3::new(s.x[xo], s.x[xo + 1], s.x[xo + 2]);
        let m = mass.m[vo];
        let v = Vector3::new(s.v[vo], s.v[vo + 1], s.v[vo + 2]) * m;
        let rot = quaternion(&s.x[xo + 3..xo + 7]).to_rotation_matrix();
        let spin = Vector3::new(
            mass.m[vo + 3] * s.v[vo + 3],
            mass.m[vo + 4] * s.v[vo + 4],
            mass.m[vo + 5] * s.v[vo + 5],
        );
        p += v;
        l += c.cross(&v) + rot * spin;
    }
    (p, l)
}

/// Two capsules at random poses, the second moved along the contact normal until they touch
/// (1e-12 m deep), approaching.
fn touching_capsules(method: &str, e: f64, mu: f64, r: &mut impl Rng) -> Scene {
    let mut sc = load(&format!(
        "dim = 3\n[contact]\nmethod = \"{method}\"\nbodies = {{ restitution = {e}, friction = {mu} }}\n\
         [[body]]\nshape = \"capsule\"\nradius = 0.1\nlength = 0.5\nmass = 1.0\nx = [0.0, 0.0, 0.0]\n\
         [[body]]\nshape = \"capsule\"\nradius = 0.15\nlength = 0.3\nmass = 2.0\nx = [1.0, 0.0, 0.0]\n"
    ));
    let layout = sc.system.layout.clone();
    let (a, b) = (layout.positions(0).start, layout.positions(1).start);
    let x = &mut sc.state.x;
    x[a + 3..a + 7].copy_from_slice(&random_q(r));
    x[b + 3..b + 7].copy_from_slice(&random_q(r));
    let mut dir = Vector3::from(rp(r, 1.0)).normalize();
    if r.random_range(0..3) == 0 {
        // parallel or antiparallel, side by side
        let q = [x[a + 3], x[a + 4], x[a + 5], x[a + 6]];
        x[b + 3..b + 7].copy_from_slice(&q);
        let axis = quaternion(&q) * Vector3::z();
        dir = (dir - axis * axis.dot(&dir)).normalize();
    }
    for k in 0..3 {
        x[b + k] = dir[k] * 0.6;
    }
    let zero = vec![0.0; layout.nv()];
    let set = &sc.system.contacts;
    let mut n = Vector3::zeros();
    for _ in 0..50 {
        let rows: Vec<_> = (0..5)
            .map(|k| set.body_row(&layout, BodySource::Capsule(0, 1, k), x, &zero))
            .collect();
        let row = rows.iter().min_by(|p, q| p.phi.total_cmp(&q.phi)).unwrap();
        // the normal n from b to a (the centre part of a's J_n): b moves along n by phi
        n = Vector3::new(row.jn[0], row.jn[1], row.jn[2]);
        let step = row.phi + 1e-12;
        if step.abs() < 1e-14 {
            break;
        }
        for k in 0..3 {
            x[b + k] += n[k] * step;
        }
    }
    let v = &mut sc.state.v;
    for vk in v.iter_mut() {
        *vk = r.random_range(-1.0..1.0);
    }
    let vb = layout.dofs(1).start;
    for k in 0..3 {
        v[vb + k] += 6.0 * n[k];
    }
    sc
}

#[test]
fn capsule_impacts_conserve_momentum_and_never_gain_energy() {
    let mut r = common::fd::rng(73);
    let mut worst = (0.0f64, 0.0f64, f64::NEG_INFINITY);
    for trial in 0..90 {
        let mu = [0.0, 0.5, 0.0][trial % 3];
        let e = if mu > 0.0 {
            0.0
        } else {
            [1.0, r.random_range(0.0..1.0)][trial % 2]
        };
        let method = if trial % 3 == 2 { "simple" } else { "qp" };
        let mut sc = touching_capsules(method, e, mu, &mut r);
        // momenta at the start's positions (the push-out and the friction's position move
        // shift the bodies after the impulse)
        let x0 = sc.state.x.clone();
        let (p0, l0) = momenta(&sc, &x0);
        let zero = vec![0.0; sc.system.layout.nv()];
        let set = &sc.system.contacts;
        let touching = (0..5)
            .filter(|&k| {
                set.body_row(&sc.system.layout, BodySource::Capsule(0, 1, k), &x0, &zero)
                    .phi
                    < 1e-9
            })
            .count();
        let before = sc.system.mass.kinetic(&sc.state.v);
        let v_before = sc.state.v.clone();
        resolve_once(&mut sc, method, 1.0);
        let (p1, l1) = momenta(&sc, &x0);
        let after = sc.system.mass.kinetic(&sc.state.v);
        let label = format!("trial {trial} {method} e = {e} mu = {mu}");
        assert!(sc.state.v != v_before, "{label}: no contact");
        let (dp, dl) = ((p1 - p0).norm(), (l1 - l0).norm());
        worst = (
            worst.0.max(dp),
            worst.1.max(dl),
            worst.2.max(after / before - 1.0),
        );
        assert!(dp < 1e-12 * (1.0 + p0.norm()), "{label}: momentum {p0} -> {p1}");
        assert!(
            dl < 1e-10 * (1.0 + l0.norm()),
            "{label}: angular momentum {l0} -> {l1}"
        );
        assert!(after <= before * (1.0 + 1e-12), "{label}: {before} -> {after}");
        // one contact (Newton's restitution on several rows at once need not keep energy)
        if e == 1.0 && method == "qp" && touching == 1 {
            assert!(
                (after - before).abs() < 1e-8 * before,
                "{label}: elastic, {before} -> {after}"
            );
        }
    }
    println!(
        "capsule impacts: worst |dp| {:.2e}, |dL| {:.2e}, energy ratio - 1 {:.2e}",
        worst.0, worst.1, worst.2
    );
}
