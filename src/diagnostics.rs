//! Diagnostics: energies, momenta and divergence detection.
//!
//! Divergence is data. A run stops with status `diverged` when
//! - the state turns non-finite,
//! - the energy moves away from its initial value by more than `energy_factor` times the system's
//!   energy scale ([`crate::system::System::energy_scale`]: initial kinetic energy, plus the magnitude
//!   of each initial potential, plus what each term can put in, such as `m |g|` times the size of the
//!   scene for gravity). Comparing with that scale rather than with `E(0)` alone judges a chain
//!   released from rest at zero height (`E(0) = 0`) correctly,
//! - or a step fails (a factorization, a linear solve, a Newton solve).

use crate::system::{Energies, System};

/// Default factor of the energy scale beyond which a run is declared diverged.
pub const DEFAULT_ENERGY_FACTOR: f64 = 100.0;

/// What the diagnostics found wrong with a completed step's state (all of kind
/// [`crate::divergence::DivergenceKind::Instability`]); the Display is the run's divergence reason.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Instability {
    /// a coordinate or velocity is NaN or infinite
    #[error("non-finite state")]
    NonFiniteState,
    /// the total energy is NaN or infinite
    #[error("non-finite energy")]
    NonFiniteEnergy,
    /// `|E - E0|` exceeds `factor` times the energy scale
    #[error("energy blow-up: |E - E0| = {drift:.3e} J exceeds {factor} x the energy scale {scale:.3e} J")]
    EnergyBlowUp {
        /// `|E - E0|` (J)
        drift: f64,
        /// the blow-up factor
        factor: f64,
        /// the energy scale (J)
        scale: f64,
    },
}

/// Energy bookkeeping over a run.
#[derive(Clone, Debug)]
pub struct EnergyWatch {
    /// initial total energy (J)
    pub initial: f64,
    /// last total energy (J)
    pub last: f64,
    /// energy scale (J) used by the blow-up test
    pub scale: f64,
    /// maximum over steps of |E(t) - offset - E(0)| (J; see [`EnergyWatch::offset`])
    pub max_abs_drift: f64,
    /// blow-up threshold factor
    pub factor: f64,
    /// scratch for per-term energies
    pub energies: Energies,
    /// energy brought in less energy taken out by particles born and removed (J; 0 without
    /// emitters): the drift is `|E - offset - E(0)|`
    pub offset: f64,
}

impl EnergyWatch {
    /// Starts watching at `(x, v)`.
    pub fn new(sys: &System, x: &[f64], v: &[f64], factor: f64) -> Self {
        let mut energies = Energies::default();
        sys.energies(x, v, &mut energies);
        let e0 = energies.total();
        EnergyWatch {
            initial: e0,
            last: e0,
            scale: sys.energy_scale(x, v).max(1e-12),
            max_abs_drift: 0.0,
            factor,
            energies,
            offset: 0.0,
        }
    }

    /// Records the energy at `(x, v)`; returns what blew up when it has (its Display is the
    /// run's divergence reason).
    pub fn observe(&mut self, sys: &System, x: &[f64], v: &[f64]) -> Option<Instability> {
        sys.energies(x, v, &mut self.energies);
        let e = self.energies.total();
        self.last = e;
        if !e.is_finite() {
            return Some(Instability::NonFiniteEnergy);
        }
        let drift = (e - self.offset - self.initial).abs();
        self.max_abs_drift = self.max_abs_drift.max(drift);
        if drift > self.factor * self.scale {
            return Some(Instability::EnergyBlowUp {
                drift,
                factor: self.factor,
                scale: self.scale,
            });
        }
        None
    }

    /// `max_abs_drift / |E(0)|`, or `None` when `E(0) = 0`.
    pub fn max_rel_drift(&self) -> Option<f64> {
        if self.initial == 0.0 {
            None
        } else {
            Some(self.max_abs_drift / self.initial.abs())
        }
    }
}
