//! One run: a scene's system stepped by one integrator with one step size, to `t_end`, through
//! the step pipeline ([`crate::step::Stepper`]).
//!
//! The loop computes the energy every step (for the drift and the blow-up test), and records the
//! energies, momenta and states every `every`-th step and at the first and last. The integrator
//! owns its scratch, so its steps never allocate; the records are reserved before the loop for at
//! most [`RESERVE_BYTES`] and grow (amortized doubling) beyond. [`RunConfig::check_budget`] refuses
//! a run whose step count exceeds the step budget or whose records would not fit in memory
//! ([`crate::limits`]).
//! Step `i` runs from `t0 + i dt` to `t0 + (i+1) dt`, the last one ending exactly at `t_end` (it is
//! shorter when `t_end` is not a multiple of `dt`).

use crate::constraint::rows::Multipliers;
use crate::constraint::{Method, RowValues};
use crate::contact::ContactRow;
use crate::diagnostics::{EnergyWatch, Instability, DEFAULT_ENERGY_FACTOR};
pub use crate::divergence::DivergenceKind;
use crate::divergence::RunEnd;
use crate::integrate::{Integrator, IntegratorKind, Options};
use crate::lifecycle::Lifecycle;
use crate::state::State;
use crate::step::{resolve_method, StepStats, Stepper};
use crate::system::System;
use serde::Serialize;
use serde_json::json;
use std::collections::BTreeMap;
use std::time::Instant;

/// What a run does.
#[derive(Clone, Debug)]
pub struct RunConfig {
    /// integrator name
    pub integrator: String,
    /// step (s)
    pub dt: f64,
    /// end time (s)
    pub t_end: f64,
    /// record every `every`-th step (initial and final always)
    pub every: usize,
    /// integrator settings
    pub opts: Options,
    /// blow-up factor of the energy scale
    pub energy_factor: f64,
    /// record states for trajectory.csv
    pub trajectory: bool,
    /// show progress on stderr when the run is long: an indicatif bar after the first
    /// [`PROGRESS_AFTER_S`] seconds, only when stderr is a terminal (see [`PROGRESS_LINES`])
    pub progress: bool,
}

/// The records reserved before the loop take at most this many bytes (64 MiB); they grow beyond.
pub const RESERVE_BYTES: usize = 64 << 20;

/// A run shows progress once it has taken this long (s).
pub const PROGRESS_AFTER_S: f64 = 3.0;

/// Without a terminal, a progress line is printed this often (s), when [`PROGRESS_LINES`].
pub const PROGRESS_EVERY_S: f64 = 10.0;

/// Whether a run without a terminal on stderr prints progress lines: no, so that files and pipes
/// (logs, notebooks, CI) get no progress at all; the bar shows only on a terminal.
pub const PROGRESS_LINES: bool = false;

/// A run that cannot start within the limits: its message names what to change.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BudgetError {
    /// `t_end / dt` steps exceed the step budget
    #[error("t_end / dt = {} s / {} s makes {steps:.3e} steps, over the step budget of {max} (--max-steps N to raise it, or a larger dt or smaller t_end)", crate::limits::fmt_num(*t_end), crate::limits::fmt_num(*dt))]
    Steps {
        /// the step (s)
        dt: f64,
        /// the end time (s)
        t_end: f64,
        /// the number of steps, as a float (it may not fit an integer)
        steps: f64,
        /// the budget
        max: u64,
    },
    /// the records (energy rows, and states for trajectory.csv) would not fit in memory
    #[error("{records:.3e} recorded steps of {row} bytes each need {}, over {} (a larger --every, a larger dt or a smaller t_end)", crate::limits::fmt_bytes(*bytes), crate::limits::memory_limit_text(*limit))]
    Records {
        /// the number of records
        records: f64,
        /// bytes per record
        row: usize,
        /// bytes in all
        bytes: f64,
        /// the memory limit (bytes)
        limit: u64,
    },
}

impl RunConfig {
    /// A run of `integrator` with step `dt` to `t_end`, default settings.
    pub fn new(integrator: &str, dt: f64, t_end: f64) -> Self {
        RunConfig {
            integrator: integrator.to_string(),
            dt,
            t_end,
            every: 1,
            opts: Options::default(),
            energy_factor: DEFAULT_ENERGY_FACTOR,
            trajectory: true,
            progress: false,
        }
    }
    /// `t_end / dt`, the number of steps before rounding, as a float (it may exceed any integer).
    pub fn steps_f64(&self) -> f64 {
        self.t_end / self.dt
    }

    /// Checks this run against the step budget [`crate::limits::max_steps`] and, for the records
    /// of `sys` from `state` (`n_steps / every + 2` energy rows, and states when `trajectory`),
    /// against the memory limit [`crate::limits::max_memory`].
    pub fn check_budget(&self, sys: &System, state: &State) -> Result<(), BudgetError> {
        // with emitters, each record also holds every particle's id (8 bytes, as a number) and
        // age fraction (4 bytes, counted as a number)
        let ids = 2 * sys.population.as_ref().map_or(0, |p| p.n_particles());
        self.check_limits(
            sys.potential_terms(&state.x).len(),
            state.x.len() + state.v.len() + ids,
            crate::limits::max_steps(),
            crate::limits::max_memory(),
        )
    }

    /// [`RunConfig::check_budget`] with the numbers given: `terms` potential terms, `state_len`
    /// numbers in a state (x and v), at most `max_steps` steps and `max_memory` bytes.
    pub fn check_limits(
        &self,
        terms: usize,
        state_len: usize,
        max_steps: u64,
        max_memory: u64,
    ) -> Result<(), BudgetError> {
        let r = self.steps_f64();
        if !(r.is_finite() && r.ceil() <= max_steps as f64) {
            return Err(BudgetError::Steps {
                dt: self.dt,
                t_end: self.t_end,
                steps: r,
                max: max_steps,
            });
        }
        let records = (self.n_steps() / self.every.max(1) + 2) as f64;
        let row = record_bytes(terms, state_len, self.trajectory);
        let bytes = records * row as f64;
        if bytes > max_memory as f64 {
            return Err(BudgetError::Records {
                records,
                row,
                bytes,
                limit: max_memory,
            });
        }
        Ok(())
    }
    /// Every option of a run: the integrator settings, tolerances, Newton limits, linear solver,
    /// stiffness mode, constraint and contact methods (as set and as used), the parallel switch,
    /// the output stride and the blow-up factor.
    pub fn options_record(&self, sys: &System) -> BTreeMap<String, serde_json::Value> {
        let o = &self.opts;
        let s = &o.solver;
        let c = &sys.constraints.settings;
        let k = &sys.contacts.settings;
        let pairs = [
            ("integrator", json!(self.integrator)),
            ("dt", json!(self.dt)),
            ("t_end", json!(self.t_end)),
            ("every", json!(self.every)),
            ("energy_factor", json!(self.energy_factor)),
            ("stiffness", json!(o.stiffness.name())),
            ("rtol", json!(o.rtol)),
            ("atol", json!(o.atol)),
            ("adaptive", json!(o.adaptive)),
            ("newton_atol", json!(o.newton_tol)),
            ("newton_rtol", json!(o.newton_rtol.unwrap_or(o.newton_tol))),
            ("newton_max_iter", json!(o.newton_max_iter)),
            (
                "pbd",
                json!({"iterations": o.pbd.iterations, "substeps": o.pbd.substeps,
                       "variant": o.pbd.variant.name(), "relaxation": o.pbd.relaxation,
                       "chebyshev": o.pbd.chebyshev}),
            ),
            (
                "solver",
                json!({"kind": s.kind.name(), "parallel": s.parallel, "cg_tol": s.cg_tol,
                       "cg_max_iter": s.cg_max_iter, "ordering": s.ordering.name(),
                       "refactor_every": s.refactor_every}),
            ),
            ("parallel", json!(s.parallel)),
            (
                "constraints",
                json!({"method": c.method.name(), "used": resolve_method(c.method, &self.integrator).name(),
                       "ks": c.ks, "kd": c.kd, "penalty_ks": c.penalty_ks, "penalty_kd": c.penalty_kd,
                       "tol": c.tol, "max_iter": c.max_iter}),
            ),
            (
                "contact",
                json!({"method": k.method.name(), "penetration": k.penetration.name(),
                       "margin": k.margin}),
            ),
            ("formulation", json!(sys.formulation.name())),
            ("formulation_used", self.formulation_used(sys)),
        ];
        pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    /// Which formulation each soft term is stepped with (`{"spring": "compliant"}`): compliant
    /// rows only for the integrators with a Newton solve of their own.
    fn formulation_used(&self, sys: &System) -> serde_json::Value {
        use IntegratorKind as K;
        let newton = matches!(
            IntegratorKind::from_name(&self.integrator),
            Some(K::ImplicitEuler | K::ImplicitMidpoint | K::Bdf2)
        );
        let used: serde_json::Map<String, serde_json::Value> = sys
            .formulation_used(self.dt, newton)
            .into_iter()
            .map(|(t, u)| (t, json!(u)))
            .collect();
        serde_json::Value::Object(used)
    }

    /// Number of steps: `ceil(t_end / dt)`, ignoring a remainder below 1e-9 of a step (saturating
    /// at `usize::MAX`: check [`RunConfig::check_budget`] first).
    pub fn n_steps(&self) -> usize {
        let r = self.t_end / self.dt;
        let n = r.round();
        if (r - n).abs() <= 1e-9 * r.max(1.0) {
            (n as usize).max(1)
        } else {
            (r.ceil() as usize).max(1)
        }
    }
}

/// Energy figures of the summary.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EnergySummary {
    /// E(0) (J)
    pub initial: f64,
    /// E at the last computed step (J)
    #[serde(rename = "final")]
    pub final_: f64,
    /// max |E(t) - E(0)| (J)
    pub max_abs_drift: f64,
    /// max_abs_drift / |E(0)|, null when E(0) = 0
    pub max_rel_drift: Option<f64>,
}

/// Where a run diverged.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Divergence {
    /// the step that failed (1-based)
    pub step: usize,
    /// the time at the start of that step (s)
    pub t: f64,
    /// why
    pub reason: String,
    /// what kind of failure: instability, solver, step-underflow or constraint-drift
    pub kind: DivergenceKind,
}

/// How a run ended: `"completed"` or `"diverged"` in summary.json and results.csv.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// it reached `t_end`
    Completed,
    /// a step failed, the state turned non-finite or the energy blew up
    Diverged,
}

impl RunStatus {
    /// Its name in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Completed => "completed",
            RunStatus::Diverged => "diverged",
        }
    }
    /// Its name in the outputs (as [`RunStatus::name`]).
    pub fn as_str(&self) -> &'static str {
        self.name()
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::ops::Deref for RunStatus {
    type Target = str;
    fn deref(&self) -> &str {
        self.name()
    }
}

impl PartialEq<str> for RunStatus {
    fn eq(&self, other: &str) -> bool {
        self.name() == other
    }
}

impl PartialEq<&str> for RunStatus {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

/// A run's statistics under the names of SUNDIALS CVODE's `CVodeGetIntegratorStats` and
/// `CVodeGetNonlinSolvStats` (summary.json's `cvode`, results.csv's last columns).
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq, Eq)]
pub struct CvodeStats {
    /// accepted internal steps (`accepted_steps`)
    pub nst: usize,
    /// force evaluations, the right-hand side of the ODE (`force_evals`)
    pub nfe: usize,
    /// Jacobian assemblies (`jacobian_evals`)
    pub nje: usize,
    /// numeric factorizations of the Newton matrix, CVODE's linear solver set-ups (`factorizations`)
    pub nsetups: usize,
    /// Newton iterations (`newton_iterations`)
    pub nni: usize,
    /// Newton convergence failures (`newton_failures`)
    pub ncfn: usize,
    /// error-test failures (`error_test_failures`)
    pub netf: usize,
}

impl CvodeStats {
    /// The CVODE names of `s`'s counters.
    pub fn of(s: &StepStats) -> Self {
        CvodeStats {
            nst: s.accepted_steps,
            nfe: s.force_evals,
            nje: s.jacobian_evals,
            nsetups: s.factorizations,
            nni: s.newton_iterations,
            ncfn: s.newton_failures,
            netf: s.error_test_failures,
        }
    }

    /// The names, in the order of the columns.
    pub const NAMES: [&'static str; 7] = ["nst", "nfe", "nje", "nsetups", "nni", "ncfn", "netf"];

    /// The values, in the order of [`CvodeStats::NAMES`].
    pub fn values(&self) -> [usize; 7] {
        [
            self.nst,
            self.nfe,
            self.nje,
            self.nsetups,
            self.nni,
            self.ncfn,
            self.netf,
        ]
    }
}

/// The run's summary (summary.json).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// completed or diverged
    pub status: RunStatus,
    /// why it diverged, with the step and time; null when completed
    pub reason: Option<String>,
    /// integrator name
    pub integrator: String,
    /// step (s)
    pub dt: f64,
    /// steps completed
    pub steps: usize,
    /// requested end time (s)
    pub t_end: f64,
    /// time actually reached (s)
    pub t_reached: f64,
    /// wall time of the step loop (s)
    pub wall_s: f64,
    /// wall time of the set-up: matrix pattern and symbolic factorization (s)
    pub setup_s: f64,
    /// energy figures
    pub energy: EnergySummary,
    /// max over steps of max |C| over the hard constraints, and of the deepest penetration of an
    /// inequality (0 without constraints; units of C: m for rods, pins, lines, planes, contacts)
    pub max_constraint_violation: f64,
    /// max over steps of max |Cdot| over the hard constraints
    pub max_constraint_velocity: f64,
    /// max over recorded steps of the constraint force |J^T lambda| (N)
    pub max_constraint_force: f64,
    /// how the hard constraints were kept ("multipliers", "projection", "penalty"; null without)
    pub constraint_method: Option<String>,
    /// how contacts were resolved ("qp", "simple"; null without)
    pub contact_method: Option<String>,
    /// solver statistics summed over the run
    pub stats: StepStats,
    /// for adaptive integrators, the statistics under CVODE's names (null for fixed-step ones)
    pub cvode: Option<CvodeStats>,
    /// where it diverged
    pub divergence: Option<Divergence>,
    /// force Jacobian used by implicit integrators
    pub stiffness: String,
    /// linear solver
    pub solver: String,
    /// how the run was made (filled by the command line; null when not recorded)
    pub provenance: Option<crate::provenance::Provenance>,
    /// scenes with emitters: births, deaths, refused births and alive particles over the run,
    /// and the energy born and removed (J); absent otherwise
    #[serde(skip_serializing_if = "Option::is_none")]
    pub particles: Option<crate::lifecycle::ParticleCounts>,
}

/// Recorded rows.
#[derive(Clone, Debug, Default)]
pub struct Record {
    /// names of the potential terms (energy.csv columns after `total`)
    pub terms: Vec<String>,
    /// rows of energy.csv: t, kinetic, potential, total, terms..., px, py, pz, lx, ly, lz
    pub energy: Vec<f64>,
    /// recorded states: (t, x, v) flattened per record
    pub times: Vec<f64>,
    /// positions of each record, `nx` each
    pub x: Vec<f64>,
    /// velocities of each record, `nv` each
    pub v: Vec<f64>,
    /// energy rows end with `constraint_violation, constraint_velocity, constraint_force`
    pub constraint_columns: bool,
    /// scenes with emitters: the id of each particle's occupant at each trajectory record
    /// (`crate::particles::NO_ID` for an empty slot), one per particle; empty otherwise
    pub ids: Vec<u64>,
    /// scenes with emitters: each particle's age fraction at each trajectory record, as
    /// [`crate::lifecycle::Lifecycle::ages_into`] gives it (the pictures' colour and opacity);
    /// empty otherwise
    pub ages: Vec<f32>,
    /// scenes with emitters: at each energy row, its time, the births, deaths and refusals since
    /// the previous row, the alive count and the cumulative energies (particles.csv); and the
    /// accounted energy `E - energy_born + energy_removed` (J)
    pub particles: Vec<(f64, crate::lifecycle::ParticleCounts, f64)>,
}

/// Bytes of one record: an energy row (`4 + terms + 6 + 3` numbers at most) and, with
/// `trajectory`, the time and the state (`state_len` numbers).
pub fn record_bytes(terms: usize, state_len: usize, trajectory: bool) -> usize {
    let energy = 13usize.saturating_add(terms);
    let states = if trajectory {
        state_len.saturating_add(1)
    } else {
        0
    };
    energy.saturating_add(states).saturating_mul(8)
}

impl Record {
    /// Width of an energy row.
    pub fn energy_width(&self) -> usize {
        4 + self.terms.len() + 6 + if self.constraint_columns { 3 } else { 0 }
    }
}

/// Measures the constraints at each step: `max |C|` (with the deepest penetration), `max |Cdot|`,
/// and at recorded steps the constraint force. The force is, for multipliers and projection, the
/// acceleration-level multiplier force `J^T lambda` that keeps `Cddot = 0` at the state (Witkin's
/// equation without feedback), and for penalty the penalty force `-J^T (ks C + kd Cdot)`.
struct Monitor {
    vals: RowValues,
    rows: Vec<ContactRow>,
    mult: Option<Multipliers>,
    f: Vec<f64>,
    lambda: Vec<f64>,
    fc: Vec<f64>,
    penalty: bool,
    max_c: f64,
    max_cdot: f64,
    max_force: f64,
    last: (f64, f64, f64),
}

impl Monitor {
    fn new(sys: &System, method: Method) -> Self {
        let cs = &sys.constraints;
        let penalty = method == Method::Penalty;
        let mult = if cs.is_empty() || penalty {
            None
        } else {
            Multipliers::new(cs, &sys.mass.inv_m).ok()
        };
        Monitor {
            vals: cs.values(),
            rows: Vec::new(),
            mult,
            f: vec![0.0; sys.nv()],
            lambda: vec![0.0; cs.n_rows()],
            fc: vec![0.0; sys.nv()],
            penalty,
            max_c: 0.0,
            max_cdot: 0.0,
            max_force: 0.0,
            last: (0.0, 0.0, 0.0),
        }
    }

    fn observe(&mut self, sys: &System, s: &State) {
        let (c, cdot) = sys.constraints.violation(&s.x, &s.v, &mut self.vals);
        let pen = sys.contacts.max_penetration(&sys.layout, &s.x, &mut self.rows);
        let c = c.max(pen);
        self.max_c = self.max_c.max(c);
        self.max_cdot = self.max_cdot.max(cdot);
        self.last.0 = c;
        self.last.1 = cdot;
    }

    fn force(&mut self, sys: &System, s: &State) -> f64 {
        let cs = &sys.constraints;
        if cs.is_empty() {
            return 0.0;
        }
        let norm = if self.penalty {
            cs.eval(&s.x, Some(&s.v), &mut self.vals);
            for r in 0..self.lambda.len() {
                self.lambda[r] =
                    -(cs.settings.penalty_ks * self.vals.c[r] + cs.settings.penalty_kd * self.vals.cdot[r]);
            }
            self.fc.iter_mut().for_each(|f| *f = 0.0);
            cs.add_jt(&self.vals, &self.lambda, &mut self.fc);
            self.fc.iter().map(|f| f * f).sum::<f64>().sqrt()
        } else if let Some(m) = &mut self.mult {
            sys.force(s.t, &s.x, &s.v, &mut self.f);
            match m.add_force(cs, &sys.mass.inv_m, &s.x, &s.v, &mut self.f, 0.0, 0.0) {
                Ok(()) => m.force_norm(),
                Err(_) => f64::NAN,
            }
        } else {
            0.0
        };
        if norm.is_finite() {
            self.max_force = self.max_force.max(norm);
        }
        self.last.2 = norm;
        norm
    }
}

/// A finished run.
pub struct Outcome {
    /// the summary
    pub summary: Summary,
    /// the last state reached
    pub state: State,
    /// recorded rows
    pub record: Record,
}

fn record(
    sys: &System,
    s: &State,
    watch: &EnergyWatch,
    rec: &mut Record,
    trajectory: bool,
    mon: &mut Monitor,
    lc: Option<&mut Lifecycle>,
) {
    let e = &watch.energies;
    if let Some(lc) = lc {
        rec.particles
            .push((s.t, lc.take_row(), e.total() - lc.energy_offset()));
        if trajectory {
            rec.ids.extend_from_slice(lc.ids());
            lc.ages_into(s.t, &mut rec.ages);
        }
    }
    rec.energy.push(s.t);
    rec.energy.push(e.kinetic);
    rec.energy.push(e.potential());
    rec.energy.push(e.total());
    rec.energy.extend_from_slice(&e.terms);
    rec.energy.extend_from_slice(&sys.linear_momentum(&s.v));
    rec.energy.extend_from_slice(&sys.angular_momentum(&s.x, &s.v));
    if rec.constraint_columns {
        mon.observe(sys, s);
        let f = mon.force(sys, s);
        rec.energy.push(mon.last.0);
        rec.energy.push(mon.last.1);
        rec.energy.push(f);
    }
    if trajectory {
        rec.times.push(s.t);
        rec.x.extend_from_slice(&s.x);
        rec.v.extend_from_slice(&s.v);
    }
}

/// Runs `cfg` from `state`. Never panics on divergence: a failed step, a non-finite state or an
/// energy blow-up ends the run with status "diverged". An unknown integrator name is a caller error
/// (checked by scene validation) and is reported as a divergence at step 0.
pub fn simulate(sys: &System, state: State, cfg: &RunConfig) -> Outcome {
    if cfg.opts.solver.parallel && rayon::current_thread_index().is_none() {
        // on one of rayon's workers, the parallel solver's `join`s use that worker's deque; from
        // outside the pool each would go through rayon's global injector, which allocates
        let mut out = None;
        rayon::scope(|_| out = Some(simulate_here(sys, state, cfg)));
        return out.expect("the scope ran");
    }
    simulate_here(sys, state, cfg)
}

/// What the step loop leaves: the work, the steps completed and where it diverged.
struct LoopEnd {
    stats: StepStats,
    steps: usize,
    divergence: Option<Divergence>,
}

/// The records, the monitor and the energy watch of a run, set up at its initial state.
struct Recorder {
    rec: Record,
    mon: Monitor,
    watch: EnergyWatch,
    has_constraints: bool,
    trajectory: bool,
}

impl Recorder {
    fn new(sys: &System, state: &State, cfg: &RunConfig, method: Method, lc: Option<&mut Lifecycle>) -> Self {
        let n = cfg.n_steps();
        let every = cfg.every.max(1);
        let has_constraints = !sys.constraints.is_empty() || !sys.contacts.is_empty();
        let mut rec = Record {
            terms: sys.potential_terms(&state.x),
            constraint_columns: has_constraints,
            ..Default::default()
        };
        let mut mon = Monitor::new(sys, method);
        if has_constraints {
            mon.observe(sys, state);
        }
        // reserve what `every` gives, at most RESERVE_BYTES; beyond, the records grow
        let row = record_bytes(rec.terms.len(), state.x.len() + state.v.len(), cfg.trajectory);
        let n_rec = (n / every).saturating_add(2).min((RESERVE_BYTES / row).max(2));
        rec.energy.reserve(n_rec * rec.energy_width());
        if cfg.trajectory {
            rec.times.reserve(n_rec);
            rec.x.reserve(n_rec * state.x.len());
            rec.v.reserve(n_rec * state.v.len());
        }
        let watch = EnergyWatch::new(sys, &state.x, &state.v, cfg.energy_factor);
        let mut r = Recorder {
            rec,
            mon,
            watch,
            has_constraints,
            trajectory: cfg.trajectory,
        };
        if lc.is_some() {
            r.rec.particles.reserve(n_rec);
        }
        if lc.is_some() && cfg.trajectory {
            let n = sys.population.as_ref().map_or(0, |p| p.n_particles());
            r.rec.ids.reserve(n_rec * n);
            r.rec.ages.reserve(n_rec * n);
        }
        r.record(sys, state, lc);
        r
    }

    fn record(&mut self, sys: &System, s: &State, lc: Option<&mut Lifecycle>) {
        record(
            sys,
            s,
            &self.watch,
            &mut self.rec,
            self.trajectory,
            &mut self.mon,
            lc,
        );
    }

    /// After a completed step: the constraint monitor, the finiteness and energy tests (a reason
    /// when the run diverged) and the record every `every`-th step.
    fn after_step(
        &mut self,
        sys: &System,
        s: &State,
        record: bool,
        mut lc: Option<&mut Lifecycle>,
    ) -> Option<Instability> {
        if self.has_constraints {
            self.mon.observe(sys, s);
        }
        if !s.is_finite() {
            return Some(Instability::NonFiniteState);
        }
        // the energy check watches E - energy_born + energy_removed
        self.watch.offset = lc.as_deref().map_or(0.0, |l| l.energy_offset());
        if let Some(found) = self.watch.observe(sys, &s.x, &s.v) {
            self.record(sys, s, lc.as_deref_mut());
            return Some(found);
        }
        if record {
            self.record(sys, s, lc);
        }
        None
    }
}

/// [`simulate`] with a user's own integrator: `integrator` takes the place of the one
/// `cfg.integrator` would name (which then only names the run in its summary), and gets the
/// same pipeline (projection and contact stages as its [`Integrator::kind`]'s constraint support
/// asks), diagnostics, divergence tests and records as the built-in ones. A custom integrator
/// reports its own kind's properties through [`Integrator::kind`] and [`Integrator::info`].
pub fn simulate_with(
    sys: &System,
    state: State,
    cfg: &RunConfig,
    integrator: Box<dyn Integrator>,
) -> Outcome {
    if cfg.opts.solver.parallel && rayon::current_thread_index().is_none() {
        // as in `simulate`: the parallel solver's joins from inside rayon's pool
        let mut out = None;
        rayon::scope(|_| out = Some(simulate_with(sys, state, cfg, integrator)));
        return out.expect("the scope ran");
    }
    let setup_start = Instant::now();
    let made = Stepper::with_integrator(integrator, sys).map_err(|e| {
        (
            format!("set-up failed: {e}"),
            DivergenceKind::of(&RunEnd::Step(&e)),
        )
    });
    let setup_s = setup_start.elapsed().as_secs_f64();
    simulate_setup(sys, state, cfg, made, setup_s)
}

/// [`simulate`] on the calling thread.
fn simulate_here(sys: &System, state: State, cfg: &RunConfig) -> Outcome {
    let setup_start = Instant::now();
    let made = match IntegratorKind::from_name(&cfg.integrator) {
        None => Err((
            format!("unknown integrator '{}'", cfg.integrator),
            DivergenceKind::of(&RunEnd::UnknownIntegrator),
        )),
        // the run's step, for the soft terms' `auto` formulation
        Some(kind) => Stepper::new(
            kind,
            sys,
            &Options {
                step: Some(cfg.dt),
                ..cfg.opts
            },
        )
        .map_err(|e| {
            (
                format!("set-up failed: {e}"),
                DivergenceKind::of(&RunEnd::Step(&e)),
            )
        }),
    };
    let setup_s = setup_start.elapsed().as_secs_f64();
    simulate_setup(sys, state, cfg, made, setup_s)
}

/// The run of a stepper made (or not) in `setup_s` seconds.
fn simulate_setup(
    sys: &System,
    mut state: State,
    cfg: &RunConfig,
    made: Result<Stepper, (String, DivergenceKind)>,
    setup_s: f64,
) -> Outcome {
    let method = match &made {
        Ok(st) if IntegratorKind::from_name(&cfg.integrator).is_none() => st.method(),
        _ => resolve_method(sys.constraints.settings.method, &cfg.integrator),
    };
    // with emitters: the run's births and deaths (it holds the activity's run lock to the end)
    let mut lifecycle = Lifecycle::new(sys, &mut state);
    if let Some(lc) = lifecycle.as_mut() {
        lc.set_horizon(cfg.t_end - state.t);
    }
    let mut recorder = Recorder::new(sys, &state, cfg, method, lifecycle.as_mut());
    let loop_start = Instant::now();
    let end = match made {
        Err((reason, kind)) => LoopEnd {
            stats: StepStats::default(),
            steps: 0,
            divergence: Some(Divergence {
                step: 0,
                t: state.t,
                reason,
                kind,
            }),
        },
        Ok(mut stepper) => step_loop(
            sys,
            &mut state,
            cfg,
            (&mut stepper, lifecycle.as_mut()),
            &mut recorder,
            &loop_start,
        ),
    };
    let wall_s = loop_start.elapsed().as_secs_f64();
    let mut summary = summarize(sys, &state, cfg, method, &recorder, end, [setup_s, wall_s]);
    summary.particles = lifecycle.as_ref().map(|l| l.totals());
    Outcome {
        summary,
        state,
        record: recorder.rec,
    }
}

/// The steps of a run: step `i` ends at `t0 + (i+1) dt` (the last one exactly at `t_end`).
fn step_loop(
    sys: &System,
    state: &mut State,
    cfg: &RunConfig,
    (stepper, mut lifecycle): (&mut Stepper, Option<&mut Lifecycle>),
    recorder: &mut Recorder,
    loop_start: &Instant,
) -> LoopEnd {
    let n = cfg.n_steps();
    let every = cfg.every.max(1);
    let mut progress = Progress::new(cfg.progress, n);
    let mut end = LoopEnd {
        stats: StepStats::default(),
        steps: 0,
        divergence: None,
    };
    let t0 = state.t;
    for i in 0..n {
        let t_next = if i + 1 == n {
            t0 + cfg.t_end
        } else {
            t0 + (i + 1) as f64 * cfg.dt
        };
        let h = t_next - state.t;
        let t_start = state.t;
        let diverged = |reason, kind| {
            Some(Divergence {
                step: i + 1,
                t: t_start,
                reason,
                kind,
            })
        };
        match stepper.step(sys, state, h) {
            Ok(st) => end.stats += st,
            Err(e) => {
                // the failed step's work counts too
                end.stats += e.work();
                end.divergence = diverged(e.to_string(), DivergenceKind::of(&RunEnd::Step(&e)));
                break;
            }
        }
        state.t = t_next;
        end.steps = i + 1;
        // deaths and births at the step's end; a multistep method restarts after them
        if lifecycle
            .as_deref_mut()
            .is_some_and(|lc| lc.after_step(sys, state))
        {
            stepper.integrator().restart();
        }
        let record = end.steps.is_multiple_of(every) || end.steps == n;
        if let Some(found) = recorder.after_step(sys, state, record, lifecycle.as_deref_mut()) {
            end.divergence = diverged(found.to_string(), DivergenceKind::of(&RunEnd::Diagnostic(found)));
            break;
        }
        if end.steps.is_multiple_of(PROGRESS_STRIDE) {
            progress.update(end.steps, state.t, loop_start);
        }
    }
    progress.finish();
    end
}

/// The summary of a run that ended at `state`; `times` are the set-up and loop wall times (s).
fn summarize(
    sys: &System,
    state: &State,
    cfg: &RunConfig,
    method: Method,
    recorder: &Recorder,
    end: LoopEnd,
    times: [f64; 2],
) -> Summary {
    let (watch, mon) = (&recorder.watch, &recorder.mon);
    let reason = end
        .divergence
        .as_ref()
        .map(|d| format!("{} at step {} (t = {} s)", d.reason, d.step, d.t));
    Summary {
        status: if end.divergence.is_some() {
            RunStatus::Diverged
        } else {
            RunStatus::Completed
        },
        reason,
        integrator: cfg.integrator.clone(),
        dt: cfg.dt,
        steps: end.steps,
        t_end: cfg.t_end,
        t_reached: state.t,
        wall_s: times[1],
        setup_s: times[0],
        energy: EnergySummary {
            initial: watch.initial,
            final_: watch.last,
            max_abs_drift: watch.max_abs_drift,
            max_rel_drift: watch.max_rel_drift(),
        },
        max_constraint_violation: mon.max_c,
        max_constraint_velocity: mon.max_cdot,
        max_constraint_force: mon.max_force,
        constraint_method: (!sys.constraints.is_empty()).then(|| method.name().to_string()),
        contact_method: (!sys.contacts.is_empty()).then(|| sys.contacts.settings.method.name().to_string()),
        cvode: IntegratorKind::from_name(&cfg.integrator)
            .filter(|k| k.info().adaptive)
            .map(|_| CvodeStats::of(&end.stats)),
        stats: end.stats,
        divergence: end.divergence,
        stiffness: cfg.opts.stiffness.name().to_string(),
        solver: cfg.opts.solver.kind.name().to_string(),
        provenance: None,
        particles: None,
    }
}

/// The loop looks at the clock every this many steps.
const PROGRESS_STRIDE: usize = 1024;

/// Progress of a long run on stderr: an indicatif bar on a terminal, nothing in a file or pipe
/// (unless [`PROGRESS_LINES`]); nothing before [`PROGRESS_AFTER_S`], nothing when not asked for.
struct Progress {
    on: bool,
    total: usize,
    bar: Option<indicatif::ProgressBar>,
    last_line: f64,
}

impl Progress {
    fn new(on: bool, total: usize) -> Self {
        Progress {
            on,
            total,
            bar: None,
            last_line: 0.0,
        }
    }

    fn update(&mut self, steps: usize, t: f64, start: &Instant) {
        if !self.on {
            return;
        }
        let el = start.elapsed().as_secs_f64();
        if el < PROGRESS_AFTER_S {
            return;
        }
        use std::io::IsTerminal;
        if let Some(b) = &self.bar {
            b.set_position(steps as u64);
        } else if std::io::stderr().is_terminal() {
            let b = indicatif::ProgressBar::new(self.total as u64);
            if let Ok(style) =
                indicatif::ProgressStyle::with_template("steps [{bar:40}] {pos}/{len} ({elapsed}, eta {eta})")
            {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_position(steps as u64);
            self.bar = Some(b);
        } else if PROGRESS_LINES && (el - self.last_line >= PROGRESS_EVERY_S || self.last_line == 0.0) {
            self.last_line = el;
            eprintln!(
                "step {steps} of {} ({:.1} %), t = {t} s, {el:.0} s",
                self.total,
                100.0 * steps as f64 / self.total.max(1) as f64
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
