//! The residual's round-off floor ends a Newton solve only when the Newton step from the iterate
//! is within the tolerance too (issue 11): the floor bounds the round-off of the stiff components
//! of the residual (`4 eps g K |x| / m`, 24 m/s for 1e14 N/m springs on 1 g beads at h = 0.1
//! under bdf2), and a residual that size in the soft directions is a velocity error of that size.
//! Before, bdf2 on the chain swung sideways at ks = 1e14 and h = 0.1 (primal) stopped after one
//! iteration a step and "completed" with a final energy of -4.3e-5 J where the compliant solve
//! gives -0.067 J; the primal bdf2 chain at 1e12 ended 3.3e-3 m from the rod chain. A primal
//! Newton matrix whose condition estimate puts its directions beyond double precision
//! (`eps kappa > 0.1`) now fails the solve (implicit-euler completed the run above with its energy
//! going from -0.054 J to +0.047 J).

use std::path::{Path, PathBuf};
use std::process::Command;

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/scenes")
}

/// Runs `scene` with `args` into a fresh directory; (status, divergence kind, final total
/// energy, trajectory rows).
fn run(name: &str, scene: &Path, args: &[&str]) -> (String, String, f64, Vec<Vec<f64>>) {
    let dir = std::env::temp_dir().join(format!("stiffbench-newton-floor-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .arg("run")
        .arg(scene)
        .args(args)
        .arg("--out")
        .arg(&dir)
        .output()
        .expect("runs");
    assert!(out.status.code().is_some(), "no exit status");
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json"))
            .unwrap_or_else(|e| panic!("{name}: {e}: {}", String::from_utf8_lossy(&out.stderr))),
    )
    .unwrap();
    let status = s["status"].as_str().unwrap_or("").to_string();
    let kind = s["divergence"]["kind"].as_str().unwrap_or("").to_string();
    let energy = std::fs::read_to_string(dir.join("energy.csv")).unwrap();
    let last = energy.lines().last().unwrap();
    let e: f64 = last.split(',').nth(3).unwrap().parse().unwrap();
    let traj = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows = traj
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    (status, kind, e, rows)
}

#[test]
fn bdf2_at_ks_1e14_does_not_complete_with_a_wrong_energy() {
    sideways_at_ks_1e14("bdf2");
}

/// Before the conditioning check, implicit-euler "completed" this run with its energy going
/// from -0.054 J to +0.047 J: its Newton directions were round-off (`eps kappa = 0.44`).
#[test]
fn implicit_euler_at_ks_1e14_does_not_complete_with_a_wrong_energy() {
    sideways_at_ks_1e14("implicit-euler");
}

fn sideways_at_ks_1e14(integrator: &str) {
    let text = std::fs::read_to_string(scenes().join("chain.toml"))
        .unwrap()
        .replace("gravity = [0.0, 0.0, -9.81]", "gravity = [9.81, 0.0, -9.81]");
    let dir = std::env::temp_dir().join(format!("stiffbench-newton-floor-scene-{integrator}"));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("side-chain.toml");
    std::fs::write(&scene, text).unwrap();
    let common = [
        "--integrator",
        integrator,
        "--dt",
        "0.1",
        "--set",
        "spring.*.ks=1e14",
    ];
    let (status, _, e_ref, _) = run(
        &format!("compliant-{integrator}"),
        &scene,
        &[&common[..], &["--formulation", "compliant"]].concat(),
    );
    assert_eq!(status, "completed");
    // measured: bdf2 -0.0667 J, implicit-euler -0.0758 J (from -0.054 J)
    assert!(e_ref < -0.06 && e_ref > -0.08, "compliant final energy {e_ref}");
    let (status, kind, e, _) = run(
        &format!("primal-{integrator}"),
        &scene,
        &[&common[..], &["--formulation", "primal"]].concat(),
    );
    // the primal matrix (condition estimate 2.0e15) is beyond double precision here: the
    // solve must either reach the compliant answer or report that it failed
    assert!(
        (status == "diverged" && kind == "solver") || (e - e_ref).abs() < 0.1 * e_ref.abs(),
        "primal: {status} ({kind}), final energy {e} J against {e_ref} J"
    );
}

#[test]
fn primal_bdf2_at_ks_1e12_moves_as_the_rods() {
    let args = |f: &'static str| ["--integrator", "bdf2", "--formulation", f];
    let (s1, _, _, springs) = run(
        "springs",
        &scenes().join("swing-chain.toml"),
        &[&args("primal")[..], &["--set", "spring.*.ks=1e12"]].concat(),
    );
    let (s2, _, _, rods) = run("rods", &scenes().join("swing-rods.toml"), &args("auto"));
    assert_eq!((s1.as_str(), s2.as_str()), ("completed", "completed"));
    assert_eq!(springs.len(), rods.len());
    let d = springs
        .iter()
        .zip(&rods)
        .map(|(a, b)| ((a[2] - b[2]).powi(2) + (a[3] - b[3]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    // measured 8.1e-11 m (3.3e-3 m when the floor alone ended the solve)
    assert!(d < 1e-8, "{d} m from the rods");
}

/// Where the mass dominates the Newton matrix (1e10 N/m springs on 1 g beads at steps of 5e-8 to
/// 3e-7 s, the stability frontier's trials, seeded with 1e-6 m of every mode) a floor-level
/// residual is noise the Newton step cannot remove: the update it gives is within its own
/// round-off (`update_floor`) and the solve ends. Without that bound every such trial failed
/// after 50 iterations at a scaled residual of 1.4e-10 m/s, and the frontier reported implicit
/// Euler, the midpoint rule and BDF2 limited to h omega = 0.14 to 0.33 where they are unlimited.
#[test]
fn implicit_methods_stay_unlimited_on_the_stiff_hanging_chain() {
    let dir = std::env::temp_dir().join(format!("stiffbench-newton-floor-frontier-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let exp = dir.join("frontier.toml");
    let scene = scenes().join("chain.toml");
    std::fs::write(
        &exp,
        format!(
            "name = \"frontier\"\nscene = {:?}\nintegrators = [\"implicit-euler\", \"implicit-midpoint\", \"bdf2\"]\n\
             dt = []\n[sweep]\n\"spring.*.ks\" = [1e10]\n[stability]\nstiffness_key = \"spring.*.ks\"\n\
             periods = 20\nh_min = 1e-10\nh_max = 0.1\ntolerance = 1e-3\nenergy_factor = 1\nlinear = true\n\
             perturbation = 1e-6\n",
            scene.to_str().unwrap()
        ),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .arg("experiment")
        .arg(&exp)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("out/stability.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3);
    for r in rows {
        assert_eq!(r[col("limit")], "h_max", "{}: {:?}", r[col("integrator")], r);
        assert_eq!(r[col("h_max_stable")], "0.1", "{}", r[col("integrator")]);
    }
}
