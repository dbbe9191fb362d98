//! One run: a scene's system stepped by one integrator with one step size, to `t_end`.
//!
//! The loop computes the energy every step (for the drift and the blow-up test), and records the
//! energies, momenta and states every `every`-th step and at the first and last. Nothing in the loop
//! allocates: the integrator owns its scratch and the records are reserved before the loop.
//! Step `i` runs from `t0 + i dt` to `t0 + (i+1) dt`, the last one ending exactly at `t_end` (it is
//! shorter when `t_end` is not a multiple of `dt`).

use crate::diagnostics::{EnergyWatch, DEFAULT_ENERGY_FACTOR};
use crate::integrate::{self, Options, StepStats};
use crate::state::State;
use crate::system::System;
use serde::Serialize;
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
        }
    }
    /// Number of steps: `ceil(t_end / dt)`, ignoring a remainder below 1e-9 of a step.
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
}

/// The run's summary (summary.json).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// "completed" or "diverged"
    pub status: String,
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
    /// max |C| over hard constraints (0 without constraints)
    pub max_constraint_violation: f64,
    /// solver statistics summed over the run
    pub stats: StepStats,
    /// where it diverged
    pub divergence: Option<Divergence>,
    /// force Jacobian used by implicit integrators
    pub stiffness: String,
    /// linear solver
    pub solver: String,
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
}

impl Record {
    /// Width of an energy row.
    pub fn energy_width(&self) -> usize {
        4 + self.terms.len() + 6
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

fn record(sys: &System, s: &State, watch: &EnergyWatch, rec: &mut Record, trajectory: bool) {
    let e = &watch.energies;
    rec.energy.push(s.t);
    rec.energy.push(e.kinetic);
    rec.energy.push(e.potential());
    rec.energy.push(e.total());
    rec.energy.extend_from_slice(&e.terms);
    rec.energy.extend_from_slice(&sys.linear_momentum(&s.v));
    rec.energy.extend_from_slice(&sys.angular_momentum(&s.x, &s.v));
    if trajectory {
        rec.times.push(s.t);
        rec.x.extend_from_slice(&s.x);
        rec.v.extend_from_slice(&s.v);
    }
}

/// Runs `cfg` from `state`. Never panics on divergence: a failed step, a non-finite state or an
/// energy blow-up ends the run with status "diverged". An unknown integrator name is a caller error
/// (checked by scene validation) and is reported as a divergence at step 0.
pub fn simulate(sys: &System, mut state: State, cfg: &RunConfig) -> Outcome {
    let n = cfg.n_steps();
    let every = cfg.every.max(1);
    let mut rec = Record { terms: sys.potential_terms(&state.x), ..Default::default() };
    let n_rec = n / every + 2;
    rec.energy.reserve(n_rec * rec.energy_width());
    if cfg.trajectory {
        rec.times.reserve(n_rec);
        rec.x.reserve(n_rec * state.x.len());
        rec.v.reserve(n_rec * state.v.len());
    }
    let mut watch = EnergyWatch::new(sys, &state.x, &state.v, cfg.energy_factor);
    record(sys, &state, &watch, &mut rec, cfg.trajectory);
    let setup_start = Instant::now();
    let made = integrate::make(&cfg.integrator, sys, &cfg.opts);
    let setup_s = setup_start.elapsed().as_secs_f64();
    let mut stats = StepStats::default();
    let mut divergence = None;
    let mut steps = 0;
    let t0 = state.t;
    let loop_start = Instant::now();
    match made {
        None => {
            divergence = Some(Divergence { step: 0, t: t0, reason: format!("unknown integrator '{}'", cfg.integrator) })
        }
        Some(Err(e)) => divergence = Some(Divergence { step: 0, t: t0, reason: format!("set-up failed: {e}") }),
        Some(Ok(mut integrator)) => {
            for i in 0..n {
                let t_next = if i + 1 == n { t0 + cfg.t_end } else { t0 + (i + 1) as f64 * cfg.dt };
                let h = t_next - state.t;
                let t_start = state.t;
                match integrator.step(sys, &mut state, h) {
                    Ok(st) => stats += st,
                    Err(e) => {
                        divergence = Some(Divergence { step: i + 1, t: t_start, reason: e.to_string() });
                        break;
                    }
                }
                state.t = t_next;
                steps = i + 1;
                if !state.is_finite() {
                    divergence = Some(Divergence { step: i + 1, t: t_start, reason: "non-finite state".into() });
                    break;
                }
                if let Some(reason) = watch.observe(sys, &state.x, &state.v) {
                    record(sys, &state, &watch, &mut rec, cfg.trajectory);
                    divergence = Some(Divergence { step: i + 1, t: t_start, reason });
                    break;
                }
                if steps % every == 0 || steps == n {
                    record(sys, &state, &watch, &mut rec, cfg.trajectory);
                }
            }
        }
    }
    let wall_s = loop_start.elapsed().as_secs_f64();
    let reason = divergence
        .as_ref()
        .map(|d| format!("{} at step {} (t = {} s)", d.reason, d.step, d.t));
    let summary = Summary {
        status: if divergence.is_some() { "diverged" } else { "completed" }.to_string(),
        reason,
        integrator: cfg.integrator.clone(),
        dt: cfg.dt,
        steps,
        t_end: cfg.t_end,
        t_reached: state.t,
        wall_s,
        setup_s,
        energy: EnergySummary {
            initial: watch.initial,
            final_: watch.last,
            max_abs_drift: watch.max_abs_drift,
            max_rel_drift: watch.max_rel_drift(),
        },
        max_constraint_violation: 0.0,
        stats,
        divergence,
        stiffness: cfg.opts.stiffness.name().to_string(),
        solver: cfg.opts.solver.kind.name().to_string(),
    };
    Outcome { summary, state, record: rec }
}
