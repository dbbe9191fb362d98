//! The command line: the contract's commands, outputs and exit statuses.

mod common;

use common::bin;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("cli", name)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `stiffbench run SCENE ARGS --out OUT_DIR`, asserting exit 0; returns the parsed `summary.json`.
fn run_ok(scene: &Path, args: &[&str], out_dir: &Path) -> serde_json::Value {
    let out = bin()
        .arg("run")
        .arg(scene)
        .args(args)
        .arg("--out")
        .arg(out_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap()
}

/// The numbers of one CSV row.
fn numbers(row: &str) -> Vec<f64> {
    row.split(',').map(|s| s.parse().unwrap()).collect()
}

const OSC: &str = common::OSC_SCENE;

#[test]
fn list_prints_every_integrator_with_its_order() {
    let out = bin().arg("list").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for (name, order) in [
        ("explicit-euler", 1),
        ("symplectic-euler", 1),
        ("velocity-verlet", 2),
        ("rk4", 4),
        ("rk45", 5),
        ("implicit-euler", 1),
        ("implicit-euler-linearized", 1),
        ("implicit-midpoint", 2),
        ("bdf2", 2),
    ] {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("{name} missing from list"));
        assert_eq!(
            line.split_whitespace().nth(1),
            Some(order.to_string().as_str()),
            "{line}"
        );
    }
    assert!(text.contains("L-stable") && text.contains("A-stable"));
}

#[test]
fn check_prints_counts() {
    let d = tmp("check");
    let scene = write(&d, "osc.toml", OSC);
    let out = bin().arg("check").arg(&scene).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("particles: 1"), "{text}");
    assert!(text.contains("spring: 1"), "{text}");
}

#[test]
fn run_writes_the_contract_files() {
    let d = tmp("run");
    let scene = write(&d, "osc.toml", OSC);
    let out_dir = d.join("out");
    let summary = run_ok(&scene, &[], &out_dir);
    assert_eq!(summary["status"], "completed");
    assert!(summary["reason"].is_null());
    assert_eq!(summary["integrator"], "symplectic-euler");
    assert_eq!(summary["steps"], 10);
    assert_eq!(summary["dt"], 0.1);
    assert_eq!(summary["t_end"], 1.0);
    assert_eq!(summary["energy"]["initial"], 0.5);
    for k in ["final", "max_abs_drift", "max_rel_drift"] {
        assert!(summary["energy"][k].is_number(), "{k}");
    }
    for k in [
        "force_evals",
        "newton_iterations",
        "linear_solves",
        "factorizations",
    ] {
        assert!(summary["stats"][k].is_number(), "{k}");
    }
    assert_eq!(summary["stats"]["force_evals"], 10);
    assert_eq!(summary["max_constraint_violation"], 0.0);
    // symplectic Euler's energy error is bounded by O(h): well under 10% here
    let rel = summary["energy"]["max_rel_drift"].as_f64().unwrap();
    assert!(rel > 1e-4 && rel < 0.1, "{rel}");

    let energy = std::fs::read_to_string(out_dir.join("energy.csv")).unwrap();
    let header = energy.lines().next().unwrap();
    assert!(header.starts_with("t,kinetic,potential,total"), "{header}");
    assert_eq!(energy.lines().count(), 1 + 11);
    let traj = std::fs::read_to_string(out_dir.join("trajectory.csv")).unwrap();
    assert_eq!(traj.lines().next().unwrap(), "t,particle,x,y,z,vx,vy,vz");
    assert_eq!(traj.lines().count(), 1 + 11);
    // first row is the initial state; 2D rows have z = vz = 0
    let first = numbers(traj.lines().nth(1).unwrap());
    assert_eq!(first, vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
}

#[test]
fn flags_override_the_scene_and_every_thins_the_output() {
    let d = tmp("flags");
    let scene = write(&d, "osc.toml", OSC);
    let out_dir = d.join("out");
    let summary = run_ok(
        &scene,
        &[
            "--integrator",
            "implicit-midpoint",
            "--dt",
            "0.01",
            "--t-end",
            "2",
            "--every",
            "50",
            "--set",
            "spring.0.ks=4.0",
        ],
        &out_dir,
    );
    assert_eq!(summary["integrator"], "implicit-midpoint");
    assert_eq!(summary["steps"], 200);
    // ks = 4: E0 = 1/2 * 4 * 1^2 = 2, conserved by the midpoint rule
    assert_eq!(summary["energy"]["initial"], 2.0);
    assert!(summary["energy"]["max_rel_drift"].as_f64().unwrap() < 1e-9);
    let traj = std::fs::read_to_string(out_dir.join("trajectory.csv")).unwrap();
    // steps 0, 50, 100, 150, 200
    assert_eq!(traj.lines().count(), 1 + 5);
    // x(2) = cos(omega t) with omega = 2
    let last = numbers(traj.lines().last().unwrap());
    assert!((last[0] - 2.0).abs() < 1e-12);
    assert!((last[2] - (4.0f64).cos()).abs() < 1e-3, "{}", last[2]);
}

#[test]
fn a_diverged_run_is_a_result_with_exit_zero() {
    let d = tmp("diverge");
    let scene = write(&d, "osc.toml", OSC);
    let out_dir = d.join("out");
    // h omega = 3 > 2: symplectic Euler is unstable
    let summary = run_ok(&scene, &["--dt", "3", "--t-end", "3000"], &out_dir);
    assert_eq!(summary["status"], "diverged");
    let reason = summary["reason"].as_str().unwrap();
    assert!(reason.contains("step") && reason.contains("t ="), "{reason}");
    assert!(summary["steps"].as_u64().unwrap() < 1000);
    assert!(out_dir.join("energy.csv").exists() && out_dir.join("trajectory.csv").exists());
}

fn assert_bad_input(args: &[&str], scene_text: Option<&str>, must_mention: &[&str]) {
    let d = tmp(&format!(
        "bad-{}",
        must_mention.join("-").replace(['/', ' ', '.', '[', ']'], "_")
    ));
    let out_dir = d.join("out");
    let mut cmd = bin();
    cmd.arg("run");
    if let Some(text) = scene_text {
        cmd.arg(write(&d, "scene.toml", text));
    }
    cmd.args(args).arg("--out").arg(&out_dir);
    let out = cmd.output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    for m in must_mention {
        assert!(err.contains(m), "stderr should mention {m:?}: {err}");
    }
    assert!(!out_dir.exists(), "bad input must write nothing");
}

#[test]
fn bad_input_exits_2_names_file_and_key_and_writes_nothing() {
    assert_bad_input(&["/nonexistent/scene.toml"], None, &["/nonexistent/scene.toml"]);
    assert_bad_input(
        &[],
        Some(&OSC.replace("mass = 1.0", "mass = -1.0")),
        &["scene.toml", "mass"],
    );
    assert_bad_input(
        &[],
        Some(&OSC.replace("ks = 1.0", "ks = 1.0\nstiff = 3")),
        &["scene.toml", "stiff"],
    );
    assert_bad_input(
        &["--integrator", "leapfrog"],
        Some(OSC),
        &["scene.toml", "leapfrog"],
    );
    assert_bad_input(&["--dt=-0.1"], Some(OSC), &["scene.toml", "dt"]);
    assert_bad_input(&["--dt", "0"], Some(OSC), &["scene.toml", "dt"]);
    assert_bad_input(&["--set", "spring.3.ks=1"], Some(OSC), &["scene.toml", "spring"]);
    assert_bad_input(&["--every", "0"], Some(OSC), &["every"]);
    assert_bad_input(&[], Some("dim = 2\n[[particle]\n"), &["scene.toml", "line"]);
}

#[test]
fn a_closed_stdout_ends_the_output_without_a_panic() {
    // `stiffbench list | head -0`: the reader is gone before the first line is written
    use std::process::Stdio;
    let mut child = bin()
        .arg("list")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "stderr: {err}");
}
