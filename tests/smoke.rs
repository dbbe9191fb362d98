//! The smoke scene (experiments/scenes/smoke.toml, issue 14): an emitter on the ground, upward
//! gravity (buoyancy), drag and a vortex field. Its births follow the floor formula, its deaths
//! the lifetimes, and its energy accounting law holds: the accounted energy
//! `E(t) - E(0) - born + removed` changes by the work of the non-conservative forces (drag and
//! the vortex's drag), computed here from the recorded trajectory with the forces' formulas.

use stiffbench::particles::NO_ID;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene::load_str;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/scenes/smoke.toml");

/// The scene's drag and vortex (as in the file): `kd`, and the vortex's `strength`, `core`, `kd`.
const KD: f64 = 0.003;
const STRENGTH: f64 = 0.4;
const CORE: f64 = 0.1;
const KD_VORTEX: f64 = 0.003;

/// The power `f . v` of the drag and of the vortex's drag on a particle at `(x, v)`
/// (vortex about the z axis through the origin).
fn power(x: &[f64], v: &[f64]) -> f64 {
    let rho2 = x[0] * x[0] + x[1] * x[1] + CORE * CORE;
    let w = [-STRENGTH * x[1] / rho2, STRENGTH * x[0] / rho2, 0.0];
    (0..3)
        .map(|a| (-KD * v[a] + KD_VORTEX * (w[a] - v[a])) * v[a])
        .sum()
}

#[test]
fn smoke_births_deaths_and_accounted_energy() {
    let text = std::fs::read_to_string(SCENE).unwrap_or_else(|e| panic!("{SCENE}: {e}"));
    for key in [
        "kd = 0.003",
        "strength = 0.4",
        "core = 0.1",
        "gravity = [0.0, 0.0, 2.0]",
    ] {
        assert!(text.contains(key), "the test's constants follow the scene: {key}");
    }
    let sc = load_str(&text, SCENE, &[]).unwrap_or_else(|e| panic!("{e}"));
    let (h, t_end) = (0.01, 6.0);
    let mut cfg = RunConfig::new("symplectic-euler", h, t_end);
    cfg.trajectory = true;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let p = o
        .summary
        .particles
        .unwrap_or_else(|| panic!("no particle counts"));
    // 200/s for 6 s: floor(6 * 200) births, none refused (deaths free the 1000 slots in time)
    assert_eq!((p.births, p.refused), (1200, 0), "{p:?}");
    assert_eq!(p.births, p.deaths + p.alive);
    // lifetimes 3 +- 0.8 s: everyone born before 6 - 3.8 s is dead, no one born after 6 - 2.2 s
    assert!((440..=760).contains(&p.deaths), "{p:?}");

    // the work of drag and vortex, by the trapezoidal rule over the records (every step)
    let rec = &o.record;
    let rows = rec.times.len();
    assert_eq!(rows, 601, "one record a step");
    let n = rec.ids.len() / rows;
    let (mut work, mut abs_work) = (0.0, 0.0);
    for r in 0..rows - 1 {
        let dt = rec.times[r + 1] - rec.times[r];
        for i in 0..n {
            let (a, b) = (rec.ids[r * n + i], rec.ids[(r + 1) * n + i]);
            if a == NO_ID || a != b {
                continue;
            }
            let m = sc.system.mass.m[3 * i];
            assert!((m - 0.001).abs() < 1e-15);
            let at = |row: usize| {
                let k = (row * n + i) * 3;
                power(&rec.x[k..k + 3], &rec.v[k..k + 3])
            };
            let (p0, p1) = (at(r), at(r + 1));
            work += 0.5 * dt * (p0 + p1);
            abs_work += 0.5 * dt * (p0.abs() + p1.abs());
        }
    }
    let e = &o.summary.energy;
    let accounted = e.final_ - e.initial - p.energy_born + p.energy_removed;
    let moved = p.energy_born.abs() + p.energy_removed.abs();
    let err = (accounted - work).abs();
    println!(
        "births {} deaths {} alive {}; born {:.4} J removed {:.4} J; accounted change {accounted:.5} J, \
         work of drag and vortex {work:.5} J (|P| integrated {abs_work:.4} J), mismatch {err:.2e} J",
        p.births, p.deaths, p.alive, p.energy_born, p.energy_removed
    );
    assert!(abs_work > 0.5, "the forces do work: {abs_work}");
    assert!(moved > 0.5, "births and deaths move energy: {moved}");
    assert!(err < 0.03 * abs_work, "accounted {accounted} vs work {work}");
    // without the accounting the law would fail by far more than its tolerance
    assert!((e.final_ - e.initial - work).abs() > 10.0 * err);
}
