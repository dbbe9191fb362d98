//! Metrics of the constraint and contact experiments (`experiments/constraints-*.toml`), and the
//! sentences of their reports, computed from results.csv's rows and the recorded energies alone
//! (so a merged report equals an unsharded one).
//!
//! An experiment asks for them with an optional table
//!
//! ```toml
//! [constraint_metrics]
//! kind = "drift"      # max |C| per combination (e.g. with and without Baumgarte terms)
//! kind = "penalty"    # max |C| against the swept penalty stiffness, with the [stability] frontier
//! kind = "energy"     # bounded against drifting energy of the plotted runs
//! kind = "rebound"    # apex heights of a bouncing ball against e^2 per bounce
//! restitution = 0.5   #   (rebound) the coefficient e
//! kind = "incline"    # acceleration along an incline against g (sin - mu cos), or sticking
//! angle = 30.0        #   (incline) the incline's angle (degrees)
//! gravity = 9.81      #   (incline) |g| (m/s^2)
//! mass = 1.0          #   (incline) the particle's mass (kg)
//! friction_key = "plane.0.friction"   # (incline) the swept key holding mu
//! ```
//! `rebound` and `incline` record the energies of every run (they need each run's series): the
//! height of a particle above a plane through the origin is its gravity potential over `m g`, and
//! on an incline the distance slid is `s = -dU / (m g sin theta)`, the speed `sqrt(2 K / m)`.

use super::data::{EnergySeries, ResultRow};
use super::report::Input;
use super::ExperimentError;
use std::fmt::Write as _;
use toml::Value;

/// What the report measures.
#[derive(Clone, Debug, PartialEq)]
pub enum Metrics {
    /// max |C| per combination
    Drift,
    /// max |C| against the penalty stiffness
    Penalty,
    /// energy behaviour of the plotted runs
    Energy,
    /// rebound heights
    Rebound {
        /// restitution coefficient e
        restitution: f64,
    },
    /// sliding or sticking on an incline
    Incline {
        /// angle (rad)
        angle: f64,
        /// |g| (m/s^2)
        gravity: f64,
        /// mass (kg)
        mass: f64,
        /// the swept key of mu
        friction_key: String,
    },
}

/// Parses the optional `[constraint_metrics]` table of an experiment file.
pub fn parse(doc: &toml::Table, label: &str) -> Result<Option<Metrics>, ExperimentError> {
    let Some(v) = doc.get("constraint_metrics") else {
        return Ok(None);
    };
    let bad = |k: &str, m: String| ExperimentError::Input(format!("{label}: constraint_metrics.{k}: {m}"));
    let t = v
        .as_table()
        .ok_or_else(|| ExperimentError::Input(format!("{label}: constraint_metrics: expected a table")))?;
    let num = |k: &str, default: Option<f64>| -> Result<f64, ExperimentError> {
        match t.get(k) {
            Some(Value::Float(f)) if f.is_finite() && *f > 0.0 => Ok(*f),
            Some(Value::Integer(i)) if *i > 0 => Ok(*i as f64),
            Some(o) => Err(bad(k, format!("expected a finite number > 0, found {o}"))),
            None => default.ok_or_else(|| bad(k, "required".into())),
        }
    };
    let kind = t
        .get("kind")
        .and_then(Value::as_str)
        .ok_or_else(|| bad("kind", "required: a string".into()))?;
    let allowed: &[&str] = match kind {
        "drift" | "penalty" | "energy" => &["kind"],
        "rebound" => &["kind", "restitution"],
        "incline" => &["kind", "angle", "gravity", "mass", "friction_key"],
        other => {
            return Err(bad(
                "kind",
                format!("unknown kind \"{other}\" (expected \"drift\", \"penalty\", \"energy\", \"rebound\" or \"incline\")"),
            ))
        }
    };
    if let Some(k) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(bad(k, format!("unknown key for kind \"{kind}\"")));
    }
    Ok(Some(match kind {
        "drift" => Metrics::Drift,
        "penalty" => Metrics::Penalty,
        "energy" => Metrics::Energy,
        "rebound" => {
            let e = num("restitution", None)?;
            if e > 1.0 {
                return Err(bad("restitution", format!("must be in (0, 1], found {e}")));
            }
            Metrics::Rebound { restitution: e }
        }
        _ => Metrics::Incline {
            angle: num("angle", None)?.to_radians(),
            gravity: num("gravity", Some(9.81))?,
            mass: num("mass", Some(1.0))?,
            friction_key: t
                .get("friction_key")
                .and_then(Value::as_str)
                .ok_or_else(|| bad("friction_key", "required: the swept key of mu".into()))?
                .to_string(),
        },
    }))
}

/// Whether every run's energies are recorded (the kinds that need each run's series).
pub fn keeps_all_energy(m: &Option<Metrics>) -> bool {
    matches!(m, Some(Metrics::Rebound { .. } | Metrics::Incline { .. }))
}

fn e3(x: f64) -> String {
    format!("{x:.3e}")
}

fn combo_label(keys: &[String], row: &ResultRow) -> String {
    keys.iter()
        .zip(&row.sweep)
        .map(|(k, v)| format!("{k} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn row_of<'a>(rows: &'a [ResultRow], s: &EnergySeries) -> Option<&'a ResultRow> {
    rows.iter().find(|r| r.run_index == s.run_index)
}

/// A point `(x, y)` of a trend.
type Point = (f64, f64);

/// The [`slope`] of `points` with the points of least and greatest x (`None` when there is no
/// slope).
fn trend(points: &[Point]) -> Option<(f64, Point, Point)> {
    let s = slope(points)?;
    let lo = points.iter().min_by(|a, b| a.0.total_cmp(&b.0))?;
    let hi = points.iter().max_by(|a, b| a.0.total_cmp(&b.0))?;
    Some((s, *lo, *hi))
}

/// Least-squares slope of log y against log x.
fn slope(points: &[(f64, f64)]) -> Option<f64> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|a| a.0).sum::<f64>() / n,
        p.iter().map(|a| a.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|a| (a.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|a| (a.0 - mx) * (a.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The report section (empty without `[constraint_metrics]`).
pub fn section(inp: &Input) -> String {
    let Some(m) = &inp.spec.constraint_metrics else {
        return String::new();
    };
    let keys: Vec<String> = inp.spec.sweep.iter().map(|(k, _)| k.clone()).collect();
    let mut out = String::new();
    let (title, lines) = match m {
        Metrics::Drift => ("Constraint drift", drift(inp, &keys)),
        Metrics::Penalty => (
            "Penalty stiffness: constraint error and stable step",
            penalty(inp, &keys),
        ),
        Metrics::Energy => ("Energy of the constrained runs", energy(inp)),
        Metrics::Rebound { restitution } => ("Rebound heights", rebound(inp, &keys, *restitution)),
        Metrics::Incline {
            angle,
            gravity,
            mass,
            friction_key,
        } => (
            "Incline with friction",
            incline(inp, &keys, *angle, *gravity, *mass, friction_key),
        ),
    };
    let _ = writeln!(out, "## Answer: {title}\n");
    if lines.is_empty() {
        let _ = writeln!(out, "(no completed runs to measure)\n");
    }
    for l in lines {
        let _ = writeln!(out, "{l}");
    }
    let _ = writeln!(out);
    out
}

fn drift(inp: &Input, keys: &[String]) -> Vec<String> {
    let rows = inp.rows;
    let mut out = vec![
        "| integrator | dt (s) | combination | status | max \\|C\\| (units of C) |".to_string(),
        "|---|---|---|---|---|".to_string(),
    ];
    for r in rows {
        out.push(format!(
            "| {} | {} | {} | {} | {} |",
            r.integrator,
            r.dt,
            combo_label(keys, r),
            r.status,
            e3(r.max_constraint_violation)
        ));
    }
    out.push(String::new());
    // per (integrator, dt): the first combination against each other one
    let mut seen: Vec<(String, u64)> = Vec::new();
    for r in rows {
        let id = (r.integrator.clone(), r.dt.to_bits());
        if seen.contains(&id) {
            continue;
        }
        seen.push(id);
        let group: Vec<&ResultRow> = rows
            .iter()
            .filter(|q| q.integrator == r.integrator && q.dt == r.dt && q.completed())
            .collect();
        if group.len() < 2 {
            continue;
        }
        let base = group[0];
        for other in &group[1..] {
            let ratio = base.max_constraint_violation / other.max_constraint_violation.max(1e-300);
            let verdict = if ratio > 1.0 {
                format!("{:.3} times smaller", ratio)
            } else {
                format!("{:.3} times larger", 1.0 / ratio)
            };
            out.push(format!(
                "- {} at dt = {} s: with {} the largest drift is {}; with {} it is {}, {verdict}.",
                r.integrator,
                r.dt,
                combo_label(keys, base),
                e3(base.max_constraint_violation),
                combo_label(keys, other),
                e3(other.max_constraint_violation),
            ));
        }
    }
    out
}

fn penalty(inp: &Input, keys: &[String]) -> Vec<String> {
    let rows = inp.rows;
    let mut out = Vec::new();
    let ks_of = |r: &ResultRow| r.sweep.first().and_then(|s| s.parse::<f64>().ok());
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.integrator.as_str()) {
            names.push(&r.integrator);
        }
    }
    out.push(format!(
        "| integrator | dt (s) | {} | status | max \\|C\\| (m) | largest stable step (s) |",
        keys.first().map(String::as_str).unwrap_or("ks")
    ));
    out.push("|---|---|---|---|---|---|".to_string());
    for r in rows {
        let ks = ks_of(r);
        let h = inp
            .stability
            .iter()
            .find(|s| s.integrator == r.integrator && Some(s.stiffness) == ks)
            .and_then(|s| s.h_max_stable)
            .map(e3)
            .unwrap_or_default();
        out.push(format!(
            "| {} | {} | {} | {} | {} | {h} |",
            r.integrator,
            r.dt,
            r.sweep.join(", "),
            r.status,
            e3(r.max_constraint_violation)
        ));
    }
    out.push(String::new());
    for name in names {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.integrator == name && r.completed())
            .filter_map(|r| ks_of(r).map(|k| (k, r.max_constraint_violation)))
            .collect();
        if let Some((s, lo, hi)) = trend(&pts) {
            out.push(format!(
                "- {name}: the constraint error falls as penalty_ks^{s:.2} (from {} m at ks = {} to {} m at ks = {}): stiffer penalties hold the rod better, as |C| ~ force / ks.",
                e3(lo.1),
                lo.0,
                e3(hi.1),
                hi.0
            ));
        }
        let st: Vec<(f64, f64)> = inp
            .stability
            .iter()
            .filter(|s| s.integrator == name && s.limit == "bisection")
            .filter_map(|s| s.h_max_stable.map(|h| (s.stiffness, h)))
            .collect();
        if let Some((s, lo, hi)) = trend(&st) {
            out.push(format!(
                "- {name}: the largest stable step falls as penalty_ks^{s:.2} (from {} s at ks = {} to {} s at ks = {}), so each tenfold gain in accuracy costs a factor {:.2} in step.",
                e3(lo.1),
                lo.0,
                e3(hi.1),
                hi.0,
                10f64.powf(-s / slope(&pts).unwrap_or(-1.0)),
            ));
        } else if inp
            .stability
            .iter()
            .any(|s| s.integrator == name && s.limit == "h_max")
        {
            out.push(format!("- {name}: stable up to the largest step tried at every stiffness (no step limit from the penalty)."));
        }
    }
    out
}

/// (relative drift over the first half, over the second half, relative trend per second).
fn energy_shape(s: &EnergySeries) -> Option<(f64, f64, f64)> {
    let e0 = s.rows.first()?[3];
    let scale = e0.abs().max(1e-300);
    let half = s.rows.len() / 2;
    if half < 2 {
        return None;
    }
    let worst = |rs: &[[f64; 4]]| rs.iter().map(|r| (r[3] - e0).abs() / scale).fold(0.0, f64::max);
    let t_end = s.rows.last()?[0];
    let trend = (s.rows.last()?[3] - e0) / scale / t_end.max(1e-300);
    Some((worst(&s.rows[..half]), worst(&s.rows[half..]), trend))
}

fn energy(inp: &Input) -> Vec<String> {
    let mut out = Vec::new();
    for s in inp.energy {
        let Some(r) = row_of(inp.rows, s) else { continue };
        let Some((first, second, trend)) = energy_shape(s) else {
            continue;
        };
        let t_end = s.rows.last().map(|r| r[0]).unwrap_or(0.0);
        let verdict = if second <= 2.0 * first + 1e-12 {
            "bounded: the second half of the run is no worse than the first"
        } else if trend < 0.0 {
            "drifting down: it loses energy steadily"
        } else {
            "drifting up: it gains energy steadily"
        };
        out.push(format!(
            "- {} (dt = {} s, {} steps, t_end = {} s): max |E - E0|/|E0| = {} over the first half and {} over the second, net change {} per second; {verdict}; max |C| = {}.",
            s.integrator,
            r.dt,
            r.steps,
            t_end,
            e3(first),
            e3(second),
            e3(trend),
            e3(r.max_constraint_violation)
        ));
    }
    out
}

/// Apex potentials: the local maxima of the potential after the start.
fn apexes(s: &EnergySeries) -> Vec<(f64, f64)> {
    let u: Vec<f64> = s.rows.iter().map(|r| r[2]).collect();
    let mut out = Vec::new();
    for i in 1..u.len().saturating_sub(1) {
        if u[i] > u[i - 1] && u[i] >= u[i + 1] {
            // parabolic refinement of the apex from the three samples
            let (a, b, c) = (u[i - 1], u[i], u[i + 1]);
            let den = a - 2.0 * b + c;
            let peak = if den < 0.0 {
                b - (a - c).powi(2) / (8.0 * den)
            } else {
                b
            };
            out.push((s.rows[i][0], peak));
        }
    }
    out
}

fn rebound(inp: &Input, keys: &[String], e: f64) -> Vec<String> {
    let mut out = Vec::new();
    let e2 = e * e;
    out.push(format!("Predicted: each apex is e^2 = {e2} of the one before (Newton's law on the normal velocity, e = {e}). Measured on the apexes above 1% of the drop height."));
    out.push(String::new());
    out.push("| integrator | dt (s) | combination | apex heights / drop height | successive ratios | worst ratio error | deepest penetration (m) |".into());
    out.push("|---|---|---|---|---|---|---|".into());
    let mut worst_all: Vec<(String, f64)> = Vec::new();
    for s in inp.energy {
        let Some(r) = row_of(inp.rows, s) else { continue };
        let u0 = match s.rows.first() {
            Some(r0) if r0[2] > 0.0 => r0[2],
            _ => continue,
        };
        // bounces above 1% of the drop height: lower ones last too few steps to resolve the impact
        let ap: Vec<f64> = apexes(s)
            .into_iter()
            .map(|(_, u)| u / u0)
            .filter(|h| *h > 1e-2)
            .collect();
        let mut heights = vec![1.0];
        heights.extend(&ap);
        let ratios: Vec<f64> = heights.windows(2).map(|w| w[1] / w[0]).collect();
        let worst = ratios.iter().map(|q| (q - e2).abs() / e2).fold(0.0, f64::max);
        out.push(format!(
            "| {} | {} | {} | {} | {} | {:.2}% | {} |",
            s.integrator,
            r.dt,
            combo_label(keys, r),
            heights
                .iter()
                .map(|h| format!("{h:.4}"))
                .collect::<Vec<_>>()
                .join(", "),
            ratios
                .iter()
                .map(|h| format!("{h:.4}"))
                .collect::<Vec<_>>()
                .join(", "),
            100.0 * worst,
            e3(r.max_constraint_violation)
        ));
        if !ratios.is_empty() {
            worst_all.push((
                format!("{} ({}, dt = {} s)", s.integrator, combo_label(keys, r), r.dt),
                worst,
            ));
        }
    }
    out.push(String::new());
    if let (Some(best), Some(bad)) = (
        worst_all.iter().min_by(|a, b| a.1.total_cmp(&b.1)),
        worst_all.iter().max_by(|a, b| a.1.total_cmp(&b.1)),
    ) {
        let within = worst_all.iter().filter(|w| w.1 <= 0.05).count();
        out.push(format!(
            "- {within} of {} runs rebound to e^2 per bounce within 5% at every measured bounce; the closest is {} (worst bounce off by {:.2}%), the farthest {} (off by {:.2}%).",
            worst_all.len(),
            best.0,
            100.0 * best.1,
            bad.0,
            100.0 * bad.1
        ));
    }
    let deepest = inp
        .rows
        .iter()
        .filter(|r| r.completed())
        .map(|r| r.max_constraint_violation)
        .fold(0.0, f64::max);
    out.push(format!(
        "- The deepest penetration over all runs is {} m.",
        e3(deepest)
    ));
    out
}

fn incline(inp: &Input, keys: &[String], angle: f64, g: f64, m: f64, key: &str) -> Vec<String> {
    let mut out = Vec::new();
    let k = keys.iter().position(|k| k == key);
    let tan = angle.tan();
    out.push(format!(
        "Incline at {:.1} degrees: tan(theta) = {tan:.4}. Predicted: the particle sticks for mu >= tan(theta), and otherwise slides at a = g (sin(theta) - mu cos(theta)).",
        angle.to_degrees()
    ));
    out.push(String::new());
    out.push("| integrator | dt (s) | mu | distance slid (m) | measured a (m/s^2) | predicted a (m/s^2) | relative error |".into());
    out.push("|---|---|---|---|---|---|---|".into());
    let mut verdicts = Vec::new();
    for s in inp.energy {
        let Some(r) = row_of(inp.rows, s) else { continue };
        let Some(mu) = k.and_then(|k| r.sweep.get(k)).and_then(|v| v.parse::<f64>().ok()) else {
            continue;
        };
        let (Some(first), Some(last)) = (s.rows.first(), s.rows.last()) else {
            continue;
        };
        let t = last[0] - first[0];
        let dist = -(last[2] - first[2]) / (m * g * angle.sin());
        let speed = (2.0 * last[1].max(0.0) / m).sqrt();
        let measured = if t > 0.0 { speed / t } else { 0.0 };
        let predicted = (g * (angle.sin() - mu * angle.cos())).max(0.0);
        let sticks = mu >= tan;
        let rel = if predicted > 0.0 {
            format!("{:.3}%", 100.0 * (measured - predicted).abs() / predicted)
        } else {
            "-".into()
        };
        out.push(format!(
            "| {} | {} | {mu} | {} | {measured:.5} | {predicted:.5} | {rel} |",
            s.integrator,
            r.dt,
            e3(dist),
        ));
        if sticks {
            verdicts.push(format!(
                "- mu = {mu} >= tan(theta) with {}: the particle {} (it moved {} m in {t} s).",
                s.integrator,
                if dist.abs() < 1e-6 { "stays" } else { "creeps" },
                e3(dist.abs())
            ));
        } else {
            let err = (measured - predicted).abs() / predicted;
            verdicts.push(format!(
                "- mu = {mu} < tan(theta) with {}: it slides at {measured:.4} m/s^2 against the predicted {predicted:.4} m/s^2, {} ({:.3}% off).",
                s.integrator,
                if err <= 0.01 { "within 1%" } else { "not within 1%" },
                100.0 * err
            ));
        }
    }
    out.push(String::new());
    out.extend(verdicts);
    out
}
