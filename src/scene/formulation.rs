//! The formulation keys: `[integrator] formulation` and each soft item's `formulation`
//! (`"auto" | "primal" | "compliant"`), `ks = inf` (the rigid limit), and the checks that tie them
//! to the integrator (docs/compliant.md).
//!
//! A soft item's own `formulation` wins over `[integrator] formulation` (default `"auto"`): a
//! `[[spring]]`'s, an `[[area]]`'s or `[[volume]]`'s, a `[[chain]]`'s (its structural springs),
//! and each spring family or energy sub-table of a generator (`cloth.structural.formulation`,
//! `cloth.stretch_energy.formulation`, `lattice.volume_energy.formulation`, ...: [`take`]); the
//! penalty constraints are always primal. The plans are recorded
//! in the system ([`System::plan_formulation`]) and resolved for each run's step by its Newton
//! solve. Bad input: `ks = inf` with `formulation = "primal"`, with isotropic damping, or with an
//! integrator that has no Newton solve of its own (the explicit ones and
//! `implicit-euler-linearized`, which stay primal); `formulation = "compliant"` on a spring with
//! isotropic damping (its damping does not act along its row).

use super::raw::{type_name, Bad, R};
use super::validate::CheckedScene;
use crate::integrate::IntegratorKind;
use crate::model::spring::Damping;
use crate::model::Formulation;
use crate::system::System;

/// A formulation name at `key`.
pub(crate) fn parse(key: &str, name: Option<&str>) -> R<Option<Formulation>> {
    name.map(|n| {
        Formulation::from_name(n).ok_or_else(|| {
            Bad::new(
                key,
                format!("unknown formulation \"{n}\" (expected \"auto\", \"primal\" or \"compliant\")"),
            )
        })
    })
    .transpose()
}

/// Removes the `formulation` keys of the generator or element table `entry` at `key`: its own
/// (`""`) when `own`, and those of its sub-tables named in `subs`; returns them parsed, by
/// sub-table name. A `formulation` key elsewhere is left to the table's reader (an unknown key).
pub(crate) fn take(
    entry: &mut toml::Value,
    key: &str,
    own: bool,
    subs: &[&str],
) -> R<Vec<(String, Formulation)>> {
    let mut out = Vec::new();
    let Some(table) = entry.as_table_mut() else {
        return Ok(out);
    };
    let mut one = |t: &mut toml::Table, name: &str, at: String| -> R<()> {
        match t.remove("formulation") {
            None => Ok(()),
            Some(toml::Value::String(n)) => {
                let f = parse(&at, Some(&n))?.unwrap_or_default();
                out.push((name.to_string(), f));
                Ok(())
            }
            Some(v) => Err(Bad::new(
                at,
                format!("expected a string, found {}", type_name(&v)),
            )),
        }
    };
    if own {
        one(table, "", format!("{key}.formulation"))?;
    }
    for sub in subs {
        if let Some(toml::Value::Table(t)) = table.get_mut(*sub) {
            one(t, sub, format!("{key}.{sub}.formulation"))?;
        }
    }
    Ok(out)
}

/// The formulation `forms` (from [`take`]) gives the sub-table `name` (`""`: the table's own).
pub(crate) fn of(forms: &[(String, Formulation)], name: &str) -> Option<Formulation> {
    forms.iter().find(|(n, _)| n == name).map(|(_, f)| *f)
}

/// Whether the integrator `name` steps soft terms compliant when asked (it has a Newton solve of
/// its own): implicit-euler, implicit-midpoint and bdf2.
pub fn steps_compliant(name: &str) -> bool {
    matches!(
        IntegratorKind::from_name(name),
        Some(IntegratorKind::ImplicitEuler | IntegratorKind::ImplicitMidpoint | IntegratorKind::Bdf2)
    )
}

/// The springs' checks that need the whole scene: `ks = inf` and `compliant` against the
/// formulation, the damping and the scene's integrator.
pub(crate) fn check_springs(spec: &CheckedScene) -> R<()> {
    let default = spec.integrator.formulation.unwrap_or_default();
    for (i, s) in spec.springs.iter().enumerate() {
        let f = s.formulation.unwrap_or(default);
        let iso = s.damping == Damping::Isotropic && s.kd != 0.0 && s.rest > 0.0;
        let key = |k: &str| format!("spring[{i}].{k}");
        if f == Formulation::Compliant && iso {
            return Err(Bad::new(
                key("formulation"),
                "a spring with isotropic damping cannot be stepped compliant (its damping does not act along the spring): use formulation = \"primal\" or damping = \"along\"",
            ));
        }
        if s.ks.is_infinite() {
            if f == Formulation::Primal {
                return Err(Bad::new(
                    key("ks"),
                    "ks = inf (the rigid limit) needs the compliant formulation (formulation = \"compliant\" or \"auto\"), found \"primal\"",
                ));
            }
            if iso {
                return Err(Bad::new(
                    key("ks"),
                    "ks = inf (the rigid limit) cannot have isotropic damping (use damping = \"along\")",
                ));
            }
        }
    }
    if let Some(name) = &spec.integrator.name {
        rigid_needs_newton(spec.springs.iter().map(|s| s.ks), name)?;
    }
    Ok(())
}

/// `ks = inf` needs an integrator with a Newton solve (the key `spring[i].ks`).
fn rigid_needs_newton(ks: impl Iterator<Item = f64>, integrator: &str) -> R<()> {
    if steps_compliant(integrator) {
        return Ok(());
    }
    for (i, k) in ks.enumerate() {
        if k.is_infinite() {
            return Err(Bad::new(
                format!("spring[{i}].ks"),
                format!(
                    "ks = inf (the rigid limit) is stepped only by the compliant formulation of implicit-euler, implicit-midpoint or bdf2, not by {integrator}"
                ),
            ));
        }
    }
    Ok(())
}

/// Records the plans of `system`'s soft terms (the springs term is `springs`, if any; the
/// generated and element terms' own requests are `own`, by term index, `None` where an element
/// asks nothing) at the initial positions `x`.
pub(crate) fn plan(
    spec: &CheckedScene,
    system: &mut System,
    springs: Option<usize>,
    own: &[(usize, Vec<Option<Formulation>>)],
    x: &[f64],
) {
    let default = spec.integrator.formulation.unwrap_or_default();
    system.formulation = default;
    for t in 0..system.forces.len() {
        let Some(n) = system.forces[t].compliant().map(|c| c.count()) else {
            continue;
        };
        if system.forces[t].name() == "constraint-penalty" {
            continue;
        }
        let requests = if Some(t) == springs {
            spec.springs
                .iter()
                .map(|s| s.formulation.unwrap_or(default))
                .collect()
        } else if let Some((_, r)) = own.iter().find(|(i, r)| *i == t && r.len() == n) {
            r.iter().map(|f| f.unwrap_or(default)).collect()
        } else {
            vec![default; n]
        };
        system.plan_formulation(t, requests, x);
    }
}

/// The check of `ks = inf` against the integrator a run uses (the command line may name another
/// than the scene): `Err((key, message))`.
pub fn check_integrator(system: &System, integrator: &str) -> Result<(), (String, String)> {
    if steps_compliant(integrator) {
        return Ok(());
    }
    for (t, plan) in system.plans.iter().enumerate() {
        if let Some(e) = plan.as_ref().and_then(|p| p.rigid) {
            return Err((
                format!("{}[{e}].ks", system.forces[t].name()),
                format!(
                    "ks = inf (the rigid limit) is stepped only by the compliant formulation of implicit-euler, implicit-midpoint or bdf2, not by {integrator}"
                ),
            ));
        }
    }
    Ok(())
}
