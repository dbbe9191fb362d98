//! Contacts of rigid bodies (src/contact/body*.rs): every gap's Jacobian `J_n = n^T (G_A - G_B)`
//! against finite differences along the layout's tangent map (random and degenerate states); the
//! QP's and the simple response's impulse for one frictionless contact against the course's
//! formula (2D and 3D); and closed forms: a sphere's rebound to `e^2 h`, a box at rest that stays
//! at rest, a sliding box that stops after `v0^2 / (2 mu g)`, a tilted box's corner impact, two
//! equal spheres exchanging velocities, and kinetic energy that never rises.

mod common;

use common::rigid::{random_q, resolve_once, steps};

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::Rng;
use stiffbench::contact::body::Ball;
use stiffbench::contact::{BodySource, ContactSet};
use stiffbench::rigid::collider::Collider;
use stiffbench::scene::Scene;
use stiffbench::state::{quaternion, Layout};

const G: f64 = 9.81;

fn load(text: &str) -> Scene {
    common::load_scene(text)
}

/// Puts each rigid body of `layout` at a random pose near the origin (particles too).
fn randomize(layout: &Layout, x: &mut [f64], r: &mut impl Rng, spread: f64) {
    for b in 0..layout.n_bodies() {
        let xs = layout.positions(b);
        let d = layout.dim;
        for k in 0..d {
            x[xs.start + k] = r.random_range(-spread..spread);
        }
        if xs.len() == 7 {
            x[xs.start + 3..xs.start + 7].copy_from_slice(&random_q(r));
        } else if xs.len() == 3 && layout.kind(b) != stiffbench::state::BodyKind::Particle {
            x[xs.start + 2] = r.random_range(-3.0..3.0);
        }
    }
}

/// `(phi(x (+) eps d) - phi(x (+) -eps d)) / 2 eps` against `J_n d` for the row of `src`.
fn fd_check(set: &ContactSet, layout: &Layout, src: BodySource, x: &[f64], r: &mut impl Rng, label: &str) {
    let v = vec![0.0; layout.nv()];
    let row = set.body_row(layout, src, x, &v);
    assert!(
        row.phi.is_finite() && row.jn[..row.n].iter().all(|j| j.is_finite()),
        "{label}: {row:?}"
    );
    let d: Vec<f64> = (0..layout.nv()).map(|_| r.random_range(-1.0..1.0)).collect();
    let eps = 1e-6;
    let phi_at = |s: f64| {
        let mut xs = x.to_vec();
        layout.advance(&mut xs, &d, s);
        set.body_row(layout, src, &xs, &v).phi
    };
    let fd = (phi_at(eps) - phi_at(-eps)) / (2.0 * eps);
    let an = row.jn_dot(&d);
    assert!(
        (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
        "{label} {src:?}: J_n d = {an}, finite differences {fd}"
    );
}

/// Every candidate row of the colliders of `sc` against every obstacle, and every pair.
fn all_sources(sc: &Scene) -> Vec<BodySource> {
    let set = &sc.system.contacts;
    let mut out = Vec::new();
    for o in 0..set.obstacles.len() {
        for (c, (_, col)) in set.bodies.colliders.iter().enumerate() {
            for k in 0..col.n_points() {
                // a cylinder's deepest rim points (0, 1) are the minimum over the rim against a
                // plane only (envelope); against a ball they slide, so only the fixed rim points
                let ball = !matches!(set.obstacles[o].shape, stiffbench::contact::Shape::Plane { .. });
                if matches!(col, Collider::Cylinder(..)) && ball && k < 2 {
                    continue;
                }
                out.push(BodySource::Obstacle(o, c, k));
            }
        }
    }
    let np = sc.system.layout.n_bodies() - set.bodies.colliders.len();
    for (c, (_, col)) in set.bodies.colliders.iter().enumerate() {
        if matches!(col, Collider::Cylinder(..)) {
            continue;
        }
        for p in 0..np {
            out.push(BodySource::Pair(Ball::Particle(p), c));
        }
        for (a, (_, ca)) in set.bodies.colliders.iter().enumerate() {
            if a != c && matches!(ca, Collider::Round(_)) {
                out.push(BodySource::Pair(Ball::Body(a), c));
            }
        }
    }
    out
}

const SCENE_3D: &str = "dim = 3\n[contact]\nbodies = true\n\
    [[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n\
    [[plane]]\nnormal = [0.0, 0.6, 0.8]\noffset = -0.3\n\
    [[sphere]]\ncentre = [0.2, -0.1, 0.3]\nradius = 0.4\n\
    [[sphere]]\ncentre = [0.0, 0.0, 0.0]\nradius = 3.0\ninside = true\n\
    [[body]]\nshape = \"box\"\nsize = [0.4, 0.3, 0.2]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\n\
    [[body]]\nshape = \"sphere\"\nradius = 0.15\nmass = 2.0\nx = [1.0, 0.0, 0.0]\n\
    [[body]]\nshape = \"sphere\"\nradius = 0.25\nmass = 1.0\nx = [2.0, 0.0, 0.0]\n\
    [[body]]\nshape = \"cylinder\"\nradius = 0.1\nlength = 0.5\nmass = 1.0\nx = [3.0, 0.0, 0.0]\n";

const SCENE_2D: &str = "dim = 2\n[contact]\nbodies = true\n\
    [[particle]]\nx = [0.0, 0.0]\nmass = 1.0\n\
    [[plane]]\nnormal = [0.6, 0.8]\noffset = -0.3\n\
    [[sphere]]\ncentre = [0.2, -0.1]\nradius = 0.4\n\
    [[body]]\nshape = \"rectangle\"\nsize = [0.4, 0.3]\nmass = 1.0\nx = [0.0, 0.0]\n\
    [[body]]\nshape = \"disk\"\nradius = 0.15\nmass = 2.0\nx = [1.0, 0.0]\n\
    [[body]]\nshape = \"disk\"\nradius = 0.25\nmass = 1.0\nx = [2.0, 0.0]\n";

#[test]
fn every_body_gap_jacobian_matches_finite_differences_on_random_states() {
    let mut r = common::fd::rng(11);
    for text in [SCENE_3D, SCENE_2D] {
        let sc = load(text);
        let (set, layout) = (&sc.system.contacts, &sc.system.layout);
        let sources = all_sources(&sc);
        assert!(sources.len() >= 19, "{} sources", sources.len());
        for trial in 0..30 {
            let mut x = sc.state.x.clone();
            randomize(layout, &mut x, &mut r, 0.6);
            for &src in &sources {
                fd_check(
                    set,
                    layout,
                    src,
                    &x,
                    &mut r,
                    &format!("{}D trial {trial}", layout.dim),
                );
            }
        }
    }
}

#[test]
fn body_gap_jacobians_hold_on_degenerate_states() {
    let mut r = common::fd::rng(12);
    let sc = load(SCENE_3D);
    let (set, layout) = (&sc.system.contacts, &sc.system.layout);
    let box_at = layout.positions(1).start;
    let mut x = sc.state.x.clone();
    // the box unturned: its bottom face parallel to a horizontal plane (the plane is tilted, so
    // turn the box to the plane's frame: about x by the plane's angle)
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -(0.6f64).atan2(0.8));
    x[box_at + 3..box_at + 7].copy_from_slice(&[tilt.w, tilt.i, tilt.j, tilt.k]);
    let v = vec![0.0; layout.nv()];
    let heights: Vec<f64> = (0..8)
        .map(|k| set.body_row(layout, BodySource::Obstacle(0, 0, k), &x, &v).phi)
        .collect();
    // four vertices at one height, four at another: the face is parallel to the plane
    let mut hs = heights.clone();
    hs.sort_by(f64::total_cmp);
    assert!(
        (hs[0] - hs[3]).abs() < 1e-12 && (hs[4] - hs[7]).abs() < 1e-12,
        "{heights:?}"
    );
    for k in 0..8 {
        fd_check(
            set,
            layout,
            BodySource::Obstacle(0, 0, k),
            &x,
            &mut r,
            "face parallel",
        );
    }
    // a sphere centre inside the box (the least-depth face), the particle inside it too
    let s1 = layout.positions(2).start;
    x[s1..s1 + 3].copy_from_slice(&[0.05, -0.03, 0.02]);
    x[0..3].copy_from_slice(&[0.03, 0.02, -0.04]);
    for trial in 0..10 {
        let q = random_q(&mut r);
        x[box_at + 3..box_at + 7].copy_from_slice(&q);
        for src in [
            BodySource::Pair(Ball::Body(1), 0),
            BodySource::Pair(Ball::Particle(0), 0),
        ] {
            let row = set.body_row(layout, src, &x, &v);
            assert!(row.phi < 0.0, "inside: phi = {}", row.phi);
            fd_check(set, layout, src, &x, &mut r, &format!("inside trial {trial}"));
        }
    }
    // coincident sphere centres: finite, along e_1
    let s2 = layout.positions(3).start;
    let c = [x[s1], x[s1 + 1], x[s1 + 2]];
    x[s2..s2 + 3].copy_from_slice(&c);
    let row = set.body_row(layout, BodySource::Pair(Ball::Body(1), 2), &x, &v);
    assert!((row.phi + 0.4).abs() < 1e-12, "phi {}", row.phi);
    assert!(row.jn[..row.n].iter().all(|j| j.is_finite()));
    assert_eq!(row.jn[0], 1.0);
    // an upright cylinder on a horizontal plane: four rim points of each end at one height
    let sc = load(
        "dim = 3\n[[plane]]\nnormal = [0.0, 0.0, 1.0]\n\
         [[body]]\nshape = \"cylinder\"\nradius = 0.1\nlength = 0.5\nmass = 1.0\nx = [0.0, 0.0, 0.25]\n",
    );
    let (set, layout) = (&sc.system.contacts, &sc.system.layout);
    let v = vec![0.0; layout.nv()];
    for k in 0..10 {
        let row = set.body_row(layout, BodySource::Obstacle(0, 0, k), &sc.state.x, &v);
        let bottom = [0, 2, 3, 4, 5].contains(&k);
        let want = if bottom { 0.0 } else { 0.5 };
        assert!(
            (row.phi - want).abs() < 1e-12,
            "cylinder point {k}: phi {}",
            row.phi
        );
        // upright, the deepest rim point (0, 1) is a kink (the rim's minimum jumps with the
        // tilt's direction): the fixed rim points carry the contact
        if k >= 2 {
            fd_check(
                set,
                layout,
                BodySource::Obstacle(0, 0, k),
                &sc.state.x,
                &mut r,
                "upright cylinder",
            );
        }
    }
}

/// One particle and one body in `dim` dimensions with pairs on, no obstacle (restitution `e`).
fn particle_and_body(dim: usize, shape: &str, e: f64) -> Scene {
    let z = if dim == 3 { ", 0.0" } else { "" };
    load(&format!(
        "dim = {dim}\n[contact]\nbodies = {{ restitution = {e} }}\n\
         [[particle]]\nx = [5.0, 0.0{z}]\nmass = 0.7\n\
         [[body]]\n{shape}\nmass = 1.3\nx = [0.0, 0.0{z}]\n"
    ))
}

/// The course's impulse (2D: `(r x n)^2 / J`; 3D: `(r x n).(R J R^T)^-1 (r x n)`), computed here
/// from the world quantities: returns `(j, v_p, v_s, omega_world)` after it.
#[allow(clippy::too_many_arguments)]
fn course_impulse(
    e: f64,
    (mp, ms): (f64, f64),
    j_world: Matrix3<f64>,
    p: Vector3<f64>,
    c: Vector3<f64>,
    n: Vector3<f64>,
    (vp, vs, w): (Vector3<f64>, Vector3<f64>, Vector3<f64>),
) -> (f64, Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let r = p - c;
    let u = (vp - vs - w.cross(&r)).dot(&n);
    let jinv = j_world.try_inverse().unwrap();
    let rn = r.cross(&n);
    let j = -(1.0 + e) * u / (1.0 / mp + 1.0 / ms + rn.dot(&(jinv * rn)));
    (
        j,
        vp + n * j / mp,
        vs - n * j / ms,
        w - jinv * (r.cross(&(n * j))),
    )
}

/// A random contact of the particle on the body's surface, approaching: sets `x`, `v`, returns
/// the world normal.
fn place_on_surface(sc: &mut Scene, shape_round: bool, r: &mut impl Rng) -> Vector3<f64> {
    let layout = &sc.system.layout;
    let d = layout.dim;
    let x = &mut sc.state.x;
    randomize(layout, x, r, 0.5);
    let pose = stiffbench::rigid::collider::Pose::of(layout, 1, x);
    let local = if shape_round {
        let mut a = Vector3::new(r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), 0.0);
        if d == 3 {
            a.z = r.random_range(-1.0..1.0);
        }
        a.normalize() * 0.3
    } else {
        // on the +x face of a 0.6 x 0.4 x 0.5 box (0.6 x 0.4 rectangle)
        let mut a = Vector3::new(0.3, r.random_range(-0.19..0.19), 0.0);
        if d == 3 {
            a.z = r.random_range(-0.24..0.24);
        }
        a
    };
    let nl = if shape_round {
        local.normalize()
    } else {
        Vector3::x()
    };
    let nw = pose.dir_to_world(&[nl.x, nl.y, nl.z]);
    let n = Vector3::from(nw);
    // 1e-12 m inside (the simple response acts on penetrating rows, phi < 0)
    let p = Vector3::from(pose.to_world(&[local.x, local.y, local.z])) - n * 1e-12;
    x[..d].copy_from_slice(&p.as_slice()[..d]);
    let v = &mut sc.state.v;
    for vi in v.iter_mut() {
        *vi = r.random_range(-1.0..1.0);
    }
    // approaching: the particle moves into the body
    for k in 0..d {
        v[k] -= 3.0 * n[k];
    }
    n
}

/// The world inertia tensor and angular velocity of body 1 of `sc`.
fn world_inertia(sc: &Scene) -> (Matrix3<f64>, Vector3<f64>) {
    let layout = &sc.system.layout;
    let (xo, vo) = (layout.positions(1).start, layout.dofs(1).start);
    let m = &sc.system.mass.m;
    if layout.dim == 2 {
        let j = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, m[vo + 2]));
        return (j, Vector3::new(0.0, 0.0, sc.state.v[vo + 2]));
    }
    let q = quaternion(&sc.state.x[xo + 3..xo + 7]);
    let rot = q.to_rotation_matrix().into_inner();
    let j = rot * Matrix3::from_diagonal(&Vector3::new(m[vo + 3], m[vo + 4], m[vo + 5])) * rot.transpose();
    let w = q * Vector3::new(sc.state.v[vo + 3], sc.state.v[vo + 4], sc.state.v[vo + 5]);
    (j, w)
}

fn v3(s: &[f64], d: usize) -> Vector3<f64> {
    let mut a = Vector3::zeros();
    for k in 0..d {
        a[k] = s[k];
    }
    a
}

#[test]
fn a_particle_body_contact_gets_the_course_impulse_through_the_qp_and_the_simple_response() {
    let mut r = common::fd::rng(21);
    for dim in [2, 3] {
        let shapes: [(&str, bool); 2] = if dim == 3 {
            [
                ("shape = \"box\"\nsize = [0.6, 0.4, 0.5]", false),
                ("shape = \"sphere\"\nradius = 0.3", true),
            ]
        } else {
            [
                ("shape = \"rectangle\"\nsize = [0.6, 0.4]", false),
                ("shape = \"disk\"\nradius = 0.3", true),
            ]
        };
        for (shape, round) in shapes {
            for trial in 0..20 {
                let e = [0.0, 0.5, 1.0][trial % 3];
                let method = ["qp", "simple"][trial % 2];
                let mut sc = particle_and_body(dim, shape, e);
                let n = place_on_surface(&mut sc, round, &mut r);
                let d = dim;
                let (jw, w) = world_inertia(&sc);
                let bo = sc.system.layout.positions(1).start;
                let bv = sc.system.layout.dofs(1).start;
                let (p, c) = (v3(&sc.state.x, d), v3(&sc.state.x[bo..], d));
                let (vp, vs) = (v3(&sc.state.v, d), v3(&sc.state.v[bv..], d));
                let (j, vp1, vs1, w1) = course_impulse(e, (0.7, 1.3), jw, p, c, n, (vp, vs, w));
                assert!(j > 0.0);
                // the rigid module's own impulse agrees too
                let mut v_imp = sc.state.v.clone();
                let col = stiffbench::rigid::impulse::Collision {
                    particle: 0,
                    body: 1,
                    normal: [n.x, n.y, n.z],
                    restitution: e,
                };
                stiffbench::rigid::impulse::apply(
                    &sc.system.layout,
                    &sc.system.mass,
                    &sc.state.x,
                    &mut v_imp,
                    &col,
                );
                resolve_once(&mut sc, method, 1.0);
                let (_, w_after) = world_inertia(&sc);
                let label = format!("{dim}D {shape} {method} e = {e} trial {trial}");
                let err = (v3(&sc.state.v, d) - vp1).norm()
                    + (v3(&sc.state.v[bv..], d) - vs1).norm()
                    + (w_after - w1).norm();
                assert!(err < 1e-8, "{label}: off the course's impulse by {err:.3e}");
                let err_imp = sc
                    .state
                    .v
                    .iter()
                    .zip(&v_imp)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(err_imp < 1e-8, "{label}: off rigid::impulse by {err_imp:.3e}");
            }
        }
    }
}

#[test]
fn a_spheres_rebound_goes_to_e_squared_h() {
    for method in ["qp", "simple"] {
        for e in [0.9, 0.7, 0.5] {
            for integrator in ["symplectic-euler", "velocity-verlet"] {
                let sc = load(&format!(
                    "dim = 3\ngravity = [0.0, 0.0, -{G}]\n[contact]\nmethod = \"{method}\"\n\
                     [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = {e}\n\
                     [[body]]\nshape = \"sphere\"\nradius = 0.1\nmass = 1.0\nx = [0.0, 0.0, 1.1]\n"
                ));
                let (h, h0) = (1e-4, 1.0);
                let t_fall = (2.0 * h0 / G).sqrt();
                let mut apex = 0.0f64;
                let mut t = 0.0;
                steps(
                    &sc,
                    integrator,
                    h,
                    ((t_fall * (1.0 + 2.0 * e) - 0.01) / h) as usize,
                    |s| {
                        t += h;
                        if t > t_fall + 0.01 {
                            apex = apex.max(s.x[2] - 0.1);
                        }
                    },
                );
                let want = e * e * h0;
                assert!(
                    (apex - want).abs() < 2e-3 * want,
                    "{method} {integrator} e = {e}: rebound {apex}, closed form {want}"
                );
            }
        }
    }
}

fn resting_box(q: [f64; 4], mu: f64) -> Scene {
    load(&format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n\
         [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = 0.5\nfriction = {mu}\n\
         [[body]]\nshape = \"box\"\nsize = [0.4, 0.3, 0.2]\nmass = 2.0\nx = [0.1, -0.2, 0.1]\nq = [{}, {}, {}, {}]\n",
        q[0], q[1], q[2], q[3]
    ))
}

#[test]
fn a_box_at_rest_on_a_plane_stays_at_rest_under_several_integrators() {
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
    for integrator in [
        "symplectic-euler",
        "velocity-verlet",
        "implicit-euler",
        "implicit-midpoint",
        "bdf2",
        "rk4",
        "rigid-splitting",
    ] {
        for (q, mu) in [([1.0, 0.0, 0.0, 0.0], 0.5), ([yaw.w, yaw.i, yaw.j, yaw.k], 0.0)] {
            let sc = resting_box(q, mu);
            let x0 = sc.state.x.clone();
            let mut worst = (0.0f64, 0.0f64);
            let s = steps(&sc, integrator, 0.01, 500, |s| {
                let dx =
                    s.x.iter()
                        .zip(&x0)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                let dv = s.v.iter().map(|a| a.abs()).fold(0.0, f64::max);
                worst = (worst.0.max(dx), worst.1.max(dv));
            });
            assert!(
                worst.0 < 1e-9 && worst.1 < 1e-9,
                "{integrator} mu = {mu}: moved {:.3e} m, speed {:.3e} (t = {})",
                worst.0,
                worst.1,
                s.t
            );
        }
    }
}

#[test]
fn a_sliding_box_stops_after_v0_squared_over_2_mu_g() {
    let (v0, mu) = (1.0, 0.3);
    let stop = v0 * v0 / (2.0 * mu * G);
    for integrator in ["symplectic-euler", "implicit-euler", "velocity-verlet"] {
        let sc = load(&format!(
            "dim = 3\ngravity = [0.0, 0.0, -{G}]\n\
             [[plane]]\nnormal = [0.0, 0.0, 1.0]\nfriction = {mu}\n\
             [[body]]\nshape = \"box\"\nsize = [0.4, 0.3, 0.2]\nmass = 2.0\nx = [0.0, 0.0, 0.1]\nv = [{v0}, 0.0, 0.0]\n"
        ));
        let h = 1e-3;
        let mut z_worst = 0.0f64;
        let s = steps(&sc, integrator, h, 1000, |s| {
            z_worst = z_worst.max((s.x[2] - 0.1).abs())
        });
        assert!(
            (s.x[0] - stop).abs() < 1e-3,
            "{integrator}: stopped at {}, closed form {stop}",
            s.x[0]
        );
        let speed = s.v.iter().map(|a| a.abs()).fold(0.0, f64::max);
        assert!(speed < 1e-9, "{integrator}: still moving at {speed:.3e}");
        assert!(
            z_worst < 1e-4 && s.x[1].abs() < 1e-9,
            "{integrator}: lifted {z_worst:.3e}, sideways {}",
            s.x[1]
        );
        let turned = (s.x[3] - 1.0)
            .abs()
            .max(s.x[4].abs())
            .max(s.x[5].abs())
            .max(s.x[6].abs());
        assert!(turned < 1e-4, "{integrator}: turned by {turned:.3e}");
    }
}

#[test]
fn a_tilted_box_dropped_on_a_corner_turns_by_the_corner_impulse() {
    let mut r = common::fd::rng(31);
    for (method, e) in [("qp", 0.5), ("simple", 0.5), ("qp", 0.0), ("simple", 1.0)] {
        let q = UnitQuaternion::from_euler_angles(0.5, 0.3, 0.2);
        let sc0 = load(&format!(
            "dim = 3\n[contact]\nmethod = \"{method}\"\n\
             [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = {e}\n\
             [[body]]\nshape = \"box\"\nsize = [0.4, 0.3, 0.2]\nmass = 2.0\nx = [0.0, 0.0, 1.0]\nq = [{}, {}, {}, {}]\n",
            q.w, q.i, q.j, q.k
        ));
        let mut sc = sc0;
        let (layout, v) = (&sc.system.layout, vec![0.0; 6]);
        // the lowest corner exactly on the plane
        let lowest = (0..8)
            .map(|k| {
                (
                    k,
                    sc.system
                        .contacts
                        .body_row(layout, BodySource::Obstacle(0, 0, k), &sc.state.x, &v)
                        .phi,
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        sc.state.x[2] -= lowest.1 + 1e-12;
        sc.state.v[..3].copy_from_slice(&[0.3, -0.2, -2.0]);
        sc.state.v[3..6].copy_from_slice(&[r.random_range(-1.0..1.0), 0.5, -0.4]);
        let row = sc.system.contacts.body_row(
            &sc.system.layout,
            BodySource::Obstacle(0, 0, lowest.0),
            &sc.state.x,
            &v,
        );
        let pose = stiffbench::rigid::collider::Pose::of(&sc.system.layout, 0, &sc.state.x);
        let (jw, w) = world_inertia_body0(&sc);
        let c = v3(&sc.state.x, 3);
        let p = {
            // the corner's world position (the row's point)
            let mut best = (f64::INFINITY, Vector3::zeros());
            for k in 0..8 {
                let s = |b: usize| if k >> b & 1 == 0 { -1.0 } else { 1.0 };
                let w = Vector3::from(pose.to_world(&[0.2 * s(0), 0.15 * s(1), 0.1 * s(2)]));
                if w.z < best.0 {
                    best = (w.z, w);
                }
            }
            best.1
        };
        assert!(p.z.abs() < 2e-12 && row.phi.abs() < 2e-12);
        let n = Vector3::z();
        let vc = v3(&sc.state.v, 3);
        let lever = p - c;
        let jinv = jw.try_inverse().unwrap();
        let rn = lever.cross(&n);
        let un = (vc + w.cross(&lever)).dot(&n);
        let j = -(1.0 + e) * un / (1.0 / 2.0 + rn.dot(&(jinv * rn)));
        let l_contact = |vv: Vector3<f64>, ww: Vector3<f64>| (c - p).cross(&(vv * 2.0)) + jw * ww;
        let l0 = l_contact(vc, w);
        resolve_once(&mut sc, method, 1.0);
        let (_, w1) = world_inertia_body0(&sc);
        let v1 = v3(&sc.state.v, 3);
        let label = format!("{method} e = {e}");
        assert!(
            (v1 - (vc + n * j / 2.0)).norm() < 1e-9,
            "{label}: centre velocity {v1} against {}",
            vc + n * j / 2.0
        );
        assert!(
            (w1 - (w + jinv * lever.cross(&(n * j)))).norm() < 1e-9,
            "{label}: omega {w1}"
        );
        // the angular momentum about the contact point is unchanged by an impulse through it, and
        // about the centre it changes by r x I
        assert!(
            (l_contact(v1, w1) - l0).norm() < 1e-9,
            "{label}: L about the corner changed"
        );
        assert!((jw * (w1 - w) - lever.cross(&(n * j))).norm() < 1e-9);
        assert!((w1 - w).norm() > 0.1, "{label}: the box did not turn");
        let un1 = (v1 + w1.cross(&lever)).dot(&n);
        assert!(
            (un1 + e * un).abs() < 1e-9,
            "{label}: corner speed {un1} against {}",
            -e * un
        );
    }
}

fn world_inertia_body0(sc: &Scene) -> (Matrix3<f64>, Vector3<f64>) {
    let m = &sc.system.mass.m;
    let q = quaternion(&sc.state.x[3..7]);
    let rot = q.to_rotation_matrix().into_inner();
    let j = rot * Matrix3::from_diagonal(&Vector3::new(m[3], m[4], m[5])) * rot.transpose();
    (j, q * Vector3::new(sc.state.v[3], sc.state.v[4], sc.state.v[5]))
}

#[test]
fn two_equal_spheres_in_a_head_on_elastic_collision_exchange_velocities() {
    for method in ["qp", "simple"] {
        for integrator in ["symplectic-euler", "rk4", "implicit-euler"] {
            let sc = load(&format!(
                "dim = 3\n[contact]\nmethod = \"{method}\"\nbodies = {{ restitution = 1.0 }}\n\
                 [[body]]\nshape = \"sphere\"\nradius = 0.1\nmass = 1.5\nx = [-0.5, 0.0, 0.0]\nv = [1.0, 0.0, 0.0]\nomega = [0.0, 0.0, 2.0]\n\
                 [[body]]\nshape = \"sphere\"\nradius = 0.1\nmass = 1.5\nx = [0.3, 0.0, 0.0]\n"
            ));
            let s = steps(&sc, integrator, 1e-3, 1000, |_| {});
            let (a, b) = (&s.v[0..3], &s.v[6..9]);
            let label = format!("{method} {integrator}");
            assert!(a.iter().all(|x| x.abs() < 1e-9), "{label}: first {a:?}");
            assert!(
                (b[0] - 1.0).abs() < 1e-9 && b[1].abs() < 1e-9 && b[2].abs() < 1e-9,
                "{label}: second {b:?}"
            );
            // no friction: the spins are untouched
            assert!(
                (s.v[5] - 2.0).abs() < 1e-9 && s.v[9..12].iter().all(|x| x.abs() < 1e-12),
                "{label}: spins {:?}",
                s.v
            );
        }
    }
}

/// A random touching configuration (each contact 1e-12 m deep, approaching): `kind` 0 a turned
/// box on its lowest corner, 1 a box flat on the plane (four contacts), 2 a sphere on a sphere,
/// 3 a particle on the box's +x face, 4 a sphere on the box's +x face.
fn touching(kind: usize, method: &str, e: f64, mu: f64, r: &mut impl Rng) -> Scene {
    let mut sc = load(&format!(
        "dim = 3\n[contact]\nmethod = \"{method}\"\nbodies = {{ restitution = {e}, friction = {mu} }}\n\
         [[particle]]\nx = [5.0, 5.0, 5.0]\nmass = 0.3\n\
         [[plane]]\nnormal = [0.0, 0.0, 1.0]\nrestitution = {e}\nfriction = {mu}\n\
         [[body]]\nshape = \"box\"\nsize = [0.4, 0.3, 0.2]\nmass = 1.0\nx = [0.0, 0.0, 2.0]\n\
         [[body]]\nshape = \"sphere\"\nradius = 0.15\nmass = 2.0\nx = [3.0, 0.0, 2.0]\n\
         [[body]]\nshape = \"sphere\"\nradius = 0.1\nmass = 0.5\nx = [-3.0, 0.0, 2.0]\n"
    ));
    let layout = sc.system.layout.clone();
    for v in sc.state.v.iter_mut() {
        *v = r.random_range(-2.0..2.0);
    }
    let (x, v) = (&mut sc.state.x, &mut sc.state.v);
    let (bx, sx, tx) = (
        layout.positions(1).start,
        layout.positions(2).start,
        layout.positions(3).start,
    );
    let (bv, tv) = (layout.dofs(1).start, layout.dofs(3).start);
    match kind {
        0 | 1 => {
            let q = if kind == 0 {
                random_q(r)
            } else {
                [1.0, 0.0, 0.0, 0.0]
            };
            x[bx + 3..bx + 7].copy_from_slice(&q);
            let set = &sc.system.contacts;
            let zero = vec![0.0; layout.nv()];
            let low = (0..8)
                .map(|k| set.body_row(&layout, BodySource::Obstacle(0, 0, k), x, &zero).phi)
                .fold(f64::INFINITY, f64::min);
            x[bx + 2] -= low + 1e-12;
            v[bv + 2] = -1.0 - v[bv + 2].abs();
        }
        2 => {
            let u = Vector3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            )
            .normalize();
            for k in 0..3 {
                x[tx + k] = x[sx + k] + u[k] * (0.25 - 1e-12);
                v[tv + k] -= 8.0 * u[k];
            }
        }
        _ => {
            x[bx + 3..bx + 7].copy_from_slice(&random_q(r));
            let pose = stiffbench::rigid::collider::Pose::of(&layout, 1, x);
            let rad = if kind == 3 { 0.0 } else { 0.1 };
            let local = [
                0.2 + rad - 1e-12,
                r.random_range(-0.14..0.14),
                r.random_range(-0.09..0.09),
            ];
            let p = pose.to_world(&local);
            let n = pose.dir_to_world(&[1.0, 0.0, 0.0]);
            let (po, pv) = if kind == 3 { (0, 0) } else { (tx, tv) };
            x[po..po + 3].copy_from_slice(&p[..3]);
            for k in 0..3 {
                v[pv + k] -= 8.0 * n[k];
            }
        }
    }
    sc
}

#[test]
fn kinetic_energy_never_rises_in_a_contact_with_e_at_most_one() {
    let mut r = common::fd::rng(41);
    for trial in 0..150 {
        let kind = trial % 5;
        // Newton's restitution with Coulomb friction can gain energy at an eccentric impact
        // (Kane's paradox; measured here: e = 1, mu = 1 on a box corner, +1.3 %): frictional
        // contacts are checked at e = 0, frictionless ones at every e <= 1
        let mu = [0.0, 0.4, 1.0][trial % 3];
        let e = if mu > 0.0 {
            0.0
        } else if trial % 7 == 0 {
            1.0
        } else {
            r.random_range(0.0..1.0)
        };
        let method = ["qp", "simple"][(trial / 5) % 2];
        let mut sc = touching(kind, method, e, mu, &mut r);
        let before = sc.system.mass.kinetic(&sc.state.v);
        let v_before = sc.state.v.clone();
        resolve_once(&mut sc, method, 1.0);
        let after = sc.system.mass.kinetic(&sc.state.v);
        let label = format!("trial {trial} kind {kind} {method} e = {e} mu = {mu}");
        assert!(sc.state.v != v_before, "{label}: no contact");
        assert!(after <= before * (1.0 + 1e-9), "{label}: {before} -> {after}");
        if e == 1.0 && mu == 0.0 && kind != 1 {
            assert!(
                (after - before).abs() < 1e-8 * before,
                "{label}: elastic, {before} -> {after}"
            );
        }
    }
}

#[test]
fn bad_body_contact_keys_name_the_key() {
    for (bad, key) in [
        ("bodies = 3", "contact.bodies"),
        ("bodies = { restitution = 2.0 }", "contact.bodies.restitution"),
        ("bodies = { friction = -1.0 }", "contact.bodies.friction"),
        ("bodies = { stiction = 1.0 }", "contact.bodies.stiction"),
    ] {
        let text = format!(
            "dim = 3\n[contact]\n{bad}\n[[body]]\nshape = \"sphere\"\nradius = 0.1\nmass = 1.0\nx = [0.0, 0.0, 0.0]\n"
        );
        let err = stiffbench::scene::load_str(&text, "t.toml", &[])
            .err()
            .unwrap_or_else(|| panic!("{bad} accepted"));
        assert_eq!(err.key, key, "{bad}: {err}");
    }
}
