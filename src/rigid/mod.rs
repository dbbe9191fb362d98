//! Rigid bodies in 2D and 3D on the workbench's energies, integrators and solvers.
//!
//! A body's coordinates live in the [`crate::state::Layout`] after the particles
//! ([`crate::state::BodyKind::Rigid`]: centre and unit quaternion, centre velocity and body-frame
//! angular velocity; [`crate::state::BodyKind::Rigid2`]: `(x, y, theta)` and `(vx, vy, omega)`),
//! with the constant diagonal mass `diag(m, m, m, J1, J2, J3)` (principal moments) in
//! [`crate::state::Mass`]. Everything else is force terms, one a file:
//! - [`inertia`]: mass properties of shapes (box, sphere, cylinder, closed mesh; rectangle, disk);
//! - [`point`]: body points, their velocities `v + w x r` and Jacobians (where forces act);
//! - [`spring`]: damped springs between body points, particles and anchors ("body-spring");
//! - [`gyroscopic`]: `-Omega x J Omega` of Euler's equations ("gyroscopic"), explicit, implicit or off;
//! - [`gravity`], [`drag`]: gravity and linear/angular drag on bodies;
//! - [`joint`]: joints (ball, hinge, fixed) and rods on body points, as hard rows or a penalty;
//! - [`impulse`]: the course's particle-body collision impulse (the contact rows of
//!   `crate::contact::body` give the same impulse; tests/rigid_contact.rs compares them);
//! - [`free_top`]: the torque-free top's flip period from Jacobi's elliptic solution (a closed form);
//! - [`collider`]: what a body's shape offers to contacts (points, pose, the tangent nudge);
//! - [`box_box`]: the separating-axis test and contact manifold of two boxes;
//! - [`broad_phase`]: bounding boxes and sweep and prune for the body pairs;
//! - [`segment`]: closest points of segments (capsule contacts).
//!
//! [`Body`] is what the outputs need to know of a body beyond its coordinates (its shape, to draw
//! it, and the rotation from its principal axes to its shape's frame).

pub mod box_box;
pub mod broad_phase;
pub mod collider;
pub mod drag;
pub mod free_top;
pub mod gravity;
pub mod gyroscopic;
pub mod impulse;
pub mod inertia;
pub mod joint;
pub mod point;
pub mod segment;
pub mod spring;

use crate::state::{quaternion, BodyKind, Layout};
use nalgebra::UnitQuaternion;

/// A body as the scene described it.
#[derive(Clone, Debug)]
pub struct Body {
    /// the layout's body index
    pub index: usize,
    /// its shape (what is drawn)
    pub shape: inertia::BodyShape,
    /// its mass properties (moments possibly overridden by `inertia = [...]`)
    pub props: inertia::MassProperties,
}

impl Body {
    /// One row of bodies.csv at `(x, v)`: `x, y, z, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz`, the
    /// orientation of the shape's own frame and the WORLD-frame angular velocity (2D: `q` the turn
    /// by `theta` about z, `w` along z).
    pub fn row(&self, layout: &Layout, x: &[f64], v: &[f64]) -> [f64; 13] {
        let (xo, vo) = (layout.positions(self.index).start, layout.dofs(self.index).start);
        let mut r = [0.0; 13];
        if layout.kind(self.index) == BodyKind::Rigid2 {
            let (s, c) = (0.5 * x[xo + 2]).sin_cos();
            r[..2].copy_from_slice(&x[xo..xo + 2]);
            r[3..7].copy_from_slice(&[c, 0.0, 0.0, s]);
            r[7..9].copy_from_slice(&v[vo..vo + 2]);
            r[12] = v[vo + 2];
            return r;
        }
        let q = quaternion(&x[xo + 3..xo + 7]);
        let w = q * nalgebra::Vector3::new(v[vo + 3], v[vo + 4], v[vo + 5]);
        let qs = q * self.props.axes.inverse();
        r[..3].copy_from_slice(&x[xo..xo + 3]);
        r[3..7].copy_from_slice(&[qs.w, qs.i, qs.j, qs.k]);
        r[7..10].copy_from_slice(&v[vo..vo + 3]);
        r[10..13].copy_from_slice(&[w.x, w.y, w.z]);
        r
    }

    /// The body's world-frame spin angular momentum `R J Omega` (3D; `(0, 0, J omega)` in 2D).
    pub fn spin(&self, layout: &Layout, x: &[f64], v: &[f64]) -> [f64; 3] {
        let (xo, vo) = (layout.positions(self.index).start, layout.dofs(self.index).start);
        let j = self.props.moments;
        if layout.kind(self.index) == BodyKind::Rigid2 {
            return [0.0, 0.0, j[2] * v[vo + 2]];
        }
        let l = nalgebra::Vector3::new(j[0] * v[vo + 3], j[1] * v[vo + 4], j[2] * v[vo + 5]);
        let w = quaternion(&x[xo + 3..xo + 7]) * l;
        [w.x, w.y, w.z]
    }

    /// The world position of the shape-frame point `p` (relative to the shape's own origin).
    pub fn world_point(&self, layout: &Layout, x: &[f64], p: &[f64; 3]) -> [f64; 3] {
        let xo = layout.positions(self.index).start;
        let c = self.props.centre;
        if layout.kind(self.index) == BodyKind::Rigid2 {
            let (s, co) = x[xo + 2].sin_cos();
            let (a, b) = (p[0] - c[0], p[1] - c[1]);
            return [x[xo] + co * a - s * b, x[xo + 1] + s * a + co * b, 0.0];
        }
        let q = quaternion(&x[xo + 3..xo + 7]) * self.props.axes.inverse();
        let w = q * nalgebra::Vector3::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
        [x[xo] + w.x, x[xo + 1] + w.y, x[xo + 2] + w.z]
    }
}

/// The principal-axes orientation `q_shape * axes` of a body whose shape frame has orientation
/// `q_shape`.
pub fn body_orientation(
    q_shape: &UnitQuaternion<f64>,
    props: &inertia::MassProperties,
) -> UnitQuaternion<f64> {
    q_shape * props.axes
}
