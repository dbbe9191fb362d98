//! Body-body and particle-body contacts: a ball (a round body of radius `r_a`, or a particle with
//! `r_a = 0`) against a round body or a cuboid (box, rectangle), as one row coupling both.
//!
//! ```text
//! ball-ball:   d = c_a - c_b,  n = d/|d|,  phi = |d| - r_a - r_b
//!              points c_a - r_a n (on a) and c_b + r_b n (on b)
//! ball-cuboid: s = R_b^T (c_a - c_b) (the centre in the cuboid's frame), q = clamp(s, -h, h)
//!   outside (s != q):  n = R_b (s - q)/|s - q|,  phi = |s - q| - r_a,      points c_a - r_a n, q
//!   inside  (s == q):  the face k of least depth h_k - |s_k|, n = R_b sign(s_k) e_k,
//!                      phi = |s_k| - h_k - r_a,  q_k = sign(s_k) h_k,     points c_a - r_a n, q
//! J_n = n^T (G_a - G_b), the point on b fixed in b's frame
//! ```
//! `J_n` is the exact derivative of `phi`: the closest point slides on the face or stays on an
//! edge or vertex (the envelope theorem), and in the inside case `n_local.(Omega x (s - q)) = 0`
//! because `s - q` is along `n_local`. Coincident centres take `n = e_1`. With one frictionless
//! contact between a particle and a body, `J_n W J_n^T = 1/m_p + 1/m_s + (r_s x n).J^-1 (r_s x n)`
//! and the QP's impulse is the course's `I = -(1+e) (v_p - v_s).n / (...)` (tests/rigid_contact.rs).

use super::body::{Ball, BodyRow, BodySource};
use super::ContactSet;
use crate::rigid::collider::{Collider, Pose};
use crate::rigid::point::Attach;
use crate::state::Layout;

/// The ball's layout body, radius and centre pose.
fn ball_of(set: &ContactSet, layout: &Layout, ball: Ball, x: &[f64]) -> (usize, f64, Pose) {
    match ball {
        Ball::Particle(p) => (p, 0.0, Pose::of(layout, p, x)),
        Ball::Body(c) => {
            let (b, col) = set.bodies.colliders[c];
            let r = match col {
                Collider::Round(r) => r,
                _ => 0.0,
            };
            (b, r, Pose::of(layout, b, x))
        }
    }
}

/// The point of the ball on its surface along `-n` (a particle: itself).
fn ball_point(ball: Ball, body: usize, r: f64, pose: &Pose, n: &[f64; 3]) -> Attach {
    match ball {
        Ball::Particle(p) => Attach::Particle(p),
        Ball::Body(_) => Attach::Body {
            body,
            at: pose.to_body(&[-r * n[0], -r * n[1], -r * n[2]]),
        },
    }
}

fn unit(d: &[f64; 3]) -> (f64, [f64; 3]) {
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if l > 0.0 {
        (l, [d[0] / l, d[1] / l, d[2] / l])
    } else {
        (0.0, [1.0, 0.0, 0.0])
    }
}

/// The closest point `q` of the cuboid of half edges `h` to `s` (its frame), the local normal
/// and the signed distance (negative inside), over the first `dim` axes.
pub fn cuboid_closest(h: &[f64; 3], s: &[f64; 3], dim: usize) -> ([f64; 3], [f64; 3], f64) {
    let mut q = [0.0; 3];
    for k in 0..dim {
        q[k] = s[k].clamp(-h[k], h[k]);
    }
    let d = [s[0] - q[0], s[1] - q[1], s[2] - q[2]];
    let (l, n) = unit(&d);
    if l > 0.0 {
        return (q, n, l);
    }
    let k = (0..dim)
        .min_by(|&i, &j| (h[i] - s[i].abs()).total_cmp(&(h[j] - s[j].abs())))
        .unwrap_or(0);
    let sign = if s[k] < 0.0 { -1.0 } else { 1.0 };
    let mut n = [0.0; 3];
    n[k] = sign;
    q[k] = sign * h[k];
    (q, n, s[k].abs() - h[k])
}

impl ContactSet {
    /// The row of `ball` against collider `c`.
    pub(super) fn pair_row(&self, layout: &Layout, ball: Ball, c: usize, x: &[f64], v: &[f64]) -> BodyRow {
        let (ba, ra, pa) = ball_of(self, layout, ball, x);
        let (bb, col) = self.bodies.colliders[c];
        let pb = Pose::of(layout, bb, x);
        let coef = (self.bodies.restitution, self.bodies.friction);
        let src = BodySource::Pair(ball, c);
        let (n, phi, at_b) = match col {
            Collider::Cuboid(h) => {
                let rel = [pa.c[0] - pb.c[0], pa.c[1] - pb.c[1], pa.c[2] - pb.c[2]];
                let s = pb.to_body(&rel);
                let (q, nl, dist) = cuboid_closest(&h, &s, layout.dim);
                (pb.dir_to_world(&nl), dist - ra, q)
            }
            Collider::Round(rb) | Collider::Cylinder(rb, _) => {
                let d = [pa.c[0] - pb.c[0], pa.c[1] - pb.c[1], pa.c[2] - pb.c[2]];
                let (l, n) = unit(&d);
                (n, l - ra - rb, pb.to_body(&[rb * n[0], rb * n[1], rb * n[2]]))
            }
            Collider::Capsule(rb, lb) => {
                let (n, dist, at) = super::body_capsule::ball_capsule(&pb, rb, lb, &pa.c);
                (n, dist - ra, at)
            }
        };
        let a = (ba, ball_point(ball, ba, ra, &pa, &n));
        let b = (bb, Attach::Body { body: bb, at: at_b });
        BodyRow::of_points(layout, src, a, Some(b), &n, phi, coef, x, v)
    }

    /// The pair rows below `margin`: round bodies against round bodies and cuboids, free
    /// particles against both, and boxes against boxes, among the broad phase's candidates
    /// (`pair_search.rs`).
    pub(super) fn pair_active(
        &self,
        layout: &Layout,
        x: &[f64],
        v: &[f64],
        margin: f64,
        out: &mut Vec<BodyRow>,
    ) {
        let near = self.pair_candidates(layout, x, margin, true);
        self.pair_rows(layout, x, v, margin, &near, out);
    }

    /// The pair rows below `margin` among the candidate pairs `near`, appended to `out`.
    pub fn pair_rows(
        &self,
        layout: &Layout,
        x: &[f64],
        v: &[f64],
        margin: f64,
        near: &super::pair_search::Near,
        out: &mut Vec<BodyRow>,
    ) {
        let cols = &self.bodies.colliders;
        let push = |ball: Ball, c: usize, out: &mut Vec<BodyRow>| {
            let row = self.pair_row(layout, ball, c, x, v);
            if row.phi < margin {
                out.push(row);
            }
        };
        for (i, &(bi, ci)) in cols.iter().enumerate() {
            if !matches!(ci, Collider::Round(_)) {
                continue;
            }
            for &j in near.of(i).iter().filter(|&&j| j < cols.len()) {
                let (bj, cj) = cols[j];
                let takes = match cj {
                    Collider::Round(_) => j > i,
                    Collider::Cuboid(_) => true,
                    Collider::Cylinder(..) => false,
                    Collider::Capsule(..) => true,
                };
                if takes && j != i && !(layout.is_fixed(bi) && layout.is_fixed(bj)) {
                    push(Ball::Body(i), j, out);
                }
            }
        }
        for (q, &p) in near.particles.iter().enumerate() {
            for &j in near.of(near.nc + q) {
                let (_, cj) = cols[j];
                if !matches!(cj, Collider::Cylinder(..)) {
                    push(Ball::Particle(p), j, out);
                }
            }
        }
        self.box_pairs_active(layout, x, v, margin, near, out);
        self.capsule_active(layout, x, v, margin, out);
    }
}
