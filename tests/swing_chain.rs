//! The swinging chain of issue 11 (9 links of 0.1 m, 10 beads of 1 g, horizontal, the first fixed,
//! 2D, gravity, h = 1/30 s, t_end = 2): with rigid rods (the KKT solve with the rows' geometric
//! stiffness) and with springs from ks = 1e2 to 1e12 (default settings: `auto` steps them
//! compliant above the threshold), implicit-euler and bdf2 complete within the Newton budget of
//! 15 iterations per step on average and the energy never grows.

mod common;

use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene;

const H: f64 = 1.0 / 30.0;

/// The chain's scene: `links` is "rods" or "springs" (ks = 1e4, overridden by the tests).
fn chain(links: &str) -> String {
    common::swing_chain(links, "1e4")
}

fn run(links: &str, integrator: &str, overrides: &[&str]) -> Outcome {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let sc = scene::load_str(&chain(links), "swing.toml", &o).unwrap();
    let cfg = RunConfig::new(integrator, H, 2.0);
    simulate(&sc.system, sc.state.clone(), &cfg)
}

/// The total energy of every recorded step.
fn totals(o: &Outcome) -> Vec<f64> {
    let w = o.record.energy_width();
    o.record.energy.chunks(w).map(|row| row[3]).collect()
}

/// Completed, within the budget, energy never above its start (and, for backward Euler, never
/// growing from one step to the next): returns the iterations per step.
fn check(o: &Outcome, integrator: &str, what: &str) -> f64 {
    assert!(
        o.summary.divergence.is_none(),
        "{what} {integrator}: {:?}",
        o.summary.divergence
    );
    assert_eq!(o.summary.steps, 60, "{what} {integrator}");
    let per_step = o.summary.stats.newton_iterations as f64 / 60.0;
    assert!(
        per_step <= 15.0,
        "{what} {integrator}: {per_step} iterations per step"
    );
    let e = totals(o);
    assert_eq!(e.len(), 61);
    let scale = 1e-9;
    for (i, w) in e.windows(2).enumerate() {
        assert!(
            w[1] <= e[0] + scale,
            "{what} {integrator}: E({}) = {} > E0 = {}",
            i + 1,
            w[1],
            e[0]
        );
        if integrator == "implicit-euler" {
            assert!(
                w[1] <= w[0] + scale,
                "{what} {integrator}: energy grew at step {}: {} -> {}",
                i + 1,
                w[0],
                w[1]
            );
        }
    }
    // the chain swung (a chain that did not move would pass the rest): its tip fell
    assert!(
        o.state.x[19] < -0.05,
        "{what} {integrator}: tip at y = {}",
        o.state.x[19]
    );
    per_step
}

#[test]
fn rods_complete_within_budget() {
    // before the rows' geometric stiffness: implicit-euler failed at step 7, bdf2 at step 4
    for (integrator, limit) in [
        ("implicit-euler", 5.0),
        ("bdf2", 5.0),
        ("implicit-midpoint", 15.0),
    ] {
        let o = run("rods", integrator, &[]);
        let per_step = check(&o, integrator, "rods");
        assert!(per_step < limit, "rods {integrator}: {per_step} per step");
    }
}

#[test]
fn rods_with_exact_stiffness_complete() {
    for integrator in ["implicit-euler", "bdf2"] {
        let sc = scene::load_str(&chain("rods"), "swing.toml", &[]).unwrap();
        let mut cfg = RunConfig::new(integrator, H, 2.0);
        cfg.opts.stiffness = stiffbench::model::Stiffness::Exact;
        let o = simulate(&sc.system, sc.state.clone(), &cfg);
        check(&o, integrator, "rods (exact)");
    }
}

#[test]
fn springs_complete_from_1e2_to_1e12_with_default_settings() {
    for ks in ["1e2", "1e6", "1e10", "1e12"] {
        for integrator in ["implicit-euler", "bdf2"] {
            let set = format!("spring.*.ks={ks}");
            let o = run("springs", integrator, &[&set]);
            let per_step = check(&o, integrator, &format!("springs ks = {ks}"));
            assert!(
                per_step < 5.0,
                "springs ks = {ks} {integrator}: {per_step} per step"
            );
        }
    }
}

#[test]
fn stiff_springs_move_as_the_rods() {
    // at ks = 1e12 the spring chain is the rod chain to far better than 1e-3 m
    for integrator in ["implicit-euler", "bdf2"] {
        let springs = run("springs", integrator, &["spring.*.ks=1e12"]);
        let rods = run("rods", integrator, &[]);
        let d = springs
            .state
            .x
            .iter()
            .zip(&rods.state.x)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(d < 1e-6, "{integrator}: {d} m");
    }
}
