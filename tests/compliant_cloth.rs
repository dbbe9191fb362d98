//! The compliant formulation on the cloth ladder (experiments/scenes/cloth-ladder.toml: a flat
//! 5 x 5 cloth pinned at its two top corners, released under gravity): at structural ks = 1e8 the
//! straight top edge between the pins must sag, a bilinear coupling of the rows' impulses and
//! their transverse normals that made the merit refuse every full Newton step (issue 11: failed
//! at step 1 after 50 iterations, scaled residual 8.8e-3). See docs/compliant.md.

use std::process::Command;

fn run(ks: &str, integrator: &str) -> (String, f64, f64, Vec<f64>) {
    let dir = std::env::temp_dir().join(format!("stiffbench-compliant-cloth-{ks}-{integrator}"));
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
        .arg(&dir)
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

fn check(ks: &str, integrator: &str, monotone: bool) {
    let (status, its, steps, total) = run(ks, integrator);
    assert_eq!(status, "completed", "ks = {ks}, {integrator}");
    assert_eq!(steps, 30.0);
    assert!(its / steps <= 15.0, "{its} iterations over {steps} steps");
    for w in total.windows(2).filter(|_| monotone) {
        assert!(w[1] <= w[0] + 1e-12, "energy grows: {} -> {}", w[0], w[1]);
    }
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
