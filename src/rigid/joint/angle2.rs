//! Planar relative angle (2D): two bodies (or a body and the world) keep the angle between them,
//! the rotation row of the 2D fixed joint (the ball rows hold the point).
//!
//! With the bodies' angles `theta_a`, `theta_b` (layout coordinate 2 of a 2D body; 0 for the
//! world) and the start's difference `rest`:
//! ```text
//! C = theta_a - theta_b - rest        J = [ 0 0 1 | 0 0 -1 ]        Cdot = omega_a - omega_b
//! Jdot v = 0                          K(mu) = 0                      (C is linear in q)
//! ```
//! In 2D the exponential map of `Layout::advance` is `theta += omega h`, so the row is exactly
//! linear in the tangent coordinates. Source: Box2D's weld joint (`b2WeldJoint`: point rows and
//! the relative-angle row), here as a holonomic row.

use super::{end_dofs, RowOut};
use crate::rigid::point::Attach;
use crate::state::{BodyKind, Layout};

/// The planar relative-angle row.
#[derive(Clone, Debug, PartialEq)]
pub struct Angle2 {
    /// first body (`Attach::Body` of a 2D body; its point is ignored)
    pub a: Attach,
    /// second body, or the world (`Attach::Anchor`)
    pub b: Attach,
    /// `theta_a - theta_b` at the start (rad)
    pub rest: f64,
}

/// The angle of an end (0 for the world and for anything that is not a 2D body).
fn angle(layout: &Layout, at: &Attach, x: &[f64]) -> f64 {
    match *at {
        Attach::Body { body, .. } if layout.kind(body) == BodyKind::Rigid2 => {
            x[layout.positions(body).start + 2]
        }
        _ => 0.0,
    }
}

/// The angle's velocity coordinate within an end's block (none for the world).
fn has_angle(layout: &Layout, at: &Attach) -> bool {
    matches!(*at, Attach::Body { body, .. } if layout.kind(body) == BodyKind::Rigid2)
}

impl Angle2 {
    /// The row between `a` and `b` holding their angle at `x`.
    pub fn new(layout: &Layout, a: Attach, b: Attach, x: &[f64]) -> Angle2 {
        let rest = angle(layout, &a, x) - angle(layout, &b, x);
        Angle2 { a, b, rest }
    }

    /// The two ends.
    pub fn ends(&self) -> [Attach; 2] {
        [self.a, self.b]
    }

    /// `C` alone at `x` (the value [`Angle2::eval`] gives).
    pub fn value(&self, layout: &Layout, x: &[f64], c: &mut [f64]) {
        c[0] = angle(layout, &self.a, x) - angle(layout, &self.b, x) - self.rest;
    }

    /// `C`, `J`, and the rates.
    pub fn eval(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>, out: RowOut) {
        let (ra, rb) = (end_dofs(layout, &self.a), end_dofs(layout, &self.b));
        let k = ra.len() + rb.len();
        out.jac[..k].iter_mut().for_each(|j| *j = 0.0);
        out.c[0] = angle(layout, &self.a, x) - angle(layout, &self.b, x) - self.rest;
        let mut cdot = 0.0;
        if has_angle(layout, &self.a) {
            out.jac[2] = 1.0;
            cdot += v.map_or(0.0, |v| v[ra.start + 2]);
        }
        if has_angle(layout, &self.b) {
            out.jac[ra.len() + 2] = -1.0;
            cdot -= v.map_or(0.0, |v| v[rb.start + 2]);
        }
        if let Some((c, jdot)) = out.rates {
            c[0] = cdot;
            jdot[0] = 0.0;
        }
    }
}
