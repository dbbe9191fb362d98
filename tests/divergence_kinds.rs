//! Failure named by its kind (issue 11, item 3): one scene per kind that really produces it, with
//! the kind asserted in summary.json (`divergence.kind`) and in results.csv (`divergence_kind`,
//! the last column, empty when completed), and the step at which the run failed.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use stiffbench::divergence::DivergenceKind;
use stiffbench::experiment::data::{results_header, APPENDED, EXTRA, KIND_COLUMN};
use stiffbench::linalg::SolverKind;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene;

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/scenes")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stiffbench-kinds-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `stiffbench run SCENE ARGS --out DIR`; returns summary.json.
fn run_cli(name: &str, scene: &Path, args: &[&str]) -> Value {
    let out = tmp(name).join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .arg("run")
        .arg(scene)
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// The divergence of a summary: (kind, step), asserting the run diverged.
fn divergence(s: &Value) -> (String, u64) {
    assert_eq!(s["status"], "diverged", "{s}");
    let d = &s["divergence"];
    (
        d["kind"].as_str().unwrap().to_string(),
        d["step"].as_u64().unwrap(),
    )
}

/// Runs the experiment `text` (its scene named by an absolute path) with the binary; returns
/// results.csv as (header, rows).
fn experiment(name: &str, text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let dir = tmp(name);
    let file = dir.join("e.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .arg("experiment")
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut r = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(|s| s.to_string()).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(|s| s.to_string()).collect())
        .collect();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("### Why runs diverged\n\nBy kind: "), "{report}");
    (h, rows)
}

/// The cell `col` of `row`.
fn cell<'a>(h: &[String], row: &'a [String], col: &str) -> &'a str {
    &row[h.iter().position(|c| c == col).unwrap()]
}

/// The chain of chain.toml swung sideways with springs of 1e6 N/m (Newton cannot converge in the
/// first implicit-Euler step of 0.1 s), written to a file of its own.
fn stiff_chain(dir: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenes().join("chain.toml"))
        .unwrap()
        .replace("gravity = [0.0, 0.0, -9.81]", "gravity = [9.81, 0.0, -9.81]")
        .replace("ks = 1e4", "ks = 1e6\nformulation = \"primal\"");
    let p = tmp(dir).join("stiff-chain.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// One particle between two planes that leave it no room (z >= 0 and z <= -0.1): the contact QP
/// is infeasible as soon as both are active.
const SQUEEZE: &str = r#"dim = 3
gravity = [0.0, 0.0, -9.81]
[integrator]
name = "symplectic-euler"
dt = 0.01
t_end = 0.1
[contact]
method = "qp"
[[particle]]
x = [0.0, 0.0, 0.05]
mass = 1.0
[[plane]]
normal = [0.0, 0.0, 1.0]
offset = 0.0
[[plane]]
normal = [0.0, 0.0, -1.0]
offset = 0.1
"#;

#[test]
fn kinds_serialize_as_kebab_case() {
    let names: Vec<String> = DivergenceKind::ALL
        .iter()
        .map(|k| serde_json::to_value(k).unwrap().as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        names,
        ["instability", "solver", "step-underflow", "constraint-drift"]
    );
    for k in DivergenceKind::ALL {
        assert_eq!(DivergenceKind::from_name(k.name()), Some(k));
    }
    assert_eq!(DivergenceKind::from_name("diverged"), None);
    // the new column came after every other one; only the columns appended since follow it
    let h = results_header(&[]);
    let tail = APPENDED.len() + EXTRA.len();
    assert_eq!(h[h.len() - 1 - tail], KIND_COLUMN);
    assert_eq!(h[h.len() - tail..h.len() - EXTRA.len()], APPENDED);
    assert_eq!(h[h.len() - EXTRA.len()..], EXTRA);
}

#[test]
fn explicit_euler_on_a_stiff_spring_is_an_instability() {
    let s = run_cli(
        "ee",
        &scenes().join("chain.toml"),
        &["--integrator", "explicit-euler", "--dt", "0.01", "--t-end", "1"],
    );
    assert_eq!(divergence(&s), ("instability".to_string(), 4));
    assert!(s["reason"].as_str().unwrap().starts_with("energy blow-up"), "{s}");
}

#[test]
fn newton_with_one_iteration_is_a_solver_failure() {
    let s = run_cli(
        "newton",
        &stiff_chain("newton-scene"),
        &[
            "--integrator",
            "implicit-euler",
            "--dt",
            "0.1",
            "--newton-max-iter",
            "1",
        ],
    );
    assert_eq!(divergence(&s), ("solver".to_string(), 1));
    assert!(s["reason"]
        .as_str()
        .unwrap()
        .contains("Newton did not converge in 1 iterations"));
    // a completed run has no divergence (null)
    let ok = run_cli("ok", &scenes().join("chain.toml"), &["--t-end", "0.1"]);
    assert_eq!(ok["status"], "completed");
    assert!(ok["divergence"].is_null(), "{ok}");
}

#[test]
fn cg_that_does_not_converge_is_a_solver_failure() {
    let sc = scene::load(&scenes().join("chain.toml"), &[]).unwrap();
    let mut cfg = RunConfig::new("implicit-euler", 1.0 / 60.0, 0.5);
    cfg.opts.solver.kind = SolverKind::Cg;
    cfg.opts.solver.cg_max_iter = 1;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let d = o.summary.divergence.as_ref().expect("diverged");
    assert_eq!(d.kind, DivergenceKind::Solver);
    assert_eq!(d.step, 1);
    assert!(
        d.reason.starts_with("CG did not converge in 1 iterations"),
        "{}",
        d.reason
    );
    // summary.json is the serialized summary
    let json = serde_json::to_value(&o.summary).unwrap();
    assert_eq!(json["divergence"]["kind"], "solver");
    // and its results.csv row
    let row = stiffbench::experiment::data::ResultRow::from_outcome(0, &o, None, vec![]);
    assert_eq!(row.divergence_kind, "solver");
}

#[test]
fn rk45_at_an_absurd_tolerance_is_a_step_underflow() {
    let s = run_cli(
        "rk45",
        &scenes().join("oscillator.toml"),
        &[
            "--integrator",
            "rk45",
            "--rtol",
            "1e-300",
            "--atol",
            "1e-300",
            "--t-end",
            "1",
        ],
    );
    assert_eq!(divergence(&s), ("step-underflow".to_string(), 1));
    assert!(
        s["reason"].as_str().unwrap().starts_with("step size underflow"),
        "{s}"
    );
}

#[test]
fn shake_with_one_sweep_is_a_constraint_drift() {
    let s = run_cli(
        "shake",
        &scenes().join("rod-chain-10.toml"),
        &[
            "--integrator",
            "symplectic-euler",
            "--constraints",
            "projection",
            "--set",
            "constraints.max_iter=1",
            "--set",
            // below round-off: neither the sweep nor the Newton finish of `shake_newton.rs` (which
            // reaches 8.6e-15 m here from one sweep) can meet it
            "constraints.tol=1e-17",
            "--t-end",
            "0.1",
        ],
    );
    assert_eq!(divergence(&s), ("constraint-drift".to_string(), 1));
    assert!(
        s["reason"]
            .as_str()
            .unwrap()
            .starts_with("SHAKE did not converge in 1 sweeps"),
        "{s}"
    );
}

#[test]
fn an_infeasible_contact_qp_is_a_solver_failure() {
    let p = tmp("squeeze-scene").join("squeeze.toml");
    std::fs::write(&p, SQUEEZE).unwrap();
    let s = run_cli("squeeze", &p, &[]);
    assert_eq!(divergence(&s), ("solver".to_string(), 3));
    assert!(
        s["reason"].as_str().unwrap().starts_with("contact QP failed"),
        "{s}"
    );
}

#[test]
fn results_csv_names_each_kind_in_its_last_column() {
    let chain = stiff_chain("exp-scene");
    let (h, rows) = experiment(
        "exp-chain",
        &format!(
            "scene = {:?}\nintegrators = [\"explicit-euler\", \"implicit-euler\", \"rk4\"]\ndt = [0.1, 1e-5]\nt_end = 0.2\n",
            chain.display().to_string()
        ),
    );
    assert_eq!(h[h.len() - 1 - APPENDED.len() - EXTRA.len()], KIND_COLUMN);
    let kinds: Vec<(&str, &str, &str, &str)> = rows
        .iter()
        .map(|r| {
            (
                cell(&h, r, "integrator"),
                cell(&h, r, "dt"),
                cell(&h, r, KIND_COLUMN),
                cell(&h, r, "steps"),
            )
        })
        .collect();
    assert_eq!(
        kinds,
        [
            // the energy test fails after the step: `steps` counts it
            ("explicit-euler", "0.1", "instability", "2"),
            // h omega = 0.3: explicit Euler grows by sqrt(1 + 0.09) a step
            ("explicit-euler", "0.00001", "instability", "106"),
            // Newton failed inside the first step before issue 11's watchdog step
            // (was ("solver", "0")); it now completes both steps
            ("implicit-euler", "0.1", "", "2"),
            ("implicit-euler", "0.00001", "", "20000"),
            ("rk4", "0.1", "instability", "1"),
            ("rk4", "0.00001", "", "20000"),
        ]
    );
    for r in &rows {
        assert_eq!(
            cell(&h, r, KIND_COLUMN).is_empty(),
            cell(&h, r, "status") == "completed"
        );
    }
    let rods = scenes().join("rod-chain-10.toml");
    let (h, rows) = experiment(
        "exp-rods",
        &format!(
            "scene = {:?}\nintegrators = [\"symplectic-euler\"]\ndt = [0.001]\nt_end = 0.01\n[sweep]\n\"constraints.method\" = [\"projection\"]\n\"constraints.max_iter\" = [1]\n\"constraints.tol\" = [1e-17]\n",
            rods.display().to_string()
        ),
    );
    assert_eq!(rows.len(), 1);
    assert_eq!(cell(&h, &rows[0], KIND_COLUMN), "constraint-drift");
    assert_eq!(cell(&h, &rows[0], "steps"), "0");
    let osc = scenes().join("oscillator.toml");
    let (h, rows) = experiment(
        "exp-rk45",
        &format!(
            "scene = {:?}\nintegrators = [\"rk45\"]\ndt = [0.1]\nrtol = 1e-300\natol = 1e-300\nt_end = 1.0\n",
            osc.display().to_string()
        ),
    );
    assert_eq!(rows.len(), 1);
    assert_eq!(cell(&h, &rows[0], KIND_COLUMN), "step-underflow");
}
