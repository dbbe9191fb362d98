//! The one place experiment code reads an integrator's name or a run's status: the parser checks
//! names with [`integrator_info`], the references and the report read the integrator's declared
//! properties (`order`, `adaptive`, ...) from it, plots colour by [`integrator_color`], and runs
//! are told apart by [`completed`].

use crate::integrate::{IntegratorInfo, IntegratorKind};
use crate::run::{Outcome, RunStatus};

/// The declared properties of the integrator `name` (None for an unknown name): every integrator
/// check of the experiment code (parser, references, report) goes through here.
#[inline]
pub fn integrator_info(name: &str) -> Option<IntegratorInfo> {
    IntegratorKind::from_name(name).map(IntegratorKind::info)
}

/// The names of every integrator, in the order `stiffbench list` prints them.
pub fn integrator_names() -> Vec<&'static str> {
    IntegratorKind::ALL.iter().map(|k| k.name()).collect()
}

/// The plot colour of the integrator `name`: its index among all integrators (0 when unknown).
pub fn integrator_color(name: &str) -> usize {
    IntegratorKind::ALL
        .iter()
        .position(|k| k.name() == name)
        .unwrap_or(0)
}

/// Whether the run `o` completed (did not diverge).
#[inline]
pub fn completed(o: &Outcome) -> bool {
    o.summary.status == RunStatus::Completed
}

/// The status of the run `o` as results.csv writes it: "completed" or "diverged".
#[inline]
pub fn status_text(o: &Outcome) -> String {
    o.summary.status.to_string()
}
