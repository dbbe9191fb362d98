//! The stiffness ladder's part of report.md (`[plot] ladder = "KEY"`, the swept stiffness): Newton
//! iterations per step against the stiffness and the error (e.g. the distance to the rigid-rod
//! solution of `[reference] scene`) against it, log-log, one curve per integrator and value of
//! the other swept keys (e.g. the formulation), and a table that states, per curve, the largest
//! stiffness completed with its iterations per step, condition estimate, error and energy change.
//!
//! A curve's point at stiffness `ks` is the run of that combination: iterations per step are
//! `newton_iterations / steps` (completed runs only); the error is the `error` column. `ks = inf`
//! (the rigid limit) cannot sit on a logarithmic axis: it is listed in the table, not drawn.

use super::data::ResultRow;
use super::plot::{self, Kind, Plot, Series};
use super::report::Input;
use super::spec::{render_value, SceneRef, Spec};
use std::fmt::Write as _;
use std::path::Path;

/// The file names of the two plots.
pub const PLOTS: [&str; 2] = ["ladder_iterations.svg", "ladder_error.svg"];

/// The `[reference] scene` sentence of the set-up.
pub fn describe_scene_reference(r: &SceneRef) -> String {
    let set = if r.set.is_empty() {
        String::new()
    } else {
        format!(" with {}", r.overrides().join(", "))
    };
    match &r.integrator {
        None => format!(
            "runs of the scene `{}`{set} (not swept), one with each run's own integrator and dt (`integrator = \"same\"`); moving particles paired in order",
            r.label
        ),
        Some(name) => format!(
            "a run of `{name}`{} of the scene `{}`{set} (not swept); moving particles paired in order",
            r.dt.map(|h| format!(" with dt = {h} s")).unwrap_or_default(),
            r.label
        ),
    }
}

/// One curve: the runs of one integrator, step and value of the other swept keys, by stiffness.
struct Curve {
    label: String,
    color: usize,
    /// (stiffness, row index), in the sweep's order
    runs: Vec<(f64, usize)>,
}

/// The curves of the ladder over the swept key `key` (index `ki` among the swept keys).
fn curves(spec: &Spec, rows: &[ResultRow], ki: usize) -> Vec<Curve> {
    let mut out: Vec<(String, Curve)> = Vec::new();
    let combos = spec.combinations();
    for (r, row) in rows.iter().enumerate() {
        let (c, ii, d) = spec.run_at(row.run_index);
        let others: Vec<String> = spec
            .sweep
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != ki)
            .map(|(k, (name, _))| format!("{name} = {}", render_value(&combos[c][k])))
            .collect();
        let mut label = spec.integrators[ii].clone();
        if !others.is_empty() {
            let _ = write!(label, ", {}", others.join(", "));
        }
        let level = spec.levels(ii)[d];
        if let Some((rt, _)) = level.tol {
            let _ = write!(label, ", rtol = {rt}");
        } else if spec.dt.len() > 1 {
            let _ = write!(label, ", dt = {}", level.dt);
        }
        let ks: f64 = row.sweep.get(ki).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN);
        match out.iter_mut().find(|(l, _)| *l == label) {
            Some((_, cv)) => cv.runs.push((ks, r)),
            None => {
                let color = out.len();
                out.push((
                    label.clone(),
                    Curve {
                        label,
                        color,
                        runs: vec![(ks, r)],
                    },
                ));
            }
        }
    }
    out.into_iter().map(|(_, c)| c).collect()
}

/// Newton iterations per step of a run (None when it took no step).
fn per_step(r: &ResultRow) -> Option<f64> {
    (r.steps > 0).then(|| r.newton_iterations as f64 / r.steps as f64)
}

fn e3(x: f64) -> String {
    format!("{x:.3e}")
}

fn opt3(x: Option<f64>) -> String {
    x.map(e3).unwrap_or_else(|| "–".into())
}

/// The series of one plot: per curve, its completed runs at finite stiffness, `y` of each.
fn series(cvs: &[Curve], rows: &[ResultRow], y: impl Fn(&ResultRow) -> Option<f64>) -> Vec<Series> {
    cvs.iter()
        .map(|cv| Series {
            label: cv.label.clone(),
            points: cv
                .runs
                .iter()
                .filter(|(ks, r)| ks.is_finite() && rows[*r].completed())
                .filter_map(|&(ks, r)| y(&rows[r]).filter(|v| *v > 0.0).map(|v| (ks, v)))
                .collect(),
            kind: Kind::LinePoints,
            color: cv.color,
        })
        .collect()
}

/// `## The stiffness ladder`: the two plots and the table; a finding per curve.
pub fn section(
    dir: &Path,
    inp: &Input,
    key: &str,
    body: &mut String,
    findings: &mut Vec<String>,
) -> Result<(), String> {
    let spec = inp.spec;
    let rows = inp.rows;
    let Some(ki) = spec.sweep.iter().position(|(k, _)| k == key) else {
        return Ok(());
    };
    let cvs = curves(spec, rows, ki);
    let unit = spec.error_norm.unit();
    plot::draw(
        &dir.join(PLOTS[0]),
        &Plot::log_log(
            format!("Newton iterations per step against {key}"),
            format!("{key} (N/m)"),
            "Newton iterations per step".into(),
            series(&cvs, rows, per_step),
        ),
    )?;
    plot::draw(
        &dir.join(PLOTS[1]),
        &Plot::log_log(
            format!("Error against {key}"),
            format!("{key} (N/m)"),
            format!("error, {} ({unit})", spec.error_norm.name()),
            series(&cvs, rows, |r| r.error),
        ),
    )?;
    let _ = writeln!(body, "## The stiffness ladder\n");
    let _ = writeln!(
        body,
        "Newton iterations per step (`newton_iterations / steps`) against the swept stiffness `{key}`, and the error ({}) against it; both log-log, one curve per integrator (and value of the other swept keys), completed runs only. A run at `{key} = inf` (the rigid limit) is listed below, not drawn. The condition estimate is the largest, over the run's factorizations, ratio of the largest to the smallest pivot of the Newton matrix's `L L^T` / `L D L^T` factor: a lower bound on its 2-norm condition number.\n",
        spec.error_norm.describe()
    );
    let _ = writeln!(body, "![iterations against stiffness]({})\n", PLOTS[0]);
    let _ = writeln!(body, "![error against stiffness]({})\n", PLOTS[1]);
    let _ = writeln!(
        body,
        "| curve | largest {key} completed | Newton its / step there | condition estimate there | error there ({unit}) | E(t_end) - E(0) there (J) | first {key} diverged (kind) |"
    );
    let _ = writeln!(body, "|---|---|---|---|---|---|---|");
    for cv in &cvs {
        let (line, finding) = curve_line(cv, rows, key);
        let _ = writeln!(body, "{line}");
        findings.push(finding);
    }
    let _ = writeln!(body);
    Ok(())
}

/// The table line and the finding of one curve.
fn curve_line(cv: &Curve, rows: &[ResultRow], key: &str) -> (String, String) {
    let top = cv
        .runs
        .iter()
        .filter(|(_, r)| rows[*r].completed())
        .max_by(|a, b| a.0.total_cmp(&b.0));
    let failed = cv
        .runs
        .iter()
        .filter(|(_, r)| !rows[*r].completed())
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let fail_text = failed
        .map(|&(ks, r)| format!("{ks:e} ({})", rows[r].divergence_kind))
        .unwrap_or_else(|| "none".into());
    match top {
        None => (
            format!("| {} | none | – | – | – | – | {fail_text} |", cv.label),
            format!(
                "{}: no run of the ladder completed (first failure at {key} = {fail_text}).",
                cv.label
            ),
        ),
        Some(&(ks, r)) => {
            let row = &rows[r];
            let its = per_step(row)
                .map(|x| format!("{x:.2}"))
                .unwrap_or_else(|| "–".into());
            let line = format!(
                "| {} | {ks:e} | {its} | {} | {} | {} | {fail_text} |",
                cv.label,
                opt3(row.condition_estimate),
                opt3(row.error),
                e3(row.energy_final - row.energy_initial)
            );
            let mut finding = format!(
                "{}: completes up to {key} = {ks:e} at {its} Newton iterations per step",
                cv.label
            );
            if let Some(e) = row.error {
                let _ = write!(finding, " (error {} there)", e3(e));
            }
            match failed {
                Some(_) => {
                    let _ = write!(finding, "; diverges first at {key} = {fail_text}.");
                }
                None => finding.push('.'),
            }
            (line, finding)
        }
    }
}
