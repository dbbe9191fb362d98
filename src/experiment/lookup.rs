//! The one place experiment code reads an integrator's name or a run's status: the parser checks
//! names with [`integrator_info`], the references and the report read the integrator's declared
//! properties (`order`, `adaptive`, ...) from it, plots colour by [`integrator_color`], and runs
//! are told apart by [`completed`].

use crate::integrate::{self, IntegratorInfo};
use crate::run::Outcome;

/// The declared properties of the integrator `name` (None for an unknown name): every integrator
/// check of the experiment code (parser, references, report) goes through here.
// MERGE: IntegratorKind::from_name
#[inline]
pub fn integrator_info(name: &str) -> Option<IntegratorInfo> {
    integrate::info(name)
}

/// The names of every integrator, in the order `stiffbench list` prints them.
// MERGE: IntegratorKind::ALL.map(name)
pub fn integrator_names() -> Vec<&'static str> {
    integrate::INTEGRATORS.iter().map(|i| i.name).collect()
}

/// The plot colour of the integrator `name`: its index among all integrators (0 when unknown).
// MERGE: IntegratorKind::from_name(name).map(|k| k as usize)
pub fn integrator_color(name: &str) -> usize {
    integrate::INTEGRATORS
        .iter()
        .position(|i| i.name == name)
        .unwrap_or(0)
}

/// Whether the run `o` completed (did not diverge).
// MERGE: o.summary.status == RunStatus::Completed
#[inline]
pub fn completed(o: &Outcome) -> bool {
    o.summary.status == "completed"
}

/// The status of the run `o` as results.csv writes it: "completed" or "diverged".
// MERGE: o.summary.status.to_string() (RunStatus serializes and displays as today)
#[inline]
pub fn status_text(o: &Outcome) -> String {
    o.summary.status.clone()
}
