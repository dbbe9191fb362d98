//! The compliant formulation on the cloth ladder (experiments/scenes/cloth-ladder.toml: a flat
//! 5 x 5 cloth pinned at its two top corners, released under gravity): at structural ks = 1e8 the
//! straight top edge between the pins must sag, a bilinear coupling of the rows' impulses and
//! their transverse normals that made the merit refuse every full Newton step (issue 11: failed
//! at step 1 after 50 iterations, scaled residual 8.8e-3). At ks = 1e12 the rows' residual sat
//! in the linear solve's round-off (condition estimate 2.8e11) until the KKT system was solved in
//! increments (failed at step 4 under implicit-euler, step 3 under bdf2). See docs/compliant.md.

use std::process::Command;

fn run(ks: &str, integrator: &str) -> (String, f64, f64, Vec<f64>) {
    let dir = std::env::temp_dir().join(format!("stiffbench-compliant-cloth-{ks}-{integrator}"));
    let out = run_in(ks, integrator, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    out
}

fn run_in(ks: &str, integrator: &str, dir: &std::path::Path) -> (String, f64, f64, Vec<f64>) {
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/scenes/cloth-ladder.toml"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .args([
            "run",
            scene,
            "--integrator",
            integrator,
            "--formulation",
            "compliant",
        ])
        .args(["--set", &format!("cloth.0.structural.ks={ks}")])
        .arg("--out")
        .arg(dir)
        .arg("--force")
        .output()
        .expect("runs");
    assert!(out.status.code().is_some(), "no exit status");
    let summary = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    let s: serde_json::Value = serde_json::from_str(&summary).expect("json");
    let status = s["status"].as_str().unwrap_or("").to_string();
    let its = s["stats"]["newton_iterations"].as_f64().unwrap_or(f64::NAN);
    let steps = s["steps"].as_f64().unwrap_or(f64::NAN);
    let energy = std::fs::read_to_string(dir.join("energy.csv")).expect("energy.csv");
    let total: Vec<f64> = energy
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).expect("total").parse().expect("number"))
        .collect();
    (status, its, steps, total)
}

/// Completes in 30 steps within `per_step` Newton iterations a step; energy non-increasing when
/// `monotone`, never above its initial value otherwise (BDF2, a two-step method).
fn check_run(ks: &str, integrator: &str, monotone: bool, per_step: f64, r: &(String, f64, f64, Vec<f64>)) {
    let (status, its, steps, total) = r;
    assert_eq!(status, "completed", "ks = {ks}, {integrator}");
    assert_eq!(*steps, 30.0);
    assert!(its / steps <= per_step, "{its} iterations over {steps} steps");
    for w in total.windows(2).filter(|_| monotone) {
        assert!(w[1] <= w[0] + 1e-12, "energy grows: {} -> {}", w[0], w[1]);
    }
    for e in total {
        assert!(*e <= total[0] + 1e-12, "energy above its initial value: {e}");
    }
}

fn check(ks: &str, integrator: &str, monotone: bool) {
    check_run(ks, integrator, monotone, 15.0, &run(ks, integrator));
}

/// The positions of trajectory.csv, by (output index, particle).
fn positions(dir: &std::path::Path) -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|v| v.parse().expect("number")).collect();
            [c[2], c[3], c[4]]
        })
        .collect()
}

/// The largest distance of any particle at any output time between two runs.
fn distance(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max)
}

/// The ladder 1e8, 1e10, 1e12 against ks = 1e14, the stiffest that completes (no rigid solution
/// exists: the straight top edge between the pins cannot sag without infinite tension, its sag
/// goes as `ks^-1/3`, and the KKT matrix's condition estimate grows as `h^2 ks`; at 1e16 the linear
/// solve is no longer accurate). Each ks completes, within 8 iterations a step at 1e12, and the
/// distance to the reference shrinks by about `100^(1/3) = 4.6` a rung (measured: implicit-euler
/// 2.3e-3, 5.2e-4, 9.5e-5 m; bdf2 3.4e-3, 7.4e-4, 1.3e-4 m).
fn ladder(integrator: &str, monotone: bool) {
    let dir = |ks: &str| std::env::temp_dir().join(format!("stiffbench-cloth-ladder-{ks}-{integrator}"));
    let reference = run_in("1e14", integrator, &dir("1e14"));
    check_run("1e14", integrator, monotone, 15.0, &reference);
    let xr = positions(&dir("1e14"));
    let mut last = f64::INFINITY;
    for ks in ["1e8", "1e10", "1e12"] {
        let r = run_in(ks, integrator, &dir(ks));
        check_run(
            ks,
            integrator,
            monotone,
            if ks == "1e12" { 8.0 } else { 15.0 },
            &r,
        );
        let d = distance(&positions(&dir(ks)), &xr);
        assert!(
            d < 0.5 * last,
            "ks = {ks}: {d} m from the reference, {last} m at the rung before"
        );
        last = d;
        let _ = std::fs::remove_dir_all(dir(ks));
    }
    assert!(last < 2e-4, "ks = 1e12: {last} m from the reference");
    let _ = std::fs::remove_dir_all(dir("1e14"));
}

#[test]
fn cloth_ladder_to_ks_1e12_compliant_implicit_euler() {
    ladder("implicit-euler", true);
}

#[test]
fn cloth_ladder_to_ks_1e12_compliant_bdf2() {
    ladder("bdf2", false);
}

#[test]
fn cloth_ladder_ks_1e8_completes_compliant_implicit_euler() {
    check("1e8", "implicit-euler", true);
}

#[test]
fn cloth_ladder_ks_1e8_completes_compliant_bdf2() {
    // (BDF2's energy is not monotone here: only completion and the iteration count)
    check("1e8", "bdf2", false);
}
