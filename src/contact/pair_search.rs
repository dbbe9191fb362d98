//! The candidate body pairs of a step: the broad phase ([`crate::rigid::broad_phase`], sweep and
//! prune over the colliders' and the free particles' bounding boxes) as neighbour lists, which the
//! narrow phase (`body_pair.rs`, `box_pair.rs`) walks instead of every pair.
//!
//! Items are the colliders `0..nc` (indices of [`super::BodyContacts::colliders`]), then the free
//! active particles `nc..` ([`Near::particles`]); particles do not pair with each other. Each
//! item's neighbours are sorted, so the rows come out in the order of the all-pairs loops, and
//! the broad phase changes the contact set in nothing (tests/rigid_box_box.rs).

use super::ContactSet;
use crate::rigid::broad_phase::{all_pairs, sweep_and_prune, Aabb};
use crate::rigid::collider::Pose;
use crate::state::Layout;

/// The candidate pairs of one state as neighbour lists.
#[derive(Clone, Debug, Default)]
pub struct Near {
    /// the free active particles (layout indices), items `nc..`
    pub particles: Vec<usize>,
    /// number of colliders
    pub nc: usize,
    /// the candidate pairs `(i, j)`, `i < j`, sorted
    pub pairs: Vec<(usize, usize)>,
    start: Vec<usize>,
    list: Vec<usize>,
}

impl Near {
    /// The neighbours of item `i`, increasing.
    pub fn of(&self, i: usize) -> &[usize] {
        if i + 1 >= self.start.len() {
            return &[];
        }
        &self.list[self.start[i]..self.start[i + 1]]
    }

    /// Number of candidate pairs.
    pub fn n_pairs(&self) -> usize {
        self.pairs.len()
    }

    /// The neighbour lists of the pairs (both ways), each sorted.
    fn index(&mut self, n: usize) {
        self.start.clear();
        self.start.resize(n + 1, 0);
        for &(i, j) in &self.pairs {
            self.start[i + 1] += 1;
            self.start[j + 1] += 1;
        }
        for k in 0..n {
            self.start[k + 1] += self.start[k];
        }
        self.list.clear();
        self.list.resize(self.start[n], 0);
        // `start[i]` is item `i`'s cursor while filling; it ends at the next item's start, so the
        // starts shift back by one afterwards
        for &(i, j) in &self.pairs {
            self.list[self.start[i]] = j;
            self.start[i] += 1;
            self.list[self.start[j]] = i;
            self.start[j] += 1;
        }
        for k in (1..n).rev() {
            self.start[k] = self.start[k - 1];
        }
        if n > 0 {
            self.start[0] = 0;
        }
        for k in 0..n {
            self.list[self.start[k]..self.start[k + 1]].sort_unstable();
        }
    }
}

impl ContactSet {
    /// The candidate pairs at `x` within `margin`: by sweep and prune (`broad`), or every pair
    /// (the all-pairs search, the reference).
    pub fn pair_candidates(&self, layout: &Layout, x: &[f64], margin: f64, broad: bool) -> Near {
        let cols = &self.bodies.colliders;
        let mut near = Near {
            nc: cols.len(),
            ..Default::default()
        };
        if cols.is_empty() {
            return near;
        }
        let on = crate::particles::ActiveView::of(self.activity.as_deref());
        let np = super::row::n_particles(layout);
        near.particles
            .extend((0..np).filter(|&p| !layout.is_fixed(p) && on.on(p)));
        let mut boxes: Vec<Aabb> = cols
            .iter()
            .map(|(b, c)| Aabb::of(Some(c), &Pose::of(layout, *b, x)))
            .collect();
        boxes.extend(
            near.particles
                .iter()
                .map(|&p| Aabb::of(None, &Pose::of(layout, p, x))),
        );
        if broad {
            let m = margin.max(0.0);
            sweep_and_prune(&boxes, cols.len(), m, &mut Vec::new(), &mut near.pairs);
        } else {
            // every pair (no bounding-box test): the narrow phase alone decides
            all_pairs(&boxes, cols.len(), f64::INFINITY, &mut near.pairs);
        }
        near.index(boxes.len());
        near
    }
}
