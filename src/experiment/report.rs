//! report.md and its plots, computed from the rows alone (so a merged report equals an unsharded
//! one): work-precision, error against step with nominal slopes, energy against time, the
//! stability map, observed orders, and sentences computed from the data.

use super::data::{EnergySeries, ResultRow, StabRow};
use super::lookup;
use super::plot::{self, Kind, Plot, Scale, Series};
use super::spec::{render_value, Cost, ErrorNorm, Reference, Spec, StabilitySpec};
use super::Meta;
use crate::divergence::DivergenceKind;
use std::fmt::Write as _;
use std::path::Path;

/// What the report is made from.
pub struct Input<'a> {
    /// the experiment
    pub spec: &'a Spec,
    /// meta data (t_end, notes)
    pub meta: &'a Meta,
    /// all rows, by run index
    pub rows: &'a [ResultRow],
    /// all stability rows, by task index
    pub stability: &'a [StabRow],
    /// energy series of the chosen runs
    pub energy: &'a [EnergySeries],
}

/// At most this many combinations get their own work-precision and error plots.
const MAX_COMBO_PLOTS: usize = 6;

fn color_of(name: &str) -> usize {
    lookup::integrator_color(name)
}

fn pct(x: f64) -> String {
    if x >= 0.01 {
        format!("{:.2}%", 100.0 * x)
    } else {
        format!("{:.2e}", x)
    }
}

fn e3(x: f64) -> String {
    format!("{x:.3e}")
}

fn g(x: f64) -> String {
    let s = format!("{x}");
    if s.len() <= 9 {
        s
    } else if (1e-3..1e4).contains(&x.abs()) {
        let s = format!("{x:.5}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.4e}")
    }
}

/// Least-squares slope of log y against log x (None with fewer than two distinct x).
pub fn loglog_slope(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Errors below this are round-off or reference accuracy and are left out of the order fits.
pub const ORDER_FLOOR: f64 = 1e-12;

/// The (dt, error) points of one integrator in one combination used for the order fit.
pub fn order_points(rows: &[ResultRow], integrator: &str, combo_rows: &[usize]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = combo_rows
        .iter()
        .map(|&i| &rows[i])
        .filter(|r| r.integrator == integrator && r.completed())
        .filter_map(|r| {
            r.error
                .filter(|e| *e > ORDER_FLOOR && e.is_finite())
                .map(|e| (r.dt, e))
        })
        .collect();
    pts.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    pts
}

struct Order {
    integrator: String,
    nominal: u32,
    all: Option<f64>,
    local: Option<f64>,
    points: usize,
}

fn orders(spec: &Spec, rows: &[ResultRow], combo_rows: &[usize]) -> Vec<Order> {
    spec.integrators
        .iter()
        .enumerate()
        .filter(|(ii, _)| !spec.sweeps_tolerance(*ii))
        .map(|(_, name)| {
            let pts = order_points(rows, name, combo_rows);
            let local = if pts.len() >= 2 {
                loglog_slope(&pts[..2])
            } else {
                None
            };
            Order {
                integrator: name.clone(),
                nominal: lookup::integrator_info(name).map(|i| i.order).unwrap_or(0),
                all: loglog_slope(&pts),
                local,
                points: pts.len(),
            }
        })
        .collect()
}

/// The target error of the cost comparison: given, or the smallest power of ten that at least
/// half of the integrators (and at least two) reach.
fn target_errors(spec: &Spec, rows: &[ResultRow], combo_rows: &[usize]) -> Vec<f64> {
    if !spec.plot.target_error.is_empty() {
        return spec.plot.target_error.clone();
    }
    target_error(spec, rows, combo_rows).into_iter().collect()
}

fn target_error(spec: &Spec, rows: &[ResultRow], combo_rows: &[usize]) -> Option<f64> {
    let mut mins: Vec<f64> = spec
        .integrators
        .iter()
        .filter_map(|name| {
            combo_rows
                .iter()
                .map(|&i| &rows[i])
                .filter(|r| r.integrator == *name && r.completed())
                .filter_map(|r| r.error.filter(|e| e.is_finite() && *e > 0.0))
                .fold(None, |m: Option<f64>, e| Some(m.map_or(e, |m| m.min(e))))
        })
        .collect();
    if mins.len() < 2 {
        return None;
    }
    mins.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let k = spec.integrators.len().div_ceil(2).max(2).min(mins.len());
    Some(10f64.powf(mins[k - 1].log10().ceil()))
}

/// The cheapest run of one integrator reaching a target error.
#[derive(Clone, Debug)]
pub struct CostPoint {
    /// the integrator
    pub integrator: String,
    /// the cost: the median wall time (s) or the force evaluations
    pub cost: f64,
    /// the cost's spread over the timed repeats (wall: fastest and slowest; nfe: the count twice)
    pub spread: (f64, f64),
    /// force evaluations
    pub nfe: usize,
    /// the median wall time (s)
    pub wall_s: f64,
    /// the step (s), or the output interval of an adaptive run
    pub dt: f64,
    /// the relative tolerance of an adaptive run
    pub rtol: Option<f64>,
}

/// The cost of row `r` under `cost`, and its spread.
fn cost_of(r: &ResultRow, cost: Cost) -> (f64, (f64, f64)) {
    match cost {
        Cost::Wall => (r.wall_s, (r.wall_s_min.min(r.wall_s), r.wall_s_max.max(r.wall_s))),
        Cost::Nfe => {
            let n = r.force_evals as f64;
            (n, (n, n))
        }
    }
}

/// The cheapest run of each integrator reaching `target` under the experiment's cost, sorted
/// by cost.
pub fn cost_at(spec: &Spec, rows: &[ResultRow], combo_rows: &[usize], target: f64) -> Vec<CostPoint> {
    let mut out = Vec::new();
    for name in &spec.integrators {
        let best = combo_rows
            .iter()
            .map(|&i| &rows[i])
            .filter(|r| r.integrator == *name && r.completed() && r.error.is_some_and(|e| e <= target))
            .min_by(|a, b| {
                cost_of(a, spec.plot.cost)
                    .0
                    .total_cmp(&cost_of(b, spec.plot.cost).0)
            });
        if let Some(r) = best {
            let (cost, spread) = cost_of(r, spec.plot.cost);
            out.push(CostPoint {
                integrator: name.clone(),
                cost,
                spread,
                nfe: r.force_evals,
                wall_s: r.wall_s,
                dt: r.dt,
                rtol: r.rtol.filter(|_| !spec.rtols.is_empty()),
            });
        }
    }
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    out
}

/// The factors a speed verdict is rounded down to: a ratio between two of them is reported as
/// the lower one, so that noise moves a verdict only when it crosses one of these.
const VERDICT_STEPS: [f64; 6] = [1.0, 2.0, 10.0, 100.0, 1000.0, 10000.0];

/// Below this conservative ratio two integrators are "within noise" even when their spreads do
/// not overlap (a few repeats under-estimate the spread).
const NOISE_RATIO: f64 = 1.25;

/// The verdict of `fast` against `slow`: "within noise of X" when their spreads overlap, else
/// "at least N times faster than X" (N the conservative ratio, the slower's fastest over the
/// faster's slowest, rounded down to [`VERDICT_STEPS`], a decade apart above 2 so that the
/// noise of a loaded machine seldom crosses one; for nfe "N times fewer force evaluations
/// than X"); a wall-time ratio below [`NOISE_RATIO`] is within noise too.
pub fn verdict(fast: &CostPoint, slow: &CostPoint, cost: Cost) -> String {
    let x = &slow.integrator;
    let ratio = slow.spread.0 / fast.spread.1.max(1e-300);
    if slow.spread.0 <= fast.spread.1 || (cost == Cost::Wall && ratio < NOISE_RATIO) {
        return format!("within noise of {x}");
    }
    let n = VERDICT_STEPS
        .iter()
        .rev()
        .find(|&&s| s <= ratio)
        .copied()
        .unwrap_or(1.0);
    let n = if n.fract() == 0.0 {
        format!("{n:.0}")
    } else {
        format!("{n}")
    };
    match cost {
        Cost::Wall if n == "1" => format!("faster than {x}"),
        Cost::Wall => format!("at least {n} times faster than {x}"),
        Cost::Nfe if n == "1" => format!("fewer force evaluations than {x}"),
        Cost::Nfe => format!("at least {n} times fewer force evaluations than {x}"),
    }
}

fn combo_label(spec: &Spec, combo: &[toml::Value]) -> String {
    spec.sweep
        .iter()
        .zip(combo)
        .map(|((k, _), v)| format!("{k} = {}", render_value(v)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn describe_reference(spec: &Spec, t_end: f64) -> String {
    match &spec.reference {
        Reference::None => "none (the `error` column is empty)".into(),
        Reference::Closed(c) => format!("the closed form `{}` computed from the scene's data", c.name()),
        Reference::Scene(r) => super::report_ladder::describe_scene_reference(r),
        Reference::File { label, .. } => format!(
            "the state at t_end stored in `{label}` (positions of the moving particles, and velocities when stored)"
        ),
        Reference::Run {
            integrator,
            dt,
            rtol,
            atol,
        } => {
            let h = dt.map(g).unwrap_or_else(|| {
                let m = spec.dt.iter().copied().fold(f64::INFINITY, f64::min).min(t_end) / 10.0;
                format!("{} (a tenth of the smallest step)", g(m))
            });
            let adaptive = lookup::integrator_info(integrator).is_some_and(|i| i.adaptive);
            if adaptive {
                let r = rtol.unwrap_or(1e-10);
                format!(
                    "a run of `{integrator}` with rtol = {}, atol = {} and output step {h} s, for each swept combination",
                    g(r),
                    g(atol.unwrap_or(r * 1e-3))
                )
            } else {
                format!("a run of `{integrator}` with the fixed step dt = {h} s, for each swept combination")
            }
        }
    }
}

/// Writes report.md and the plots into `dir`: the set-up, the findings, the constraint metrics,
/// the sections of the body (per combination: work-precision, error against step and observed
/// orders; energy against time; the stability frontier; the results table and why runs
/// diverged), and the list of files.
pub fn write(dir: &Path, inp: &Input) -> Result<(), String> {
    let spec = inp.spec;
    let _png = plot::png_while(spec.plot.png);
    let per_combo = spec.per_combo();
    let mut md = String::new();
    let mut findings: Vec<String> = Vec::new();
    setup_section(&mut md, inp);
    let mut body = String::new();
    if per_combo > 0 {
        runs_sections(dir, inp, &mut body, &mut findings)?;
    }
    if !inp.energy.is_empty() {
        energy_section(dir, inp, &mut body, &mut findings)?;
    }
    if let Some(st) = &spec.stability {
        stability_section(dir, st, inp.stability, &mut body, &mut findings)?;
    }
    if let Some(key) = spec.plot.ladder.as_deref().filter(|_| per_combo > 0) {
        super::report_ladder::section(dir, inp, key, &mut body, &mut findings)?;
    }
    if per_combo > 0 {
        results_section(&mut body, spec, inp.rows);
    }
    findings_section(&mut md, &findings);
    md.push_str(&super::constraint_metrics::section(inp));
    md.push_str(&body);
    files_section(&mut md, spec);
    std::fs::write(dir.join("report.md"), md).map_err(|e| e.to_string())
}

/// The title, the question and `## Set-up`: the files, integrators, steps, swept values, reference,
/// error norm, run counts and missing references.
fn setup_section(md: &mut String, inp: &Input) {
    let spec = inp.spec;
    let rows = inp.rows;
    let t_end = inp.meta.t_end;
    let per_combo = spec.per_combo();
    let _ = writeln!(md, "# Experiment: {}\n", spec.name);
    if let Some(q) = &spec.question {
        let _ = writeln!(md, "**Question.** {q}\n");
    }
    let _ = writeln!(md, "## Set-up\n");
    let _ = writeln!(
        md,
        "- experiment file: `{}`; scene: `{}`",
        inp.meta.experiment_file, spec.scene_label
    );
    let _ = writeln!(
        md,
        "- integrators: {}",
        spec.integrators
            .iter()
            .map(|s| format!("`{s}`"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if !spec.dt.is_empty() {
        let _ = writeln!(
            md,
            "- steps dt (s): {}; end time t_end = {} s",
            spec.dt.iter().map(|h| g(*h)).collect::<Vec<_>>().join(", "),
            g(t_end)
        );
    }
    if !spec.rtols.is_empty() {
        let adaptive: Vec<String> = (0..spec.integrators.len())
            .filter(|&i| spec.sweeps_tolerance(i))
            .map(|i| format!("`{}`", spec.integrators[i]))
            .collect();
        let atol = if spec.atols.is_empty() {
            spec.atol
                .map(|a| format!("atol = {}", g(a)))
                .unwrap_or_else(|| "atol: the scene's or the default".into())
        } else {
            format!(
                "atol = {}",
                spec.atols.iter().map(|a| g(*a)).collect::<Vec<_>>().join(", ")
            )
        };
        let _ = writeln!(
            md,
            "- tolerances rtol = {} ({atol}) for the adaptive integrators ({}), one run each with output interval dt = {} s; the fixed-step integrators run once per dt",
            spec.rtols.iter().map(|r| g(*r)).collect::<Vec<_>>().join(", "),
            adaptive.join(", "),
            g(spec.dt.iter().copied().fold(0.0, f64::max))
        );
    }
    for (k, vals) in &spec.sweep {
        let _ = writeln!(
            md,
            "- swept `{k}`: {}",
            vals.iter().map(render_value).collect::<Vec<_>>().join(", ")
        );
    }
    if per_combo > 0 {
        let _ = writeln!(md, "- reference: {}", describe_reference(spec, t_end));
        let _ = writeln!(
            md,
            "- error norm: {}; beside it results.csv holds `error_max`, the largest absolute position coordinate error over the moving particles at t_end (m), and `error_v`, the root mean square over them of |v(t_end) - v_ref(t_end)| (m/s), where the reference has them",
            spec.error_norm.describe()
        );
        let _ = writeln!(md, "- {}", timing_text(spec, rows));
        let n_div = rows.iter().filter(|r| !r.completed()).count();
        let _ = writeln!(
            md,
            "- runs: {} ({} completed, {} diverged)",
            rows.len(),
            rows.len() - n_div,
            n_div
        );
    }
    for n in &inp.meta.reference_notes {
        let _ = writeln!(md, "- **reference missing**: {n}");
    }
    let _ = writeln!(md);
}

/// How the wall times were taken: repeats, serial or parallel, and the cost measure.
fn timing_text(spec: &Spec, rows: &[ResultRow]) -> String {
    let cost = match spec.plot.cost {
        Cost::Wall => "cost: wall time of the step loop",
        Cost::Nfe => "cost: force evaluations (nfe), a count that does not depend on the machine",
    };
    let parallel = rows.iter().any(|r| r.timing == "parallel");
    let how = match spec.repeats {
        Some(n) => format!(
            "timings: every run timed {n} times after the accuracy runs, one at a time (no two timed runs shared a core); wall_s is the median, wall_s_min and wall_s_max the spread"
        ),
        None if parallel => "timings: one sample a run, **taken while the runs shared the cores** (--jobs > 1); set `repeats = N` for timings taken one at a time".into(),
        None => "timings: one sample a run, taken one at a time; set `repeats = N` for a spread".into(),
    };
    format!("{how}; {cost}; speed verdicts say \"within noise\" when the [min, max] spreads overlap and also below a conservative ratio of 1.25 (the slower's fastest over the faster's slowest), and round that ratio down to 2, 10, 100, 1000 or 10000")
}

/// One swept combination's rows, label and plot names.
struct Combo<'a> {
    /// the experiment
    spec: &'a Spec,
    /// all rows
    rows: &'a [ResultRow],
    /// indices into `rows` of this combination's runs
    rows_of: Vec<usize>,
    /// "k = v, ..." (empty without a sweep)
    label: String,
    /// "_c" with more than one combination, else empty (plot file names)
    suffix: String,
    /// " (label)" or empty (section titles)
    title_tail: String,
}

impl Combo<'_> {
    /// "With label: " or empty (findings).
    fn prefix(&self) -> String {
        if self.label.is_empty() {
            String::new()
        } else {
            format!("With {}: ", self.label)
        }
    }
}

/// Per combination: the findings (observed orders, costs, divergences), and for the first
/// [`MAX_COMBO_PLOTS`] the work-precision and error plots and the table of observed orders.
fn runs_sections(
    dir: &Path,
    inp: &Input,
    body: &mut String,
    findings: &mut Vec<String>,
) -> Result<(), String> {
    let spec = inp.spec;
    let rows = inp.rows;
    let combos = spec.combinations();
    let per_combo = spec.per_combo();
    let has_ref = !matches!(spec.reference, Reference::None);
    let shown = combos.len().min(MAX_COMBO_PLOTS);
    for (c, combo) in combos.iter().enumerate() {
        let label = combo_label(spec, combo);
        let cb = Combo {
            spec,
            rows,
            rows_of: (c * per_combo..(c + 1) * per_combo)
                .filter(|&i| i < rows.len())
                .collect(),
            suffix: if combos.len() > 1 {
                format!("_{c}")
            } else {
                String::new()
            },
            title_tail: if label.is_empty() {
                String::new()
            } else {
                format!(" ({label})")
            },
            label,
        };
        let ords = orders(spec, rows, &cb.rows_of);
        if has_ref {
            reference_findings(&cb, &ords, findings);
        }
        divergence_findings(&cb, findings);
        if c >= shown || !has_ref {
            continue;
        }
        combo_plots(dir, &cb, body)?;
        if spec.dt.len() >= 2 {
            orders_table(body, &ords, &cb.title_tail, spec.error_norm.unit());
        }
    }
    if combos.len() > shown && has_ref {
        let _ = writeln!(
            body,
            "(Plots are drawn for the first {shown} of {} combinations; results.csv holds all.)\n",
            combos.len()
        );
    }
    Ok(())
}

/// The findings of a combination measured against a reference: the observed orders, and the
/// cheapest integrators at each target error.
fn reference_findings(cb: &Combo, ords: &[Order], findings: &mut Vec<String>) {
    let spec = cb.spec;
    let prefix = cb.prefix();
    let fitted: Vec<String> = ords
        .iter()
        .filter_map(|o| {
            o.all
                .map(|s| format!("{} {:.2} (nominal {})", o.integrator, s, o.nominal))
        })
        .collect();
    if !fitted.is_empty() && spec.dt.len() >= 2 {
        findings.push(format!(
            "{prefix}observed orders (slope of log error against log dt): {}.",
            fitted.join(", ")
        ));
    }
    let props: Vec<String> = (0..spec.integrators.len())
        .filter(|&ii| spec.sweeps_tolerance(ii))
        .filter_map(|ii| {
            let name = &spec.integrators[ii];
            let pts: Vec<(f64, f64)> = cb
                .rows_of
                .iter()
                .map(|&i| &cb.rows[i])
                .filter(|r| r.integrator == *name && r.completed())
                .filter_map(|r| Some((r.rtol?, r.error.filter(|e| *e > ORDER_FLOOR)?)))
                .collect();
            loglog_slope(&pts).map(|s| format!("{name} {s:.2}"))
        })
        .collect();
    if !props.is_empty() {
        findings.push(format!(
            "{prefix}tolerance proportionality (slope of log error against log rtol; 1 is proportional): {}.",
            props.join(", ")
        ));
    }
    for target in target_errors(spec, cb.rows, &cb.rows_of) {
        let costs = cost_at(spec, cb.rows, &cb.rows_of, target);
        if let Some(s) = cost_finding(spec, &prefix, target, &costs) {
            findings.push(s);
        }
        if let Some(s) = verdict_line(spec, &prefix, target, &costs) {
            findings.push(s);
        }
    }
}

/// The sentence on the cheapest integrator reaching `target` (None when none does): its cost,
/// then the verdicts against the next cheapest and the most expensive ([`verdict`]).
fn cost_finding(spec: &Spec, prefix: &str, target: f64, costs: &[CostPoint]) -> Option<String> {
    let unit = spec.error_norm.unit();
    let best = costs.first()?;
    let at = match best.rtol {
        Some(r) => format!("rtol = {}", g(r)),
        None => format!("dt = {} s", g(best.dt)),
    };
    let what = match spec.plot.cost {
        Cost::Wall => "the cheapest in wall time",
        Cost::Nfe => "the cheapest in force evaluations",
    };
    let spread = match spec.plot.cost {
        Cost::Wall => format!(
            ", median of [{}, {}] s",
            e3(best.spread.0.min(best.wall_s)),
            e3(best.spread.1.max(best.wall_s))
        ),
        Cost::Nfe => String::new(),
    };
    let mut s = format!(
        "{prefix}at error ≤ {} {unit} {what} is {} ({} s wall time{spread}, {} force evaluations, {at})",
        e3(target),
        best.integrator,
        e3(best.wall_s),
        best.nfe,
    );
    if let Some(second) = costs.get(1) {
        let _ = write!(
            s,
            ": {} (the next cheapest)",
            verdict(best, second, spec.plot.cost)
        );
    }
    if costs.len() > 2 {
        let last = costs.last().expect("three");
        let _ = write!(
            s,
            " and {} (the most expensive)",
            verdict(best, last, spec.plot.cost)
        );
    }
    let missing: Vec<&String> = spec
        .integrators
        .iter()
        .filter(|n| !costs.iter().any(|c| &c.integrator == *n))
        .collect();
    if !missing.is_empty() {
        let _ = write!(
            s,
            "; {} never reach{} it at these steps",
            missing.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
            if missing.len() == 1 { "es" } else { "" }
        );
    }
    Some(s + ".")
}

/// The speed verdicts alone at `target` (no measured numbers, so that two runs of the same
/// experiment print the same line): "Verdict at error ≤ T: A is V against each other
/// integrator reaching it", see [`verdict`].
pub fn verdict_line(spec: &Spec, prefix: &str, target: f64, costs: &[CostPoint]) -> Option<String> {
    let best = costs.first()?;
    if costs.len() < 2 {
        return None;
    }
    let parts: Vec<String> = costs[1..]
        .iter()
        .map(|c| verdict(best, c, spec.plot.cost))
        .collect();
    let basis = match (spec.plot.cost, spec.repeats) {
        (Cost::Nfe, _) => "force evaluations".to_string(),
        (Cost::Wall, Some(n)) => format!("wall time, {n} repeats"),
        (Cost::Wall, None) => "wall time, one sample each: not a stable verdict, set `repeats`".to_string(),
    };
    Some(format!(
        "{prefix}Verdict at error ≤ {} {} ({basis}): {} is {}.",
        e3(target),
        spec.error_norm.unit(),
        best.integrator,
        parts.join(", ")
    ))
}

/// For each integrator that diverged in the combination: at which steps.
fn divergence_findings(cb: &Combo, findings: &mut Vec<String>) {
    for name in &cb.spec.integrators {
        let div: Vec<f64> = cb
            .rows_of
            .iter()
            .map(|&i| &cb.rows[i])
            .filter(|r| r.integrator == *name && !r.completed())
            .map(|r| r.rtol.filter(|_| !cb.spec.rtols.is_empty()).unwrap_or(r.dt))
            .collect();
        let ii = cb.spec.integrators.iter().position(|n| n == name).unwrap_or(0);
        let (what, unit, n) = if cb.spec.sweeps_tolerance(ii) {
            ("rtol", "", cb.spec.rtols.len())
        } else {
            ("dt", " s", cb.spec.dt.len())
        };
        let tried = if what == "dt" { "steps" } else { "tolerances" };
        if !div.is_empty() {
            findings.push(format!(
                "{}{name} diverged at {what} = {}{unit} ({} of the {n} {tried} tried).",
                cb.prefix(),
                div.iter().map(|h| g(*h)).collect::<Vec<_>>().join(", "),
                div.len(),
            ));
        }
    }
}

/// The work-precision and error-against-step series of a combination: one line per integrator,
/// and on the error plot a dashed line of its nominal order through its point at the smallest step.
fn combo_series(cb: &Combo) -> (Vec<Series>, Vec<Series>) {
    let mut wp = Vec::new();
    let mut eh = Vec::new();
    let spec = cb.spec;
    for (ii, name) in spec.integrators.iter().enumerate() {
        let by_tol = spec.sweeps_tolerance(ii);
        let mut pts: Vec<(f64, f64, f64)> = cb
            .rows_of
            .iter()
            .map(|&i| &cb.rows[i])
            .filter(|r| r.integrator == *name && r.completed())
            .filter_map(|r| {
                let x = if by_tol { r.rtol.unwrap_or(r.dt) } else { r.dt };
                r.error
                    .filter(|e| *e > 0.0 && e.is_finite())
                    .map(|e| (x, cost_of(r, spec.plot.cost).0.max(1e-9), e))
            })
            .collect();
        pts.sort_by(|a, b| b.0.total_cmp(&a.0));
        if pts.is_empty() {
            continue;
        }
        wp.push(Series {
            label: if by_tol {
                format!("{name} (rtol sweep)")
            } else {
                name.clone()
            },
            points: pts.iter().map(|p| (p.1, p.2)).collect(),
            kind: Kind::LinePoints,
            color: color_of(name),
        });
        if by_tol {
            continue;
        }
        eh.push(Series {
            label: name.clone(),
            points: pts.iter().map(|p| (p.0, p.2)).collect(),
            kind: Kind::LinePoints,
            color: color_of(name),
        });
        let order = lookup::integrator_info(name).map(|i| i.order).unwrap_or(1) as f64;
        let (h0, e0) = (pts.last().unwrap().0, pts.last().unwrap().2);
        let h1 = pts.first().unwrap().0;
        if h1 > h0 {
            eh.push(Series {
                label: String::new(),
                points: vec![(h0, e0), (h1, e0 * (h1 / h0).powf(order))],
                kind: Kind::Dashed,
                color: color_of(name),
            });
        }
    }
    (wp, eh)
}

/// `## Work-precision` and `## Error against step` of a combination, with their plots.
fn combo_plots(dir: &Path, cb: &Combo, body: &mut String) -> Result<(), String> {
    let (wp, mut eh) = combo_series(cb);
    if wp.is_empty() {
        return Ok(());
    }
    let spec = cb.spec;
    let unit = spec.error_norm.unit();
    let (suffix, title_tail) = (&cb.suffix, &cb.title_tail);
    let f1 = format!("work_precision{suffix}.svg");
    plot::draw(
        &dir.join(&f1),
        &Plot::log_log(
            format!(
                "Work-precision: error against {}{title_tail}",
                match spec.plot.cost {
                    Cost::Wall => "wall time",
                    Cost::Nfe => "force evaluations",
                }
            ),
            match spec.plot.cost {
                Cost::Wall => "wall time of the run (s)".into(),
                Cost::Nfe => "force evaluations, nfe".into(),
            },
            format!("error, {} ({unit})", spec.error_norm.name()),
            wp,
        ),
    )?;
    eh.push(Series {
        label: "dashed: nominal order of the integrator of the same colour".into(),
        points: Vec::new(),
        kind: Kind::Dashed,
        color: 9,
    });
    if eh.len() == 1 {
        // every integrator sweeps tolerances: no error-against-step plot
        let _ = writeln!(body, "## Work-precision{title_tail}\n");
        let _ = writeln!(body, "![work-precision]({f1})\n");
        return Ok(());
    }
    let f2 = format!("error_vs_h{suffix}.svg");
    plot::draw(
        &dir.join(&f2),
        &Plot::log_log(
            format!("Error against step, with nominal order slopes{title_tail}"),
            "step dt (s)".into(),
            format!("error, {} ({unit})", spec.error_norm.name()),
            eh,
        ),
    )?;
    let _ = writeln!(body, "## Work-precision{title_tail}\n");
    let _ = writeln!(
        body,
        "Error against the {} of each run (log-log; one line per integrator, one point per step, or per tolerance for an adaptive integrator's rtol sweep; down and left is better).\n",
        match spec.plot.cost {
            Cost::Wall => "wall time (the median of the timed repeats)",
            Cost::Nfe => "force evaluations",
        }
    );
    let _ = writeln!(body, "![work-precision]({f1})\n");
    let _ = writeln!(body, "## Error against step{title_tail}\n");
    let _ = writeln!(
        body,
        "Dashed lines: the nominal order of each integrator, drawn through its point at the smallest step.\n"
    );
    let _ = writeln!(body, "![error against step]({f2})\n");
    Ok(())
}

/// `### Observed orders` of a combination.
fn orders_table(body: &mut String, ords: &[Order], title_tail: &str, unit: &str) {
    let _ = writeln!(body, "### Observed orders{title_tail}\n");
    let _ = writeln!(
        body,
        "Least-squares slope of log(error) against log(dt) over the completed runs with error > {ORDER_FLOOR:e} {unit}; \"local\" uses the two smallest steps only.\n"
    );
    let _ = writeln!(
        body,
        "| integrator | nominal order | observed (all points) | observed (two smallest dt) | points |"
    );
    let _ = writeln!(body, "|---|---|---|---|---|");
    for o in ords {
        let f = |x: Option<f64>| x.map(|v| format!("{v:.2}")).unwrap_or_else(|| "–".into());
        let _ = writeln!(
            body,
            "| {} | {} | {} | {} | {} |",
            o.integrator,
            o.nominal,
            f(o.all),
            f(o.local),
            o.points
        );
    }
    let _ = writeln!(body);
}

/// `## Energy against time`: the plot of the chosen runs' energies (total, or relative error on a
/// log axis), and the finding on how each run's energy behaves.
fn energy_section(
    dir: &Path,
    inp: &Input,
    body: &mut String,
    findings: &mut Vec<String>,
) -> Result<(), String> {
    let spec = inp.spec;
    let relative = spec.plot.energy_axis.as_deref() == Some("relative");
    let c = spec.energy_combination();
    let label = combo_label(spec, &spec.combinations()[c]);
    let tail = if label.is_empty() {
        String::new()
    } else {
        format!(", {label}")
    };
    let dt = spec.energy_dt().unwrap_or(0.0);
    let (series, scale_y, clipped) = if relative {
        (relative_energy_series(inp.energy), Scale::Log, false)
    } else {
        total_energy_series(inp.energy)
    };
    let f = "energy.svg";
    plot::draw(
        &dir.join(f),
        &Plot {
            title: if relative {
                format!(
                    "Relative energy error |E(t) - E(0)| / |E(0)| (dt = {} s{tail})",
                    g(dt)
                )
            } else {
                format!(
                    "Total energy against time (dt = {} s{tail}){}",
                    g(dt),
                    if clipped { ", clipped" } else { "" }
                )
            },
            xlabel: "time t (s)".into(),
            ylabel: if relative {
                "|E(t) - E(0)| / |E(0)| (1)".into()
            } else {
                "total energy E (J)".into()
            },
            x: Scale::Linear,
            y: scale_y,
            series,
        },
    )?;
    let _ = writeln!(body, "## Energy against time\n");
    let _ = writeln!(
        body,
        "Total energy (kinetic plus potential) of the runs with dt = {} s{tail}{}.\n",
        g(dt),
        if clipped {
            "; the axis is clipped to E(0) ± 2|E(0)|, curves leaving it blew up"
        } else {
            ""
        }
    );
    let _ = writeln!(body, "![energy against time]({f})\n");
    let parts: Vec<String> = inp
        .energy
        .iter()
        .filter_map(|s| energy_behaviour(s, inp.rows))
        .collect();
    if !parts.is_empty() {
        findings.push(format!("Energy at dt = {} s{tail}: {}.", g(dt), parts.join("; ")));
    }
    Ok(())
}

/// |E(t) - E(0)| / |E(0)| of each series (|E(t) - E(0)| when E(0) = 0), for a log axis.
fn relative_energy_series(energy: &[EnergySeries]) -> Vec<Series> {
    let mut series = Vec::new();
    for s in energy {
        let e0 = s.rows.first().map(|r| r[3]).unwrap_or(0.0);
        let d = if e0 != 0.0 { e0.abs() } else { 1.0 };
        series.push(Series {
            label: s.integrator.clone(),
            points: s
                .rows
                .iter()
                .map(|r| (r[0], (r[3] - e0).abs() / d))
                .filter(|p| p.1 > 0.0)
                .collect(),
            kind: Kind::Line,
            color: color_of(&s.integrator),
        });
    }
    series
}

/// The total energy of each series, on an axis clipped to E(0) ± 2|E(0)| (E(0) of the first
/// series); returns the series, the axis and whether it clips.
fn total_energy_series(energy: &[EnergySeries]) -> (Vec<Series>, Scale, bool) {
    let e0 = energy[0].rows.first().map(|r| r[3]).unwrap_or(0.0);
    let all: Vec<f64> = energy
        .iter()
        .flat_map(|s| s.rows.iter().map(|r| r[3]))
        .filter(|v| v.is_finite())
        .collect();
    let (mn, mx) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(*v), b.max(*v))
    });
    // E(0) = 0 up to round-off (a chain released at zero height): scale by the range instead
    let range = mx.abs().max(mn.abs());
    let a = if e0 != 0.0 && e0.abs() > 1e-12 * range {
        e0.abs()
    } else {
        range.max(1e-12)
    };
    let (lo, hi) = (mn.max(e0 - 2.0 * a), mx.min(e0 + 2.0 * a));
    let clipped = lo > mn || hi < mx;
    let pad = 0.05 * (hi - lo).max(1e-12 * a);
    let scale_y = Scale::Fixed(lo - pad, hi + pad);
    let series = energy
        .iter()
        .map(|s| Series {
            label: s.integrator.clone(),
            points: s.rows.iter().map(|r| (r[0], r[3])).collect(),
            kind: Kind::Line,
            color: color_of(&s.integrator),
        })
        .collect();
    (series, scale_y, clipped)
}

/// How the energy of the series `s` behaves: diverged, conserved to round-off, bounded, gained or
/// lost (None without records or with E(0) = 0).
fn energy_behaviour(s: &EnergySeries, rows: &[ResultRow]) -> Option<String> {
    let row = rows.iter().find(|r| r.run_index == s.run_index);
    let (first, last) = (s.rows.first()?, s.rows.last()?);
    let e0 = first[3];
    // E(0) = 0 up to round-off (a chain released at zero height: 1e-27 J): no relative verdict
    let scale = s.rows.iter().map(|r| r[3].abs()).fold(0.0, f64::max);
    if e0 == 0.0 || e0.abs() <= 1e-12 * scale {
        return None;
    }
    let rel = (last[3] - e0) / e0.abs();
    let status = row.map(|r| r.status.as_str()).unwrap_or("?");
    let n = s.rows.len();
    let mean = |a: &[[f64; 4]]| a.iter().map(|r| r[3]).sum::<f64>() / a.len().max(1) as f64;
    let trend = if n >= 4 {
        (mean(&s.rows[n / 2..]) - mean(&s.rows[..n / 2])) / e0.abs()
    } else {
        rel
    };
    let excursion = s.rows.iter().map(|r| (r[3] - e0).abs()).fold(0.0, f64::max) / e0.abs();
    let what = if status != "completed" {
        format!(
            "{} diverged (E went from {} J to {} J when it stopped at t = {} s)",
            s.integrator,
            e3(e0),
            e3(last[3]),
            g(last[0])
        )
    } else if excursion < 1e-10 {
        format!(
            "{} conserves it to round-off (largest excursion {:.1e} of E(0))",
            s.integrator, excursion
        )
    } else if trend.abs() < 0.1 * excursion
        && s.rows[n / 2..]
            .iter()
            .any(|r| (r[3] - e0).abs() < 0.5 * excursion * e0.abs())
    {
        format!(
            "{} keeps it bounded, oscillating within {:.2e} of E(0) with no trend",
            s.integrator, excursion
        )
    } else if rel > 0.0 {
        format!(
            "{} gains {} of E(0) by t = {} s",
            s.integrator,
            pct(rel),
            g(last[0])
        )
    } else {
        let ratio = last[3] / e0;
        let mut w = format!(
            "{} loses {} of E(0) by t = {} s",
            s.integrator,
            pct(-rel),
            g(last[0])
        );
        if ratio > 0.0 && e0 > 0.0 && last[0] > 0.0 {
            let gamma = -ratio.ln() / (2.0 * last[0]);
            let _ = write!(w, " (on average like E(0) e^(-2γt) with γ = {:.3e} 1/s)", gamma);
        }
        w
    };
    Some(what)
}

/// `## Stability frontier`: the map, the table and one finding per integrator.
fn stability_section(
    dir: &Path,
    st: &StabilitySpec,
    stab: &[StabRow],
    body: &mut String,
    findings: &mut Vec<String>,
) -> Result<(), String> {
    let f = "stability.svg";
    plot::draw(
        &dir.join(f),
        &Plot {
            title: format!(
                "Stability map: largest stable step over {} periods",
                g(st.periods)
            ),
            xlabel: format!("stiffness {} (N/m)", st.stiffness_key),
            ylabel: "largest stable step h (s)".into(),
            x: Scale::Log,
            y: Scale::Log,
            series: stability_series(st, stab),
        },
    )?;
    let _ = writeln!(body, "## Stability frontier\n");
    let _ = writeln!(
        body,
        "For each integrator and stiffness, the largest step h in [{}, {}] s for which a run over {} periods of the stiffest spring (ω = sqrt(ks / m_min), at least {} steps) neither diverges nor lets |E(t) - E(0)| exceed {} times the energy scale; found by geometric bisection to a relative width of {}. The dashed lines are h = 2/ω, the stability limit of symplectic Euler and velocity Verlet on a single spring of that stiffness, and h = 2/ω_max with ω_max the highest frequency of the scene's linearization at the start, their limit on the whole system (the column h ω_max below is then 2 for them).\n",
        g(st.h_min), g(st.h_max), g(st.periods), st.min_steps, g(st.energy_factor), g(st.tolerance)
    );
    let _ = writeln!(body, "![stability map]({f})\n");
    stability_table(body, stab);
    let kinds: Vec<&str> = stab.iter().map(|r| r.divergence_kind.as_str()).collect();
    let _ = writeln!(
        body,
        "At the frontier, the failing run just above it: {}\n",
        kind_tally(&kinds)
    );
    for name in &st.integrators {
        if let Some(s) = stability_finding(st, stab, name) {
            findings.push(s);
        }
    }
    super::report_stability::section(body, st, stab, findings);
    Ok(())
}

/// The stability map's series: the largest stable step of each integrator against stiffness, and
/// the dashed bounds h = 2/ω and h = 2/ω_max.
fn stability_series(st: &StabilitySpec, stab: &[StabRow]) -> Vec<Series> {
    let mut series = Vec::new();
    for name in &st.integrators {
        let mut pts: Vec<(f64, f64)> = stab
            .iter()
            .filter(|r| r.integrator == *name)
            .filter_map(|r| r.h_max_stable.map(|h| (r.stiffness, h)))
            .collect();
        pts.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
        let capped = stab.iter().any(|r| r.integrator == *name && r.limit == "h_max");
        if !pts.is_empty() {
            series.push(Series {
                label: if capped {
                    format!("{name} (stable up to h_max where flat)")
                } else {
                    name.clone()
                },
                points: pts,
                kind: Kind::LinePoints,
                color: color_of(name),
            });
        }
    }
    series.extend(kind_series(stab));
    series.extend(super::report_stability::series(stab));
    let mut bound: Vec<(f64, f64)> = stab.iter().map(|r| (r.stiffness, 2.0 / r.omega)).collect();
    bound.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    bound.dedup();
    if !bound.is_empty() {
        series.push(Series {
            label: "h = 2/ω, ω = sqrt(ks / m_min)".into(),
            points: bound,
            kind: Kind::Dashed,
            color: 9,
        });
    }
    // the limit of symplectic Euler and Verlet on the whole system: h = 2 / omega_max, the
    // highest frequency of the linearization (for a chain about twice sqrt(ks / m))
    let mut bound_max: Vec<(f64, f64)> = stab
        .iter()
        .filter_map(|r| r.omega_max.map(|w| (r.stiffness, 2.0 / w)))
        .collect();
    bound_max.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    bound_max.dedup();
    if !bound_max.is_empty() {
        series.push(Series {
            label: "h = 2/ω_max (linearization)".into(),
            points: bound_max,
            kind: Kind::Dashed,
            color: 8,
        });
    }
    series
}

/// The frontier points coloured by the kind of failure just above them (stability.csv's
/// `divergence_kind`): one series of markers per kind that occurs, so that "the method is
/// unstable here" and "the solver gave up here" differ in colour.
fn kind_series(stab: &[StabRow]) -> Vec<Series> {
    DivergenceKind::ALL
        .iter()
        .filter_map(|k| {
            let mut pts: Vec<(f64, f64)> = stab
                .iter()
                .filter(|r| r.divergence_kind == k.name())
                .filter_map(|r| r.h_max_stable.map(|h| (r.stiffness, h)))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
            (!pts.is_empty()).then(|| Series {
                label: format!("above it: {k}"),
                points: pts,
                kind: Kind::Points,
                color: kind_color(*k),
            })
        })
        .collect()
}

/// The colour index of a divergence kind on the stability map.
fn kind_color(k: DivergenceKind) -> usize {
    match k {
        DivergenceKind::Instability => 3,
        DivergenceKind::Solver => 11,
        DivergenceKind::StepUnderflow => 6,
        DivergenceKind::ConstraintDrift => 5,
    }
}

/// The table of the stability frontier, one row per task.
fn stability_table(body: &mut String, stab: &[StabRow]) {
    let _ = writeln!(body, "| integrator | ks (N/m) | ω (rad/s) | largest stable h (s) | h ω | bounded by | ω_max of the linearization (rad/s) | h ω_max |");
    let _ = writeln!(body, "|---|---|---|---|---|---|---|---|");
    for r in stab {
        let h = r.h_max_stable.map(e3).unwrap_or_else(|| "–".into());
        let hw = r
            .h_max_stable
            .map(|h| format!("{:.4}", h * r.omega))
            .unwrap_or_else(|| "–".into());
        let wm = r.omega_max.map(e3).unwrap_or_else(|| "–".into());
        let hwm = r
            .h_max_stable
            .zip(r.omega_max)
            .map(|(h, w)| format!("{:.4}", h * w))
            .unwrap_or_else(|| "–".into());
        let _ = writeln!(
            body,
            "| {} | {} | {} | {h} | {hw} | {} | {wm} | {hwm} |",
            r.integrator,
            g(r.stiffness),
            e3(r.omega),
            r.limit
        );
    }
    let _ = writeln!(body);
}

/// The finding on the integrator `name`'s stability: stable everywhere up to h_max, or its
/// largest stable step in units of 1/ω and how it scales with the stiffness.
fn stability_finding(st: &StabilitySpec, stab: &[StabRow], name: &str) -> Option<String> {
    let mine: Vec<&StabRow> = stab.iter().filter(|r| r.integrator == *name).collect();
    if mine.is_empty() {
        return None;
    }
    if mine.iter().all(|r| r.limit == "h_max") {
        return Some(format!(
            "{name} is stable at every stiffness up to the largest step tried, h_max = {} s.",
            g(st.h_max)
        ));
    }
    let bis: Vec<&&StabRow> = mine.iter().filter(|r| r.limit == "bisection").collect();
    if bis.is_empty() {
        return None;
    }
    let mut hw: Vec<f64> = bis
        .iter()
        .filter_map(|r| r.h_max_stable.map(|h| h * r.omega))
        .collect();
    hw.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = hw[hw.len() / 2];
    let slope = loglog_slope(
        &bis.iter()
            .filter_map(|r| r.h_max_stable.map(|h| (r.stiffness, h)))
            .collect::<Vec<_>>(),
    );
    let mut s = format!(
        "{name}: the largest stable step is h ≈ {:.3}/ω (median over {} stiffnesses, from {:.3} to {:.3})",
        med,
        hw.len(),
        hw[0],
        hw[hw.len() - 1]
    );
    if let Some(sl) = slope.filter(|_| bis.len() >= 3) {
        let _ = write!(s, ", so it scales as ks^{sl:.2}");
    }
    let capped = mine.iter().filter(|r| r.limit == "h_max").count();
    if capped > 0 {
        let _ = write!(s, "; stable up to h_max at {capped} softer stiffnesses");
    }
    Some(s + ".")
}

/// `## Results`: the first 300 rows, then `### Why runs diverged`.
fn results_section(body: &mut String, spec: &Spec, rows: &[ResultRow]) {
    let unit = spec.error_norm.unit();
    let _ = writeln!(body, "## Results\n");
    let limit = 300;
    let _ = write!(body, "| # | integrator | dt (s) |");
    for (k, _) in &spec.sweep {
        let _ = write!(body, " {k} |");
    }
    let _ = writeln!(body, " status | steps | wall (s) | error ({unit}) | error_max (m) | max rel. energy drift | force evals | Newton its | factorizations |");
    let _ = writeln!(body, "|{}", "---|".repeat(12 + spec.sweep.len()));
    for r in rows.iter().take(limit) {
        let dt = match r.rtol.filter(|_| !spec.rtols.is_empty()) {
            Some(rt) => format!("{} (rtol {})", g(r.dt), g(rt)),
            None => g(r.dt),
        };
        let _ = write!(body, "| {} | {} | {dt} |", r.run_index, r.integrator);
        for v in &r.sweep {
            let _ = write!(body, " {v} |");
        }
        let _ = writeln!(
            body,
            " {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.status,
            r.steps,
            e3(r.wall_s),
            r.error.map(e3).unwrap_or_else(|| "–".into()),
            r.more_errors.max.map(e3).unwrap_or_else(|| "–".into()),
            r.energy_max_rel_drift.map(e3).unwrap_or_else(|| "–".into()),
            r.force_evals,
            r.newton_iterations,
            r.factorizations
        );
    }
    if rows.len() > limit {
        let _ = writeln!(body, "\n({} more rows in results.csv.)", rows.len() - limit);
    }
    let _ = writeln!(body);
    divergence_reasons(body, rows);
}

/// `### Why runs diverged`: the reasons of the first 40 diverged runs.
fn divergence_reasons(body: &mut String, rows: &[ResultRow]) {
    let div: Vec<&ResultRow> = rows.iter().filter(|r| !r.completed()).collect();
    if div.is_empty() {
        return;
    }
    let _ = writeln!(body, "### Why runs diverged\n");
    let _ = writeln!(body, "{}\n", kind_counts(&div));
    for r in div.iter().take(40) {
        let _ = writeln!(
            body,
            "- run {} ({}, dt = {} s): {} [{}]",
            r.run_index,
            r.integrator,
            g(r.dt),
            r.reason,
            r.divergence_kind
        );
    }
    if div.len() > 40 {
        let _ = writeln!(body, "- … and {} more (see results.csv)", div.len() - 40);
    }
    let _ = writeln!(body);
}

/// How many of the diverged runs `div` failed by each kind (in [`DivergenceKind::ALL`]'s order),
/// e.g. "By kind: 12 instability (...), 2 solver (...).".
fn kind_counts(div: &[&ResultRow]) -> String {
    let kinds: Vec<&str> = div.iter().map(|r| r.divergence_kind.as_str()).collect();
    format!("By kind: {}", kind_tally(&kinds))
}

/// The kinds named in `kinds` counted, e.g. "12 instability (the method is unstable: ...), 2
/// solver (the solver gave up: ...)." ("none failed." when there are none).
fn kind_tally(kinds: &[&str]) -> String {
    let parts: Vec<String> = DivergenceKind::ALL
        .iter()
        .filter_map(|k| {
            let n = kinds.iter().filter(|s| **s == k.name()).count();
            (n > 0).then(|| format!("{n} {k} ({})", kind_meaning(*k)))
        })
        .collect();
    if parts.is_empty() {
        "none failed.".to_string()
    } else {
        format!("{}.", parts.join(", "))
    }
}

/// What a divergence kind says about the method, in the report's words.
fn kind_meaning(k: DivergenceKind) -> &'static str {
    match k {
        DivergenceKind::Instability => "the method is unstable: energy blow-up or non-finite state",
        DivergenceKind::Solver => "the solver gave up: Newton, a factorization, CG or the QP",
        DivergenceKind::StepUnderflow => "the adaptive step size underflowed",
        DivergenceKind::ConstraintDrift => "the constraints could not be kept: projection or multipliers",
    }
}

/// `## Findings`.
fn findings_section(md: &mut String, findings: &[String]) {
    let _ = writeln!(md, "## Findings\n");
    if findings.is_empty() {
        let _ = writeln!(md, "(no runs to compare)\n");
    }
    for f in findings {
        let _ = writeln!(md, "- {f}");
    }
    let _ = writeln!(md);
}

/// `## Files`.
fn files_section(md: &mut String, spec: &Spec) {
    let _ = writeln!(md, "## Files\n");
    let _ = writeln!(
        md,
        "`results.csv` (one row per run{}), {}`energy/run_N.csv` (recorded energies of the plotted runs), `meta.json` (the experiment text, for `stiffbench merge`).",
        if spec.error_norm == ErrorNorm::FinalRms { "" } else { "; `error` uses the norm named above" },
        if spec.stability.is_some() { "`stability.csv` (the frontier), " } else { "" }
    );
}
