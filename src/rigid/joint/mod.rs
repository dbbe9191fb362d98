//! Joints and constraints on body points: hard rows `C(x) = 0` whose stencils are bodies (and
//! particles, and fixed anchors), in the bodies' velocity coordinates.
//!
//! A row element ([`BodyRow`]) has at most [`crate::model::MAX_ROWS`] rows and a stencil of two
//! ends, each a whole body block of velocity coordinates (6 for a 3D body: centre velocity, then
//! the body-frame angular velocity `Omega`; `dim` for a particle; none for an anchor or the world).
//! Each element gives, at a state,
//! ```text
//! C,   J = dC/dq (rows x k, in the tangent coordinates of Layout::advance: R <- R exp([dtheta]x)),
//! Cdot = J v,   Jdot v (the velocity-dependent part of Cddot),
//! K(mu) = d(J^T mu)/dq at fixed mu (the rows' geometric stiffness, k x k)
//! ```
//! and nothing else: the multipliers (`J W J^T lambda` with `W = M^-1 = diag(1/m, 1/J_i)` in
//! body axes, which is Witkin's `W = blockdiag(1/m, J_world^-1)` written in the coordinates where
//! it is constant), the KKT rows and SHAKE/RATTLE are [`crate::constraint`]'s, unchanged.
//!
//! Files, one model each:
//! - [`ball`]: two points coincide (3 rows; the ball joint, and a body point pinned);
//! - [`align`]: body-fixed directions kept perpendicular (`(R_a u) . (R_b w) = 0`, the rotation rows);
//! - [`hinge`]: ball + 2 align rows (one free axis), and the hinge angle for limits;
//! - [`fixed`]: ball + 3 align rows (no relative motion; in 2D ball + [`angle2`]);
//! - [`angle2`]: the planar relative angle (2D);
//! - [`distance`]: a rigid rod between two body points;
//! - [`penalty`]: the rows as a stiff energy `ks/2 |C|^2` ("joint-penalty").
//!
//! Source: Witkin, "Constrained Dynamics" (SIGGRAPH 2001 course notes) for the rows and
//! multipliers; Baraff, "Linear-time dynamics using Lagrange multipliers" (SIGGRAPH 1996) for the
//! joint rows on rigid bodies. Every derivative is checked by finite differences in
//! tests/rigid_joints.rs.

pub mod align;
pub mod angle2;
pub mod ball;
pub mod distance;
pub mod fixed;
pub mod hinge;
pub mod penalty;

use super::point::Attach;
use crate::state::{BodyKind, Layout};

/// One element of body rows.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyRow {
    /// two points coincide
    Ball(ball::Ball),
    /// directions kept perpendicular
    Align(align::Align),
    /// a rod between two points
    Distance(distance::PointDistance),
    /// the planar relative angle (2D)
    Angle2(angle2::Angle2),
}

/// An element's values at one state (`k` the stencil's coordinates).
pub struct RowOut<'a> {
    /// `C` (rows)
    pub c: &'a mut [f64],
    /// `J` (rows x k, row-major)
    pub jac: &'a mut [f64],
    /// `Cdot = J v` and `Jdot v` (rows each), when a velocity is given
    pub rates: Option<(&'a mut [f64], &'a mut [f64])>,
}

/// The velocity coordinates of an end (empty for an anchor).
pub fn end_dofs(layout: &Layout, at: &Attach) -> core::ops::Range<usize> {
    match *at {
        Attach::Anchor(_) => 0..0,
        Attach::Particle(i) => layout.dofs(i),
        Attach::Body { body, .. } => layout.dofs(body),
    }
}

/// The layout body of an end (none for an anchor).
pub fn end_body(at: &Attach) -> Option<usize> {
    match *at {
        Attach::Anchor(_) => None,
        Attach::Particle(i) => Some(i),
        Attach::Body { body, .. } => Some(body),
    }
}

impl BodyRow {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        match self {
            BodyRow::Ball(b) => b.dim,
            BodyRow::Align(a) => a.rows(),
            BodyRow::Distance(_) => 1,
            BodyRow::Angle2(_) => 1,
        }
    }
    /// The two ends (stencil order: `a`'s coordinates, then `b`'s).
    pub fn ends(&self) -> [Attach; 2] {
        match self {
            BodyRow::Ball(b) => [b.a, b.b],
            BodyRow::Align(a) => a.ends(),
            BodyRow::Distance(d) => [d.a, d.b],
            BodyRow::Angle2(g) => g.ends(),
        }
    }
    /// The stencil's velocity coordinates into `out`; returns their count `k`.
    pub fn dofs(&self, layout: &Layout, out: &mut [usize]) -> usize {
        let mut k = 0;
        for e in self.ends() {
            for g in end_dofs(layout, &e) {
                out[k] = g;
                k += 1;
            }
        }
        k
    }
    /// `C`, `J` (and `Cdot`, `Jdot v` when `v` is given) at `(x, v)`.
    pub fn eval(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>, out: RowOut) {
        match self {
            BodyRow::Ball(b) => b.eval(layout, x, v, out),
            BodyRow::Align(a) => a.eval(layout, x, v, out),
            BodyRow::Distance(d) => d.eval(layout, x, v, out),
            BodyRow::Angle2(g) => g.eval(layout, x, v, out),
        }
    }
    /// `C` alone at `x` (the same values as [`BodyRow::eval`]'s, without the Jacobian).
    pub fn value(&self, layout: &Layout, x: &[f64], c: &mut [f64]) {
        match self {
            BodyRow::Ball(b) => b.value(layout, x, c),
            BodyRow::Align(a) => a.value(layout, x, c),
            BodyRow::Distance(d) => d.value(layout, x, c),
            BodyRow::Angle2(g) => g.value(layout, x, c),
        }
    }
    /// `out = d(J^T mu)/dq` at fixed `mu` (`k x k`, row-major, not symmetric in general).
    pub fn geometric(&self, layout: &Layout, x: &[f64], mu: &[f64], out: &mut [f64]) {
        let k = self.dofs(layout, &mut [0; crate::model::MAX_K]);
        out[..k * k].iter_mut().for_each(|o| *o = 0.0);
        match self {
            BodyRow::Ball(b) => b.geometric(layout, x, mu, out),
            BodyRow::Align(a) => a.geometric(layout, x, mu, out),
            BodyRow::Distance(d) => d.geometric(layout, x, mu, out),
            // linear in q: no geometric stiffness
            BodyRow::Angle2(_) => {}
        }
    }
    /// Whether every end is fixed or an anchor (the rows cannot move anything).
    pub fn all_fixed(&self, layout: &Layout) -> bool {
        self.ends()
            .iter()
            .all(|e| end_body(e).is_none_or(|b| layout.is_fixed(b)))
    }
}

/// Whether `at` is an end that turns (a rigid body in 3D).
pub fn turns(layout: &Layout, at: &Attach) -> bool {
    matches!(*at, Attach::Body { body, .. } if layout.kind(body) == BodyKind::Rigid)
}
