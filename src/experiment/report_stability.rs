//! The linear frontier in report.md's stability section: the table of both frontiers side by
//! side, one finding per integrator on how closely they agree, and the markers of the linear
//! frontier on the stability map. Computed from stability.csv's rows alone.

use super::data::StabRow;
use super::lookup;
use super::plot::{Kind, Series};
use super::spec::StabilitySpec;
use std::fmt::Write;

/// The relative difference under which the two frontiers are said to agree.
const AGREE: f64 = 0.01;

/// `### Both frontiers`: how the linear frontier is computed, the side-by-side table and a
/// finding per integrator (pushed to `findings`). Nothing when no row has a linear frontier or
/// a reason for none.
pub fn section(body: &mut String, st: &StabilitySpec, stab: &[StabRow], findings: &mut Vec<String>) {
    if !st.linear {
        return;
    }
    let _ = writeln!(
        body,
        "### Both frontiers: the nonlinear runs and the linear frontier\n"
    );
    let _ = writeln!(
        body,
        "The linear frontier is the largest step whose amplification matrix, one step of the method on the linearization at the initial state (exact stiffness and damping, fixed coordinates removed), has spectral radius ≤ 1 + 1e-6 (the tolerance covers the neutral modes of undamped symplectic methods; explicit Euler on an undamped system, unstable at every h > 0, meets it at h ω_max = sqrt(2e-6) = 1.41e-3: a frontier 0 within the tolerance). Every run of the bisection above starts from the initial state plus {:e} m of every mode of the linearization (at most 1e-6 times the energy scale in energy) and takes at least enough steps for a mode growing by the spectral radius one bracket width above the linear frontier to cross the detection threshold (column steps, capped at {}). Agreement is (h_nonlinear - h_linear) / h_linear.\n",
        st.perturbation, st.max_growth_steps
    );
    let _ = writeln!(body, "| integrator | ks (N/m) | h nonlinear (s) | h ω_max | h linear (s) | h ω_max linear | agreement | linear bound | steps |");
    let _ = writeln!(body, "|---|---|---|---|---|---|---|---|---|");
    for r in stab {
        let hw = |h: Option<f64>| {
            h.zip(r.omega_max)
                .map(|(h, w)| format!("{:.4}", h * w))
                .unwrap_or_else(|| "–".into())
        };
        let e3 = |h: Option<f64>| h.map(|h| format!("{h:.3e}")).unwrap_or_else(|| "–".into());
        let agree = r
            .agreement()
            .map(|a| format!("{:+.2}%", 100.0 * a))
            .unwrap_or_else(|| "–".into());
        let _ = writeln!(
            body,
            "| {} | {} | {} | {} | {} | {} | {agree} | {} | {} |",
            r.integrator,
            r.stiffness,
            e3(r.h_max_stable),
            hw(r.h_max_stable),
            e3(r.h_linear),
            hw(r.h_linear),
            r.linear_limit,
            r.trial_steps
        );
    }
    let _ = writeln!(body);
    for name in &st.integrators {
        if let Some(f) = finding(stab, name) {
            findings.push(f);
        }
    }
}

/// How the two frontiers of `name` compare: unlimited for both, within 1 %, or where not.
fn finding(stab: &[StabRow], name: &str) -> Option<String> {
    let mine: Vec<&StabRow> = stab.iter().filter(|r| r.integrator == *name).collect();
    let both: Vec<&&StabRow> = mine.iter().filter(|r| r.agreement().is_some()).collect();
    if both.is_empty() {
        let why = mine.first().map(|r| r.linear_limit.clone()).unwrap_or_default();
        return Some(format!("{name}: linear frontier {why}."));
    }
    if both
        .iter()
        .all(|r| r.linear_limit == "h_max" && r.limit == "h_max")
    {
        return Some(format!(
            "{name}: both frontiers are unlimited (stable up to h_max at every stiffness)."
        ));
    }
    let small = both
        .iter()
        .all(|r| r.h_linear.zip(r.omega_max).is_some_and(|(h, w)| h * w < 0.01));
    if small {
        return Some(format!("{name}: the linear frontier is 0 within the tolerance (unstable at every h > 0); the runs see the growth only from the largest step that grows past the threshold within their length."));
    }
    let off: Vec<String> = both
        .iter()
        .filter(|r| r.agreement().is_some_and(|a| a.abs() >= AGREE))
        .map(|r| {
            format!(
                "ks = {} ({:+.1}%)",
                r.stiffness,
                100.0 * r.agreement().unwrap_or(0.0)
            )
        })
        .collect();
    let worst = both
        .iter()
        .filter_map(|r| r.agreement())
        .fold(0.0f64, |m, a| m.max(a.abs()));
    Some(if off.is_empty() {
        format!(
            "{name}: the nonlinear and linear frontiers agree within 1% at every stiffness (largest difference {:.2}%).",
            100.0 * worst
        )
    } else {
        format!(
            "{name}: the frontiers agree within 1% except at {} (the scene is not linear there, or its runs do not see the growth).",
            off.join(", ")
        )
    })
}

/// Markers of the linear frontier of each integrator that has a bounded one, on the stability map.
pub fn series(stab: &[StabRow]) -> Vec<Series> {
    let mut names: Vec<&str> = Vec::new();
    for r in stab {
        if !names.contains(&r.integrator.as_str()) {
            names.push(&r.integrator);
        }
    }
    let mut out = Vec::new();
    for name in names {
        let mut pts: Vec<(f64, f64)> = stab
            .iter()
            .filter(|r| r.integrator == name && r.linear_limit == "bisection")
            .filter_map(|r| r.h_linear.map(|h| (r.stiffness, h)))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if !pts.is_empty() {
            out.push(Series {
                label: format!("{name}: linear frontier (ρ = 1)"),
                points: pts,
                kind: Kind::Line,
                color: lookup::integrator_color(name),
            });
        }
    }
    out
}
