//! Newton's faults of issue 10: a failed run reports the work it did (and its Newton failure), the
//! KKT Newton reaches tolerances below the old 1e-11 floor, and the mixed tolerance
//! `atol + rtol max|v|` lets an implicit-Euler decay follow its closed form far below `atol`.

use std::path::{Path, PathBuf};
use std::process::Command;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene;

fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("experiments/scenes")
        .join(name)
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stiffbench"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stiffbench-newton-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The chain of experiments/scenes/chain.toml, swung sideways (gravity at 45 degrees) with springs
/// of 1e6 N/m, under implicit Euler at dt = 0.1, with Newton limited to 3 iterations: Newton cannot
/// converge in the first step. (With 50 iterations it failed before issue 11's watchdog step; it
/// now converges, in 21 iterations under bdf2's first step.)
fn failing_chain() -> (scene::Scene, RunConfig) {
    let set = [
        "spring.*.ks=1e6".to_string(),
        "gravity=[9.81,0,-9.81]".to_string(),
        // the primal solve (the compliant one, which auto picks here, converges)
        "spring.*.formulation=primal".to_string(),
    ];
    let sc = scene::load(&scene_path("chain.toml"), &set).unwrap();
    let mut cfg = RunConfig::new("implicit-euler", 0.1, 2.0);
    cfg.opts.newton_max_iter = 3;
    (sc, cfg)
}

#[test]
fn failed_newton_run_reports_its_work() {
    // before the fix: stats all 0 (force_evals, newton_iterations, factorizations) after 50 iterations
    let (sc, cfg) = failing_chain();
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let s = &o.summary;
    assert_eq!(s.status, "diverged");
    assert!(s
        .reason
        .as_ref()
        .unwrap()
        .contains("Newton did not converge in 3 iterations"));
    assert_eq!(s.steps, 0);
    let st = s.stats;
    assert!(st.newton_iterations >= cfg.opts.newton_max_iter, "{st:?}");
    assert!(st.force_evals > st.newton_iterations, "{st:?}");
    assert!(st.factorizations >= st.newton_iterations, "{st:?}");
    assert_eq!(st.linear_solves, st.newton_iterations, "{st:?}");
    assert_eq!(st.jacobian_evals, st.newton_iterations, "{st:?}");
    assert_eq!(st.newton_failures, 1);
    assert_eq!(st.accepted_steps, 0);
}

#[test]
fn failed_bdf2_run_counts_the_steps_before_and_the_failed_one() {
    let (sc, mut cfg) = failing_chain();
    cfg.integrator = "bdf2".into();
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let s = &o.summary;
    assert_eq!(s.status, "diverged");
    // no case is left where bdf2 fails after accepted steps (issue 11): it fails in its start
    assert_eq!(s.steps, 0, "{}", s.reason.as_ref().unwrap());
    let st = s.stats;
    // the accepted steps did at least one iteration each; the failed one did the limit
    assert!(
        st.newton_iterations >= s.steps + cfg.opts.newton_max_iter,
        "{st:?}"
    );
    assert_eq!(st.newton_failures, 1);
    assert_eq!(st.accepted_steps, s.steps);
}

#[test]
fn completed_run_has_no_newton_failures() {
    let sc = scene::load(&scene_path("chain.toml"), &[]).unwrap();
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("implicit-euler", 1.0 / 60.0, 0.5),
    );
    assert_eq!(o.summary.status, "completed");
    assert_eq!(o.summary.stats.newton_failures, 0);
    assert!(o.summary.stats.newton_iterations > 0);
}

#[test]
fn failed_run_summary_json_shows_the_work_and_the_failure() {
    let out = tmp("fail-json");
    let st = bin()
        .arg("run")
        .arg(scene_path("chain.toml"))
        .args(["--integrator", "implicit-euler", "--dt", "0.1", "--t-end", "2"])
        .args(["--newton-max-iter", "3"])
        .args(["--set", "spring.*.ks=1e6", "--set", "gravity=[9.81,0,-9.81]"])
        .args(["--formulation", "primal"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(j["status"], "diverged");
    let stats = &j["stats"];
    assert!(stats["newton_iterations"].as_u64().unwrap() >= 3, "{stats}");
    assert!(stats["force_evals"].as_u64().unwrap() > 0, "{stats}");
    assert!(stats["factorizations"].as_u64().unwrap() > 0, "{stats}");
    assert_eq!(stats["newton_failures"], 1, "{stats}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn kkt_newton_tol_1e_12_rod_pendulum_completes() {
    // before the fix: "Newton did not converge in 50 iterations (scaled residual 1.152e-11) at
    // step 240": the compliance of the KKT matrix biased the solution to C = -gc eps mu
    let sc = scene::load(&scene_path("rod-pendulum.toml"), &[]).unwrap();
    for tol in [1e-12, 1e-14, 1e-16] {
        let mut cfg = RunConfig::new("implicit-euler", 0.01, 10.0);
        cfg.opts.newton_tol = tol;
        let o = simulate(&sc.system, sc.state.clone(), &cfg);
        let s = &o.summary;
        assert_eq!(s.status, "completed", "tol {tol}: {:?}", s.reason);
        assert_eq!(s.steps, 1000);
        assert_eq!(s.stats.newton_failures, 0);
        // the rod keeps its length to round-off (the biased solution drifted to 1.8e-13 m)
        assert!(
            s.max_constraint_violation <= 1e-14,
            "tol {tol}: {}",
            s.max_constraint_violation
        );
    }
}

#[test]
fn kkt_solution_is_not_biased_by_the_compliance() {
    // default tolerance: before the fix max |C| = 1.8e-13 m (implicit Euler), 8.4e-14 m (BDF2)
    let sc = scene::load(&scene_path("rod-pendulum.toml"), &[]).unwrap();
    for name in ["implicit-euler", "bdf2"] {
        let o = simulate(&sc.system, sc.state.clone(), &RunConfig::new(name, 0.01, 10.0));
        assert_eq!(o.summary.status, "completed");
        let c = o.summary.max_constraint_violation;
        assert!(c <= 1e-14, "{name}: max |C| = {c:e}");
    }
}

/// `A_n = sqrt(w^2 x^2 + v^2) / w` of each recorded state of the oscillator of
/// experiments/scenes/oscillator.toml (w = 1 rad/s), with the step index `n`.
fn amplitudes(t: &[f64], x: &[f64], v: &[f64], h: f64) -> Vec<(f64, f64)> {
    (0..t.len())
        .map(|k| {
            let a =
                (x[2 * k].powi(2) + x[2 * k + 1].powi(2) + v[2 * k].powi(2) + v[2 * k + 1].powi(2)).sqrt();
            ((t[k] / h).round(), a)
        })
        .collect()
}

#[test]
fn implicit_euler_decay_follows_closed_form_below_the_absolute_tolerance() {
    // backward Euler on x'' = -w^2 x: z = w x + i v obeys z1 = z0 / (1 + i h w), so the amplitude
    // is exactly A_n = A_0 (1 + h^2 w^2)^(-n/2). With atol = 1e-10 m/s (the old fixed absolute
    // part) the decay stalled near 1e-9 m (ratio to the closed form 2.6e12 at t = 1000 s)
    let sc = scene::load(&scene_path("oscillator.toml"), &[]).unwrap();
    let h = 0.1;
    let mut cfg = RunConfig::new("implicit-euler", h, 1000.0);
    cfg.every = 250;
    cfg.opts.newton_tol = 0.0;
    cfg.opts.newton_rtol = Some(1e-10);
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    assert_eq!(o.summary.status, "completed");
    let r = &o.record;
    let amps = amplitudes(&r.times, &r.x, &r.v, h);
    let last = amps.last().unwrap();
    assert_eq!(last.0, 10000.0);
    for &(n, a) in &amps {
        let exact = (1.0 + h * h).powf(-n / 2.0);
        assert!(
            (a / exact - 1.0).abs() < 1e-6,
            "n = {n}: A = {a:e}, closed form {exact:e}"
        );
    }
    assert!(last.1 < 1e-21, "{}", last.1);
}

#[test]
fn newton_atol_flag_lets_the_decay_reach_1e_20() {
    let out = tmp("decay");
    let st = bin()
        .arg("run")
        .arg(scene_path("oscillator.toml"))
        .args([
            "--integrator",
            "implicit-euler",
            "--dt",
            "0.1",
            "--t-end",
            "900",
            "--every",
            "9000",
        ])
        .args(["--newton-atol", "0"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let row: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(row[0], 900.0);
    // t, particle, x, y, z, vx, vy, vz
    let a = (row[2].powi(2) + row[3].powi(2) + row[5].powi(2) + row[6].powi(2)).sqrt();
    let exact = 1.01f64.powf(-4500.0);
    assert!((a / exact - 1.0).abs() < 1e-6, "A = {a:e}, closed form {exact:e}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_newton_tolerances_are_refused() {
    for args in [
        &["--newton-atol=-1"][..],
        &["--newton-rtol", "nan"][..],
        &["--newton-atol", "0", "--newton-rtol", "0"][..],
        &["--newton-tol", "0"][..],
    ] {
        let out = tmp("bad");
        let st = bin()
            .arg("run")
            .arg(scene_path("oscillator.toml"))
            .args(["--integrator", "implicit-euler"])
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(st.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&st.stderr);
        assert!(err.contains("--newton-"), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}: wrote output");
    }
}

#[test]
fn newton_tol_keeps_its_meaning() {
    // `--newton-tol T` (or `newton_tol` alone) is `atol = rtol = T`: T (1 + max|v|), as before
    let o = stiffbench::integrate::Options {
        newton_tol: 1e-8,
        ..Default::default()
    };
    assert_eq!(o.newton_tolerance(3.0), 1e-8 * 4.0);
    let mixed = stiffbench::integrate::Options {
        newton_tol: 1e-12,
        newton_rtol: Some(1e-6),
        ..Default::default()
    };
    assert_eq!(mixed.newton_tolerance(2.0), 1e-12 + 2e-6);
    let d = stiffbench::integrate::Options::default();
    assert_eq!((d.newton_tol, d.newton_rtol), (1e-10, None));
}
