//! The settings every run of an experiment shares: integrator options from the experiment and the
//! scene, the scene's divergence factor, the recording interval and the reference's default step.

use super::super::spec::Spec;
use crate::integrate::Options;
use crate::run::RunConfig;
use crate::scene::Scene;

/// The integrator options of the runs on scene `sc`: the experiment's tolerances, else the scene's.
pub fn options(spec: &Spec, sc: &Scene) -> Options {
    let mut opts = Options::default();
    sc.integrator.apply(&mut opts);
    if let Some(r) = spec.rtol.or(sc.integrator.rtol) {
        opts.rtol = r;
    }
    if let Some(a) = spec.atol.or(sc.integrator.atol) {
        opts.atol = a;
    }
    opts
}

/// A run of `name` with step `dt` to `t_end` on scene `sc`, with [`options`] and the scene's
/// divergence energy factor (recording as [`RunConfig::new`] sets it).
pub fn run_config(spec: &Spec, sc: &Scene, name: &str, dt: f64, t_end: f64) -> RunConfig {
    let mut cfg = RunConfig::new(name, dt, t_end);
    cfg.opts = options(spec, sc);
    if let Some(f) = sc.divergence_energy_factor {
        cfg.energy_factor = f;
    }
    cfg
}

/// The default reference step: a tenth of the smallest step (or t_end / 1000 without steps).
pub fn reference_dt(spec: &Spec, t_end: f64) -> f64 {
    spec.dt.iter().copied().fold(f64::INFINITY, f64::min).min(t_end) / 10.0
}

/// Records kept for the energy plot: about 500 points a run unless `every` is given.
pub fn every_for(spec: &Spec, n_steps: usize) -> usize {
    spec.every.unwrap_or_else(|| (n_steps / 500).max(1))
}

/// The swept tolerances `tol` of a run's [`crate::experiment::spec::Level`] into `opts` (an
/// absent atol keeps the experiment's or scene's).
pub fn apply_tolerances(opts: &mut Options, tol: Option<(f64, Option<f64>)>) {
    if let Some((r, a)) = tol {
        opts.rtol = r;
        if let Some(a) = a {
            opts.atol = a;
        }
    }
}
