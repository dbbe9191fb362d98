//! The collision geometry of bodies: what a body's shape offers to contacts, and the body's pose.
//!
//! A body collides by points fixed in its principal frame (`at`, from the centre of mass, as
//! [`super::point::Attach::Body`] takes them). For the primitives the principal frame is the
//! shape's own frame (`axes` is the identity and the centre is the origin), so:
//! ```text
//! sphere / disk (radius r), against a direction n (unit, world, from the obstacle to the body):
//!     the closest point  at = R^T (-r n)            (the point of the surface nearest the obstacle)
//! box / rectangle (half edges a):  the 8 (4) vertices  at = (+-a1, +-a2, +-a3)
//! cylinder (radius r, half length l along z), against n:
//!     on each end z = +-l, the rim point deepest against n, nb = R^T n,
//!     at = (r d, +-l), d = -(nb_x, nb_y)/|(nb_x, nb_y)| (d = (1, 0) when nb is along z), then
//!     the four rim points at the body angles 0, 90, 180, 270 degrees on each end (fixed in the
//!     body: an upright cylinder rests on them)
//! capsule (radius r, axis segment z in [-l, l]), against n: the two end caps' points
//!     at = (0, 0, +-l) - r R^T n (its other contacts are segment distances:
//!     crate::contact::body_capsule)
//! ```
//! A mesh has no collider (docs/rigid.md). [`Pose`] is a body's world centre and rotation `R`
//! at a state, [`nudge`] moves one body along a tangent increment (`c += dc`,
//! `q <- q exp(dtheta / 2)`, as `Layout::advance`), so that contacts push bodies out without
//! knowing rotations.

use super::inertia::BodyShape;
use crate::state::{quaternion, BodyKind, Layout};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// What a body offers to contacts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Collider {
    /// a ball (3D) or a disk (2D) of this radius (m)
    Round(f64),
    /// a box (3D) or a rectangle (2D, third half edge 0) of these half edges (m)
    Cuboid([f64; 3]),
    /// a cylinder of radius and half length along the body z (m)
    Cylinder(f64, f64),
    /// a capsule of radius and half length of its axis segment along the body z (m)
    Capsule(f64, f64),
}

impl Collider {
    /// The collider of a shape; a mesh has none.
    pub fn of(shape: &BodyShape) -> Option<Collider> {
        match *shape {
            BodyShape::Sphere { radius } | BodyShape::Disk { radius } => Some(Collider::Round(radius)),
            BodyShape::Box { size } => Some(Collider::Cuboid([size[0] / 2.0, size[1] / 2.0, size[2] / 2.0])),
            BodyShape::Rectangle { size } => Some(Collider::Cuboid([size[0] / 2.0, size[1] / 2.0, 0.0])),
            BodyShape::Cylinder { radius, length } => Some(Collider::Cylinder(radius, length / 2.0)),
            BodyShape::Mesh { .. } => None,
            BodyShape::Capsule { radius, length } => Some(Collider::Capsule(radius, length / 2.0)),
        }
    }

    /// The most candidate points of a collider.
    pub const MAX_POINTS: usize = 10;

    /// How many candidate points [`Collider::points_towards`] gives.
    pub fn n_points(&self) -> usize {
        match *self {
            Collider::Round(_) => 1,
            Collider::Cuboid(a) if a[2] == 0.0 => 4,
            Collider::Cuboid(_) => 8,
            Collider::Cylinder(..) => 10,
            Collider::Capsule(..) => 2,
        }
    }

    /// The candidate contact points (principal frame) of a collider against the world direction
    /// `n` from the obstacle towards the body; returns how many were written (a round body has
    /// one, `R^T (-r n)`).
    pub fn points_towards(&self, pose: &Pose, n: &[f64; 3], out: &mut [[f64; 3]; 10]) -> usize {
        match *self {
            Collider::Round(r) => {
                let b = pose.to_body(&[-r * n[0], -r * n[1], -r * n[2]]);
                out[0] = b;
                1
            }
            Collider::Cuboid(a) => {
                let corners = if a[2] == 0.0 { 4 } else { 8 };
                for (i, o) in out.iter_mut().enumerate().take(corners) {
                    let s = |k: usize| if i >> k & 1 == 0 { -1.0 } else { 1.0 };
                    *o = [s(0) * a[0], s(1) * a[1], s(2) * a[2]];
                }
                corners
            }
            Collider::Cylinder(r, l) => {
                let nb = pose.to_body(n);
                let len = nb[0].hypot(nb[1]);
                // the rim point furthest against n (deepest into the obstacle)
                let d = if len > 1e-12 {
                    [-nb[0] / len, -nb[1] / len]
                } else {
                    [1.0, 0.0]
                };
                out[0] = [r * d[0], r * d[1], -l];
                out[1] = [r * d[0], r * d[1], l];
                let mut k = 2;
                for z in [-l, l] {
                    for (c, s) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
                        out[k] = [r * c, r * s, z];
                        k += 1;
                    }
                }
                k
            }
            Collider::Capsule(r, l) => {
                let nb = pose.to_body(n);
                out[0] = [-r * nb[0], -r * nb[1], -l - r * nb[2]];
                out[1] = [-r * nb[0], -r * nb[1], l - r * nb[2]];
                2
            }
        }
    }
}

/// A body's world centre and rotation at one state.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    /// centre of mass (world, m; z = 0 in 2D)
    pub c: [f64; 3],
    /// rotation from the principal frame to the world
    pub rot: Matrix3<f64>,
}

impl Pose {
    /// The pose of layout body `b` at positions `x` (a particle: its position, no rotation).
    pub fn of(layout: &Layout, b: usize, x: &[f64]) -> Pose {
        let xo = layout.positions(b).start;
        let mut c = [0.0; 3];
        let d = layout.dim;
        c[..d].copy_from_slice(&x[xo..xo + d]);
        let rot = match layout.kind(b) {
            BodyKind::Particle => Matrix3::identity(),
            BodyKind::Rigid2 => {
                nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), x[xo + 2]).into_inner()
            }
            BodyKind::Rigid => quaternion(&x[xo + 3..xo + 7]).to_rotation_matrix().into_inner(),
        };
        Pose { c, rot }
    }
    /// `R^T w` (a world vector into the principal frame).
    pub fn to_body(&self, w: &[f64; 3]) -> [f64; 3] {
        let b = self.rot.transpose() * Vector3::from(*w);
        [b.x, b.y, b.z]
    }
    /// `c + R at` (a principal-frame point into the world).
    pub fn to_world(&self, at: &[f64; 3]) -> [f64; 3] {
        let w = self.rot * Vector3::from(*at);
        [self.c[0] + w.x, self.c[1] + w.y, self.c[2] + w.z]
    }
    /// `R a` (a principal-frame direction into the world).
    pub fn dir_to_world(&self, a: &[f64; 3]) -> [f64; 3] {
        let w = self.rot * Vector3::from(*a);
        [w.x, w.y, w.z]
    }
}

/// Moves layout body `b` along the tangent increment `delta` (its velocity coordinates' shape):
/// a particle or a 2D body `x += delta`; a 3D body `c += delta[..3]`,
/// `q <- q exp(delta[3..] / 2)` (renormalised), the map `Layout::advance` applies.
pub fn nudge(layout: &Layout, b: usize, x: &mut [f64], delta: &[f64]) {
    let xo = layout.positions(b).start;
    match layout.kind(b) {
        BodyKind::Particle | BodyKind::Rigid2 => {
            for (k, dk) in delta.iter().enumerate() {
                x[xo + k] += dk;
            }
        }
        BodyKind::Rigid => {
            for k in 0..3 {
                x[xo + k] += delta[k];
            }
            let turn = UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5]));
            let q = quaternion(&x[xo + 3..xo + 7]) * turn;
            x[xo + 3..xo + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        }
    }
}
