//! What kind of failure ended a run: the `kind` of summary.json's `divergence` and results.csv's
//! `divergence_kind`. "The method is unstable here" is a different finding from "our solver gave
//! up here"; the kind tells them apart.
//!
//! - `instability`: the state or its energy turned non-finite, or the energy left `energy_factor`
//!   times its scale ([`crate::diagnostics::Instability`]), or the state became non-finite inside
//!   a step ([`StepError::NonFinite`]);
//! - `solver`: a Newton solve, a factorization, a linear solve, CG or the contact QP failed, or the
//!   step could not be set up (a sparse matrix too large, KKT rows asked of CG, an unknown
//!   integrator);
//! - `step-underflow`: rk45's adaptive step fell below what the arithmetic resolves;
//! - `constraint-drift`: a hard-constraint stage failed: SHAKE/RATTLE did not converge or met a
//!   degenerate row, or the `J W J^T` multiplier solve could not be factorized or gave
//!   non-finite multipliers. The code has no separate bound on the constraint violation of a
//!   completed step (max |C| is recorded, not judged), so this kind means "the constraints could
//!   no longer be kept", as the constraint stage reports it.
//!
//! The kind is derived from the typed errors and diagnostics by one exhaustive match
//! ([`DivergenceKind::of`]), never from message text.

use crate::constraint::projection::ProjectionError;
use crate::constraint::rows::RowError;
use crate::constraint::ConstraintError;
use crate::contact::ContactError;
use crate::diagnostics::Instability as Found;
use crate::integrate::StepError;
use crate::linalg::LinalgError;
use crate::step::StepFailure;
use serde::Serialize;

/// The kind of failure that ended a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DivergenceKind {
    /// energy blow-up or non-finite state: the method is unstable here
    Instability,
    /// Newton, a factorization, a linear solve, CG or the QP failed: the solver gave up here
    Solver,
    /// rk45's step size underflow
    StepUnderflow,
    /// a constraint stage failed (projection not converging, multipliers failing)
    ConstraintDrift,
}

/// What ended a run, as the step loop sees it.
#[derive(Clone, Copy, Debug)]
pub enum RunEnd<'a> {
    /// a step of the pipeline (or its set-up) failed
    Step(&'a StepFailure),
    /// the diagnostics after a completed step
    Diagnostic(Found),
    /// the integrator's name is unknown (a caller error; scene validation prevents it)
    UnknownIntegrator,
}

impl DivergenceKind {
    /// Every kind, in the order the outputs list them.
    pub const ALL: [DivergenceKind; 4] = [
        DivergenceKind::Instability,
        DivergenceKind::Solver,
        DivergenceKind::StepUnderflow,
        DivergenceKind::ConstraintDrift,
    ];

    /// Its name in the outputs (kebab-case, as serialized).
    pub fn name(self) -> &'static str {
        match self {
            DivergenceKind::Instability => "instability",
            DivergenceKind::Solver => "solver",
            DivergenceKind::StepUnderflow => "step-underflow",
            DivergenceKind::ConstraintDrift => "constraint-drift",
        }
    }

    /// The kind named `s` in the outputs.
    pub fn from_name(s: &str) -> Option<DivergenceKind> {
        DivergenceKind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The kind of the failure `f`: one exhaustive match over the typed errors.
    pub fn of(f: &RunEnd) -> DivergenceKind {
        use DivergenceKind::*;
        let constraint = |e: &ConstraintError| match e {
            ConstraintError::Rows(RowError::Factorization(_) | RowError::NonFinite) => ConstraintDrift,
            ConstraintError::Rows(RowError::Build(_)) => Solver,
            ConstraintError::Projection(
                ProjectionError::NotConverged { .. }
                | ProjectionError::Degenerate(_)
                | ProjectionError::Rows(RowError::Factorization(_) | RowError::NonFinite),
            ) => ConstraintDrift,
            ConstraintError::Projection(ProjectionError::Rows(RowError::Build(_))) => Solver,
            ConstraintError::KktNeedsDirect => Solver,
        };
        match f {
            RunEnd::Diagnostic(
                Found::NonFiniteState | Found::NonFiniteEnergy | Found::EnergyBlowUp { .. },
            ) => Instability,
            RunEnd::UnknownIntegrator => Solver,
            RunEnd::Step(StepFailure::Contact { cause, .. }) => match cause {
                ContactError::Settings(_)
                | ContactError::SetUp(_)
                | ContactError::Unsolved { .. }
                | ContactError::NonFinite => Solver,
            },
            RunEnd::Step(StepFailure::Projection { cause, .. }) => constraint(cause),
            RunEnd::Step(StepFailure::Integrator(e)) => match e.cause() {
                StepError::Linalg(
                    LinalgError::Factorization(_)
                    | LinalgError::Inaccurate(_)
                    | LinalgError::CgNotConverged { .. }
                    | LinalgError::NotSymmetric
                    | LinalgError::Build(_),
                ) => Solver,
                StepError::NewtonNotConverged { .. } => Solver,
                StepError::NonFinite => Instability,
                StepError::StepSizeTooSmall(_) => StepUnderflow,
                StepError::Constraint(c) => constraint(c),
                StepError::ContactsUnsupported { .. } => Solver,
                StepError::RigidBodiesUnsupported { .. } => Solver,
                StepError::TermUnsupported { .. } => Solver,
                // `cause()` never returns the wrapper; read as the solver's failure if it did
                StepError::AfterWork { .. } => Solver,
            },
        }
    }
}

impl std::fmt::Display for DivergenceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::IntegratorStats;
    use crate::step::StepStats;

    fn step(e: StepError) -> DivergenceKind {
        DivergenceKind::of(&RunEnd::Step(&StepFailure::Integrator(e)))
    }

    #[test]
    fn each_typed_failure_has_its_kind() {
        use DivergenceKind::*;
        let newton = StepError::NewtonNotConverged {
            iterations: 3,
            residual: 1.0,
        };
        assert_eq!(step(newton.clone()), Solver);
        // the attached work does not change the kind
        let work = IntegratorStats {
            force_evals: 2,
            ..Default::default()
        };
        assert_eq!(step(newton.with_work(work)), Solver);
        assert_eq!(
            step(StepError::StepSizeTooSmall(1e-15).with_work(work)),
            StepUnderflow
        );
        assert_eq!(step(StepError::NonFinite), Instability);
        assert_eq!(step(LinalgError::Factorization("x".into()).into()), Solver);
        assert_eq!(
            step(
                LinalgError::CgNotConverged {
                    iterations: 1,
                    residual: 1.0
                }
                .into()
            ),
            Solver
        );
        let shake = ConstraintError::Projection(ProjectionError::NotConverged {
            iterations: 1,
            newton: 0,
            violation: 1e-3,
        });
        assert_eq!(step(shake.clone().into()), ConstraintDrift);
        assert_eq!(
            step(ConstraintError::Rows(RowError::NonFinite).into()),
            ConstraintDrift
        );
        assert_eq!(step(ConstraintError::KktNeedsDirect.into()), Solver);
        let work = Box::new(StepStats::default());
        let projection = StepFailure::Projection {
            cause: shake,
            work: work.clone(),
        };
        assert_eq!(DivergenceKind::of(&RunEnd::Step(&projection)), ConstraintDrift);
        let contact = StepFailure::Contact {
            cause: ContactError::NonFinite,
            work,
        };
        assert_eq!(DivergenceKind::of(&RunEnd::Step(&contact)), Solver);
        for found in [
            Found::NonFiniteState,
            Found::NonFiniteEnergy,
            Found::EnergyBlowUp {
                drift: 1.0,
                factor: 100.0,
                scale: 1e-3,
            },
        ] {
            assert_eq!(DivergenceKind::of(&RunEnd::Diagnostic(found)), Instability);
        }
        assert_eq!(DivergenceKind::of(&RunEnd::UnknownIntegrator), Solver);
    }

    #[test]
    fn diagnostics_keep_their_text() {
        let e = Found::EnergyBlowUp {
            drift: 7893.0,
            factor: 100.0,
            scale: 0.2403,
        };
        assert_eq!(
            e.to_string(),
            "energy blow-up: |E - E0| = 7.893e3 J exceeds 100 x the energy scale 2.403e-1 J"
        );
        assert_eq!(Found::NonFiniteState.to_string(), "non-finite state");
        assert_eq!(Found::NonFiniteEnergy.to_string(), "non-finite energy");
    }
}
