//! One run's particle lifecycle: deaths, births, ids and the energy they carry (issue 14; the
//! slots, flags and emitters it works on are in [`crate::particles`], which knows no system: this
//! module, which needs the system's energies, sits above both).
//!
//! At the end of every step (time `t`), [`Lifecycle::after_step`]:
//! 1. kills every emitted particle whose death time `birth + lifetime` is `<= t` (so it dies at
//!    the end of the step that contains its death time) or that is outside its emitter's
//!    `kill_box`: its slot is parked (at rest at the emitter's centre, inactive) and freed;
//! 2. makes each emitter's births `n = floor((t - t_last) rate)` (`crate::particles::emitter`)
//!    in its free slots, the lowest free slot first, and counts those with no free slot as
//!    refused;
//! 3. accounts the energy: `energy_removed += E(before the deaths) - E(after)`,
//!    `energy_born += E(after the births) - E(before)`, with `E` the system's total energy
//!    (kinetic plus every potential term), so that `E(t) - E(0) - energy_born + energy_removed`
//!    changes only by what the integrator does.
//!
//! Everything is allocated in [`Lifecycle::new`]: steps with births and deaths do not allocate.

use crate::particles::Population;
pub use crate::particles::NO_ID;
use crate::state::ParticleCoords;
use crate::state::State;
use crate::system::{Energies, System};
use rand_chacha::ChaCha8Rng;
use std::sync::MutexGuard;

/// Counts of a run's lifecycle (births and deaths since the run's start, or since the last
/// [`Lifecycle::take_row`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ParticleCounts {
    /// particles born
    pub births: u64,
    /// particles that died (lifetime or kill box)
    pub deaths: u64,
    /// births refused for want of a free slot (counted, not made)
    pub refused: u64,
    /// particles alive now (the scene's own included)
    pub alive: u64,
    /// energy brought by the births (J), cumulative
    pub energy_born: f64,
    /// energy taken away by the deaths (J), cumulative
    pub energy_removed: f64,
}

/// The births and deaths of one run of a system with emitters.
pub struct Lifecycle<'a> {
    pop: &'a Population,
    coords: ParticleCoords,
    _run: MutexGuard<'a, ()>,
    rngs: Vec<ChaCha8Rng>,
    /// births counted so far per emitter (made and refused): `t_last = start + counted / rate`
    counted: Vec<u64>,
    /// free slots of each emitter, a stack with the lowest slot on top
    free: Vec<Vec<usize>>,
    /// the id of each particle's occupant, [`NO_ID`] for an empty slot
    ids: Vec<u64>,
    /// the death time of each particle (s; infinite: immortal)
    death: Vec<f64>,
    /// the birth time of each particle (s; the scene's own: the run's start)
    birth: Vec<f64>,
    /// the age scale of immortal particles (s; the run's length, see [`Lifecycle::set_horizon`])
    horizon: f64,
    next_id: u64,
    dying: Vec<usize>,
    energies: Energies,
    total: ParticleCounts,
    since: ParticleCounts,
}

impl<'a> Lifecycle<'a> {
    /// The lifecycle of a run of `sys` (None when it has no emitters) from `state`: takes the
    /// activity's run lock, resets the flags and parks every slot.
    pub fn new(sys: &'a System, state: &mut State) -> Option<Self> {
        let pop = sys.population.as_deref()?;
        let run = pop.activity.lock_run();
        pop.activity.reset();
        let coords = ParticleCoords::new(pop.dim);
        let n = pop.n_particles();
        let mut ids: Vec<u64> = (0..n as u64).collect();
        let mut free = Vec::with_capacity(pop.emitters.len());
        for (spec, slots) in &pop.emitters {
            for p in slots.clone() {
                ids[p] = NO_ID;
                park(coords, state, p, &spec.position);
            }
            free.push(slots.clone().rev().collect());
        }
        let mut energies = Energies::default();
        sys.energies(&state.x, &state.v, &mut energies);
        let total = ParticleCounts {
            alive: pop.base as u64,
            ..Default::default()
        };
        Some(Lifecycle {
            pop,
            coords,
            _run: run,
            rngs: pop.emitters.iter().map(|(s, _)| s.rng()).collect(),
            counted: vec![0; pop.emitters.len()],
            free,
            ids,
            death: vec![f64::INFINITY; n],
            birth: vec![state.t; n],
            horizon: 1.0,
            next_id: pop.base as u64,
            dying: Vec::with_capacity(pop.capacity()),
            energies,
            total,
            since: ParticleCounts::default(),
        })
    }

    /// The counts since the run's start.
    pub fn totals(&self) -> ParticleCounts {
        self.total
    }

    /// `energy_born - energy_removed` (J): what the energy check subtracts from `E(t) - E(0)`.
    pub fn energy_offset(&self) -> f64 {
        self.total.energy_born - self.total.energy_removed
    }

    /// The id of each particle's occupant ([`NO_ID`]: an empty slot), by particle index.
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// The age scale of immortal particles in [`Lifecycle::ages_into`] (s; the run's length).
    pub fn set_horizon(&mut self, horizon: f64) {
        if horizon.is_finite() && horizon > 0.0 {
            self.horizon = horizon;
        }
    }

    /// Appends each particle's age fraction at time `t` to `out` (what the pictures colour by,
    /// `crate::output::age`): `(t - birth) / lifetime` in `[0, 1]` for an emitted particle (its
    /// own drawn lifetime; `(t - birth) / horizon`, at most 1, for an immortal one), NaN for an
    /// empty slot, -1 for a particle of the scene's own (not aged).
    pub fn ages_into(&self, t: f64, out: &mut Vec<f32>) {
        let base = self.pop.base;
        for (p, &id) in self.ids.iter().enumerate() {
            let u = if p < base {
                -1.0
            } else if id == NO_ID {
                f64::NAN
            } else {
                let life = self.death[p] - self.birth[p];
                let scale = if life.is_finite() { life } else { self.horizon };
                if scale > 0.0 {
                    ((t - self.birth[p]) / scale).clamp(0.0, 1.0)
                } else {
                    1.0
                }
            };
            out.push(u as f32);
        }
    }

    /// Births, deaths and refusals since the last call (alive and the energies: the totals), and
    /// starts counting again.
    pub fn take_row(&mut self) -> ParticleCounts {
        let row = ParticleCounts {
            alive: self.total.alive,
            energy_born: self.total.energy_born,
            energy_removed: self.total.energy_removed,
            ..self.since
        };
        self.since = ParticleCounts::default();
        row
    }

    fn total_energy(&mut self, sys: &System, s: &State) -> f64 {
        sys.energies(&s.x, &s.v, &mut self.energies);
        self.energies.total()
    }

    /// Deaths then births at the end of a step (`s.t` its end time); returns whether any particle
    /// was born or died (a multistep integrator must then restart).
    pub fn after_step(&mut self, sys: &System, s: &mut State) -> bool {
        let (t, pop) = (s.t, self.pop);
        self.dying.clear();
        let mut births = 0u64;
        for (e, (spec, slots)) in pop.emitters.iter().enumerate() {
            for p in slots.clone() {
                if self.ids[p] != NO_ID
                    && (self.death[p] <= t
                        || spec.kill_box.is_some_and(|b| b.outside(&s.x[self.coords.x(p)])))
                {
                    self.dying.push(p);
                }
            }
            births += spec.births_until(t).saturating_sub(self.counted[e]);
        }
        if self.dying.is_empty() && births == 0 {
            return false;
        }
        let e0 = self.total_energy(sys, s);
        let e1 = if self.dying.is_empty() {
            e0
        } else {
            self.kill(sys, s, e0)
        };
        if births > 0 {
            self.give_birth(s);
            let e2 = self.total_energy(sys, s);
            self.total.energy_born += e2 - e1;
        }
        true
    }

    /// Parks the dying particles; returns the energy after.
    fn kill(&mut self, sys: &System, s: &mut State, e0: f64) -> f64 {
        for i in 0..self.dying.len() {
            let p = self.dying[i];
            let e = self.emitter_of(p);
            let pop = self.pop;
            park(self.coords, s, p, &pop.emitters[e].0.position);
            self.pop.activity.set(p, false);
            self.ids[p] = NO_ID;
            self.death[p] = f64::INFINITY;
            self.free[e].push(p);
        }
        let n = self.dying.len() as u64;
        self.total.deaths += n;
        self.since.deaths += n;
        self.total.alive -= n;
        let e1 = self.total_energy(sys, s);
        self.total.energy_removed += e0 - e1;
        e1
    }

    fn emitter_of(&self, p: usize) -> usize {
        self.pop
            .emitters
            .iter()
            .position(|(_, r)| r.contains(&p))
            .unwrap_or(0)
    }

    /// Each emitter's births at `s.t`, in its free slots.
    fn give_birth(&mut self, s: &mut State) {
        let (t, pop) = (s.t, self.pop);
        let d = pop.dim;
        for (e, (spec, _)) in pop.emitters.iter().enumerate() {
            let until = spec.births_until(t);
            let n = until.saturating_sub(self.counted[e]);
            self.counted[e] = until;
            let made = n.min(self.free[e].len() as u64);
            for _ in 0..made {
                let Some(p) = self.free[e].pop() else { break };
                let b = spec.draw(d, &mut self.rngs[e]);
                s.x[self.coords.x(p)].copy_from_slice(&b.x[..d]);
                s.v[self.coords.v(p)].copy_from_slice(&b.v[..d]);
                self.pop.activity.set(p, true);
                self.ids[p] = self.next_id;
                self.next_id += 1;
                self.death[p] = t + b.lifetime;
                self.birth[p] = t;
            }
            self.total.births += made;
            self.since.births += made;
            self.total.alive += made;
            self.total.refused += n - made;
            self.since.refused += n - made;
        }
    }
}

/// Parks particle `p` at `at`, at rest.
fn park(coords: ParticleCoords, s: &mut State, p: usize, at: &[f64; 3]) {
    let d = coords.dim();
    s.x[coords.x(p)].copy_from_slice(&at[..d]);
    s.v[coords.v(p)].iter_mut().for_each(|v| *v = 0.0);
}
