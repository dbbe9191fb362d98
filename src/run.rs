//! One run: a scene's system stepped by one integrator with one step size, to `t_end`.
//!
//! The loop computes the energy every step (for the drift and the blow-up test), and records the
//! energies, momenta and states every `every`-th step and at the first and last. Nothing in the loop
//! allocates: the integrator owns its scratch and the records are reserved before the loop.
//! Step `i` runs from `t0 + i dt` to `t0 + (i+1) dt`, the last one ending exactly at `t_end` (it is
//! shorter when `t_end` is not a multiple of `dt`).

use crate::constraint::rows::Multipliers;
use crate::constraint::{Method, RowValues};
use crate::contact::Row;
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
    /// energy rows end with `constraint_violation, constraint_velocity, constraint_force`
    pub constraint_columns: bool,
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
    rows: Vec<Row>,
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
        let pen = sys
            .contacts
            .max_penetration(&s.x, &sys.mass.inv_m, &mut self.rows);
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
) {
    let e = &watch.energies;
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

/// [`simulate`] on the calling thread.
fn simulate_here(sys: &System, mut state: State, cfg: &RunConfig) -> Outcome {
    let n = cfg.n_steps();
    let every = cfg.every.max(1);
    let has_constraints = !sys.constraints.is_empty() || !sys.contacts.is_empty();
    let mut rec = Record {
        terms: sys.potential_terms(&state.x),
        constraint_columns: has_constraints,
        ..Default::default()
    };
    let method = sys.constraints.settings.method.resolve(&cfg.integrator);
    let mut mon = Monitor::new(sys, method);
    if has_constraints {
        mon.observe(sys, &state);
    }
    let n_rec = n / every + 2;
    rec.energy.reserve(n_rec * rec.energy_width());
    if cfg.trajectory {
        rec.times.reserve(n_rec);
        rec.x.reserve(n_rec * state.x.len());
        rec.v.reserve(n_rec * state.v.len());
    }
    let mut watch = EnergyWatch::new(sys, &state.x, &state.v, cfg.energy_factor);
    record(sys, &state, &watch, &mut rec, cfg.trajectory, &mut mon);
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
            divergence = Some(Divergence {
                step: 0,
                t: t0,
                reason: format!("unknown integrator '{}'", cfg.integrator),
            })
        }
        Some(Err(e)) => {
            divergence = Some(Divergence {
                step: 0,
                t: t0,
                reason: format!("set-up failed: {e}"),
            })
        }
        Some(Ok(mut integrator)) => {
            for i in 0..n {
                let t_next = if i + 1 == n {
                    t0 + cfg.t_end
                } else {
                    t0 + (i + 1) as f64 * cfg.dt
                };
                let h = t_next - state.t;
                let t_start = state.t;
                match integrator.step(sys, &mut state, h) {
                    Ok(st) => stats += st,
                    Err(e) => {
                        // the failed step's work counts too
                        stats += e.work();
                        divergence = Some(Divergence {
                            step: i + 1,
                            t: t_start,
                            reason: e.to_string(),
                        });
                        break;
                    }
                }
                state.t = t_next;
                steps = i + 1;
                if has_constraints {
                    mon.observe(sys, &state);
                }
                if !state.is_finite() {
                    divergence = Some(Divergence {
                        step: i + 1,
                        t: t_start,
                        reason: "non-finite state".into(),
                    });
                    break;
                }
                if let Some(reason) = watch.observe(sys, &state.x, &state.v) {
                    record(sys, &state, &watch, &mut rec, cfg.trajectory, &mut mon);
                    divergence = Some(Divergence {
                        step: i + 1,
                        t: t_start,
                        reason,
                    });
                    break;
                }
                if steps % every == 0 || steps == n {
                    record(sys, &state, &watch, &mut rec, cfg.trajectory, &mut mon);
                }
            }
        }
    }
    let wall_s = loop_start.elapsed().as_secs_f64();
    let reason = divergence
        .as_ref()
        .map(|d| format!("{} at step {} (t = {} s)", d.reason, d.step, d.t));
    let summary = Summary {
        status: if divergence.is_some() {
            "diverged"
        } else {
            "completed"
        }
        .to_string(),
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
        max_constraint_violation: mon.max_c,
        max_constraint_velocity: mon.max_cdot,
        max_constraint_force: mon.max_force,
        constraint_method: (!sys.constraints.is_empty()).then(|| method.name().to_string()),
        contact_method: (!sys.contacts.is_empty()).then(|| sys.contacts.settings.method.name().to_string()),
        stats,
        divergence,
        stiffness: cfg.opts.stiffness.name().to_string(),
        solver: cfg.opts.solver.kind.name().to_string(),
    };
    Outcome {
        summary,
        state,
        record: rec,
    }
}
