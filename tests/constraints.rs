//! Hard constraints: the physics each method must get right (numbers that could fail), and errors.

use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene::{self, Scene};

const G: f64 = 9.81;

fn load(text: &str) -> Scene {
    scene::load_str(text, "test.toml", &[]).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn run(sc: &Scene, integrator: &str, dt: f64, t_end: f64, every: usize) -> Outcome {
    let mut cfg = RunConfig::new(integrator, dt, t_end);
    cfg.every = every;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(
        o.summary.status, "completed",
        "{integrator}: {:?}",
        o.summary.reason
    );
    o
}

/// A 2D pendulum of length `l` released from rest at angle `theta0`, kept by `method`.
fn pendulum(l: f64, theta0: f64, method: &str, extra: &str) -> String {
    format!(
        "dim = 2\ngravity = [0.0, -{G}]\n[constraints]\nmethod = \"{method}\"\n{extra}\n[[particle]]\nx = [{}, {}]\nmass = 1.0\n\
         [[constraint]]\nkind = \"distance\"\na = 0\nanchor = [0.0, 0.0]\nlength = {l}\n",
        l * theta0.sin(),
        -l * theta0.cos()
    )
}

/// Times at which x(t) crosses zero going in the positive direction (linear interpolation).
fn upward_crossings(o: &Outcome) -> Vec<f64> {
    let (nx, t) = (o.state.x.len(), &o.record.times);
    let x = |r: usize| o.record.x[r * nx];
    let mut out = Vec::new();
    for r in 1..t.len() {
        if x(r - 1) < 0.0 && x(r) >= 0.0 {
            let s = -x(r - 1) / (x(r) - x(r - 1));
            out.push(t[r - 1] + s * (t[r] - t[r - 1]));
        }
    }
    out
}

#[test]
fn small_angle_pendulum_period_within_a_thousandth() {
    let (l, theta0) = (1.0, 0.1);
    let expected = 2.0 * std::f64::consts::PI * (l / G).sqrt() * (1.0 + theta0 * theta0 / 16.0);
    for (method, integrator) in [
        ("multipliers", "rk4"),
        ("projection", "velocity-verlet"),
        ("multipliers", "implicit-midpoint"),
    ] {
        let sc = load(&pendulum(l, theta0, method, ""));
        let o = run(&sc, integrator, 1e-3, 10.0, 1);
        let c = upward_crossings(&o);
        assert!(c.len() >= 4, "{method}/{integrator}: {} crossings", c.len());
        let period = (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64;
        let rel = (period - expected).abs() / expected;
        assert!(
            rel < 1e-3,
            "{method}/{integrator}: period {period} vs {expected} ({rel:.2e})"
        );
        // the rod keeps its length
        assert!(
            o.summary.max_constraint_violation < 1e-6,
            "{method}/{integrator}: drift {}",
            o.summary.max_constraint_violation
        );
    }
}

#[test]
fn rod_length_drift_is_bounded_without_feedback_and_shrinks_with_baumgarte() {
    let sc = load(&pendulum(1.0, 1.0, "multipliers", ""));
    let plain = run(&sc, "rk4", 1e-2, 20.0, 10).summary.max_constraint_violation;
    assert!(plain < 1e-4, "rk4 drift {plain}");
    let sc = load(&pendulum(1.0, 1.0, "multipliers", "ks = 400.0\nkd = 40.0"));
    let fed = run(&sc, "explicit-euler", 1e-3, 20.0, 10)
        .summary
        .max_constraint_violation;
    let sc = load(&pendulum(1.0, 1.0, "multipliers", ""));
    let free = run(&sc, "explicit-euler", 1e-3, 20.0, 10)
        .summary
        .max_constraint_violation;
    assert!(fed < free / 10.0, "Baumgarte {fed} vs none {free}");
}

#[test]
fn bead_on_a_circle_stays_within_a_micrometre_with_baumgarte() {
    let text = format!(
        "dim = 2\ngravity = [0.0, -{G}]\n[constraints]\nmethod = \"multipliers\"\nks = 1e4\nkd = 200.0\n\
         [[particle]]\nx = [1.0, 0.0]\nv = [0.0, 3.0]\nmass = 0.5\n\
         [[constraint]]\nkind = \"circle\"\na = 0\ncentre = [0.0, 0.0]\nradius = 1.0\n"
    );
    let sc = load(&text);
    for integrator in ["rk4", "rk45"] {
        let o = run(&sc, integrator, 1e-3, 10.0, 1);
        let nx = o.state.x.len();
        let worst = (0..o.record.times.len())
            .map(|r| {
                let p = &o.record.x[r * nx..r * nx + 2];
                ((p[0] * p[0] + p[1] * p[1]).sqrt() - 1.0).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "{integrator}: off the wire by {worst:.3e} m");
    }
}

#[test]
fn rattle_energy_error_stays_bounded_over_1e5_steps() {
    let sc = load(&pendulum(1.0, 1.0, "projection", ""));
    let o = run(&sc, "velocity-verlet", 1e-3, 100.0, 1000);
    assert_eq!(o.summary.steps, 100_000);
    let drift = o.summary.energy.max_rel_drift.unwrap();
    assert!(drift < 1e-5, "RATTLE energy drift {drift:.3e}");
    assert!(o.summary.max_constraint_violation < 1e-9);
    // the energy error does not grow: the second half is no worse than twice the first
    let w = o.record.energy_width();
    let e: Vec<f64> = o.record.energy.chunks(w).map(|r| r[3]).collect();
    let e0 = e[0];
    let half = e.len() / 2;
    let first = e[..half].iter().map(|x| (x - e0).abs()).fold(0.0, f64::max);
    let second = e[half..].iter().map(|x| (x - e0).abs()).fold(0.0, f64::max);
    assert!(
        second <= 2.0 * first + 1e-12,
        "energy error grows: {first:.3e} then {second:.3e}"
    );
}

#[test]
fn chain_of_rods_under_every_method_keeps_its_links() {
    let mut text = format!("dim = 3\ngravity = [0.0, 0.0, -{G}]\n[constraints]\nmethod = \"auto\"\n");
    text += "[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 0.1\nfixed = true\n";
    for i in 1..=5 {
        text += &format!("[[particle]]\nx = [{}, 0.0, 0.0]\nmass = 0.1\n", 0.2 * i as f64);
        text += &format!("[[constraint]]\nkind = \"distance\"\na = {}\nb = {}\n", i - 1, i);
    }
    let sc = load(&text);
    for integrator in [
        "rk4",
        "symplectic-euler",
        "velocity-verlet",
        "implicit-euler",
        "bdf2",
    ] {
        let o = run(&sc, integrator, 1e-3, 2.0, 100);
        assert!(
            o.summary.max_constraint_violation < 1e-5,
            "{integrator}: {}",
            o.summary.max_constraint_violation
        );
        assert!(o.summary.max_constraint_force > 0.0);
    }
    // penalty: the error is about the weight over the stiffness, and it is reported
    let sc = scene::load_str(
        &text.replace("\"auto\"", "\"penalty\"\npenalty_ks = 1e5"),
        "t.toml",
        &[],
    )
    .unwrap();
    let o = run(&sc, "implicit-euler", 1e-3, 2.0, 100);
    let err = o.summary.max_constraint_violation;
    assert!(err > 1e-6 && err < 1e-3, "penalty error {err}");
}

#[test]
fn line_plane_and_pin_hold() {
    let text = format!(
        "dim = 3\ngravity = [0.0, 0.0, -{G}]\n\
         [[particle]]\nx = [0.0, 0.0, 0.0]\nv = [1.0, 1.0, 0.0]\nmass = 1.0\n\
         [[particle]]\nx = [1.0, 0.0, 0.0]\nv = [0.0, 1.0, 0.0]\nmass = 1.0\n\
         [[particle]]\nx = [2.0, 0.0, 0.0]\nmass = 1.0\n\
         [[constraint]]\nkind = \"line\"\na = 0\ndirection = [1.0, 1.0, 0.0]\n\
         [[constraint]]\nkind = \"plane\"\na = 1\nnormal = [0.0, 0.0, 1.0]\n\
         [[constraint]]\nkind = \"pin\"\na = 2\n"
    );
    let sc = load(&text);
    for integrator in ["rk4", "velocity-verlet", "implicit-euler"] {
        let o = run(&sc, integrator, 1e-2, 1.0, 10);
        let x = &o.state.x;
        assert!(
            (x[0] - x[1]).abs() < 1e-8 && x[2].abs() < 1e-8,
            "{integrator}: line {:?}",
            &x[..3]
        );
        assert!(x[5].abs() < 1e-8, "{integrator}: plane z = {}", x[5]);
        assert!(
            (x[6] - 2.0).abs() + x[7].abs() + x[8].abs() < 1e-8,
            "{integrator}: pin {:?}",
            &x[6..]
        );
        // the pin holds the weight: the constraint force is at least m g
        assert!(
            o.summary.max_constraint_force >= G - 1e-6,
            "{}",
            o.summary.max_constraint_force
        );
    }
}

#[test]
fn bad_constraint_input_names_file_and_key() {
    let base = "dim = 3\n[[particle]]\nx = [1.0, 0.0, 0.0]\nmass = 1.0\n";
    for (tail, key) in [
        (
            "[[constraint]]\nkind = \"circle\"\na = 0\ncentre = [0.0, 0.0, 0.0]\n",
            "constraint[0].axis",
        ),
        (
            "[[constraint]]\nkind = \"sphere\"\na = 0\ncentre = [1.0, 0.0, 0.0]\n",
            "constraint[0].radius",
        ),
        (
            "[[constraint]]\nkind = \"line\"\na = 0\ndirection = [0.0, 0.0, 0.0]\n",
            "constraint[0].direction",
        ),
        ("[[constraint]]\nkind = \"pin\"\na = 3\n", "constraint[0].a"),
        (
            "[[constraint]]\nkind = \"distance\"\na = 0\nanchor = [0.0, 0.0, 0.0]\nmin = 2.0\nmax = 1.0\n",
            "constraint[0].max",
        ),
        (
            "[[constraint]]\nkind = \"distance\"\na = 0\nanchor = [0.0, 0.0, 0.0]\nlength = 1.0\nmin = 0.5\n",
            "constraint[0].length",
        ),
        ("[constraints]\nmethod = \"lagrange\"\n", "constraints.method"),
        ("[constraints]\nks = -1.0\n", "constraints.ks"),
        ("[contact]\nmethod = \"magic\"\n", "contact.method"),
        (
            "[[sphere]]\ncentre = [0.0, 0.0, 0.0]\nradius = 0.0\n",
            "sphere[0].radius",
        ),
    ] {
        let e = scene::load_str(&format!("{base}{tail}"), "bad.toml", &[]).expect_err(tail);
        assert_eq!((e.file.as_str(), e.key.as_str()), ("bad.toml", key), "{e}");
    }
}

#[test]
fn conflicting_constraints_are_a_recorded_divergence() {
    // a pin at the origin and a rod of 1 m to a point 5 m away: no position satisfies both
    let text = "dim = 2\n[[particle]]\nx = [0.0, 0.0]\nmass = 1.0\n\
                [[constraint]]\nkind = \"pin\"\na = 0\n\
                [[constraint]]\nkind = \"distance\"\na = 0\nanchor = [5.0, 0.0]\nlength = 1.0\n";
    let sc = load(text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("velocity-verlet", 1e-2, 1.0),
    );
    assert_eq!(o.summary.status, "diverged");
    let reason = o.summary.reason.unwrap();
    assert!(reason.contains("SHAKE"), "{reason}");
}

#[test]
fn kkt_keeps_the_pendulum_on_its_rod_in_implicit_euler_and_bdf2() {
    // released at 1 rad: 1000 steps of 10 ms, the rod's length is held by the Newton iterations
    for method in ["auto", "multipliers", "kkt"] {
        let sc = load(&pendulum(1.0, 1.0, method, ""));
        for integrator in ["implicit-euler", "bdf2"] {
            let o = run(&sc, integrator, 1e-2, 10.0, 10);
            let s = &o.summary;
            assert_eq!(s.steps, 1000);
            assert_eq!(
                s.constraint_method.as_deref(),
                Some("kkt"),
                "{method}/{integrator}"
            );
            assert!(
                s.max_constraint_violation < 1e-8,
                "{method}/{integrator}: max |C| = {:.3e}",
                s.max_constraint_violation
            );
            assert_eq!(s.stats.projection_sweeps, 0, "no projection after the step");
            let per_step = s.stats.newton_iterations as f64 / s.steps as f64;
            assert!(
                per_step <= 4.0,
                "{method}/{integrator}: {per_step} Newton iterations per step"
            );
            // the rod holds the weight: the reported constraint force reaches m g
            assert!(s.max_constraint_force >= G * 0.5, "{}", s.max_constraint_force);
        }
    }
}

#[test]
fn kkt_midpoint_pendulum_keeps_its_period_and_energy() {
    let (l, theta0) = (1.0, 0.1);
    let expected = 2.0 * std::f64::consts::PI * (l / G).sqrt() * (1.0 + theta0 * theta0 / 16.0);
    let sc = load(&pendulum(l, theta0, "kkt", ""));
    let o = run(&sc, "implicit-midpoint", 1e-3, 10.0, 1);
    assert_eq!(o.summary.constraint_method.as_deref(), Some("kkt"));
    let c = upward_crossings(&o);
    let period = (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64;
    let rel = (period - expected).abs() / expected;
    assert!(rel < 1e-3, "period {period} vs {expected} ({rel:.2e})");
    assert!(
        o.summary.max_constraint_violation < 1e-10,
        "{}",
        o.summary.max_constraint_violation
    );
    let per_step = o.summary.stats.newton_iterations as f64 / o.summary.steps as f64;
    assert!(per_step <= 4.0, "{per_step} Newton iterations per step");
    // symmetric in time: no secular energy drift, at a large swing and a large step too
    let sc = load(&pendulum(1.0, 1.0, "kkt", ""));
    let o = run(&sc, "implicit-midpoint", 1e-2, 20.0, 10);
    let drift = o.summary.energy.max_rel_drift.unwrap();
    assert!(drift < 1e-6, "midpoint+KKT energy drift {drift:.3e}");
    assert!(o.summary.max_constraint_violation < 1e-8);
}

#[test]
fn linearized_kkt_step_bounds_the_drift() {
    // one KKT solve a step with the second-order row target: C(x1) = O(h^3), not accumulating
    let sc = load(&pendulum(1.0, 1.0, "auto", ""));
    let o = run(&sc, "implicit-euler-linearized", 1e-2, 10.0, 10);
    assert_eq!(o.summary.constraint_method.as_deref(), Some("kkt"));
    assert!(
        o.summary.max_constraint_violation < 1e-4,
        "{}",
        o.summary.max_constraint_violation
    );
    let half = run(&sc, "implicit-euler-linearized", 5e-3, 10.0, 10)
        .summary
        .max_constraint_violation;
    assert!(
        half < o.summary.max_constraint_violation / 4.0,
        "{half} vs {}",
        o.summary.max_constraint_violation
    );
}

#[test]
fn kkt_chain_of_rods_under_every_implicit_integrator() {
    let mut text = format!("dim = 3\ngravity = [0.0, 0.0, -{G}]\n[constraints]\nmethod = \"kkt\"\n");
    text += "[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 0.1\nfixed = true\n";
    for i in 1..=10 {
        text += &format!(
            "[[particle]]\nx = [{}, 0.0, {}]\nmass = 0.1\n",
            0.1 * i as f64,
            0.01 * (i % 2) as f64
        );
        text += &format!("[[constraint]]\nkind = \"distance\"\na = {}\nb = {}\n", i - 1, i);
    }
    // and a spring across two links, so A has off-diagonal blocks
    text += "[[spring]]\na = 2\nb = 4\nks = 100.0\n";
    let sc = load(&text);
    for integrator in ["implicit-euler", "implicit-midpoint", "bdf2"] {
        let o = run(&sc, integrator, 5e-3, 2.0, 50);
        assert_eq!(o.summary.constraint_method.as_deref(), Some("kkt"));
        assert!(
            o.summary.max_constraint_violation < 1e-8,
            "{integrator}: {}",
            o.summary.max_constraint_violation
        );
        let per_step = o.summary.stats.newton_iterations as f64 / o.summary.steps as f64;
        assert!(
            per_step <= 8.0,
            "{integrator}: {per_step} Newton iterations per step"
        );
    }
}

#[test]
fn constraint_method_tells_the_truth_for_every_integrator() {
    use stiffbench::integrate::INTEGRATORS;
    for setting in ["auto", "multipliers", "kkt", "projection", "penalty"] {
        let sc = load(&pendulum(1.0, 0.5, setting, "penalty_ks = 1e4"));
        for info in INTEGRATORS {
            if setting == "penalty" && info.name == "projective-dynamics" {
                // a penalty term has no distance form: refused by name (tests/pbd.rs,
                // projective_dynamics_refuses_terms_without_a_distance_form)
                continue;
            }
            let o = run(&sc, info.name, 1e-3, 0.05, 10);
            let symplectic = matches!(info.name, "symplectic-euler" | "velocity-verlet");
            // the position-based methods keep hard rows by projection whatever the setting
            let position_based = matches!(info.name, "xpbd" | "projective-dynamics");
            let expected = match setting {
                "auto" if symplectic => "projection",
                "auto" | "multipliers" | "kkt" if position_based => "projection",
                "auto" | "multipliers" | "kkt" if info.implicit => "kkt",
                "auto" | "multipliers" | "kkt" => "multipliers",
                other => other,
            };
            let s = &o.summary;
            assert_eq!(
                s.constraint_method.as_deref(),
                Some(expected),
                "{setting}/{}",
                info.name
            );
            // and the work done says the same: SHAKE sweeps only with projection, Newton only inside
            // implicit integrators
            if expected == "projection" {
                assert!(s.max_constraint_violation < 1e-9, "{setting}/{}", info.name);
            } else {
                assert_eq!(s.stats.projection_sweeps, 0, "{setting}/{}: projected", info.name);
            }
        }
    }
}

#[test]
fn kkt_with_cg_is_a_clear_set_up_failure() {
    let sc = load(&pendulum(1.0, 0.5, "kkt", ""));
    let mut cfg = RunConfig::new("implicit-euler", 1e-2, 0.1);
    cfg.opts.solver.kind = stiffbench::linalg::SolverKind::Cg;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status, "diverged");
    let reason = o.summary.reason.unwrap();
    assert!(reason.contains("--solver direct"), "{reason}");
}
