//! The particle-body collision impulse (`stiffbench::rigid::impulse`) against the course's formula
//! `j = -(1+e) (v_p - v_s).n / (1/m_p + 1/m_s + (r_s x n)^2 / J_s)` in 2D and its 3D form with the
//! world inertia tensor `R J R^T` (inverted here by nalgebra), and against the laws it must keep:
//! the relative normal velocity becomes `-e` times itself, linear momentum and angular momentum
//! about the origin are conserved, kinetic energy too when `e = 1`; separating pairs get nothing.

mod common;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::Rng;
use stiffbench::rigid::impulse::{apply, Collision};
use stiffbench::state::{Layout, Mass};

struct Case {
    layout: Layout,
    mass: Mass,
    x: Vec<f64>,
    v: Vec<f64>,
}

/// One particle of mass `mp` then one body of mass `ms` and moments `j` in `dim` dimensions.
fn case(dim: usize, mp: f64, ms: f64, j: [f64; 3], x: Vec<f64>, v: Vec<f64>) -> Case {
    let mut layout = Layout::particles(dim, vec![false]);
    layout.push_rigid(false);
    let mut mass = Mass::particles(dim, &[mp], &[false]);
    let entries: Vec<f64> = if dim == 3 {
        vec![ms, ms, ms, j[0], j[1], j[2]]
    } else {
        vec![ms, ms, j[2]]
    };
    for m in entries {
        mass.m.push(m);
        mass.inv_m.push(1.0 / m);
    }
    Case { layout, mass, x, v }
}

/// (linear momentum, angular momentum about the origin, kinetic energy).
fn laws(c: &Case) -> (Vector3<f64>, Vector3<f64>, f64) {
    let d = c.layout.dim;
    let (mp, ms) = (c.mass.m[0], c.mass.m[d]);
    let v3 = |s: &[f64]| {
        if d == 3 {
            Vector3::new(s[0], s[1], s[2])
        } else {
            Vector3::new(s[0], s[1], 0.0)
        }
    };
    let (p, vp) = (v3(&c.x[..d]), v3(&c.v[..d]));
    let (cs, vs) = (v3(&c.x[d..2 * d]), v3(&c.v[d..2 * d]));
    let spin = if d == 3 {
        let q = stiffbench::state::quaternion(&c.x[6..10]);
        q * Vector3::new(c.mass.m[6] * c.v[6], c.mass.m[7] * c.v[7], c.mass.m[8] * c.v[8])
    } else {
        Vector3::new(0.0, 0.0, c.mass.m[4] * c.v[4])
    };
    let lin = vp * mp + vs * ms;
    let ang = p.cross(&vp) * mp + cs.cross(&vs) * ms + spin;
    (lin, ang, c.mass.kinetic(&c.v))
}

/// The relative normal velocity `(v_p - v - omega x r).n` (world omega `w`).
fn normal_speed(
    p: Vector3<f64>,
    vp: Vector3<f64>,
    cs: Vector3<f64>,
    vs: Vector3<f64>,
    w: Vector3<f64>,
    n: Vector3<f64>,
) -> f64 {
    (vp - vs - w.cross(&(p - cs))).dot(&n)
}

#[test]
fn the_2d_impulse_is_the_course_formula_and_keeps_the_laws() {
    let mut r = common::fd::rng(5);
    for trial in 0..50 {
        let e = [0.0, 0.4, 1.0][trial % 3];
        let (mp, ms, j) = (
            r.random_range(0.1..2.0),
            r.random_range(0.5..5.0),
            r.random_range(0.05..1.0),
        );
        let p = [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)];
        let cs = [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)];
        let ang: f64 = r.random_range(0.0..std::f64::consts::TAU);
        let n = [ang.cos(), ang.sin()];
        let v: Vec<f64> = (0..5).map(|_| r.random_range(-2.0..2.0)).collect();
        let mut c = case(2, mp, ms, [0.0, 0.0, j], vec![p[0], p[1], cs[0], cs[1], 0.3], v);
        let w = Vector3::new(0.0, 0.0, c.v[4]);
        let pv = |a: &[f64]| Vector3::new(a[0], a[1], 0.0);
        let nn = pv(&n);
        let u = normal_speed(pv(&p), pv(&c.v[..2]), pv(&cs), pv(&c.v[2..4]), w, nn);
        let before = laws(&c);
        let got = apply(
            &c.layout,
            &c.mass,
            &c.x.clone(),
            &mut c.v,
            &Collision {
                particle: 0,
                body: 1,
                normal: [n[0], n[1], 0.0],
                restitution: e,
            },
        );
        if u >= 0.0 {
            assert_eq!(got, 0.0);
            continue;
        }
        let rxn = (p[0] - cs[0]) * n[1] - (p[1] - cs[1]) * n[0];
        let want = -(1.0 + e) * u / (1.0 / mp + 1.0 / ms + rxn * rxn / j);
        assert!((got - want).abs() < 1e-12 * want.abs(), "j {got} against {want}");
        let w1 = Vector3::new(0.0, 0.0, c.v[4]);
        let u1 = normal_speed(pv(&p), pv(&c.v[..2]), pv(&cs), pv(&c.v[2..4]), w1, nn);
        assert!(
            (u1 + e * u).abs() < 1e-12 * u.abs().max(1.0),
            "u1 {u1} against {}",
            -e * u
        );
        let after = laws(&c);
        assert!((after.0 - before.0).norm() < 1e-12 && (after.1 - before.1).norm() < 1e-12);
        if e == 1.0 {
            assert!((after.2 - before.2).abs() < 1e-12 * before.2);
        } else {
            assert!(after.2 < before.2);
        }
    }
}

#[test]
fn the_3d_impulse_uses_the_world_inertia_and_keeps_the_laws() {
    let mut r = common::fd::rng(6);
    let mut hits = 0;
    for trial in 0..50 {
        let e = [0.0, 0.7, 1.0][trial % 3];
        let (mp, ms) = (r.random_range(0.1..2.0), r.random_range(0.5..5.0));
        let jm = [
            r.random_range(0.05..1.0),
            r.random_range(0.05..1.0),
            r.random_range(0.05..1.0),
        ];
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(
            r.random_range(-2.0..2.0),
            r.random_range(-2.0..2.0),
            r.random_range(-2.0..2.0),
        ));
        let p = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        );
        let cs = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        );
        let n = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        let v: Vec<f64> = (0..9).map(|_| r.random_range(-2.0..2.0)).collect();
        let x = vec![p.x, p.y, p.z, cs.x, cs.y, cs.z, q.w, q.i, q.j, q.k];
        let mut c = case(3, mp, ms, jm, x.clone(), v);
        let world = |v: &[f64]| q * Vector3::new(v[6], v[7], v[8]);
        let v3 = |a: &[f64]| Vector3::new(a[0], a[1], a[2]);
        let u = normal_speed(p, v3(&c.v[..3]), cs, v3(&c.v[3..6]), world(&c.v), n);
        let before = laws(&c);
        let got = apply(
            &c.layout,
            &c.mass,
            &x,
            &mut c.v,
            &Collision {
                particle: 0,
                body: 1,
                normal: n.into(),
                restitution: e,
            },
        );
        if u >= 0.0 {
            assert_eq!(got, 0.0);
            continue;
        }
        hits += 1;
        let rot = q.to_rotation_matrix().into_inner();
        let j_world = rot * Matrix3::from_diagonal(&Vector3::from(jm)) * rot.transpose();
        let rn = (p - cs).cross(&n);
        let want = -(1.0 + e) * u / (1.0 / mp + 1.0 / ms + rn.dot(&(j_world.try_inverse().unwrap() * rn)));
        assert!((got - want).abs() < 1e-10 * want.abs(), "j {got} against {want}");
        let u1 = normal_speed(p, v3(&c.v[..3]), cs, v3(&c.v[3..6]), world(&c.v), n);
        assert!(
            (u1 + e * u).abs() < 1e-12 * u.abs().max(1.0),
            "u1 {u1} against {}",
            -e * u
        );
        let after = laws(&c);
        assert!(
            (after.0 - before.0).norm() < 1e-12 && (after.1 - before.1).norm() < 1e-11,
            "{before:?} {after:?}"
        );
        if e == 1.0 {
            assert!((after.2 - before.2).abs() < 1e-12 * before.2);
        } else {
            assert!(after.2 < before.2);
        }
    }
    assert!(hits > 10, "{hits}");
}
