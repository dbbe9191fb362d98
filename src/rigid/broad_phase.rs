//! The broad phase of body-body contacts: an axis-aligned bounding box per collider (and per
//! particle, a point), and sorted sweep and prune on one axis (Baraff 1992; Cohen et al. 1995),
//! so that the narrow phase sees only the pairs whose boxes overlap.
//!
//! ```text
//! box (half edges h, rotation R):        half extent along world k   e_k = sum_j |R_kj| h_j
//! ball / disk (radius r):                e_k = r
//! cylinder (radius r, half length l, world axis u = R e_3):  e_k = l |u_k| + r sqrt(1 - u_k^2)
//! particle:                              e_k = 0
//! ```
//! Each extent is exact for its shape (the support function along `+-e_k`), so a pair whose
//! gap is below `margin` always has boxes that overlap within `margin` on every axis: the
//! broad phase loses no contact. The sweep sorts the boxes by their low end on the axis of the
//! widest spread of centres and scans each box's successors while they start before its high
//! end (plus `margin`), testing the other two axes: `O(n log n + k)` for `k` overlapping pairs,
//! against the `n (n - 1) / 2` of testing every pair. Items `solid..` are points (particles)
//! that never pair with each other.

use super::collider::{Collider, Pose};

/// An axis-aligned box (world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// low corner
    pub lo: [f64; 3],
    /// high corner
    pub hi: [f64; 3],
}

impl Aabb {
    /// The bounding box of `collider` at `pose` (`None`: a point, a particle).
    pub fn of(collider: Option<&Collider>, pose: &Pose) -> Aabb {
        let r = &pose.rot;
        let mut e = [0.0; 3];
        for (k, ek) in e.iter_mut().enumerate() {
            *ek = match collider {
                None => 0.0,
                Some(Collider::Round(rad)) => *rad,
                Some(Collider::Cuboid(h)) => (0..3).map(|j| r[(k, j)].abs() * h[j]).sum(),
                Some(Collider::Cylinder(rad, l)) => {
                    let u = r[(k, 2)];
                    l * u.abs() + rad * (1.0 - u * u).max(0.0).sqrt()
                }
                // the axis segment `c + R (0, 0, t)`, `|t| <= l`, swept by a ball of radius `rad`
                Some(Collider::Capsule(rad, l)) => l * r[(k, 2)].abs() + rad,
            };
        }
        Aabb {
            lo: [pose.c[0] - e[0], pose.c[1] - e[1], pose.c[2] - e[2]],
            hi: [pose.c[0] + e[0], pose.c[1] + e[1], pose.c[2] + e[2]],
        }
    }

    /// Whether the boxes overlap within `margin` on axis `k`.
    #[inline]
    pub fn overlaps_on(&self, o: &Aabb, k: usize, margin: f64) -> bool {
        self.lo[k] <= o.hi[k] + margin && o.lo[k] <= self.hi[k] + margin
    }

    /// Whether the boxes overlap within `margin` on every axis.
    pub fn overlaps(&self, o: &Aabb, margin: f64) -> bool {
        (0..3).all(|k| self.overlaps_on(o, k, margin))
    }
}

/// The axis along which the boxes' centres spread most.
fn sweep_axis(boxes: &[Aabb]) -> usize {
    let spread = |k: usize| {
        let (lo, hi) = boxes.iter().fold((f64::MAX, f64::MIN), |(lo, hi), b| {
            let c = 0.5 * (b.lo[k] + b.hi[k]);
            (lo.min(c), hi.max(c))
        });
        hi - lo
    };
    (0..3)
        .max_by(|&a, &b| spread(a).total_cmp(&spread(b)))
        .unwrap_or(0)
}

/// The pairs `(i, j)`, `i < j`, whose boxes overlap within `margin`, sorted, by sweep and prune;
/// items `solid..` are points that do not pair with each other. `order` is scratch.
pub fn sweep_and_prune(
    boxes: &[Aabb],
    solid: usize,
    margin: f64,
    order: &mut Vec<usize>,
    out: &mut Vec<(usize, usize)>,
) {
    out.clear();
    order.clear();
    order.extend(0..boxes.len());
    let k = sweep_axis(boxes);
    order.sort_unstable_by(|&a, &b| boxes[a].lo[k].total_cmp(&boxes[b].lo[k]));
    for (s, &i) in order.iter().enumerate() {
        let bi = &boxes[i];
        for &j in &order[s + 1..] {
            let bj = &boxes[j];
            if bj.lo[k] > bi.hi[k] + margin {
                break;
            }
            if (i < solid || j < solid) && bi.overlaps(bj, margin) {
                out.push((i.min(j), i.max(j)));
            }
        }
    }
    out.sort_unstable();
}

/// The same pairs by testing every pair (the reference of the tests).
pub fn all_pairs(boxes: &[Aabb], solid: usize, margin: f64, out: &mut Vec<(usize, usize)>) {
    out.clear();
    for i in 0..boxes.len().min(solid) {
        for j in i + 1..boxes.len() {
            if boxes[i].overlaps(&boxes[j], margin) {
                out.push((i, j));
            }
        }
    }
}
