//! Hinge joint: a ball joint whose two bodies (or body and world) also keep one axis in common.
//!
//! Given the axis `e` (world frame, at the start, unit) and two unit directions `t_1, t_2` normal
//! to it (`t_1` the world axis least parallel to `e`, made normal to it; `t_2 = e x t_1`), the
//! hinge stores `u = R_a0^T e` in body `a` and `w_i = R_b0^T t_i` in body `b` (`R_b0 = 1` for the
//! world), and its rows are
//! ```text
//! C = [ p_a - p_b ;  (R_a u) . (R_b w_1) ;  (R_a u) . (R_b w_2) ]     (3 + 2 rows)
//! ```
//! the [`super::ball`] rows and two [`super::align`] rows (their `J`, `Jdot v` and geometric
//! stiffness there): the relative turn about the axis is free, the two turns across it are not.
//!
//! The hinge angle (for `min`/`max` limits), with a reference direction `s` normal to `e`
//! stored in both bodies (`s_a = R_a0^T s`, `s_b = R_b0^T s`), `P = R_a s_a`, `Q = R_b s_b`,
//! `N = R_b w_axis` (the axis as `b` carries it):
//! ```text
//! theta = atan2( (Q x P) . N,  Q . P )          (0 at the start; a's turn relative to b about N)
//! dtheta = (x dy - y dx) / (x^2 + y^2),   y = (Q x P) . N,   x = Q . P
//! dy/dphi_a = (Q.P) N - (P.N) Q,   dx/dphi_a = P x Q
//! dy/dphi_b = Q x (P x N) + N x (Q x P),   dx/dphi_b = Q x P
//! ```
//! (world-frame turns `dphi`; `J = [0, R_a^T dtheta/dphi_a | 0, R_b^T dtheta/dphi_b]`).
//! Source: Baraff 1996; the angle is Bullet's `btHingeConstraint::getHingeAngle` written with
//! one reference direction.

use super::align::Align;
use super::ball::Ball;
use super::{end_dofs, turns, BodyRow};
use crate::rigid::point::Attach;
use crate::state::{quaternion, Layout};
use nalgebra::{Matrix3, Vector3};

/// A unit direction normal to the unit `e`: the world axis least parallel to it, made normal.
pub fn normal_to(e: &Vector3<f64>) -> Vector3<f64> {
    let i = (0..3)
        .min_by(|&i, &j| e[i].abs().total_cmp(&e[j].abs()))
        .unwrap_or(0);
    let mut t = Vector3::zeros();
    t[i] = 1.0;
    (t - e * e.dot(&t)).normalize()
}

/// The rotation of an end at `x` (identity for the world and for particles).
pub fn rotation(layout: &Layout, at: &Attach, x: &[f64]) -> Matrix3<f64> {
    match *at {
        Attach::Body { body, .. } if turns(layout, at) => {
            let xo = layout.positions(body).start;
            quaternion(&x[xo + 3..xo + 7]).to_rotation_matrix().into_inner()
        }
        _ => Matrix3::identity(),
    }
}

/// A hinge's rows and its angle.
#[derive(Clone, Debug, PartialEq)]
pub struct Hinge {
    /// the point rows
    pub ball: Ball,
    /// the two axis rows
    pub align: Align,
    /// the reference direction in a's and b's frames (for the angle)
    s: [[f64; 3]; 2],
    /// the axis in b's frame
    axis_b: [f64; 3],
}

impl Hinge {
    /// The hinge between `a` and `b` (points; `b` may be an anchor) about the world axis `axis`
    /// (unit) at the state `x`.
    pub fn new(layout: &Layout, a: Attach, b: Attach, axis: [f64; 3], x: &[f64]) -> Self {
        let e = Vector3::from(axis).normalize();
        let (ra, rb) = (rotation(layout, &a, x), rotation(layout, &b, x));
        let t1 = normal_to(&e);
        let t2 = e.cross(&t1);
        let arr = |v: Vector3<f64>| [v.x, v.y, v.z];
        let u = arr(ra.transpose() * e);
        let align = Align {
            a,
            b,
            pairs: vec![(u, arr(rb.transpose() * t1)), (u, arr(rb.transpose() * t2))],
        };
        Hinge {
            ball: Ball { a, b, dim: 3 },
            align,
            s: [arr(ra.transpose() * t1), arr(rb.transpose() * t1)],
            axis_b: arr(rb.transpose() * e),
        }
    }

    /// Its row elements.
    pub fn rows(&self) -> Vec<BodyRow> {
        vec![
            BodyRow::Ball(self.ball.clone()),
            BodyRow::Align(self.align.clone()),
        ]
    }

    /// The hinge angle `theta` (rad, in (-pi, pi]) and its Jacobian row on the stencil `[a, b]`
    /// (`jac` of length `k`); returns `k`.
    pub fn angle(&self, layout: &Layout, x: &[f64], jac: &mut [f64]) -> (f64, usize) {
        let (a, b) = (self.ball.a, self.ball.b);
        let (ra, rb) = (rotation(layout, &a, x), rotation(layout, &b, x));
        let p = ra * Vector3::from(self.s[0]);
        let q = rb * Vector3::from(self.s[1]);
        let n = rb * Vector3::from(self.axis_b);
        let (y, xx) = (q.cross(&p).dot(&n), q.dot(&p));
        let theta = y.atan2(xx);
        let r2 = (xx * xx + y * y).max(1e-300);
        let dya = n * q.dot(&p) - q * p.dot(&n);
        let dxa = p.cross(&q);
        let dyb = q.cross(&p.cross(&n)) + n.cross(&q.cross(&p));
        let dxb = q.cross(&p);
        let ga = (dya * xx - dxa * y) / r2;
        let gb = (dyb * xx - dxb * y) / r2;
        let (na, nb) = (end_dofs(layout, &a).len(), end_dofs(layout, &b).len());
        let k = na + nb;
        jac[..k].iter_mut().for_each(|j| *j = 0.0);
        if na == 6 {
            jac[3..6].copy_from_slice((ra.transpose() * ga).as_slice());
        }
        if nb == 6 {
            jac[na + 3..na + 6].copy_from_slice((rb.transpose() * gb).as_slice());
        }
        (theta, k)
    }
}
