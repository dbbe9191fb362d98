//! Particle systems: emitters, lifetimes and active flags (issue 14, the course's first chapter).
//!
//! Files:
//! - `mod.rs`: [`Population`] (the emitters of a system and their slots) and [`MaskedSink`];
//! - `activity.rs`: [`Activity`], the active flags shared by the system, the per-particle terms
//!   and the contacts, and [`ActiveView`], one pass's view of them;
//! - `emitter.rs`: [`EmitterSpec`], the birth count `n = floor((t - t_last) rate)`, the birth
//!   regions and the seeded draws;
//! - [`crate::lifecycle`] (a module of its own above the system, whose energies it reads):
//!   `Lifecycle`, one run's births, deaths, ids and energy accounting.
//!
//! # The design: fixed capacity, active flags
//! A scene with emitters is built once, at load, with every slot of every emitter (its
//! `capacity`) as an ordinary particle of the layout, after all other particles: the state, the
//! mass matrix, the implicit integrators' sparse pattern and their symbolic factorizations are
//! sized once and never change. A slot is active while a particle lives in it; otherwise it is
//! parked: at rest at its emitter's centre, and outside everything:
//! - forces: `System::force` zeroes the force on inactive coordinates (as on fixed ones) and the
//!   per-particle terms (gravity, drag, fields) skip them; no spring, element or constraint can
//!   name a slot (the scene's indices stop before the first slot);
//! - Jacobians: `System::add_jacobians` passes the blocks through [`MaskedSink`], which zeroes the
//!   rows and columns of inactive coordinates, so an inactive particle's row of
//!   `M - a dfdv - b dfdx` is its mass alone, and Newton leaves it at rest;
//! - energies: the per-particle potentials skip inactive particles, and their kinetic energy is 0;
//! - contacts: obstacles make no rows for them;
//! - pair forces take the flags as a mask (`Option<&[bool]>`, [`ActiveView::mask`]).
//!
//! Ids are never reused: the scene's own particles keep their index as id, emitted ones get
//! `base, base + 1, ...` in birth order (a slot is reused, its id is not). A birth with every slot
//! of its emitter taken is counted (`refused`) and not made.
//!
//! At the end of each step the run's [`crate::lifecycle::Lifecycle`] kills the particles whose death time has come
//! (`birth + lifetime`, at the end of the step that contains it) or that left their emitter's
//! `kill_box`, then makes the step's births; the energy the particles take away or bring is
//! accumulated (`energy_removed`, `energy_born`: the system's total energy just before less just
//! after each change), so `E(t) - E(0) - born + removed` is what the energy check watches.

pub mod activity;
pub mod emitter;

pub use activity::{ActiveView, Activity};
pub use emitter::{EmitterSpec, KillBox, Region};

/// The id of an empty slot.
pub const NO_ID: u64 = u64::MAX;

use crate::linalg::{JacobianSink, MAX_BLOCK};
use std::ops::Range;
use std::sync::Arc;

/// The emitters of a system and their slots.
#[derive(Debug)]
pub struct Population {
    /// spatial dimension
    pub dim: usize,
    /// particles before the first slot (the scene's own, always active)
    pub base: usize,
    /// each emitter and its slots (particle indices)
    pub emitters: Vec<(EmitterSpec, Range<usize>)>,
    /// the active flags of every particle
    pub activity: Arc<Activity>,
}

impl Population {
    /// The emitters `specs` with their slots after the `base` particles of a scene.
    pub fn new(dim: usize, base: usize, specs: Vec<EmitterSpec>) -> Self {
        let mut next = base;
        let emitters: Vec<_> = specs
            .into_iter()
            .map(|s| {
                let r = next..next + s.capacity;
                next = r.end;
                (s, r)
            })
            .collect();
        let mut flags = vec![true; next];
        flags[base..].iter_mut().for_each(|f| *f = false);
        Population {
            dim,
            base,
            emitters,
            activity: Arc::new(Activity::new(flags)),
        }
    }

    /// Total number of particles (scene and slots).
    pub fn n_particles(&self) -> usize {
        self.activity.len()
    }

    /// Total number of slots.
    pub fn capacity(&self) -> usize {
        self.n_particles() - self.base
    }
}

/// A Jacobian sink that zeroes the rows and columns of inactive coordinates before passing a
/// block on: `P J P` with `P` the projector onto the active particles' coordinates (so the
/// implicit matrix's entries of a parked particle are its mass alone, in the same pattern).
pub struct MaskedSink<'a, 'b> {
    /// where the blocks go
    pub inner: &'a mut dyn JacobianSink,
    /// the flags of this pass
    pub view: &'a ActiveView<'b>,
    /// spatial dimension (a particle's coordinates are `p d .. p d + d`)
    pub dim: usize,
    /// coordinates below this are particles' (rigid bodies' come after and are always active)
    pub particle_dofs: usize,
}

impl MaskedSink<'_, '_> {
    #[inline]
    fn active_dof(&self, i: usize) -> bool {
        i >= self.particle_dofs || self.view.on(i / self.dim)
    }
}

impl JacobianSink for MaskedSink<'_, '_> {
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
        if dofs.iter().all(|&i| self.active_dof(i)) {
            return self.inner.add_block(dofs, dfdx, dfdv);
        }
        let k = dofs.len();
        let mut on = [false; MAX_BLOCK];
        for (o, &i) in on.iter_mut().zip(dofs) {
            *o = self.active_dof(i);
        }
        let mask = |src: &[f64], dst: &mut [f64]| {
            for r in 0..k {
                for c in 0..k {
                    dst[r * k + c] = if on[r] && on[c] { src[r * k + c] } else { 0.0 };
                }
            }
        };
        let (mut x, mut v) = ([0.0; MAX_BLOCK * MAX_BLOCK], [0.0; MAX_BLOCK * MAX_BLOCK]);
        if let Some(a) = dfdx {
            mask(a, &mut x[..k * k]);
        }
        if let Some(a) = dfdv {
            mask(a, &mut v[..k * k]);
        }
        self.inner
            .add_block(dofs, dfdx.map(|_| &x[..k * k]), dfdv.map(|_| &v[..k * k]));
    }

    fn add_pair_block(&mut self, dofs: &[usize], bx: &[f64; 9], bv: Option<&[f64; 9]>) {
        if dofs.iter().all(|&i| self.active_dof(i)) {
            return self.inner.add_pair_block(dofs, bx, bv);
        }
        // expanded (the trait's default), then masked by `add_block`
        let k = dofs.len();
        let d = k / 2;
        let (mut x, mut v) = ([0.0; MAX_BLOCK * MAX_BLOCK], [0.0; MAX_BLOCK * MAX_BLOCK]);
        for i in 0..d {
            for j in 0..d {
                for (sign, r, c) in [
                    (1.0, i, j),
                    (-1.0, i, d + j),
                    (-1.0, d + i, j),
                    (1.0, d + i, d + j),
                ] {
                    x[r * k + c] = sign * bx[i * 3 + j];
                    if let Some(bv) = bv {
                        v[r * k + c] = sign * bv[i * 3 + j];
                    }
                }
            }
        }
        self.add_block(dofs, Some(&x[..k * k]), bv.map(|_| &v[..k * k]));
    }
}
