//! Fixed joint: two bodies (or a body and the world) keep their relative pose.
//!
//! The ball rows hold the point; three [`super::align`] rows hold the orientation. With the
//! world axes `X, Y, Z` at the start, body `a` stores `u_i = R_a0^T (X, Y, Z)_i` and body `b`
//! stores `w_i = R_b0^T (Y, Z, X)_i`:
//! ```text
//! C = [ p_a - p_b ;  (R_a u_1).(R_b w_1) ;  (R_a u_2).(R_b w_2) ;  (R_a u_3).(R_b w_3) ]   (3 + 3)
//! ```
//! all zero at the start. Their rotation Jacobians are `n_i = A_i x T_i = Z, X, Y` there (full
//! rank: every small relative turn `dphi` changes `C` by `(dphi_z, dphi_x, dphi_y)`), and near the
//! start `C = 0` holds only at the start's relative orientation. `J`, `Jdot v` and the geometric
//! stiffness are the rows' own ([`super::ball`], [`super::align`]).
//! In 2D ([`fixed2`]) the rows are the ball's 2 and the relative angle's 1 ([`super::angle2`]).
//! Source: Baraff 1996 (a weld as point + orientation rows).

use super::align::Align;
use super::ball::Ball;
use super::hinge::rotation;
use super::BodyRow;
use crate::rigid::point::Attach;
use crate::state::Layout;
use nalgebra::Vector3;

/// The rows of a fixed joint between `a` and `b` (points; `b` may be an anchor) at the state `x`.
pub fn fixed(layout: &Layout, a: Attach, b: Attach, x: &[f64]) -> Vec<BodyRow> {
    let (ra, rb) = (rotation(layout, &a, x), rotation(layout, &b, x));
    let arr = |v: Vector3<f64>| [v.x, v.y, v.z];
    let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
    let pairs = (0..3)
        .map(|i| {
            (
                arr(ra.transpose() * axes[i]),
                arr(rb.transpose() * axes[(i + 1) % 3]),
            )
        })
        .collect();
    vec![
        BodyRow::Ball(Ball { a, b, dim: 3 }),
        BodyRow::Align(Align { a, b, pairs }),
    ]
}

/// The rows of a 2D fixed joint: the point (2 rows) and the relative angle (1 row).
pub fn fixed2(layout: &Layout, a: Attach, b: Attach, x: &[f64]) -> Vec<BodyRow> {
    vec![
        BodyRow::Ball(Ball { a, b, dim: 2 }),
        BodyRow::Angle2(super::angle2::Angle2::new(layout, a, b, x)),
    ]
}
