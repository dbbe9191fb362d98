//! The tables an experiment writes (results.csv, stability.csv, energy/run_N.csv), with readers so
//! that `merge` rebuilds exactly what an unsharded run holds in memory. Floats are written in Rust's
//! shortest round-trip form, so reading them back gives the same numbers.
//!
//! results.csv holds every solver statistic of the run summary's `stats`
//! ([`crate::step::StepStats`]): the ones named in [`RESULT_TAIL`] as typed columns, and after
//! them every other field of the struct, in its declaration order ([`more_stat_names`]). Those
//! columns are derived from the struct by serializing it, so a statistic added to `StepStats`
//! appears in results.csv without further edits. The last column, [`KIND_COLUMN`], is the kind
//! of a diverged run's failure ([`crate::divergence::DivergenceKind`]; empty when completed), and
//! after it the columns of [`APPENDED`] (statistics added since, each after every earlier column,
//! so that none of them moves: `condition_estimate`).

use crate::run::Outcome;
use crate::step::StepStats;
use std::path::Path;

/// Fixed columns of results.csv before the swept keys (the contract's columns first).
pub const RESULT_HEAD: [&str; 8] = [
    "integrator",
    "dt",
    "status",
    "steps",
    "wall_s",
    "error",
    "energy_max_rel_drift",
    "max_constraint_violation",
];
/// Columns of results.csv after the swept keys.
pub const RESULT_TAIL: [&str; 11] = [
    "force_evals",
    "newton_iterations",
    "linear_solves",
    "factorizations",
    "rejected_steps",
    "reason",
    "run_index",
    "energy_initial",
    "energy_final",
    "energy_max_abs_drift",
    "t_reached",
];

/// The column of results.csv after the statistics: the divergence kind (empty when the run
/// completed).
pub const KIND_COLUMN: &str = "divergence_kind";

/// Statistics of `StepStats` written after [`KIND_COLUMN`] (in this order, each a new last column
/// when it was added) rather than among the other statistics, which would move `divergence_kind`.
pub const APPENDED: [&str; 1] = ["condition_estimate"];

/// Statistics of `StepStats` in summary.json only, not in results.csv (yet).
pub const SUMMARY_ONLY: [&str; 1] = ["pattern_rebuilds"];

/// Columns of results.csv after [`APPENDED`]: the tolerances of an adaptive run (empty for
/// fixed-step ones), the further error norms (`error_max`: the largest absolute position
/// coordinate error over the moving particles at t_end, m; `error_v`: the root mean square over
/// the moving particles of |v(t_end) - v_ref(t_end)|, m/s; empty where the reference has no
/// such value), the spread of the timed repeats (`wall_s` is their median) and how many were
/// made, whether the timing runs had the machine to themselves (`timing`: "serial" or
/// "parallel"), and the statistics under CVODE's names
/// ([`crate::run::CvodeStats`], filled for every run).
pub const EXTRA: [&str; 16] = [
    "rtol",
    "atol",
    "error_max",
    "error_v",
    "wall_s_min",
    "wall_s_max",
    "repeats",
    "timing",
    "nst",
    "nfe",
    "nje",
    "nsetups",
    "nni",
    "ncfn",
    "netf",
    "wall_per_nfe_us",
];

/// The further error norms of a run (see [`EXTRA`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MoreErrors {
    /// max over moving particles and coordinates of |x - x_ref| at t_end (m)
    pub max: Option<f64>,
    /// RMS over moving particles of |v - v_ref| at t_end (m/s)
    pub velocity: Option<f64>,
}

/// One run: a row of results.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct ResultRow {
    /// index of the run in the expansion (combination, integrator, dt)
    pub run_index: usize,
    /// integrator name
    pub integrator: String,
    /// step (s)
    pub dt: f64,
    /// "completed" or "diverged"
    pub status: String,
    /// steps completed
    pub steps: usize,
    /// wall time of the step loop (s)
    pub wall_s: f64,
    /// error against the reference (None when diverged or without a reference)
    pub error: Option<f64>,
    /// max |E - E0| / |E0| (None when E0 = 0)
    pub energy_max_rel_drift: Option<f64>,
    /// max |C| of hard constraints
    pub max_constraint_violation: f64,
    /// the swept values, rendered
    pub sweep: Vec<String>,
    /// force evaluations
    pub force_evals: usize,
    /// Newton iterations
    pub newton_iterations: usize,
    /// linear solves
    pub linear_solves: usize,
    /// numeric factorizations
    pub factorizations: usize,
    /// rejected steps (rk45)
    pub rejected_steps: usize,
    /// divergence reason (empty when completed)
    pub reason: String,
    /// E(0) (J)
    pub energy_initial: f64,
    /// E at the last step (J)
    pub energy_final: f64,
    /// max |E - E0| (J)
    pub energy_max_abs_drift: f64,
    /// time reached (s)
    pub t_reached: f64,
    /// the other statistics of `stats`, rendered, in the order of [`more_stat_names`]
    pub more_stats: Vec<String>,
    /// the kind of failure (empty when completed): "instability", "solver", "step-underflow",
    /// "constraint-drift"
    pub divergence_kind: String,
    /// the largest pivot-ratio condition estimate of the run's Newton matrices (None when nothing
    /// was factorized; see [`crate::step::StepStats::condition_estimate`])
    pub condition_estimate: Option<f64>,
    /// the relative tolerance of an adaptive run (None for fixed-step runs)
    pub rtol: Option<f64>,
    /// the absolute tolerance of an adaptive run
    pub atol: Option<f64>,
    /// the further error norms
    pub more_errors: MoreErrors,
    /// the fastest of the timed repeats (s)
    pub wall_s_min: f64,
    /// the slowest of the timed repeats (s)
    pub wall_s_max: f64,
    /// timed repeats (wall_s is their median)
    pub repeats: usize,
    /// "serial" when the timed runs ran one at a time, "parallel" when they shared the pool
    pub timing: String,
    /// the CVODE-named statistics
    pub cvode: crate::run::CvodeStats,
}

/// Every field of `stats` as (name, value) in the struct's declaration order, read off its serde
/// serialization (a csv record with headers), so that new fields need no edit here.
pub fn stat_fields(stats: &StepStats) -> Vec<(String, String)> {
    let mut w = csv::Writer::from_writer(Vec::new());
    // serializing a struct of numbers into memory cannot fail; an empty list is the fallback
    if w.serialize(stats).is_err() {
        return Vec::new();
    }
    let bytes = w.into_inner().unwrap_or_default();
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    let names: Vec<String> = match r.headers() {
        Ok(h) => h.iter().map(str::to_string).collect(),
        Err(_) => return Vec::new(),
    };
    let values: Vec<String> = match r.records().next() {
        Some(Ok(rec)) => rec.iter().map(str::to_string).collect(),
        _ => return Vec::new(),
    };
    names.into_iter().zip(values).collect()
}

/// The statistics of `stats` not already in [`RESULT_TAIL`], as (name, value), in declaration order.
fn more_stat_fields(stats: &StepStats) -> Vec<(String, String)> {
    stat_fields(stats)
        .into_iter()
        .filter(|(n, _)| !RESULT_TAIL.contains(&n.as_str()) && !APPENDED.contains(&n.as_str()))
        .filter(|(n, _)| !SUMMARY_ONLY.contains(&n.as_str()))
        .collect()
}

/// Names of the last columns of results.csv: the fields of `StepStats` not in [`RESULT_TAIL`], in
/// declaration order (`jacobian_evals`, `cg_iterations`, `accepted_steps`, ...).
pub fn more_stat_names() -> Vec<String> {
    more_stat_fields(&StepStats::default())
        .into_iter()
        .map(|(n, _)| n)
        .collect()
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn parse_opt(s: &str, what: &str) -> Result<Option<f64>, String> {
    if s.is_empty() {
        Ok(None)
    } else {
        s.parse()
            .map(Some)
            .map_err(|_| format!("{what}: not a number: {s}"))
    }
}

fn parse<T: std::str::FromStr>(s: &str, what: &str) -> Result<T, String> {
    s.parse().map_err(|_| format!("{what}: cannot read \"{s}\""))
}

impl ResultRow {
    /// The row of a finished run.
    pub fn from_outcome(run_index: usize, o: &Outcome, error: Option<f64>, sweep: Vec<String>) -> ResultRow {
        let s = &o.summary;
        ResultRow {
            run_index,
            integrator: s.integrator.clone(),
            dt: s.dt,
            status: super::lookup::status_text(o),
            steps: s.steps,
            wall_s: s.wall_s,
            error,
            energy_max_rel_drift: s.energy.max_rel_drift,
            max_constraint_violation: s.max_constraint_violation,
            sweep,
            force_evals: s.stats.force_evals,
            newton_iterations: s.stats.newton_iterations,
            linear_solves: s.stats.linear_solves,
            factorizations: s.stats.factorizations,
            rejected_steps: s.stats.rejected_steps,
            reason: s.reason.clone().unwrap_or_default(),
            energy_initial: s.energy.initial,
            energy_final: s.energy.final_,
            energy_max_abs_drift: s.energy.max_abs_drift,
            t_reached: s.t_reached,
            more_stats: more_stat_fields(&s.stats).into_iter().map(|(_, v)| v).collect(),
            divergence_kind: s
                .divergence
                .as_ref()
                .map(|d| d.kind.name().to_string())
                .unwrap_or_default(),
            condition_estimate: s.stats.condition_estimate,
            rtol: None,
            atol: None,
            more_errors: MoreErrors::default(),
            wall_s_min: s.wall_s,
            wall_s_max: s.wall_s,
            repeats: 1,
            timing: "parallel".to_string(),
            cvode: crate::run::CvodeStats::of(&s.stats),
        }
    }

    /// Sets the wall times from the timed repeats `walls` (s): the median, the fastest and the
    /// slowest; `serial` when they ran one at a time.
    pub fn set_timings(&mut self, walls: &[f64], serial: bool) {
        if walls.is_empty() {
            return;
        }
        let mut w = walls.to_vec();
        w.sort_by(|a, b| a.total_cmp(b));
        let n = w.len();
        self.wall_s = if n % 2 == 1 {
            w[n / 2]
        } else {
            0.5 * (w[n / 2 - 1] + w[n / 2])
        };
        self.wall_s_min = w[0];
        self.wall_s_max = w[n - 1];
        self.repeats = n;
        self.timing = if serial { "serial" } else { "parallel" }.to_string();
    }

    /// Wall time per force evaluation (microseconds; None without evaluations).
    pub fn wall_per_nfe_us(&self) -> Option<f64> {
        (self.force_evals > 0).then(|| 1e6 * self.wall_s / self.force_evals as f64)
    }

    /// Whether the run completed.
    pub fn completed(&self) -> bool {
        self.status == "completed"
    }

    fn cells(&self) -> Vec<String> {
        let mut c = vec![
            self.integrator.clone(),
            self.dt.to_string(),
            self.status.clone(),
            self.steps.to_string(),
            self.wall_s.to_string(),
            opt(self.error),
            opt(self.energy_max_rel_drift),
            self.max_constraint_violation.to_string(),
        ];
        c.extend(self.sweep.iter().cloned());
        c.extend([
            self.force_evals.to_string(),
            self.newton_iterations.to_string(),
            self.linear_solves.to_string(),
            self.factorizations.to_string(),
            self.rejected_steps.to_string(),
            self.reason.clone(),
            self.run_index.to_string(),
            self.energy_initial.to_string(),
            self.energy_final.to_string(),
            self.energy_max_abs_drift.to_string(),
            self.t_reached.to_string(),
        ]);
        c.extend(self.more_stats.iter().cloned());
        c.push(self.divergence_kind.clone());
        c.push(opt(self.condition_estimate));
        c.extend([
            opt(self.rtol),
            opt(self.atol),
            opt(self.more_errors.max),
            opt(self.more_errors.velocity),
            self.wall_s_min.to_string(),
            self.wall_s_max.to_string(),
            self.repeats.to_string(),
            self.timing.clone(),
        ]);
        c.extend(self.cvode.values().iter().map(|v| v.to_string()));
        c.push(opt(self.wall_per_nfe_us()));
        c
    }
}

/// The header of results.csv for the swept keys `keys`.
pub fn results_header(keys: &[String]) -> Vec<String> {
    let mut h: Vec<String> = RESULT_HEAD.iter().map(|s| s.to_string()).collect();
    h.extend(keys.iter().cloned());
    h.extend(RESULT_TAIL.iter().map(|s| s.to_string()));
    h.extend(more_stat_names());
    h.push(KIND_COLUMN.to_string());
    h.extend(APPENDED.iter().map(|s| s.to_string()));
    h.extend(EXTRA.iter().map(|s| s.to_string()));
    h
}

/// Writes results.csv.
pub fn write_results(path: &Path, keys: &[String], rows: &[ResultRow]) -> Result<(), String> {
    let mut w = csv::Writer::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    w.write_record(results_header(keys)).map_err(|e| e.to_string())?;
    for r in rows {
        w.write_record(r.cells()).map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| e.to_string())
}

/// Reads results.csv written by [`write_results`].
pub fn read_results(path: &Path, keys: &[String]) -> Result<Vec<ResultRow>, String> {
    let file = path.display().to_string();
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{file}: {e}"))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| format!("{file}: {e}"))?
        .iter()
        .map(|s| s.to_string())
        .collect();
    if header != results_header(keys) {
        return Err(format!(
            "{file}: unexpected header (written by another experiment or version?)"
        ));
    }
    let nk = keys.len();
    let more = more_stat_names();
    let mut rows = Vec::new();
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| format!("{file}: {e}"))?;
        let f = |i: usize| rec.get(i).unwrap_or("");
        let w = |s: &str| format!("{file}: row {}: {s}", line + 1);
        let t = 8 + nk;
        rows.push(ResultRow {
            integrator: f(0).to_string(),
            dt: parse(f(1), &w("dt"))?,
            status: f(2).to_string(),
            steps: parse(f(3), &w("steps"))?,
            wall_s: parse(f(4), &w("wall_s"))?,
            error: parse_opt(f(5), &w("error"))?,
            energy_max_rel_drift: parse_opt(f(6), &w("energy_max_rel_drift"))?,
            max_constraint_violation: parse(f(7), &w("max_constraint_violation"))?,
            sweep: (0..nk).map(|k| f(8 + k).to_string()).collect(),
            force_evals: parse(f(t), &w("force_evals"))?,
            newton_iterations: parse(f(t + 1), &w("newton_iterations"))?,
            linear_solves: parse(f(t + 2), &w("linear_solves"))?,
            factorizations: parse(f(t + 3), &w("factorizations"))?,
            rejected_steps: parse(f(t + 4), &w("rejected_steps"))?,
            reason: f(t + 5).to_string(),
            run_index: parse(f(t + 6), &w("run_index"))?,
            energy_initial: parse(f(t + 7), &w("energy_initial"))?,
            energy_final: parse(f(t + 8), &w("energy_final"))?,
            energy_max_abs_drift: parse(f(t + 9), &w("energy_max_abs_drift"))?,
            t_reached: parse(f(t + 10), &w("t_reached"))?,
            more_stats: more
                .iter()
                .enumerate()
                .map(|(k, name)| {
                    let v = f(t + 11 + k);
                    parse::<f64>(v, &w(name)).map(|_| v.to_string())
                })
                .collect::<Result<_, _>>()?,
            divergence_kind: read_kind(f(t + 11 + more.len()), &w(KIND_COLUMN))?,
            condition_estimate: parse_opt(f(t + 12 + more.len()), &w(APPENDED[0]))?,
            rtol: None,
            atol: None,
            more_errors: MoreErrors::default(),
            wall_s_min: 0.0,
            wall_s_max: 0.0,
            repeats: 1,
            timing: String::new(),
            cvode: crate::run::CvodeStats::default(),
        });
        let e = t + 13 + more.len();
        read_extra(rows.last_mut().expect("pushed"), |k| f(e + k), &w)?;
    }
    Ok(rows)
}

/// The columns of [`EXTRA`] of a row: `cell(k)` is the k-th of them.
fn read_extra<'a>(
    row: &mut ResultRow,
    cell: impl Fn(usize) -> &'a str,
    w: &dyn Fn(&str) -> String,
) -> Result<(), String> {
    row.rtol = parse_opt(cell(0), &w("rtol"))?;
    row.atol = parse_opt(cell(1), &w("atol"))?;
    row.more_errors.max = parse_opt(cell(2), &w("error_max"))?;
    row.more_errors.velocity = parse_opt(cell(3), &w("error_v"))?;
    row.wall_s_min = parse(cell(4), &w("wall_s_min"))?;
    row.wall_s_max = parse(cell(5), &w("wall_s_max"))?;
    row.repeats = parse(cell(6), &w("repeats"))?;
    row.timing = cell(7).to_string();
    let mut v = [0usize; 7];
    for (k, name) in crate::run::CvodeStats::NAMES.iter().enumerate() {
        v[k] = parse(cell(8 + k), &w(name))?;
    }
    row.cvode = crate::run::CvodeStats {
        nst: v[0],
        nfe: v[1],
        nje: v[2],
        nsetups: v[3],
        nni: v[4],
        ncfn: v[5],
        netf: v[6],
    };
    Ok(())
}

/// A `divergence_kind` cell: empty or a kind's name.
fn read_kind(s: &str, what: &str) -> Result<String, String> {
    if s.is_empty() || crate::divergence::DivergenceKind::from_name(s).is_some() {
        Ok(s.to_string())
    } else {
        Err(format!("{what}: not a divergence kind: \"{s}\""))
    }
}

/// One stability frontier point: a row of stability.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct StabRow {
    /// index of the task (combination, integrator)
    pub task_index: usize,
    /// integrator name
    pub integrator: String,
    /// the swept stiffness (N/m)
    pub stiffness: f64,
    /// sqrt(ks / m_min) (rad/s)
    pub omega: f64,
    /// the largest stable step found (s); None when even h_min was unstable
    pub h_max_stable: Option<f64>,
    /// all swept values, rendered
    pub sweep: Vec<String>,
    /// what bounds the result: "bisection", "h_max" (stable up to h_max), "h_min", "step budget"
    pub limit: String,
    /// largest frequency of the linearization at the initial state (rad/s)
    pub omega_max: Option<f64>,
    /// trial runs made
    pub trials: usize,
    /// the kind of failure of the smallest unstable step tried, the run at the frontier (empty
    /// when no trial failed)
    pub divergence_kind: String,
    /// the linear frontier (s): the largest step whose amplification matrix on the linearization
    /// has spectral radius <= 1 (see `experiment::linear`); None when not computed or none
    pub h_linear: Option<f64>,
    /// what bounds the linear frontier ("bisection", "h_max", "h_min") or why there is none
    pub linear_limit: String,
    /// the fewest steps a trial takes (the growth rule, min_steps and periods at the frontier)
    pub trial_steps: usize,
}

impl StabRow {
    /// `(h_max_stable - h_linear) / h_linear`, when both exist.
    pub fn agreement(&self) -> Option<f64> {
        self.h_max_stable.zip(self.h_linear).map(|(h, l)| (h - l) / l)
    }
}

/// Header of stability.csv.
pub fn stability_header(keys: &[String]) -> Vec<String> {
    let mut h: Vec<String> = ["integrator", "stiffness", "omega", "h_max_stable", "h_omega"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.extend(keys.iter().cloned());
    h.extend(
        [
            "limit",
            "omega_max",
            "h_omega_max",
            "trials",
            "task_index",
            KIND_COLUMN,
            "h_linear",
            "h_omega_linear",
            "agreement",
            "linear_limit",
            "trial_steps",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    h
}

/// Writes stability.csv.
pub fn write_stability(path: &Path, keys: &[String], rows: &[StabRow]) -> Result<(), String> {
    let mut w = csv::Writer::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    w.write_record(stability_header(keys))
        .map_err(|e| e.to_string())?;
    for r in rows {
        let mut c = vec![
            r.integrator.clone(),
            r.stiffness.to_string(),
            r.omega.to_string(),
            opt(r.h_max_stable),
            opt(r.h_max_stable.map(|h| h * r.omega)),
        ];
        c.extend(r.sweep.iter().cloned());
        c.extend([
            r.limit.clone(),
            opt(r.omega_max),
            opt(r.h_max_stable.zip(r.omega_max).map(|(h, w)| h * w)),
            r.trials.to_string(),
            r.task_index.to_string(),
            r.divergence_kind.clone(),
            opt(r.h_linear),
            opt(r.h_linear.zip(r.omega_max).map(|(h, w)| h * w)),
            opt(r.agreement()),
            r.linear_limit.clone(),
            r.trial_steps.to_string(),
        ]);
        w.write_record(c).map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| e.to_string())
}

/// Reads stability.csv.
pub fn read_stability(path: &Path, keys: &[String]) -> Result<Vec<StabRow>, String> {
    let file = path.display().to_string();
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{file}: {e}"))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| format!("{file}: {e}"))?
        .iter()
        .map(|s| s.to_string())
        .collect();
    if header != stability_header(keys) {
        return Err(format!("{file}: unexpected header"));
    }
    let nk = keys.len();
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(|e| format!("{file}: {e}"))?;
        let f = |i: usize| rec.get(i).unwrap_or("");
        let t = 5 + nk;
        out.push(StabRow {
            integrator: f(0).to_string(),
            stiffness: parse(f(1), &file)?,
            omega: parse(f(2), &file)?,
            h_max_stable: parse_opt(f(3), &file)?,
            sweep: (0..nk).map(|k| f(5 + k).to_string()).collect(),
            limit: f(t).to_string(),
            omega_max: parse_opt(f(t + 1), &file)?,
            trials: parse(f(t + 3), &file)?,
            task_index: parse(f(t + 4), &file)?,
            divergence_kind: read_kind(f(t + 5), &file)?,
            h_linear: parse_opt(f(t + 6), &file)?,
            linear_limit: f(t + 9).to_string(),
            trial_steps: parse(f(t + 10), &file)?,
        });
    }
    Ok(out)
}

/// The recorded energies of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergySeries {
    /// run index
    pub run_index: usize,
    /// integrator
    pub integrator: String,
    /// rows (t, kinetic, potential, total)
    pub rows: Vec<[f64; 4]>,
}

impl EnergySeries {
    /// From a run's record.
    pub fn from_record(run_index: usize, integrator: &str, o: &Outcome) -> Self {
        let w = o.record.energy_width();
        let rows = o
            .record
            .energy
            .chunks(w)
            .map(|r| [r[0], r[1], r[2], r[3]])
            .collect();
        EnergySeries {
            run_index,
            integrator: integrator.to_string(),
            rows,
        }
    }

    /// File name inside `energy/`.
    pub fn file_name(run_index: usize) -> String {
        format!("run_{run_index}.csv")
    }

    /// Writes `energy/run_N.csv`.
    pub fn write(&self, dir: &Path) -> Result<(), String> {
        let path = dir.join(Self::file_name(self.run_index));
        let mut w = csv::Writer::from_path(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        w.write_record(["t", "kinetic", "potential", "total", "integrator"])
            .map_err(|e| e.to_string())?;
        for r in &self.rows {
            w.write_record([
                r[0].to_string(),
                r[1].to_string(),
                r[2].to_string(),
                r[3].to_string(),
                self.integrator.clone(),
            ])
            .map_err(|e| e.to_string())?;
        }
        w.flush().map_err(|e| e.to_string())
    }

    /// Reads `energy/run_N.csv`.
    pub fn read(dir: &Path, run_index: usize) -> Result<Self, String> {
        let path = dir.join(Self::file_name(run_index));
        let file = path.display().to_string();
        let mut r = csv::Reader::from_path(&path).map_err(|e| format!("{file}: {e}"))?;
        let mut rows = Vec::new();
        let mut integrator = String::new();
        for rec in r.records() {
            let rec = rec.map_err(|e| format!("{file}: {e}"))?;
            let f = |i: usize| -> Result<f64, String> { parse(rec.get(i).unwrap_or(""), &file) };
            rows.push([f(0)?, f(1)?, f(2)?, f(3)?]);
            integrator = rec.get(4).unwrap_or("").to_string();
        }
        Ok(EnergySeries {
            run_index,
            integrator,
            rows,
        })
    }
}
