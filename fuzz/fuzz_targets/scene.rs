//! Scene files: text -> `scene::load_str` (parse, `--set` overrides, validate, build), then, for
//! small scenes, two steps of an integrator through `run::simulate`.
//!
//! Lines of the input that start with `#set ` are also taken as `--set KEY=VALUE` overrides (they
//! are TOML comments, so the scene text stays valid). The integrator is the scene's
//! `[integrator] name` when it names a known one, otherwise one picked from the input's bytes.
//! What must hold: nothing panics, aborts, hangs or allocates without bound.
#![no_main]

mod limit_alloc;

use libfuzzer_sys::fuzz_target;
use stiffbench::integrate::INTEGRATORS;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene;

/// Scenes with more moving dofs than this are only loaded, not stepped (keeps each input fast).
const MAX_STEPPED_DOFS: usize = 300;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let overrides: Vec<String> = text
        .lines()
        .filter_map(|l| l.strip_prefix("#set "))
        .map(str::to_string)
        .collect();
    let Ok(sc) = scene::load_str(text, "fuzz.toml", &overrides) else {
        return;
    };
    if sc.counts.dofs > MAX_STEPPED_DOFS || sc.state.x.len() > 3 * MAX_STEPPED_DOFS {
        return;
    }
    let pick = data
        .iter()
        .fold(0usize, |h, &b| h.wrapping_mul(31).wrapping_add(b as usize));
    let name = sc
        .integrator
        .name
        .clone()
        .filter(|n| stiffbench::integrate::info(n).is_some())
        .unwrap_or_else(|| INTEGRATORS[pick % INTEGRATORS.len()].name.to_string());
    let dt = sc.integrator.dt.unwrap_or(1e-3);
    let mut cfg = RunConfig::new(&name, dt, 2.0 * dt);
    cfg.trajectory = false;
    if let Some(r) = sc.integrator.rtol {
        cfg.opts.rtol = r;
    }
    if let Some(a) = sc.integrator.atol {
        cfg.opts.atol = a;
    }
    if let Some(f) = sc.divergence_energy_factor {
        cfg.energy_factor = f;
    }
    let out = simulate(&sc.system, sc.state.clone(), &cfg);
    let s = &out.summary;
    assert!(
        s.status == "completed" || (s.status == "diverged" && s.reason.is_some()),
        "status {} reason {:?}",
        s.status,
        s.reason
    );
});
