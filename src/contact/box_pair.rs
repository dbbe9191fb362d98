//! Box-box contacts as body rows: each point of the manifold of [`crate::rigid::box_box`] (a
//! vertex under a face, an incident edge crossing a side plane, or two edges) is one row
//!
//! ```text
//! phi = the point's gap (box_box.rs),   n from the box it stands on to the other
//! J_n = n^T (G_A,p - G_B,p)             p fixed in both boxes (A: the box n points to)
//! ```
//! of the body QP (restitution and friction of `[contact] bodies`), of the simple response and
//! of the push-out, as the ball pairs of `body_pair.rs`. 3D boxes only (2D rectangles do not
//! collide with each other). The row's source `BodySource::BoxBox(i, j, feature)` holds the
//! features, so it is re-evaluated at moved positions.

use super::body::{BodyRow, BodySource};
use super::pair_search::Near;
use super::ContactSet;
use crate::rigid::box_box::{self, BoxFeature, Obb, MAX_MANIFOLD};
use crate::rigid::collider::{Collider, Pose};
use crate::rigid::point::Attach;
use crate::state::Layout;

impl ContactSet {
    /// The two boxes of colliders `i`, `j` (their layout bodies, poses and boxes).
    fn box_pair(&self, layout: &Layout, i: usize, j: usize, x: &[f64]) -> Option<[(usize, Pose, Obb); 2]> {
        let cols = &self.bodies.colliders;
        let one = |c: usize| match cols[c] {
            (b, Collider::Cuboid(h)) => {
                let pose = Pose::of(layout, b, x);
                Some((b, pose, Obb::of(&pose, &h)))
            }
            _ => None,
        };
        Some([one(i)?, one(j)?])
    }

    /// The row of `feature` of the boxes of colliders `i` and `j`.
    pub(super) fn box_box_row(
        &self,
        layout: &Layout,
        (i, j): (usize, usize),
        feature: BoxFeature,
        x: &[f64],
        v: &[f64],
    ) -> BodyRow {
        let [a, b] = self
            .box_pair(layout, i, j, x)
            .expect("a box-box row names two boxes");
        let pt = box_box::eval(&a.2, &b.2, feature);
        let (to, other) = if pt.toward_b { (&b, &a) } else { (&a, &b) };
        let local = |s: &(usize, Pose, Obb), p: &[f64; 3]| Attach::Body {
            body: s.0,
            at: s.1.to_body(&[p[0] - s.1.c[0], p[1] - s.1.c[1], p[2] - s.1.c[2]]),
        };
        let pa = (to.0, local(to, &pt.p_toward));
        let pb = (other.0, local(other, &pt.p_other));
        let coef = (self.bodies.restitution, self.bodies.friction);
        let src = BodySource::BoxBox(i, j, feature);
        BodyRow::of_points(layout, src, pa, Some(pb), &pt.n, pt.phi, coef, x, v)
    }

    /// The box-box rows below `margin` of the candidate pairs `near` (3D only).
    pub(super) fn box_pairs_active(
        &self,
        layout: &Layout,
        x: &[f64],
        v: &[f64],
        margin: f64,
        near: &Near,
        out: &mut Vec<BodyRow>,
    ) {
        if layout.dim != 3 {
            return;
        }
        let cols = &self.bodies.colliders;
        let mut features = [BoxFeature::EdgeEdge { ea: 0, eb: 0 }; MAX_MANIFOLD];
        for i in 0..cols.len() {
            for &j in near.of(i).iter().filter(|&&j| j > i && j < cols.len()) {
                if layout.is_fixed(cols[i].0) && layout.is_fixed(cols[j].0) {
                    continue;
                }
                let Some([a, b]) = self.box_pair(layout, i, j, x) else {
                    continue;
                };
                let n = box_box::manifold(&a.2, &b.2, margin, &mut features);
                for &f in &features[..n] {
                    out.push(self.box_box_row(layout, (i, j), f, x, v));
                }
            }
        }
    }
}
