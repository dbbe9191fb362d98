//! A run as a user asks for it: the command line's flags of `stiffbench run`, or the keyword
//! arguments of the Python package's `run` and `load`, checked against the scene into a
//! [`RunConfig`]. Both front ends go through [`RunRequest::config`], so a bad value gets the same
//! message (file, key, what is wrong) from either.
//!
//! Precedence: a request's value, else the scene's `[integrator]` table, else the default.

use crate::constraint::Method;
use crate::contact::ContactMethod;
use crate::integrate::IntegratorKind;
use crate::linalg::SolverKind;
use crate::model::{Formulation, Stiffness};
use crate::run::{BudgetError, RunConfig};
use crate::scene::{InputError, Scene};

pub use crate::output::TrajectoryFormat;

/// The settings of one run before they are checked: what `stiffbench run`'s flags or the Python
/// keywords say (`None`: not given).
#[derive(Clone, Debug, PartialEq)]
pub struct RunRequest {
    /// `--integrator` (else the scene's `[integrator] name`)
    pub integrator: Option<String>,
    /// `--dt` (s)
    pub dt: Option<f64>,
    /// `--t-end` (s)
    pub t_end: Option<f64>,
    /// `--every` (record every K-th step)
    pub every: usize,
    /// `--constraints`: replaces the scene's `[constraints] method`
    pub constraints: Option<Method>,
    /// `--contact`: replaces the scene's `[contact] method`
    pub contact: Option<ContactMethod>,
    /// `--formulation`: replaces the scene's `[integrator] formulation`
    pub formulation: Option<Formulation>,
    /// `--stiffness`
    pub stiffness: Stiffness,
    /// `--solver`
    pub solver: SolverKind,
    /// `--parallel`
    pub parallel: bool,
    /// `--rtol` (else the scene's)
    pub rtol: Option<f64>,
    /// `--atol` (else the scene's)
    pub atol: Option<f64>,
    /// `--newton-tol`
    pub newton_tol: Option<f64>,
    /// `--newton-atol`
    pub newton_atol: Option<f64>,
    /// `--newton-rtol`
    pub newton_rtol: Option<f64>,
    /// `--newton-max-iter`
    pub newton_max_iter: Option<usize>,
}

impl Default for RunRequest {
    fn default() -> Self {
        RunRequest {
            integrator: None,
            dt: None,
            t_end: None,
            every: 1,
            constraints: None,
            contact: None,
            formulation: None,
            stiffness: Stiffness::Projected,
            solver: SolverKind::Direct,
            parallel: false,
            rtol: None,
            atol: None,
            newton_tol: None,
            newton_atol: None,
            newton_rtol: None,
            newton_max_iter: None,
        }
    }
}

/// The option names [`RunRequest::set`] takes (the long flags, `-` written `_`).
pub const OPTION_NAMES: [&str; 15] = [
    "integrator",
    "dt",
    "t_end",
    "every",
    "constraints",
    "contact",
    "formulation",
    "stiffness",
    "solver",
    "parallel",
    "rtol",
    "atol",
    "newton_tol",
    "newton_atol",
    "newton_rtol",
];

fn named<T: Copy>(all: &[T], name: fn(T) -> &'static str, text: &str) -> Result<T, String> {
    all.iter().copied().find(|&t| name(t) == text).ok_or_else(|| {
        let known: Vec<&str> = all.iter().map(|&t| name(t)).collect();
        format!("unknown value '{text}' (known: {})", known.join(", "))
    })
}

fn number(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| format!("expected a number, found '{text}'"))
}

impl RunRequest {
    /// The scene tables the request replaces before the scene is built (see
    /// [`crate::scene::load_with`]): `--constraints`, `--contact`, `--formulation`.
    pub fn tables(&self) -> Vec<(&'static str, &'static str, &'static str)> {
        let mut tables = Vec::new();
        if let Some(c) = self.constraints {
            tables.push(("constraints", "method", c.name()));
        }
        if let Some(c) = self.contact {
            tables.push(("contact", "method", c.name()));
        }
        if let Some(f) = self.formulation {
            tables.push(("integrator", "formulation", f.name()));
        }
        tables
    }

    /// Sets the option `key` (one of [`OPTION_NAMES`] or `newton_max_iter`) from its text, as the
    /// command line would parse it; the error names what is wrong.
    pub fn set(&mut self, key: &str, text: &str) -> Result<(), String> {
        match key {
            "integrator" => self.integrator = Some(text.to_string()),
            "dt" => self.dt = Some(number(text)?),
            "t_end" => self.t_end = Some(number(text)?),
            "every" => {
                self.every = text
                    .trim()
                    .parse()
                    .map_err(|_| format!("expected a whole number >= 1, found '{text}'"))?
            }
            "constraints" => self.constraints = Some(named(&Method::ALL, Method::name, text)?),
            "contact" => self.contact = Some(named(&ContactMethod::ALL, ContactMethod::name, text)?),
            "formulation" => self.formulation = Some(named(&Formulation::ALL, Formulation::name, text)?),
            "stiffness" => self.stiffness = named(&Stiffness::ALL, Stiffness::name, text)?,
            "solver" => self.solver = named(&SolverKind::ALL, SolverKind::name, text)?,
            "parallel" => {
                self.parallel = match text {
                    "true" | "True" | "1" => true,
                    "false" | "False" | "0" => false,
                    _ => return Err(format!("expected true or false, found '{text}'")),
                }
            }
            "rtol" => self.rtol = Some(number(text)?),
            "atol" => self.atol = Some(number(text)?),
            "newton_tol" => self.newton_tol = Some(number(text)?),
            "newton_atol" => self.newton_atol = Some(number(text)?),
            "newton_rtol" => self.newton_rtol = Some(number(text)?),
            "newton_max_iter" => {
                self.newton_max_iter = Some(
                    text.trim()
                        .parse()
                        .map_err(|_| format!("expected a whole number >= 1, found '{text}'"))?,
                )
            }
            _ => {
                return Err(format!(
                    "unknown option '{key}' (known: {}, newton_max_iter)",
                    OPTION_NAMES.join(", ")
                ))
            }
        }
        Ok(())
    }

    /// The run's configuration from this request and the scene's `[integrator]` table, checked;
    /// `file` names the scene in errors (the key is the flag or the scene key at fault).
    pub fn config(&self, file: &str, sc: &Scene) -> Result<RunConfig, InputError> {
        let bad = |key: &str, msg: &str| InputError {
            file: file.to_string(),
            key: key.to_string(),
            message: msg.to_string(),
        };
        let name = self
            .integrator
            .clone()
            .or(sc.integrator.name.clone())
            .ok_or_else(|| {
                bad(
                    "integrator.name",
                    "no integrator: give --integrator or [integrator] name",
                )
            })?;
        if IntegratorKind::from_name(&name).is_none() {
            return Err(bad(
                "--integrator",
                &format!("unknown integrator '{name}' (known: {})", IntegratorKind::names()),
            ));
        }
        crate::scene::formulation::check_integrator(&sc.system, &name).map_err(|(key, m)| bad(&key, &m))?;
        let dt = self
            .dt
            .or(sc.integrator.dt)
            .ok_or_else(|| bad("integrator.dt", "no time step: give --dt or [integrator] dt"))?;
        let t_end = self.t_end.or(sc.integrator.t_end).ok_or_else(|| {
            bad(
                "integrator.t_end",
                "no end time: give --t-end or [integrator] t_end",
            )
        })?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(bad("--dt", "the time step must be a positive number"));
        }
        if !(t_end.is_finite() && t_end > 0.0) {
            return Err(bad("--t-end", "the end time must be a positive number"));
        }
        if self.every == 0 {
            return Err(bad("--every", "must be at least 1"));
        }
        let mut cfg = RunConfig::new(&name, dt, t_end);
        cfg.every = self.every;
        self.apply_solve(&mut cfg, sc).map_err(|(k, m)| bad(&k, &m))?;
        cfg.check_budget(&sc.system, &sc.state).map_err(|e| match e {
            BudgetError::Steps { .. } => bad("--dt", &e.to_string()),
            BudgetError::Records { .. } => bad("--every", &e.to_string()),
        })?;
        Ok(cfg)
    }

    /// The solver settings: stiffness, linear solver, tolerances, Newton limits, blow-up factor.
    fn apply_solve(&self, cfg: &mut RunConfig, sc: &Scene) -> Result<(), (String, String)> {
        cfg.opts.stiffness = self.stiffness;
        sc.integrator.apply(&mut cfg.opts);
        cfg.opts.solver.kind = self.solver;
        cfg.opts.solver.parallel = self.parallel;
        let positive = |v: Option<f64>, key: &str| match v {
            Some(x) if !(x.is_finite() && x > 0.0) => {
                Err((key.to_string(), "must be a positive number".to_string()))
            }
            other => Ok(other),
        };
        if let Some(r) = positive(self.rtol.or(sc.integrator.rtol), "rtol")? {
            cfg.opts.rtol = r;
        }
        if let Some(a) = positive(self.atol.or(sc.integrator.atol), "atol")? {
            cfg.opts.atol = a;
        }
        if let Some(t) = positive(self.newton_tol, "--newton-tol")? {
            cfg.opts.newton_tol = t;
            cfg.opts.newton_rtol = None;
        }
        self.apply_newton_tolerances(cfg)?;
        if let Some(n) = self.newton_max_iter {
            if n == 0 {
                return Err(("--newton-max-iter".into(), "must be at least 1".into()));
            }
            cfg.opts.newton_max_iter = n;
        }
        if let Some(f) = sc.divergence_energy_factor {
            cfg.energy_factor = f;
        }
        Ok(())
    }

    /// `--newton-atol` and `--newton-rtol` (after `--newton-tol`, whose parts they replace):
    /// numbers >= 0, not both 0.
    fn apply_newton_tolerances(&self, cfg: &mut RunConfig) -> Result<(), (String, String)> {
        let nonnegative = |v: Option<f64>, key: &str| match v {
            Some(x) if !(x.is_finite() && x >= 0.0) => {
                Err((key.to_string(), "must be a number >= 0".to_string()))
            }
            other => Ok(other),
        };
        let o = &mut cfg.opts;
        if let Some(a) = nonnegative(self.newton_atol, "--newton-atol")? {
            // keep the relative part as it was
            o.newton_rtol = Some(o.newton_rtol.unwrap_or(o.newton_tol));
            o.newton_tol = a;
        }
        if let Some(r) = nonnegative(self.newton_rtol, "--newton-rtol")? {
            o.newton_rtol = Some(r);
        }
        if o.newton_tol == 0.0 && o.newton_rtol == Some(0.0) {
            return Err((
                "--newton-atol".into(),
                "--newton-atol and --newton-rtol cannot both be 0".into(),
            ));
        }
        Ok(())
    }
}
