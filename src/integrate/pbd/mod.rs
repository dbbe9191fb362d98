//! Position-based comparators of the Newton-based integrators: XPBD and projective dynamics.
//!
//! Files:
//! - `mod.rs` (this file): their settings ([`PbdSettings`], the `[integrator]` keys
//!   `iterations`, `substeps`, `variant`, `relaxation`, `chebyshev`), [`Variant`], and the checks
//!   they share (particles only);
//! - [`xpbd`]: extended position-based dynamics (Macklin, Müller & Chentanez 2016) with small
//!   steps (Macklin et al. 2019), Gauss-Seidel and Jacobi sweeps;
//! - [`projective`]: projective dynamics' local/global solve of the backward Euler step
//!   (Bouaziz et al. 2014; Liu et al. 2013), with Chebyshev acceleration (Wang 2015).
//!
//! Both step the soft terms through the [`crate::model::Condition`] rows the compliant
//! formulation uses ([`crate::model::CompliantRows`]); the other terms (gravity, drag, fields,
//! and soft elements with `ks = 0`) act as explicit forces at the start of each (sub)step. Contacts
//! are the step pipeline's contact stage after the step (position weight 1, as symplectic Euler).

pub mod projective;
pub mod xpbd;

use super::StepError;
use crate::state::BodyKind;
use crate::system::System;

/// How XPBD sweeps its constraints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Variant {
    /// one constraint after the other, each seeing the corrections before it
    #[default]
    GaussSeidel,
    /// every constraint from the sweep's start positions, corrections summed and scaled by the
    /// number of constraints on each particle
    Jacobi,
}

impl Variant {
    /// Every variant, in the order the documentation lists them.
    pub const ALL: [Variant; 2] = [Variant::GaussSeidel, Variant::Jacobi];
    /// Its name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Variant::GaussSeidel => "gauss-seidel",
            Variant::Jacobi => "jacobi",
        }
    }
    /// From a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Variant::ALL.into_iter().find(|v| v.name() == s)
    }
}

/// The settings of the position-based integrators (`[integrator]` keys).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PbdSettings {
    /// solver iterations per (sub)step: XPBD's constraint sweeps, projective dynamics'
    /// local/global iterations (default 10)
    pub iterations: usize,
    /// XPBD's substeps per step (default 1; projective dynamics takes one step)
    pub substeps: usize,
    /// XPBD's sweep (default Gauss-Seidel)
    pub variant: Variant,
    /// the Jacobi variant's relaxation `omega` (default 1, in (0, 2))
    pub relaxation: f64,
    /// projective dynamics' Chebyshev acceleration with this spectral radius estimate `rho`
    /// (in (0, 1)); `None` (the default): plain local/global iterations
    pub chebyshev: Option<f64>,
}

impl Default for PbdSettings {
    fn default() -> Self {
        PbdSettings {
            iterations: 10,
            substeps: 1,
            variant: Variant::GaussSeidel,
            relaxation: 1.0,
            chebyshev: None,
        }
    }
}

/// The largest `iterations` and `substeps` a scene may ask for (each).
pub const MAX_COUNT: usize = 1_000_000;

/// Refuses systems with bodies other than particles (both methods move points).
fn particles_only(sys: &System, integrator: &'static str) -> Result<(), StepError> {
    let l = &sys.layout;
    if (0..l.n_bodies()).any(|b| l.kind(b) != BodyKind::Particle) {
        return Err(StepError::RigidBodiesUnsupported { integrator });
    }
    Ok(())
}

/// The soft elements a position-based method takes over (one list per term, as
/// [`System::force_except`] reads it: `true` for an element with `ks > 0`, an empty list for a
/// term without rows), and the `(term, element)` pairs of those elements.
fn soft_elements(sys: &System) -> (Vec<Vec<bool>>, Vec<(usize, usize)>) {
    let mut skip = vec![Vec::new(); sys.forces.len()];
    let mut list = Vec::new();
    for (t, term) in sys.forces.iter().enumerate() {
        let Some(rows) = term.compliant() else {
            continue;
        };
        let mask: Vec<bool> = (0..rows.count()).map(|e| rows.element(e).1 > 0.0).collect();
        for (e, _) in mask.iter().enumerate().filter(|(_, &m)| m) {
            list.push((t, e));
        }
        skip[t] = mask;
    }
    (skip, list)
}
