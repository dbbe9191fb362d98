//! Filling [`super::ImplicitMatrix`]: the sink that adds the terms' Jacobian blocks into the
//! precomputed CSC slots (`A += -cx dfdx - cv dfdv`, and `y += dfdx w` in the same pass), on one
//! thread or on two.
//!
//! **Two threads** ([`ParallelPlan`], with `--parallel` when the solver splits the system into two
//! domains and a separator, [`super::split`]). The elements of the terms that can assemble any
//! subset of their elements (`Force::assembles_subsets`: every soft condition) are dealt into three
//! lists: those whose coordinates are all in domain 0, all in domain 1, and the rest (touching the
//! separator or a fixed body). The first two lists are assembled at the same time on two threads,
//! then the third, and the other terms, on one. Entries of domain-0 elements and of domain-1
//! elements lie in different rows and columns of `A`, and their product entries in different
//! coordinates, so the two threads never add into the same place: the plan checks it once, entry
//! by entry, and is not made otherwise.

use crate::model::{JacobianSink, Stiffness};
use crate::system::System;

use super::NONE;

/// Where a sink adds its values: a slice it owns, or an array shared by two threads that add at
/// disjoint indices.
pub(crate) trait Accumulate {
    /// `self[i] += v`
    fn add(&mut self, i: usize, v: f64);
}

impl Accumulate for &mut [f64] {
    #[inline]
    fn add(&mut self, i: usize, v: f64) {
        self[i] += v;
    }
}

/// An array written by two threads at disjoint indices ([`ParallelPlan`] checks the indices of the
/// two threads once, when it is made).
#[derive(Clone, Copy)]
pub(crate) struct Shared {
    ptr: *mut f64,
    len: usize,
}

// SAFETY: a `Shared` is only handed to the two threads of `ParallelPlan::assemble`, whose index
// sets are disjoint (checked in `ParallelPlan::new`), and lives no longer than the borrow it was
// made from (the `assemble` call).
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

impl Shared {
    fn new(s: &mut [f64]) -> Self {
        Shared {
            ptr: s.as_mut_ptr(),
            len: s.len(),
        }
    }
}

impl Accumulate for Shared {
    #[inline]
    fn add(&mut self, i: usize, v: f64) {
        assert!(i < self.len);
        // SAFETY: in bounds (checked above); no other thread writes index `i` during the
        // assembly (the plan's disjointness check), and the array outlives the assembly.
        unsafe { *self.ptr.add(i) += v }
    }
}

/// Adds blocks into the slots, in the declared order (`cursor`), or, for a subset of a term's
/// elements, at each element's own slots (`subset`).
pub(crate) struct AssemblySink<'a, V, Y> {
    slots: &'a [u32],
    cursor: usize,
    /// (the term's elements being added, the next one, the term's first block, block starts)
    subset: Option<(&'a [u32], usize, usize, &'a [u32])>,
    vals: V,
    cv: f64,
    cx: f64,
    product: Option<(&'a [f64], Y)>,
}

impl<'a> AssemblySink<'a, &'a mut [f64], &'a mut [f64]> {
    /// The one-thread sink over all blocks in order.
    pub(crate) fn sequential(
        slots: &'a [u32],
        vals: &'a mut [f64],
        cv: f64,
        cx: f64,
        product: Option<(&'a [f64], &'a mut [f64])>,
    ) -> Self {
        AssemblySink {
            slots,
            cursor: 0,
            subset: None,
            vals,
            cv: -cv,
            cx: -cx,
            product,
        }
    }
}

impl<V: Accumulate, Y: Accumulate> AssemblySink<'_, V, Y> {
    /// Slots consumed so far (sequential use).
    pub(crate) fn cursor(&self) -> usize {
        self.cursor
    }

    /// The `kk` slots of the next block.
    #[inline]
    fn next_slots(&mut self, kk: usize) -> usize {
        if let Some((elements, next, base, starts)) = &mut self.subset {
            self.cursor = starts[*base + elements[*next] as usize] as usize;
            *next += 1;
        }
        let c = self.cursor;
        self.cursor += kk;
        c
    }
}

impl<V: Accumulate, Y: Accumulate> JacobianSink for AssemblySink<'_, V, Y> {
    #[inline]
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
        let k = dofs.len();
        let start = self.next_slots(k * k);
        let slots = &self.slots[start..start + k * k];
        let (cx, cv) = (self.cx, self.cv);
        for e in 0..k * k {
            let s = slots[e];
            if s != NONE {
                let a = dfdx.map_or(0.0, |x| cx * x[e]) + dfdv.map_or(0.0, |v| cv * v[e]);
                self.vals.add(s as usize, a);
            }
        }
        if let (Some(x), Some((w, y))) = (dfdx, self.product.as_mut()) {
            for i in 0..k {
                let mut s = 0.0;
                for j in 0..k {
                    s += x[i * k + j] * w[dofs[j]];
                }
                y.add(dofs[i], s);
            }
        }
    }

    /// The pair form `[[B, -B], [-B, B]]`: the same `4 d^2` slots, from `d^2` values; the product
    /// `y_a += Bx (w_a - w_b)`, `y_b -= Bx (w_a - w_b)`.
    #[inline]
    fn add_pair_block(&mut self, dofs: &[usize], bx: &[f64; 9], bv: Option<&[f64; 9]>) {
        let k = dofs.len();
        let d = k / 2;
        let start = self.next_slots(k * k);
        let slots = &self.slots[start..start + k * k];
        for i in 0..d {
            for j in 0..d {
                let b = self.cx * bx[i * 3 + j] + bv.map_or(0.0, |bv| self.cv * bv[i * 3 + j]);
                for (sign, r, c) in [
                    (1.0, i, j),
                    (-1.0, i, d + j),
                    (-1.0, d + i, j),
                    (1.0, d + i, d + j),
                ] {
                    let s = slots[r * k + c];
                    if s != NONE {
                        self.vals.add(s as usize, sign * b);
                    }
                }
            }
        }
        if let Some((w, y)) = self.product.as_mut() {
            for i in 0..d {
                let mut s = 0.0;
                for j in 0..d {
                    s += bx[i * 3 + j] * (w[dofs[j]] - w[dofs[d + j]]);
                }
                y.add(dofs[i], s);
                y.add(dofs[d + i], -s);
            }
        }
    }
}

/// The two-thread assembly: for each term that assembles subsets, its elements of domain 0, of
/// domain 1 and the rest (see the module documentation).
pub struct ParallelPlan {
    lists: Vec<Option<[Vec<u32>; 3]>>,
}

impl ParallelPlan {
    /// The plan for the split `side` of the free coordinates, or `None` when no term can assemble
    /// subsets or (it cannot happen by construction) the two domains' entries overlap.
    pub(crate) fn new(
        sys: &System,
        side: &[u8],
        free_of: &[u32],
        block_slots: &[u32],
        block_start: &[u32],
    ) -> Option<Self> {
        let mut lists = Vec::with_capacity(sys.forces.len());
        let mut any = false;
        for term in &sys.forces {
            if !term.assembles_subsets() {
                lists.push(None);
                continue;
            }
            any = true;
            let mut l: [Vec<u32>; 3] = Default::default();
            let mut e = 0u32;
            term.jacobian_pattern(&mut |dofs: &[usize]| {
                let mut class = None;
                for &g in dofs {
                    let f = free_of[g];
                    let c = if f == NONE { 2 } else { side[f as usize].min(2) };
                    class = match class {
                        None => Some(c),
                        Some(a) if a == c => Some(a),
                        Some(_) => Some(2),
                    };
                }
                l[class.unwrap_or(2) as usize].push(e);
                e += 1;
            });
            lists.push(Some(l));
        }
        if !any {
            return None;
        }
        // the check that makes `Shared` sound: no slot and no coordinate added by both threads
        let nnz = block_slots
            .iter()
            .filter(|&&s| s != NONE)
            .map(|&s| s as usize + 1)
            .max()?;
        let mut owner = vec![0u8; nnz];
        let mut first_block = 0usize;
        for (term, l) in sys.forces.iter().zip(&lists) {
            let mut count = 0usize;
            term.jacobian_pattern(&mut |_| count += 1);
            if let Some(l) = l {
                for d in 0..2 {
                    for &e in &l[d] {
                        let b = first_block + e as usize;
                        let range = block_start[b] as usize..block_start[b + 1] as usize;
                        for &s in &block_slots[range] {
                            if s == NONE {
                                continue;
                            }
                            let o = &mut owner[s as usize];
                            if *o != 0 && *o != d as u8 + 1 {
                                return None;
                            }
                            *o = d as u8 + 1;
                        }
                    }
                }
            }
            first_block += count;
        }
        // coordinates: a domain element has only free coordinates of its own domain (by its
        // class), and each free coordinate has one side, so the product entries are disjoint too
        Some(ParallelPlan { lists })
    }

    /// Adds every term's blocks into `vals` (zeroed, with the masses) and the product.
    pub(crate) fn assemble<'a>(
        &'a self,
        sys: &System,
        (t, x, v, mode): (f64, &[f64], &[f64], Stiffness),
        (slots, starts, term_block): (&'a [u32], &'a [u32], &[u32]),
        vals: &mut [f64],
        (cv, cx): (f64, f64),
        product: Option<(&'a [f64], &mut [f64])>,
    ) {
        let vals = Shared::new(vals);
        let (w, y) = match product {
            Some((w, y)) => (Some(w), Some(Shared::new(y))),
            None => (None, None),
        };
        let product = w.zip(y);
        let sink =
            |subset: Option<(&'a [u32], usize)>| shared_sink(slots, starts, subset, vals, (cv, cx), product);
        let domain = |d: usize| {
            for (k, term) in sys.forces.iter().enumerate() {
                if let Some(l) = &self.lists[k] {
                    let mut s = sink(Some((&l[d], term_block[k] as usize)));
                    term.add_jacobians_of(t, x, v, mode, &l[d], &mut s);
                }
            }
        };
        rayon::join(|| domain(0), || domain(1));
        for (k, term) in sys.forces.iter().enumerate() {
            match &self.lists[k] {
                Some(l) => {
                    let mut s = sink(Some((&l[2], term_block[k] as usize)));
                    term.add_jacobians_of(t, x, v, mode, &l[2], &mut s);
                }
                None => {
                    let mut s = sink(None);
                    s.cursor = starts[term_block[k] as usize] as usize;
                    term.add_jacobians(t, x, v, mode, &mut s);
                }
            }
        }
    }
}

/// A sink over shared arrays (one of the threads of [`ParallelPlan::assemble`]).
fn shared_sink<'a>(
    slots: &'a [u32],
    starts: &'a [u32],
    subset: Option<(&'a [u32], usize)>,
    vals: Shared,
    (cv, cx): (f64, f64),
    product: Option<(&'a [f64], Shared)>,
) -> AssemblySink<'a, Shared, Shared> {
    AssemblySink {
        slots,
        cursor: 0,
        subset: subset.map(|(l, base)| (l, 0, base, starts)),
        vals,
        cv: -cv,
        cx: -cx,
        product,
    }
}
