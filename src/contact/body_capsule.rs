//! Capsule contacts: a capsule is the set of points within `r` of its axis segment
//! `A(t) = c + R (0, 0, t)`, `t in [-l, l]`, so each of its gaps is a distance from a point of
//! the segment, at a parameter `t*` found by a closest-point routine ([`crate::rigid::segment`]),
//! minus the radii:
//! ```text
//! plane, inside a ball:  the two end caps,  t = -l (k = 0), +l (k = 1)
//!     phi = dist_obstacle(A(t)) - r,  n its normal at A(t),  point A(t) - r n
//! outside a ball (C, R): the closest point of each half, t in [-l, 0] (k = 0), [0, l] (k = 1),
//!     t = clamp(R^T (C - c)).z, phi = |A(t) - C| - R - r
//! ball (centre y, radius r_a; a particle r_a = 0) - capsule:  t = clamp(R^T (y - c)).z,
//!     n = (y - A(t))/|y - A(t)|,  phi = |y - A(t)| - r_a - r,  points y - r_a n, A(t) + r n
//! capsule a - capsule b (5 rows): k = 0 the closest points of the two segments (s*, t*); k = 1, 2
//!     a's ends against b's segment; k = 3, 4 b's ends against a's segment;
//!     n = (A(s) - B(t))/|A(s) - B(t)|, phi = |A(s) - B(t)| - r_a - r_b
//! capsule - box (3 rows): k = 0, 1 the end caps against the box (its closest point, as a sphere);
//!     k = 2 the segment's deepest point, t* = argmin_t sdf_box(A(t)) (convex: golden section)
//!     phi = sdf_box(A(t)) - r, n the box's normal there
//! J_n = n^T (G_a - G_b) with the points fixed in their bodies (`Attach::Body`)
//! ```
//! Every `phi` is a minimum over the segment parameters of a smooth distance, or a distance at a
//! fixed end, so `J_n` at fixed `t*` is its exact derivative (the envelope theorem); the caps'
//! points move with `Omega x (-r R^T n)`, normal to `n`, as a sphere's. Each row is the gap of a
//! pair of material points (at fixed parameters), so every row is a valid non-penetration row and
//! the deepest is the capsule's true gap. Two parallel capsules touch along an interval: their
//! closest points are then not unique (the segment routine takes one end), and the end rows
//! (k = 1..4) give a contact at each end of the overlap, so that one capsule rests on another
//! without rocking. A capsule lying on a plane or a box face rests on its two end caps.
//! The force of a pair row acts along `n` at points whose difference is along `n`, so it conserves
//! linear and angular momentum. Source: Ericson, *Real-Time Collision Detection* (2005), 5.1.9
//! (segments) and 5.5.7 (capsule tests); multiple contacts for parallel capsules as in Box2D's
//! `b2CollideCapsules` and MuJoCo's capsule-capsule collider.

use super::body::{BodyRow, BodySource};
use super::body_pair::cuboid_closest;
use super::{ContactSet, Shape};
use crate::rigid::collider::{Collider, Pose};
use crate::rigid::point::Attach;
use crate::rigid::segment::{closest_segments, golden_min, lerp};
use crate::state::Layout;

/// Rows of a capsule pair: against a capsule.
pub const CAPSULE_CAPSULE_ROWS: usize = 5;
/// Rows of a capsule pair: against a box.
pub const CAPSULE_BOX_ROWS: usize = 3;

fn unit(d: &[f64; 3]) -> (f64, [f64; 3]) {
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if l > 0.0 {
        (l, [d[0] / l, d[1] / l, d[2] / l])
    } else {
        (0.0, [1.0, 0.0, 0.0])
    }
}

/// The axis ends of a capsule of half length `l` at `pose` (world).
fn ends(pose: &Pose, l: f64) -> ([f64; 3], [f64; 3]) {
    (pose.to_world(&[0.0, 0.0, -l]), pose.to_world(&[0.0, 0.0, l]))
}

/// The body point `(0, 0, t) + r R^T n` of a capsule (its surface point along `n`).
fn surface(pose: &Pose, t: f64, r: f64, n: &[f64; 3]) -> [f64; 3] {
    let nb = pose.to_body(n);
    [r * nb[0], r * nb[1], t + r * nb[2]]
}

/// The ball-capsule gap: the capsule's axis parameter `t` closest to the ball centre `y` (world),
/// the normal from the capsule to the ball, `|y - A(t)| - r` (the ball's radius not taken off),
/// and the capsule's body point `(0, 0, t) + r R^T n`.
pub fn ball_capsule(pose: &Pose, r: f64, l: f64, y: &[f64; 3]) -> ([f64; 3], f64, [f64; 3]) {
    let rel = [y[0] - pose.c[0], y[1] - pose.c[1], y[2] - pose.c[2]];
    let t = pose.to_body(&rel)[2].clamp(-l, l);
    let a = pose.to_world(&[0.0, 0.0, t]);
    let (dist, n) = unit(&[y[0] - a[0], y[1] - a[1], y[2] - a[2]]);
    (n, dist - r, surface(pose, t, r, &n))
}

impl ContactSet {
    /// Candidate `k` (0 or 1) of a capsule (radius `r`, half length `l`) at `pose` against
    /// obstacle `o`: the normal, the gap and the body point.
    pub(super) fn capsule_obstacle_gap(
        &self,
        o: usize,
        pose: &Pose,
        r: f64,
        l: f64,
        k: usize,
    ) -> ([f64; 3], f64, [f64; 3]) {
        let t = match &self.obstacles[o].shape {
            Shape::Sphere {
                centre,
                inside: false,
                ..
            } => {
                let rel = [
                    centre[0] - pose.c[0],
                    centre[1] - pose.c[1],
                    centre[2] - pose.c[2],
                ];
                let z = pose.to_body(&rel)[2];
                if k == 0 {
                    z.clamp(-l, 0.0)
                } else {
                    z.clamp(0.0, l)
                }
            }
            _ => [-l, l][k.min(1)],
        };
        let p = pose.to_world(&[0.0, 0.0, t]);
        let (n, dist) = self.obstacle_normal(o, &p);
        let at = surface(pose, t, -r, &n);
        (n, dist - r, at)
    }

    /// Row `k` of capsule collider `a` against collider `b` (a capsule or a box).
    pub(super) fn capsule_row(
        &self,
        layout: &Layout,
        a: usize,
        b: usize,
        k: usize,
        x: &[f64],
        v: &[f64],
    ) -> BodyRow {
        let cols = &self.bodies.colliders;
        let ((ba, ca), (bb, cb)) = (cols[a], cols[b]);
        let (pa, pb) = (Pose::of(layout, ba, x), Pose::of(layout, bb, x));
        let Collider::Capsule(ra, la) = ca else {
            unreachable!("capsule rows start from a capsule")
        };
        let (n, phi, at_a, at_b) = match cb {
            Collider::Capsule(rb, lb) => capsule_capsule(&pa, (ra, la), &pb, (rb, lb), k),
            Collider::Cuboid(h) => capsule_box(&pa, (ra, la), &pb, &h, k),
            _ => unreachable!("capsule pairs are with capsules and boxes"),
        };
        let coef = (self.bodies.restitution, self.bodies.friction);
        let src = BodySource::Capsule(a, b, k);
        let a = (ba, Attach::Body { body: ba, at: at_a });
        let b = (bb, Attach::Body { body: bb, at: at_b });
        BodyRow::of_points(layout, src, a, Some(b), &n, phi, coef, x, v)
    }

    /// The capsule pairs' rows below `margin`: capsule-capsule and capsule-box (3D), every pair.
    pub(super) fn capsule_active(
        &self,
        layout: &Layout,
        x: &[f64],
        v: &[f64],
        margin: f64,
        out: &mut Vec<BodyRow>,
    ) {
        let cols = &self.bodies.colliders;
        for (i, &(bi, ci)) in cols.iter().enumerate() {
            if !matches!(ci, Collider::Capsule(..)) {
                continue;
            }
            for (j, &(bj, cj)) in cols.iter().enumerate() {
                let rows = match cj {
                    Collider::Capsule(..) if j > i => CAPSULE_CAPSULE_ROWS,
                    Collider::Cuboid(_) if layout.dim == 3 => CAPSULE_BOX_ROWS,
                    _ => continue,
                };
                if layout.is_fixed(bi) && layout.is_fixed(bj) {
                    continue;
                }
                for k in 0..rows {
                    let row = self.capsule_row(layout, i, j, k, x, v);
                    if row.phi < margin {
                        out.push(row);
                    }
                }
            }
        }
    }
}

/// Row `k` of two capsules: `(n from b to a, phi, a's body point, b's body point)`.
fn capsule_capsule(
    pa: &Pose,
    (ra, la): (f64, f64),
    pb: &Pose,
    (rb, lb): (f64, f64),
    k: usize,
) -> ([f64; 3], f64, [f64; 3], [f64; 3]) {
    let ((a0, a1), (b0, b1)) = (ends(pa, la), ends(pb, lb));
    let on_b = |y: &[f64; 3]| crate::rigid::segment::closest_to_point(&b0, &b1, y);
    let on_a = |y: &[f64; 3]| crate::rigid::segment::closest_to_point(&a0, &a1, y);
    // (s, t) in [0, 1]^2 along a and b
    let (s, t) = match k {
        0 => closest_segments(&a0, &a1, &b0, &b1),
        1 => (0.0, on_b(&a0)),
        2 => (1.0, on_b(&a1)),
        3 => (on_a(&b0), 0.0),
        _ => (on_a(&b1), 1.0),
    };
    let (p, q) = (lerp(&a0, &a1, s), lerp(&b0, &b1, t));
    let (dist, n) = unit(&[p[0] - q[0], p[1] - q[1], p[2] - q[2]]);
    let (ta, tb) = (-la + 2.0 * la * s, -lb + 2.0 * lb * t);
    (
        n,
        dist - ra - rb,
        surface(pa, ta, -ra, &n),
        surface(pb, tb, rb, &n),
    )
}

/// The signed distance of the world point `y` to the box of half edges `h` at `pose`: the
/// box's closest (or least-depth face) point `q` (box frame), the world normal and the distance.
fn box_sdf(pose: &Pose, h: &[f64; 3], y: &[f64; 3]) -> ([f64; 3], [f64; 3], f64) {
    let rel = [y[0] - pose.c[0], y[1] - pose.c[1], y[2] - pose.c[2]];
    let (q, nl, d) = cuboid_closest(h, &pose.to_body(&rel), 3);
    (q, pose.dir_to_world(&nl), d)
}

/// Row `k` of a capsule against a box: `(n from the box to the capsule, phi, the capsule's body
/// point, the box's)`.
fn capsule_box(
    pa: &Pose,
    (ra, la): (f64, f64),
    pb: &Pose,
    h: &[f64; 3],
    k: usize,
) -> ([f64; 3], f64, [f64; 3], [f64; 3]) {
    let at = |t: f64| pa.to_world(&[0.0, 0.0, t]);
    let t = match k {
        0 => -la,
        1 => la,
        _ => golden_min(-la, la, |t| box_sdf(pb, h, &at(t)).2),
    };
    let (q, n, d) = box_sdf(pb, h, &at(t));
    (n, d - ra, surface(pa, t, -ra, &n), q)
}
