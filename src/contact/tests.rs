//! Unit tests of the contact conditions and rows: finite differences of the gaps on random
//! configurations, the rows against the hand-made formulas they replace (bit for bit), the choice
//! at coincident points and at a sphere's centre, and layouts with a rigid body after the particles.

use super::*;
use crate::constraint::distance::Distance;
use crate::constraint::ConstraintSet;
use crate::model::Condition;
use crate::state::{Layout, Mass, ParticleCoords};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(9)
}

fn random(r: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| r.random_range(-scale..scale)).collect()
}

/// Checks `jac` and the Hessian of the one-row condition `c` against central differences at `xl`.
fn check_fd(label: &str, c: &dyn Condition, xl: &[f64]) {
    let k = xl.len();
    let eval = |x: &[f64]| {
        let (mut v, mut j) = ([0.0], [0.0; 6]);
        c.eval(x, &mut v, &mut j[..k]);
        (v[0], j)
    };
    let (_, jac) = eval(xl);
    let mut hess = [0.0; 36];
    c.hessian(xl, 0, &mut hess[..k * k]);
    let eps = 1e-6;
    for i in 0..k {
        let (mut xp, mut xm) = (xl.to_vec(), xl.to_vec());
        xp[i] += eps;
        xm[i] -= eps;
        let ((cp, jp), (cm, jm)) = (eval(&xp), eval(&xm));
        let fd = (cp - cm) / (2.0 * eps);
        assert!(
            (fd - jac[i]).abs() < 1e-7,
            "{label}: dC/dx[{i}] = {} by FD, {} by jac",
            fd,
            jac[i]
        );
        for j in 0..k {
            let fd = (jp[j] - jm[j]) / (2.0 * eps);
            let h = hess[j * k + i];
            assert!(
                (fd - h).abs() < 1e-5 * (1.0 + h.abs()),
                "{label}: H[{j},{i}] = {fd} by FD, {h}"
            );
        }
    }
}

fn limit(parts: [usize; 2], n_parts: usize, anchor: [f64; 3], min: Option<f64>, max: Option<f64>) -> Limit {
    Limit {
        parts,
        n_parts,
        anchor,
        min,
        max,
        restitution: 0.3,
    }
}

fn shapes() -> Vec<Shape> {
    let n = [1.0f64, 2.0, 2.0];
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    vec![
        Shape::Plane {
            normal: [n[0] / l, n[1] / l, n[2] / l],
            offset: -0.2,
        },
        Shape::Sphere {
            centre: [0.1, -0.2, 0.3],
            radius: 0.5,
            inside: false,
        },
        Shape::Sphere {
            centre: [0.1, -0.2, 0.3],
            radius: 2.0,
            inside: true,
        },
    ]
}

#[test]
fn obstacle_gaps_match_finite_differences() {
    let mut r = rng();
    for dim in [2, 3] {
        for shape in shapes() {
            for _ in 0..20 {
                let xl = random(&mut r, dim, 1.5);
                check_fd(
                    &format!("{shape:?} {dim}D"),
                    &ObstacleGap::new(dim, &shape, 0),
                    &xl,
                );
            }
        }
    }
}

#[test]
fn limit_gaps_match_finite_differences() {
    let mut r = rng();
    for dim in [2, 3] {
        for upper in [false, true] {
            for (np, bound) in [(2, 0.7), (1, 0.7), (2, 0.0), (1, 0.0)] {
                let b = Some(bound);
                let lim = limit([0, 1], np, [0.3, 0.1, -0.2], b, b.map(|m| m + 0.5));
                for _ in 0..20 {
                    let xl = random(&mut r, dim * np, 1.0);
                    let label = format!("limit {dim}D, {np} particles, upper {upper}, bound {bound}");
                    check_fd(&label, &LimitGap::new(dim, &lim, upper), &xl);
                }
            }
        }
    }
}

/// The limit's gap is the rigid rod's condition `l - L` (the spring's geometry), signed, at every
/// non-coincident configuration: the same numbers bit for bit.
#[test]
fn limit_gaps_are_the_rods_condition() {
    let mut r = rng();
    for dim in [2, 3] {
        for _ in 0..50 {
            let xl = random(&mut r, 2 * dim, 1.0);
            let (min, max) = (r.random_range(0.01..0.5), r.random_range(0.5..2.0));
            let lim = limit([0, 1], 2, [0.0; 3], Some(min), Some(max));
            for (upper, bound, s) in [(false, min, 1.0), (true, max, -1.0)] {
                let (mut c, mut j) = ([0.0], [0.0; 6]);
                Distance::between(dim, 0, 1, bound).eval(&xl, &mut c, &mut j[..2 * dim]);
                let (mut g, mut jg) = ([0.0], [0.0; 6]);
                LimitGap::new(dim, &lim, upper).eval(&xl, &mut g, &mut jg[..2 * dim]);
                assert_eq!(g[0].to_bits(), (s * c[0]).to_bits());
                for i in 0..2 * dim {
                    assert_eq!(jg[i].to_bits(), (s * j[i]).to_bits());
                }
            }
        }
    }
}

/// Both particles of a limit at the same place: the rod has no direction (the spring takes
/// `u = 0`, no force), but the gap pushes along the first axis, `a` to `+x` and `b` to `-x` for a
/// lower limit; `phi = -min` (or `max`), the Hessian zero, nothing NaN.
#[test]
fn a_limit_at_coincident_points_pushes_along_the_first_axis() {
    for dim in [2, 3] {
        let p = [0.25, -0.5, 0.75];
        let mut xl = [0.0; 6];
        xl[..dim].copy_from_slice(&p[..dim]);
        xl[dim..2 * dim].copy_from_slice(&p[..dim]);
        let xl = &xl[..2 * dim];
        let lim = limit([0, 1], 2, [0.0; 3], Some(0.1), Some(0.5));
        for (upper, phi, s) in [(false, -0.1, 1.0), (true, 0.5, -1.0)] {
            let gap = LimitGap::new(dim, &lim, upper);
            let (mut c, mut j, mut h) = ([0.0], [9.0; 6], [9.0; 36]);
            gap.eval(xl, &mut c, &mut j[..2 * dim]);
            gap.hessian(xl, 0, &mut h[..4 * dim * dim]);
            assert_eq!(c[0], phi);
            let mut want = [0.0; 6];
            want[0] = s;
            want[dim] = -s;
            assert_eq!(&j[..2 * dim], &want[..2 * dim], "{dim}D upper {upper}");
            assert!(h[..4 * dim * dim].iter().all(|&v| v == 0.0));
        }
        // the spring itself has no direction there: its Jacobian is zero
        let (mut c, mut j) = ([0.0], [9.0; 6]);
        Distance::between(dim, 0, 1, 0.1).eval(xl, &mut c, &mut j[..2 * dim]);
        assert!(j[..2 * dim].iter().all(|&v| v == 0.0));
        // an anchored limit with the particle on its anchor, and a zero lower bound
        let lim = limit([0, 0], 1, p, Some(0.0), None);
        let (mut c, mut j) = ([1.0], [9.0; 6]);
        LimitGap::new(dim, &lim, false).eval(&xl[..dim], &mut c, &mut j[..dim]);
        assert_eq!(c[0], 0.0);
        assert_eq!(j[0], 1.0);
        assert!(j[1..dim].iter().all(|&v| v == 0.0));
    }
}

/// At a sphere's centre the gap pushes along the first axis too.
#[test]
fn a_particle_at_a_spheres_centre_has_a_defined_gap() {
    for dim in [2, 3] {
        for inside in [false, true] {
            let shape = Shape::Sphere {
                centre: [0.1, -0.2, 0.3],
                radius: 0.5,
                inside,
            };
            let gap = ObstacleGap::new(dim, &shape, 0);
            let xl = &[0.1, -0.2, 0.3][..dim];
            let (mut c, mut j, mut h) = ([0.0], [9.0; 3], [9.0; 9]);
            gap.eval(xl, &mut c, &mut j[..dim]);
            gap.hessian(xl, 0, &mut h[..dim * dim]);
            let s = if inside { -1.0 } else { 1.0 };
            assert_eq!(c[0], s * -0.5);
            assert_eq!(j[0], s);
            assert!(j[1..dim].iter().all(|&v| v == 0.0));
            assert!(h[..dim * dim].iter().all(|&v| v == 0.0));
        }
    }
}

/// The rows as they were written by hand before they were built on conditions (the reference for
/// "no number changes").
fn hand_made(set: &ContactSet, source: Source, x: &[f64]) -> (f64, [f64; 6], [[f64; 3]; 2]) {
    let d = set.dim;
    let unit = |r: [f64; 3]| {
        let l = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let u = if l > 0.0 {
            [r[0] / l, r[1] / l, r[2] / l]
        } else {
            [1.0, 0.0, 0.0]
        };
        (l, u)
    };
    let mut jac = [0.0; 6];
    match source {
        Source::Obstacle(o, p) => {
            let xp = &x[p * d..p * d + d];
            let (phi, n) = match &set.obstacles[o].shape {
                Shape::Plane { normal, offset } => {
                    ((0..d).map(|k| normal[k] * xp[k]).sum::<f64>() - offset, *normal)
                }
                Shape::Sphere {
                    centre,
                    radius,
                    inside,
                } => {
                    let mut r = [0.0; 3];
                    for k in 0..d {
                        r[k] = xp[k] - centre[k];
                    }
                    let (l, u) = unit(r);
                    if *inside {
                        (radius - l, [-u[0], -u[1], -u[2]])
                    } else {
                        (l - radius, u)
                    }
                }
            };
            jac[..d].copy_from_slice(&n[..d]);
            (phi, jac, row::tangents_of(&n, d))
        }
        Source::Limit(l, upper) => {
            let lim = &set.limits[l];
            let a = lim.parts[0];
            let mut r = [0.0; 3];
            for k in 0..d {
                let other = if lim.n_parts == 2 {
                    x[lim.parts[1] * d + k]
                } else {
                    lim.anchor[k]
                };
                r[k] = x[a * d + k] - other;
            }
            let (len, u) = unit(r);
            let s = if upper { -1.0 } else { 1.0 };
            let phi = if upper {
                lim.max.unwrap_or(f64::INFINITY) - len
            } else {
                len - lim.min.unwrap_or(0.0)
            };
            for k in 0..d {
                jac[k] = s * u[k];
                if lim.n_parts == 2 {
                    jac[d + k] = -s * u[k];
                }
            }
            (phi, jac, [[0.0; 3]; 2])
        }
    }
}

#[test]
fn rows_are_the_hand_made_rows_bit_for_bit() {
    let mut r = rng();
    for dim in [2, 3] {
        let mut obstacles: Vec<Obstacle> = shapes()
            .into_iter()
            .map(|shape| Obstacle {
                shape,
                restitution: 0.5,
                friction: 0.4,
            })
            .collect();
        if dim == 2 {
            obstacles[0].shape = Shape::Plane {
                normal: [0.6, 0.8, 0.0],
                offset: 0.1,
            };
        }
        let limits = vec![
            limit([0, 1], 2, [0.0; 3], Some(0.2), Some(0.9)),
            limit([2, 2], 1, [0.5, 0.5, 0.5], Some(0.0), Some(1.1)),
            limit([1, 2], 2, [0.0; 3], None, Some(0.6)),
        ];
        let set = ContactSet {
            dim,
            obstacles,
            limits,
            settings: ContactSettings::default(),
            activity: None,
            bodies: Default::default(),
        };
        let coords = ParticleCoords::new(dim);
        for trial in 0..40 {
            let mut x = random(&mut r, 3 * dim, 1.0);
            if trial == 0 {
                // degenerate: particles 0 and 1 coincide, particle 2 on its anchor
                let (p0, anchor) = (x[..dim].to_vec(), [0.5; 3]);
                x[dim..2 * dim].copy_from_slice(&p0);
                x[2 * dim..].copy_from_slice(&anchor[..dim]);
            }
            let mut sources: Vec<Source> = (0..3)
                .flat_map(|o| (0..3).map(move |p| Source::Obstacle(o, p)))
                .collect();
            sources.extend((0..3).flat_map(|l| [Source::Limit(l, false), Source::Limit(l, true)]));
            for src in sources {
                let row = set.row(coords, src, &x);
                let (phi, jac, tangents) = hand_made(&set, src, &x);
                assert_eq!(row.phi.to_bits(), phi.to_bits(), "{src:?}");
                assert_eq!(row.jac.map(f64::to_bits), jac.map(f64::to_bits), "{src:?}");
                assert_eq!(row.tangents, tangents, "{src:?}");
                assert!(row.phi.is_finite() && row.jac.iter().all(|j| j.is_finite()));
            }
        }
    }
}

/// Two free particles and a fixed one, then a rigid body (7 positions, 6 velocities), all below the
/// floor `z >= 0`: the contact sees particles only, and a fixed particle through the layout.
fn with_rigid_body() -> (ContactSet, Layout, Mass, Vec<f64>, Vec<f64>) {
    let mut layout = Layout::particles(3, vec![false, true, false]);
    layout.push_rigid(false);
    let mut mass = Mass::particles(3, &[1.0, 1.0, 2.0], &[false, true, false]);
    mass.m.extend([3.0, 3.0, 3.0, 0.1, 0.2, 0.3]);
    mass.inv_m
        .extend([1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 10.0, 5.0, 1.0 / 0.3]);
    let set = ContactSet {
        dim: 3,
        obstacles: vec![Obstacle {
            shape: Shape::Plane {
                normal: [0.0, 0.0, 1.0],
                offset: 0.0,
            },
            restitution: 0.5,
            friction: 0.0,
        }],
        limits: vec![],
        settings: ContactSettings::default(),
        activity: None,
        bodies: Default::default(),
    };
    // particle 0 just below the floor, the fixed one far below, particle 2 above; the rigid body's
    // centre and quaternion would read as deep penetrations if taken for particles
    let x = vec![
        0.0, 0.0, -0.01, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, -5.0, 1.0, -2.0, -3.0, -4.0,
    ];
    let v = vec![
        0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.2, -9.0, 0.4, 0.5, 0.6,
    ];
    assert_eq!((x.len(), v.len()), (layout.nx(), layout.nv()));
    (set, layout, mass, x, v)
}

#[test]
fn only_free_particles_make_rows_when_a_rigid_body_follows_them() {
    let (set, layout, _, x, _) = with_rigid_body();
    let mut rows = Vec::new();
    set.active(&layout, &x, 1e-9, &mut rows);
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].source, Source::Obstacle(0, 0));
    assert_eq!(rows[0].phi, -0.01);
    assert_eq!(set.max_penetration(&layout, &x, &mut rows), 0.01);
}

#[test]
fn the_qp_bounces_a_particle_and_leaves_a_rigid_body_alone() {
    let (set, layout, mass, mut x, mut v) = with_rigid_body();
    let (x1, v0) = (x.clone(), v.clone());
    let mut qp = ContactQp::new(&ConstraintSet::empty(3));
    let stats = qp
        .resolve(&set, &layout, &mass, &v0, &mut x, &mut v, 1e-3, 1.0)
        .unwrap();
    assert_eq!(stats.impacts, 1);
    assert!(stats.solves == 1 && stats.iterations > 0);
    // pushed out to the floor, bounced with e = 0.5
    assert!(x[2].abs() < 1e-15, "z = {}", x[2]);
    assert!((v[2] - 0.5).abs() < 1e-7, "vz = {}", v[2]);
    assert!(v[..2].iter().all(|c| c.abs() < 1e-9));
    assert_eq!(&x[3..], &x1[3..]);
    assert_eq!(&v[3..], &v0[3..]);
}

#[test]
fn the_simple_response_bounces_a_particle_and_leaves_a_rigid_body_alone() {
    for penetration in [Penetration::Push, Penetration::Interpolate] {
        let (mut set, layout, mass, mut x, mut v) = with_rigid_body();
        set.settings.penetration = penetration;
        x[2] = -1e-5;
        let (x1, v1) = (x.clone(), v.clone());
        // the step started above the floor, at the same speed
        let mut x0 = x.clone();
        x0[2] = 0.99e-3;
        let rows = SimpleResponse::default().resolve(&set, &layout, &mass, &x0, &v1, &mut x, &mut v, 1e-3);
        assert_eq!(rows, 1);
        assert_eq!(v[2], 0.5, "{penetration:?}");
        assert!(x[2] >= 0.0 && x[2] < 1e-5, "{penetration:?}: z = {}", x[2]);
        assert_eq!(&x[3..], &x1[3..]);
        assert_eq!(&v[3..], &v1[3..]);
    }
}

/// Two coincident free particles with a lower limit: both resolutions push them apart along the
/// first axis, by `min / 2` each (equal masses), and nothing is NaN.
#[test]
fn coincident_particles_under_a_lower_limit_are_pushed_apart_along_x() {
    let layout = Layout::particles(3, vec![false, false]);
    let mass = Mass::particles(3, &[1.0, 1.0], &[false, false]);
    let set = ContactSet {
        dim: 3,
        obstacles: vec![],
        limits: vec![limit([0, 1], 2, [0.0; 3], Some(0.1), None)],
        settings: ContactSettings::default(),
        activity: None,
        bodies: Default::default(),
    };
    let start = vec![0.2, 0.3, 0.4, 0.2, 0.3, 0.4];
    let want = [0.25, 0.3, 0.4, 0.15, 0.3, 0.4];
    let (mut x, mut v) = (start.clone(), vec![0.0; 6]);
    let stats = ContactQp::new(&ConstraintSet::empty(3))
        .resolve(&set, &layout, &mass, &[0.0; 6], &mut x, &mut v, 1e-3, 1.0)
        .unwrap();
    assert_eq!(stats.solves, 1);
    for i in 0..6 {
        assert!((x[i] - want[i]).abs() < 1e-15, "qp: x = {x:?}");
        // the interior point stops within ~sqrt(tol) of the resting row's boundary
        assert!(v[i].abs() < 1e-6, "qp: v = {v:?}");
    }
    for penetration in [Penetration::Push, Penetration::Interpolate] {
        let mut set = set.clone();
        set.settings.penetration = penetration;
        let (mut x, mut v) = (start.clone(), vec![0.0; 6]);
        let rows =
            SimpleResponse::default().resolve(&set, &layout, &mass, &start, &[0.0; 6], &mut x, &mut v, 1e-3);
        assert_eq!(rows, 1);
        for i in 0..6 {
            assert!((x[i] - want[i]).abs() < 1e-15, "{penetration:?}: x = {x:?}");
            assert_eq!(v[i], 0.0);
        }
    }
}

#[test]
fn contact_errors_keep_their_text() {
    use clarabel::solver::SolverStatus;
    let cases = [
        (
            ContactError::Settings("x".into()),
            "contact QP failed: settings: x",
        ),
        (ContactError::SetUp("y".into()), "contact QP failed: set-up: y"),
        (
            ContactError::Unsolved {
                status: SolverStatus::PrimalInfeasible,
                rows: 2,
            },
            "contact QP failed: PrimalInfeasible with 2 active contact rows",
        ),
        (ContactError::NonFinite, "contact QP failed: non-finite solution"),
    ];
    for (e, text) in cases {
        assert_eq!(e.to_string(), text);
    }
}
