//! Finite-difference checks of every rigid-body term (issue 13): the body-point spring between
//! bodies, particles and anchors (force = -grad U, -dPsi/dv, exact `dfdx`, `dfdv`; the projected
//! blocks symmetric negative semi-definite), body gravity, linear and angular drag, and the
//! gyroscopic torque, on random and degenerate configurations in 2D and 3D.
//!
//! Positions of a rigid body live on a manifold (the quaternion), so every difference in `x` is
//! taken along the layout's own tangent map: `x (+) eps e_j` is [`Layout::advance`] by the unit
//! velocity `e_j` for a time `eps` (the body-frame rotation `R exp([eps e_j]x)`), the same
//! perturbation the Jacobians are defined against.

mod common;

use common::fd::{assert_close, assert_psd, jacobians, rand_vec, rng, vec_as_mat};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use stiffbench::model::{Force, Stiffness};
use stiffbench::rigid::drag::BodyDrag;
use stiffbench::rigid::gravity::BodyGravity;
use stiffbench::rigid::gyroscopic::GyroscopicTorque;
use stiffbench::rigid::point::Attach;
use stiffbench::rigid::spring::{BodySprings, PointSpring};
use stiffbench::state::{BodyKind, Layout};

/// `x (+) s e_j`.
fn moved(l: &Layout, x: &[f64], j: usize, s: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    let mut dv = vec![0.0; l.nv()];
    dv[j] = 1.0;
    l.advance(&mut y, &dv, s);
    y
}

fn force(term: &dyn Force, x: &[f64], v: &[f64]) -> DVector<f64> {
    common::fd::force(term, 0.0, x, v)
}

/// Central differences of the force along the tangent directions of `x`.
fn fd_dfdx(term: &dyn Force, l: &Layout, x: &[f64], v: &[f64], h: f64) -> DMatrix<f64> {
    let n = l.nv();
    let mut m = DMatrix::zeros(n, n);
    for j in 0..n {
        let col = (force(term, &moved(l, x, j, h), v) - force(term, &moved(l, x, j, -h), v)) / (2.0 * h);
        m.set_column(j, &col);
    }
    m
}

fn fd_dfdv(term: &dyn Force, x: &[f64], v: &[f64], h: f64) -> DMatrix<f64> {
    common::fd::fd_dfdv(term, 0.0, x, v, h)
}

/// `dU` along the tangent directions.
fn fd_gradient(term: &dyn Force, l: &Layout, x: &[f64], h: f64) -> DVector<f64> {
    DVector::from_fn(l.nv(), |j, _| {
        (term.potential(&moved(l, x, j, h)).unwrap() - term.potential(&moved(l, x, j, -h)).unwrap())
            / (2.0 * h)
    })
}

fn fd_dissipation_gradient(term: &dyn Force, x: &[f64], v: &[f64], h: f64) -> DVector<f64> {
    DVector::from_fn(v.len(), |j, _| {
        let (mut vp, mut vm) = (v.to_vec(), v.to_vec());
        vp[j] += h;
        vm[j] -= h;
        (term.dissipation(0.0, x, &vp).unwrap() - term.dissipation(0.0, x, &vm).unwrap()) / (2.0 * h)
    })
}

/// `particles` particles then `bodies` rigid bodies in `dim` dimensions, at a random state
/// (random unit quaternions; `still` zeroes every velocity).
fn random_state(
    dim: usize,
    particles: usize,
    bodies: usize,
    seed: u64,
    still: bool,
) -> (Layout, Vec<f64>, Vec<f64>) {
    let mut l = Layout::particles(dim, vec![false; particles]);
    for _ in 0..bodies {
        l.push_rigid(false);
    }
    let mut r = rng(seed);
    let mut x = rand_vec(&mut r, l.nx(), -1.0, 1.0);
    let mut v = if still {
        vec![0.0; l.nv()]
    } else {
        rand_vec(&mut r, l.nv(), -2.0, 2.0)
    };
    for b in 0..l.n_bodies() {
        if l.kind(b) == BodyKind::Rigid {
            let q = l.positions(b).start + 3;
            let n: f64 = x[q..q + 4].iter().map(|c| c * c).sum::<f64>().sqrt();
            x[q..q + 4].iter_mut().for_each(|c| *c /= n);
        }
    }
    if still {
        v.iter_mut().for_each(|c| *c = 0.0);
    }
    (l, x, v)
}

fn point(r: &mut impl Rng, body: usize, dim: usize) -> Attach {
    let mut at = [0.0; 3];
    for c in at.iter_mut().take(dim) {
        *c = r.random_range(-0.5..0.5);
    }
    Attach::Body { body, at }
}

/// Checks a spring term: exact Jacobians against differences, force against the potential's and
/// dissipation's gradients, projected blocks symmetric negative semi-definite.
fn check_springs(label: &str, l: &Layout, springs: Vec<PointSpring>, x: &[f64], v: &[f64]) {
    let undamped: Vec<PointSpring> = springs
        .iter()
        .map(|s| PointSpring { kd: 0.0, ..s.clone() })
        .collect();
    let term = BodySprings::new(l, springs);
    let elastic = BodySprings::new(l, undamped);
    let (jx, jv) = jacobians(&term, 0.0, x, v, Stiffness::Exact);
    assert_close(
        &format!("{label} dfdx"),
        &jx,
        &fd_dfdx(&term, l, x, v, 1e-6),
        1e-6,
    );
    assert_close(&format!("{label} dfdv"), &jv, &fd_dfdv(&term, x, v, 1e-6), 1e-6);
    let f_el = force(&elastic, x, v);
    let grad_u = -fd_gradient(&elastic, l, x, 1e-6);
    if f_el.norm() > 1e-9 {
        assert_close(
            &format!("{label} -grad U"),
            &vec_as_mat(&f_el),
            &vec_as_mat(&grad_u),
            1e-6,
        );
    } else {
        // at rest length: both vanish (the difference to round-off)
        assert!(grad_u.norm() < 1e-9, "{label}: -grad U = {grad_u}");
    }
    let f_d = force(&term, x, v) - f_el;
    let grad_psi = -fd_dissipation_gradient(&term, x, v, 1e-6);
    if f_d.norm() > 0.0 {
        assert_close(
            &format!("{label} -grad Psi"),
            &vec_as_mat(&f_d),
            &vec_as_mat(&grad_psi),
            1e-6,
        );
    }
    let (px, pv) = jacobians(&term, 0.0, x, v, Stiffness::Projected);
    assert_psd(&format!("{label} -dfdx projected"), &-px);
    assert_psd(&format!("{label} -dfdv"), &-pv);
    assert!(jx.norm() > 0.0, "{label}: a zero Jacobian proves nothing");
}

/// Body-body, body-particle and body-anchor springs in 3D, with and without rest length, at 20
/// random states.
#[test]
fn body_springs_3d_match_finite_differences() {
    for seed in 0..20 {
        let (l, x, v) = random_state(3, 1, 2, seed, false);
        let mut r = rng(100 + seed);
        let springs = vec![
            PointSpring {
                a: point(&mut r, 1, 3),
                b: point(&mut r, 2, 3),
                ks: 50.0,
                kd: 0.7,
                rest: 0.3,
            },
            PointSpring {
                a: Attach::Particle(0),
                b: point(&mut r, 2, 3),
                ks: 20.0,
                kd: 0.2,
                rest: 0.0,
            },
            PointSpring {
                a: point(&mut r, 1, 3),
                b: Attach::Anchor([0.2, -0.1, 0.4]),
                ks: 10.0,
                kd: 0.5,
                rest: 0.8,
            },
        ];
        check_springs(&format!("3d seed {seed}"), &l, springs, &x, &v);
    }
}

/// The same in 2D (`theta`, `omega`: the lever `R90 R r`).
#[test]
fn body_springs_2d_match_finite_differences() {
    for seed in 0..20 {
        let (l, x, v) = random_state(2, 1, 2, seed, false);
        let mut r = rng(200 + seed);
        let springs = vec![
            PointSpring {
                a: point(&mut r, 1, 2),
                b: point(&mut r, 2, 2),
                ks: 50.0,
                kd: 0.7,
                rest: 0.3,
            },
            PointSpring {
                a: point(&mut r, 2, 2),
                b: Attach::Particle(0),
                ks: 20.0,
                kd: 0.3,
                rest: 0.0,
            },
            PointSpring {
                a: point(&mut r, 1, 2),
                b: Attach::Anchor([0.2, -0.1, 0.0]),
                ks: 10.0,
                kd: 0.5,
                rest: 0.8,
            },
        ];
        check_springs(&format!("2d seed {seed}"), &l, springs, &x, &v);
    }
}

/// Degenerate configurations: bodies at rest (no damping turn), points at the centre of mass (no
/// lever), the identity orientation, a spring at its rest length, and a zero-length spring whose
/// ends coincide (finite, zero force).
#[test]
fn body_springs_on_degenerate_configurations() {
    for dim in [2, 3] {
        let (l, mut x, v) = random_state(dim, 0, 2, 7, true);
        let qo = l.positions(0).start + dim;
        if dim == 3 {
            x[qo..qo + 4].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        }
        let centre = Attach::Body {
            body: 0,
            at: [0.0; 3],
        };
        let mut r = rng(9);
        let far = point(&mut r, 1, dim);
        let springs = vec![
            PointSpring {
                a: centre,
                b: far,
                ks: 30.0,
                kd: 0.4,
                rest: 0.5,
            },
            PointSpring {
                a: far,
                b: Attach::Anchor([0.0; 3]),
                ks: 5.0,
                kd: 0.0,
                rest: 0.0,
            },
        ];
        check_springs(&format!("{dim}d at rest"), &l, springs, &x, &v);
        // at rest length: the force vanishes, the stiffness does not
        let pa = stiffbench::rigid::point::PointState::eval(&l, &centre, &x, &v);
        let pb = stiffbench::rigid::point::PointState::eval(&l, &far, &x, &v);
        let len = (0..3).map(|k| (pa.p[k] - pb.p[k]).powi(2)).sum::<f64>().sqrt();
        let s = vec![PointSpring {
            a: centre,
            b: far,
            ks: 30.0,
            kd: 0.0,
            rest: len,
        }];
        let term = BodySprings::new(&l, s.clone());
        assert!(force(&term, &x, &v).norm() < 1e-12);
        check_springs(&format!("{dim}d at rest length"), &l, s, &x, &v);
        // coincident ends of a spring with rest length: finite everywhere
        let same = vec![PointSpring {
            a: centre,
            b: Attach::Anchor([x[0], x[1], if dim == 3 { x[2] } else { 0.0 }]),
            ks: 30.0,
            kd: 1.0,
            rest: 0.5,
        }];
        let term = BodySprings::new(&l, same);
        let (jx, jv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
        assert!(force(&term, &x, &v).iter().all(|c| c.is_finite()));
        assert!(common::fd::all_finite(&jx) && common::fd::all_finite(&jv));
    }
}

/// Gravity on body centres: `f = -grad U`, no Jacobian (a constant force: its differences vanish).
#[test]
fn body_gravity_is_minus_the_gradient_of_its_potential() {
    for dim in [2, 3] {
        let (l, x, v) = random_state(dim, 0, 2, 11, false);
        let b: Vec<_> = (0..2)
            .map(|b| (l.positions(b).start, l.dofs(b).start, 1.5 + b as f64))
            .collect();
        let term = BodyGravity::new(dim, [0.3, -9.81, if dim == 3 { 1.2 } else { 0.0 }], b);
        let f = force(&term, &x, &v);
        assert_close(
            "gravity",
            &vec_as_mat(&f),
            &vec_as_mat(&-fd_gradient(&term, &l, &x, 1e-6)),
            1e-8,
        );
        assert!(fd_dfdx(&term, &l, &x, &v, 1e-6).norm() < 1e-9 * f.norm());
        assert!(term.jacobian().is_none());
    }
}

/// Linear and angular drag: `dfdv` and `-dPsi/dv` against differences.
#[test]
fn body_drag_matches_finite_differences() {
    for dim in [2, 3] {
        let (l, x, v) = random_state(dim, 1, 2, 13, false);
        let (lin, ang) = if dim == 3 { (3, 3) } else { (2, 1) };
        let b = (1..3)
            .map(|b| (l.dofs(b).start, lin, ang, 0.3 * b as f64, 0.05 * b as f64))
            .collect();
        let term = BodyDrag::new(b);
        let (jx, jv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
        assert_close("drag dfdv", &jv, &fd_dfdv(&term, &x, &v, 1e-6), 1e-8);
        assert!(jx.norm() == 0.0 && fd_dfdx(&term, &l, &x, &v, 1e-6).norm() == 0.0);
        let f = force(&term, &x, &v);
        assert_close(
            "drag -grad Psi",
            &vec_as_mat(&f),
            &vec_as_mat(&-fd_dissipation_gradient(&term, &x, &v, 1e-6)),
            1e-8,
        );
        // the particle is untouched
        assert!(f.rows(0, dim).norm() == 0.0);
    }
}

/// The gyroscopic torque `-Omega x J Omega`: its `dfdv` (not symmetric) against differences, no
/// work (`Omega . f = 0`), zero for a spin about a principal axis and for a symmetric body.
#[test]
fn gyroscopic_torque_matches_finite_differences_and_does_no_work() {
    for seed in 0..10 {
        let (l, x, v) = random_state(3, 1, 2, 300 + seed, false);
        let j = [[0.1, 0.25, 0.4], [1.0, 1.0, 3.0]];
        let b = (1..3).map(|b| (l.dofs(b).start + 3, j[b - 1])).collect();
        let term = GyroscopicTorque::new(b, true);
        let (_, jv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
        assert_close(
            &format!("gyro seed {seed}"),
            &jv,
            &fd_dfdv(&term, &x, &v, 1e-6),
            1e-7,
        );
        assert!(
            (&jv - jv.transpose()).norm() > 1e-6,
            "the gyroscopic Jacobian is not symmetric"
        );
        let f = force(&term, &x, &v);
        assert!(
            f.dot(&DVector::from_column_slice(&v)).abs()
                < 1e-13 * f.norm() * DVector::from_column_slice(&v).norm()
        );
        assert!(f.norm() > 0.0);
    }
    let w = [0.0, 2.0, 0.0];
    assert_eq!(GyroscopicTorque::torque(&w, &[0.1, 0.2, 0.3]), [0.0; 3]);
    let t = GyroscopicTorque::torque(&[0.3, -0.5, 2.0], &[1.0, 1.0, 3.0]);
    assert!(t[2].abs() < 1e-15 && t[0].abs() > 0.1);
    let explicit = GyroscopicTorque::new(vec![(3, [0.1, 0.2, 0.3])], false);
    assert!(explicit.jacobian().is_none());
}
