//! Hinge angle limits (`[[joint]] kind = "hinge"`, `min`/`max`) as one-sided rows of the body QP
//! (`body_qp.rs`), beside the contacts.
//!
//! With the hinge angle `theta(q)` and its Jacobian `J_theta = dtheta/dq` in the bodies'
//! velocity coordinates ([`Hinge::angle`], checked by finite differences in
//! tests/rigid_joints.rs), each side is a gap over the hinge's two bodies:
//! ```text
//! lower  theta >= min:   phi = theta - min,   J_n =  J_theta
//! upper  theta <= max:   phi = max - theta,   J_n = -J_theta
//! ```
//! A side is active when it would be passed within the next step at the present rate,
//! `phi < margin + h max(0, -J_n v)` (a speculative row, so that the angle does not pass the limit
//! by a step's turn `|omega| h`); its target is the contacts' (`-phi/h` when resting, so that a
//! side away from the limit may still approach it by `phi` within the step; `0` at an impact,
//! restitution 0). A limit away from its bound makes no row, and the QP does not run. The gap is
//! not pushed out in positions (a push along `W J_n^T` turns one body about its centre and would
//! break the joint's point rows): a small overshoot is closed through the velocity target
//! `-phi/h`. The joint rows themselves are the QP's equality rows, so the limit's impulse keeps
//! `J v = 0` of every joint.
//!
//! The angle is measured from the start (0 there) and wraps at `+-pi`, so limits are within
//! `(-pi, pi)` with `min <= 0 <= max` (the scene checks).
//! Source: the hinge limits of ODE and Bullet (`btHingeConstraint::setLimit`), here as
//! inequality rows of the velocity QP (Anitescu & Potra 1997).

use super::body::{BodyRow, BodySource, BODY_K};
use super::ContactSet;
use crate::rigid::joint::hinge::Hinge;
use crate::rigid::joint::{end_body, end_dofs};
use crate::state::Layout;

/// The limits of one hinge.
#[derive(Clone, Debug, PartialEq)]
pub struct HingeLimit {
    /// the hinge (its angle)
    pub hinge: Hinge,
    /// lower limit (rad)
    pub min: Option<f64>,
    /// upper limit (rad)
    pub max: Option<f64>,
}

impl HingeLimit {
    /// The row of the upper (`upper`) or lower side at `x`, tagged `source`.
    pub fn row(&self, layout: &Layout, source: BodySource, upper: bool, x: &[f64]) -> BodyRow {
        let mut jac = [0.0; BODY_K];
        let (theta, k) = self.hinge.angle(layout, x, &mut jac);
        let (phi, s) = if upper {
            (self.max.unwrap_or(f64::INFINITY) - theta, -1.0)
        } else {
            (theta - self.min.unwrap_or(f64::NEG_INFINITY), 1.0)
        };
        let (a, b) = (self.hinge.ball.a, self.hinge.ball.b);
        let first = end_body(&a).unwrap_or(0);
        let mut row = BodyRow {
            source,
            bodies: [first, end_body(&b).unwrap_or(first)],
            nb: if end_body(&b).is_some() { 2 } else { 1 },
            dofs: [0; BODY_K],
            n: k,
            n0: end_dofs(layout, &a).len(),
            jn: [0.0; BODY_K],
            jt: [[0.0; BODY_K]; 2],
            nt: 0,
            phi,
            e: 0.0,
            mu: 0.0,
        };
        for (i, g) in end_dofs(layout, &a).chain(end_dofs(layout, &b)).enumerate() {
            row.dofs[i] = g;
            row.jn[i] = s * jac[i];
        }
        row
    }
}

impl ContactSet {
    /// Whether any hinge has a limit.
    pub fn has_hinge_limits(&self) -> bool {
        !self.bodies.hinge_limits.is_empty()
    }

    /// Appends to `out` every side of a hinge limit that is passed, or would be within a step
    /// `h` at the rate `v`, at `(x, v)`.
    pub fn hinge_limit_active(&self, layout: &Layout, x: &[f64], v: &[f64], h: f64, out: &mut Vec<BodyRow>) {
        let margin = self.settings.margin;
        for (i, l) in self.bodies.hinge_limits.iter().enumerate() {
            for (upper, set) in [(false, l.min.is_some()), (true, l.max.is_some())] {
                if !set {
                    continue;
                }
                let row = l.row(layout, BodySource::HingeLimit(i, upper), upper, x);
                if row.phi < margin + h * (-row.jn_dot(v)).max(0.0) {
                    out.push(row);
                }
            }
        }
    }
}
