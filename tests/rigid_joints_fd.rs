//! Finite-difference checks of the joint rows on bodies (issue 13): every row element
//! ([`BodyRow`]: ball, the hinge's and the fixed joint's align rows, body-point rods) and the hinge
//! angle, on random and degenerate configurations, between two bodies, a body and a particle, a
//! body and an anchor, in 3D (and the ball in 2D); and the "joint-penalty" term's force and
//! Jacobians.
//!
//! Differences in `x` are taken along the layout's tangent map (`x (+) eps e_j`, the body-frame
//! turn `R exp([eps e_j]x)`), the perturbation the Jacobians are defined against:
//! - `J` against `(C(x (+) eps e_j) - C(x (+) -eps e_j)) / 2 eps`;
//! - `Cdot = J v` against the difference of `C` along `x (+) t v`;
//! - `Jdot v` against the second difference `(C(x (+) eps v) - 2 C(x) + C(x (+) -eps v)) / eps^2`
//!   (constant velocity coordinates: the body-frame `Omega` constant, so `Cddot = Jdot v`);
//! - the geometric stiffness `K(mu) = d(J^T mu)/dq` against differences of `J^T mu`.

mod common;

use common::fd::{assert_close, jacobians, rand_vec, rng, vec_as_mat};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use stiffbench::model::{Force, Stiffness};
use stiffbench::rigid::joint::align::Align;
use stiffbench::rigid::joint::ball::Ball;
use stiffbench::rigid::joint::distance::PointDistance;
use stiffbench::rigid::joint::fixed::fixed;
use stiffbench::rigid::joint::hinge::Hinge;
use stiffbench::rigid::joint::penalty::JointPenalty;
use stiffbench::rigid::joint::{BodyRow, RowOut};
use stiffbench::rigid::point::Attach;
use stiffbench::state::{BodyKind, Layout};

/// `x (+) s w` for a whole velocity vector `w`.
fn along(l: &Layout, x: &[f64], w: &[f64], s: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    l.advance(&mut y, w, s);
    y
}

fn unit(n: usize, j: usize) -> Vec<f64> {
    let mut e = vec![0.0; n];
    e[j] = 1.0;
    e
}

/// One particle then two rigid bodies in `dim` dimensions at a random state.
fn random_state(dim: usize, seed: u64, still: bool) -> (Layout, Vec<f64>, Vec<f64>) {
    let mut l = Layout::particles(dim, vec![false]);
    l.push_rigid(false);
    l.push_rigid(false);
    let mut r = rng(seed);
    let mut x = rand_vec(&mut r, l.nx(), -1.0, 1.0);
    let v = if still {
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
    (l, x, v)
}

fn point(r: &mut impl Rng, body: usize, dim: usize) -> Attach {
    let mut at = [0.0; 3];
    for c in at.iter_mut().take(dim) {
        *c = r.random_range(-0.5..0.5);
    }
    Attach::Body { body, at }
}

/// `(C, J (rows x nv, full width), Cdot, Jdot v)` of `row` at `(x, v)`.
fn values(
    row: &BodyRow,
    l: &Layout,
    x: &[f64],
    v: &[f64],
) -> (DVector<f64>, DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let m = row.rows();
    let mut dofs = [0usize; 12];
    let k = row.dofs(l, &mut dofs);
    let (mut c, mut jac, mut cdot, mut jdot) = ([0.0; 4], [0.0; 48], [0.0; 4], [0.0; 4]);
    row.eval(
        l,
        x,
        Some(v),
        RowOut {
            c: &mut c,
            jac: &mut jac,
            rates: Some((&mut cdot, &mut jdot)),
        },
    );
    let mut full = DMatrix::zeros(m, l.nv());
    for r in 0..m {
        for i in 0..k {
            full[(r, dofs[i])] += jac[r * k + i];
        }
    }
    (
        DVector::from_column_slice(&c[..m]),
        full,
        DVector::from_column_slice(&cdot[..m]),
        DVector::from_column_slice(&jdot[..m]),
    )
}

fn c_at(row: &BodyRow, l: &Layout, x: &[f64]) -> DVector<f64> {
    values(row, l, x, &vec![0.0; l.nv()]).0
}

/// `J^T mu` (full width) at `x`.
fn jt_mu(row: &BodyRow, l: &Layout, x: &[f64], mu: &DVector<f64>) -> DVector<f64> {
    values(row, l, x, &vec![0.0; l.nv()]).1.transpose() * mu
}

/// Checks `J`, `Cdot`, `Jdot v` and `K(mu)` of `row` at `(x, v)` by differences.
fn check_row(label: &str, row: &BodyRow, l: &Layout, x: &[f64], v: &[f64], mu_seed: u64) {
    let n = l.nv();
    let h = 1e-6;
    let (c, j, cdot, jdot) = values(row, l, x, v);
    assert!(
        c.iter().chain(j.iter()).chain(jdot.iter()).all(|a| a.is_finite()),
        "{label}: finite"
    );
    let mut fd = DMatrix::zeros(row.rows(), n);
    for q in 0..n {
        let e = unit(n, q);
        let col = (c_at(row, l, &along(l, x, &e, h)) - c_at(row, l, &along(l, x, &e, -h))) / (2.0 * h);
        fd.set_column(q, &col);
    }
    assert_close(&format!("{label} J"), &j, &fd, 1e-6);
    let cdot_fd = (c_at(row, l, &along(l, x, v, h)) - c_at(row, l, &along(l, x, v, -h))) / (2.0 * h);
    assert_close(
        &format!("{label} Cdot"),
        &vec_as_mat(&cdot),
        &vec_as_mat(&cdot_fd),
        1e-6,
    );
    let e2 = 1e-4;
    let jdot_fd =
        (c_at(row, l, &along(l, x, v, e2)) - 2.0 * c + c_at(row, l, &along(l, x, v, -e2))) / (e2 * e2);
    assert_close(
        &format!("{label} Jdot v"),
        &vec_as_mat(&jdot),
        &vec_as_mat(&jdot_fd),
        1e-5,
    );
    let mut r = rng(mu_seed);
    let mu = DVector::from_vec(rand_vec(&mut r, row.rows(), -3.0, 3.0));
    let mut dofs = [0usize; 12];
    let k = row.dofs(l, &mut dofs);
    let mut kk = [0.0; 144];
    row.geometric(l, x, mu.as_slice(), &mut kk);
    let mut analytic = DMatrix::zeros(n, n);
    for a in 0..k {
        for b in 0..k {
            analytic[(dofs[a], dofs[b])] += kk[a * k + b];
        }
    }
    let mut fdk = DMatrix::zeros(n, n);
    for q in 0..n {
        let e = unit(n, q);
        let col =
            (jt_mu(row, l, &along(l, x, &e, h), &mu) - jt_mu(row, l, &along(l, x, &e, -h), &mu)) / (2.0 * h);
        fdk.set_column(q, &col);
    }
    assert_close(&format!("{label} K(mu)"), &analytic, &fdk, 1e-6);
}

/// Random unit vector.
fn dir(r: &mut impl Rng) -> [f64; 3] {
    let v: [f64; 3] = [0, 1, 2].map(|_| r.random_range(-1.0..1.0));
    let n = v.iter().map(|c| c * c).sum::<f64>().sqrt();
    v.map(|c| c / n)
}

/// Every row element between two bodies, a body and a particle, and a body and an anchor, at 20
/// random states each: `J`, `Cdot`, `Jdot v` and `K(mu)` within 1e-6 (`Jdot v` 1e-5) of the
/// differences.
#[test]
fn every_row_matches_its_differences_on_random_states() {
    for seed in 0..20u64 {
        let (l, x, v) = random_state(3, seed, false);
        let mut r = rng(100 + seed);
        let (a, b) = (point(&mut r, 1, 3), point(&mut r, 2, 3));
        let anchor = Attach::Anchor([0.3, -0.2, 0.5]);
        let particle = Attach::Particle(0);
        let mut rows = vec![
            ("ball body-body", BodyRow::Ball(Ball { a, b, dim: 3 })),
            ("ball body-anchor", BodyRow::Ball(Ball { a, b: anchor, dim: 3 })),
            (
                "ball particle-body",
                BodyRow::Ball(Ball {
                    a: particle,
                    b,
                    dim: 3,
                }),
            ),
            (
                "rod body-body",
                BodyRow::Distance(PointDistance { a, b, length: 0.7 }),
            ),
            (
                "rod body-anchor",
                BodyRow::Distance(PointDistance {
                    a,
                    b: anchor,
                    length: 0.7,
                }),
            ),
            (
                "rod body-particle",
                BodyRow::Distance(PointDistance {
                    a,
                    b: particle,
                    length: 0.3,
                }),
            ),
        ];
        let pairs = (0..3).map(|_| (dir(&mut r), dir(&mut r))).collect::<Vec<_>>();
        rows.push((
            "align body-body",
            BodyRow::Align(Align {
                a,
                b,
                pairs: pairs.clone(),
            }),
        ));
        rows.push((
            "align body-world",
            BodyRow::Align(Align {
                a,
                b: anchor,
                pairs: pairs.clone(),
            }),
        ));
        rows.push(("align world-body", BodyRow::Align(Align { a: anchor, b, pairs })));
        let axis = dir(&mut r);
        for (name, row) in Hinge::new(&l, a, b, axis, &x).rows().into_iter().enumerate() {
            rows.push((["hinge ball", "hinge align"][name], row));
        }
        for (name, row) in fixed(&l, a, anchor, &x).into_iter().enumerate() {
            rows.push((["fixed ball", "fixed align"][name], row));
        }
        for (label, row) in &rows {
            check_row(&format!("seed {seed} {label}"), row, &l, &x, &v, seed);
        }
    }
}

/// The ball joint in 2D (the planar hinge), body-body and body-anchor, 20 random states.
#[test]
fn the_ball_rows_in_2d_match_their_differences() {
    for seed in 0..20u64 {
        let (l, x, v) = random_state(2, seed, false);
        let mut r = rng(200 + seed);
        let (a, b) = (point(&mut r, 1, 2), point(&mut r, 2, 2));
        for row in [
            BodyRow::Ball(Ball { a, b, dim: 2 }),
            BodyRow::Ball(Ball {
                a,
                b: Attach::Anchor([0.1, 0.2, 0.0]),
                dim: 2,
            }),
            BodyRow::Distance(PointDistance { a, b, length: 0.5 }),
        ] {
            check_row(&format!("2D seed {seed}"), &row, &l, &x, &v, seed);
        }
    }
}

/// Degenerate configurations: at rest; the identity orientation; the points at the centres;
/// coincident points (the ball's `C = 0`; the rod's direction taken along x, every value finite);
/// a hinge axis nearly parallel to a world axis (the reference direction is the least parallel
/// one); a hinge and a fixed joint exactly satisfied (`C = 0`, the rows still full rank).
#[test]
fn degenerate_configurations() {
    let (l, mut x, v) = random_state(3, 7, true);
    for b in 1..3 {
        let q = l.positions(b).start + 3;
        x[q..q + 4].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
    }
    let centre = |b| Attach::Body {
        body: b,
        at: [0.0; 3],
    };
    let a = Attach::Body {
        body: 1,
        at: [0.0, 0.0, 0.5],
    };
    check_row(
        "at rest, identity, centres",
        &BodyRow::Ball(Ball {
            a: centre(1),
            b: centre(2),
            dim: 3,
        }),
        &l,
        &x,
        &v,
        1,
    );
    // coincident points: put body 2's centre on body 1's point a
    let (p1, p2) = (l.positions(1).start, l.positions(2).start);
    for k in 0..3 {
        x[p2 + k] = x[p1 + k] + [0.0, 0.0, 0.5][k];
    }
    let (_, _, vm) = random_state(3, 8, false);
    let ball = BodyRow::Ball(Ball {
        a,
        b: centre(2),
        dim: 3,
    });
    assert!(c_at(&ball, &l, &x).norm() < 1e-15);
    check_row("coincident ball", &ball, &l, &x, &vm, 2);
    let rod = BodyRow::Distance(PointDistance {
        a,
        b: centre(2),
        length: 0.5,
    });
    let (c, j, _, jdot) = values(&rod, &l, &x, &vm);
    assert!((c[0] + 0.5).abs() < 1e-15 && j.iter().all(|a| a.is_finite()) && jdot[0].is_finite());
    assert!(j.norm() > 0.5, "the coincident rod still pushes (along x)");
    // a hinge about an axis 1e-9 off the world x axis, at the start (C = 0)
    let (l, x, vr) = random_state(3, 9, false);
    let axis = [1.0, 1e-9, -1e-9];
    let n = (1.0f64 + 2e-18).sqrt();
    let hinge = Hinge::new(&l, a, Attach::Anchor([0.0; 3]), axis.map(|c| c / n), &x);
    for row in hinge.rows() {
        if let BodyRow::Align(_) = row {
            let (c, j, _, _) = values(&row, &l, &x, &vr);
            assert!(c.norm() < 1e-12, "aligned at the start: {c}");
            assert!(j.rank(1e-9) == 2, "two independent rows");
        }
        check_row("hinge near x", &row, &l, &x, &vr, 3);
    }
    let rows = fixed(
        &l,
        a,
        Attach::Body {
            body: 2,
            at: [0.1, 0.2, 0.3],
        },
        &x,
    );
    let (c, j, _, _) = values(&rows[1], &l, &x, &vr);
    assert!(
        c.norm() < 1e-12 && j.rank(1e-9) == 3,
        "fixed: zero and full rank at the start"
    );
    for row in &rows {
        check_row("fixed at the start", row, &l, &x, &vr, 4);
    }
}

/// The hinge angle: zero at the start, the turn about the axis after a turn about it, and its
/// Jacobian row against differences, at random states (where the axes are not aligned) and aligned.
#[test]
fn the_hinge_angle_and_its_jacobian() {
    for seed in 0..20u64 {
        let (l, x0, v) = random_state(3, seed, false);
        let mut r = rng(300 + seed);
        let (a, b) = (point(&mut r, 1, 3), point(&mut r, 2, 3));
        let axis = dir(&mut r);
        for other in [b, Attach::Anchor([0.0; 3])] {
            let h = Hinge::new(&l, a, other, axis, &x0);
            let mut jac = [0.0; 12];
            let (t0, _) = h.angle(&l, &x0, &mut jac);
            assert!(t0.abs() < 1e-12, "zero at the start: {t0}");
            // turn body a by 0.3 rad about the world axis: omega_body = R^T axis
            let q = l.positions(1).start + 3;
            let rot = stiffbench::state::quaternion(&x0[q..q + 4]);
            let wb = rot.inverse() * nalgebra::Vector3::from(axis);
            let mut w = vec![0.0; l.nv()];
            w[l.dofs(1).start + 3..l.dofs(1).start + 6].copy_from_slice(wb.as_slice());
            let x1 = along(&l, &x0, &w, 0.3);
            let (t1, _) = h.angle(&l, &x1, &mut jac);
            assert!((t1 - 0.3).abs() < 1e-12, "turned by 0.3: {t1}");
            // Jacobian at a random (unaligned) state
            let xr = along(&l, &x0, &v, 0.2);
            let (_, k) = h.angle(&l, &xr, &mut jac);
            let mut dofs = [0usize; 12];
            let _ = BodyRow::Ball(h.ball.clone()).dofs(&l, &mut dofs);
            let n = l.nv();
            let mut an = DMatrix::zeros(1, n);
            for i in 0..k {
                an[(0, dofs[i])] = jac[i];
            }
            let eps = 1e-6;
            let fd = DMatrix::from_fn(1, n, |_, q| {
                let e = unit(n, q);
                let mut s = [0.0; 12];
                (h.angle(&l, &along(&l, &xr, &e, eps), &mut s).0
                    - h.angle(&l, &along(&l, &xr, &e, -eps), &mut s).0)
                    / (2.0 * eps)
            });
            assert_close(&format!("seed {seed} angle"), &an, &fd, 1e-6);
        }
    }
}

/// "joint-penalty": the force is `-grad U` and `-dPsi/dv`; the exact `dfdx` (at kd = 0) and
/// `dfdv` match differences; the projected blocks are symmetric.
#[test]
fn the_penalty_term_matches_its_differences() {
    for seed in 0..10u64 {
        let (l, x, v) = random_state(3, seed, false);
        let mut r = rng(400 + seed);
        let (a, b) = (point(&mut r, 1, 3), point(&mut r, 2, 3));
        let mut rows = Hinge::new(&l, a, b, dir(&mut r), &along(&l, &x, &v, -0.3)).rows();
        rows.extend(fixed(&l, b, Attach::Anchor([0.2; 3]), &along(&l, &x, &v, -0.2)));
        rows.push(BodyRow::Distance(PointDistance {
            a,
            b: Attach::Particle(0),
            length: 0.4,
        }));
        let elastic = JointPenalty::new(&l, rows.clone(), 50.0, 0.0);
        let damped = JointPenalty::new(&l, rows, 50.0, 3.0);
        let n = l.nv();
        let h = 1e-6;
        let (jx, _) = jacobians(&elastic, 0.0, &x, &v, Stiffness::Exact);
        let fd = DMatrix::from_fn(n, n, |i, q| {
            let e = unit(n, q);
            let fp = common::fd::force(&elastic, 0.0, &along(&l, &x, &e, h), &v);
            let fm = common::fd::force(&elastic, 0.0, &along(&l, &x, &e, -h), &v);
            (fp[i] - fm[i]) / (2.0 * h)
        });
        assert_close(&format!("seed {seed} penalty dfdx"), &jx, &fd, 1e-6);
        let (_, jv) = jacobians(&damped, 0.0, &x, &v, Stiffness::Exact);
        assert_close(
            &format!("seed {seed} penalty dfdv"),
            &jv,
            &common::fd::fd_dfdv(&damped, 0.0, &x, &v, h),
            1e-6,
        );
        let grad = DVector::from_fn(n, |q, _| {
            let e = unit(n, q);
            (elastic.potential(&along(&l, &x, &e, h)).unwrap()
                - elastic.potential(&along(&l, &x, &e, -h)).unwrap())
                / (2.0 * h)
        });
        let f = common::fd::force(&elastic, 0.0, &x, &v);
        assert_close(
            &format!("seed {seed} -grad U"),
            &vec_as_mat(&f),
            &vec_as_mat(&(-grad)),
            1e-6,
        );
        let (px, pv) = jacobians(&damped, 0.0, &x, &v, Stiffness::Projected);
        assert!(
            (&px - px.transpose()).norm() < 1e-12 * (1.0 + px.norm())
                && (&pv - pv.transpose()).norm() < 1e-12 * (1.0 + pv.norm())
        );
        let fdv = common::fd::force(&damped, 0.0, &x, &v) - f;
        let psi = DVector::from_fn(n, |q, _| {
            let (mut vp, mut vm) = (v.clone(), v.clone());
            vp[q] += h;
            vm[q] -= h;
            (damped.dissipation(0.0, &x, &vp).unwrap() - damped.dissipation(0.0, &x, &vm).unwrap())
                / (2.0 * h)
        });
        assert_close(
            &format!("seed {seed} -dPsi/dv"),
            &vec_as_mat(&fdv),
            &vec_as_mat(&(-psi)),
            1e-6,
        );
    }
}
