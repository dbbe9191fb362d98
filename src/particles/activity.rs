//! Active flags: which particle slots take part in the dynamics.
//!
//! A scene with emitters is allocated once, at load, with every slot of every emitter's capacity
//! (the course's fixed-size array with active flags). A slot is *active* while a particle lives in
//! it and *parked* otherwise: at rest (`v = 0`) at its emitter's centre, outside every force,
//! energy, constraint and contact (see `crate::particles` for how each part honours the flags).
//!
//! The flags are shared (`Arc`) by the system, the per-particle force terms and the contact set,
//! and are changed only between steps, by the run's [`crate::lifecycle::Lifecycle`]. A system is
//! shared by the runs of an experiment, so a run takes the activity's run lock
//! ([`Activity::lock_run`]) for its whole length: two runs of one emitter scene never interleave
//! (they run one after the other). Readers take a read lock for one pass over the particles.

use std::sync::{Mutex, MutexGuard, RwLock, RwLockReadGuard};

/// The active flags of every particle of a system (particles that are not emitter slots are
/// always active).
#[derive(Debug)]
pub struct Activity {
    flags: RwLock<Vec<bool>>,
    initial: Vec<bool>,
    run: Mutex<()>,
}

impl Activity {
    /// Flags starting at `initial` (one per particle).
    pub fn new(initial: Vec<bool>) -> Self {
        Activity {
            flags: RwLock::new(initial.clone()),
            initial,
            run: Mutex::new(()),
        }
    }

    /// Number of particles flagged.
    pub fn len(&self) -> usize {
        self.initial.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.initial.is_empty()
    }

    /// The flags, for one pass (a read lock): `Option<&[bool]>` for the pair-list builder is
    /// `Some(&view)`.
    pub fn read(&self) -> RwLockReadGuard<'_, Vec<bool>> {
        self.flags.read().unwrap_or_else(|e| e.into_inner())
    }

    /// Sets the flag of particle `p` (between steps only).
    pub fn set(&self, p: usize, on: bool) {
        let mut f = self.flags.write().unwrap_or_else(|e| e.into_inner());
        f[p] = on;
    }

    /// Back to the flags of the loaded scene (every emitter slot parked).
    pub fn reset(&self) {
        let mut f = self.flags.write().unwrap_or_else(|e| e.into_inner());
        f.copy_from_slice(&self.initial);
    }

    /// Exclusive use of the flags for one run (held by [`crate::lifecycle::Lifecycle`]).
    pub fn lock_run(&self) -> MutexGuard<'_, ()> {
        self.run.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A view of the flags for one pass over the particles: every particle active when the system
/// has no emitters.
pub struct ActiveView<'a>(Option<RwLockReadGuard<'a, Vec<bool>>>);

impl<'a> ActiveView<'a> {
    /// The view of `activity` (`None`: all active).
    #[inline]
    pub fn of(activity: Option<&'a Activity>) -> Self {
        ActiveView(activity.map(Activity::read))
    }
    /// Whether particle `p` is active (particles beyond the flags, such as rigid bodies' indices,
    /// count as active).
    #[inline]
    pub fn on(&self, p: usize) -> bool {
        match &self.0 {
            None => true,
            Some(f) => f.get(p).copied().unwrap_or(true),
        }
    }
    /// The flags as a slice (`None`: all active), for `Option<&[bool]>` interfaces.
    #[inline]
    pub fn mask(&self) -> Option<&[bool]> {
        self.0.as_deref().map(|v| v.as_slice())
    }
}
