//! The stiffness ladder and its machinery (issue 11, item 4): `[reference] scene` / `set` /
//! `integrator = "same"` (the distance to another scene's runs), string and `inf` sweep values,
//! the condition estimate of the Newton matrix, the ladder's plots, and the shipped experiments.
//!
//! `spring_chain_at_1e12_moves_as_the_rod_chain` needs the compliant formulation (issue 11, item
//! 2): it checks for it first (`compliant_formulation_available`, a run with
//! `--set spring.*.formulation=compliant`) and says SKIPPED on stderr when the scene key does not
//! exist yet.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stiffbench"))
}

/// A temporary folder holding the ladder's two chain scenes and `exp.toml` with `text`.
fn setup(text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    for s in ["swing-chain.toml", "swing-rods.toml"] {
        std::fs::copy(repo().join("experiments/scenes").join(s), dir.path().join(s)).unwrap();
    }
    let file = dir.path().join("exp.toml");
    std::fs::write(&file, text).unwrap();
    (dir, file)
}

/// Runs `stiffbench experiment FILE --out DIR --jobs 2`: (exit status, stderr).
fn experiment(file: &Path, out: &Path) -> (i32, String) {
    let o = bin()
        .args([
            "experiment",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "2",
        ])
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// The rows of results.csv as maps from column name to cell.
fn results(out: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    r.records()
        .map(|rec| {
            h.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(str::to_string))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|_| panic!("{col} = {:?}", row[col]))
}

/// The recorded positions of a `stiffbench run`'s trajectory.csv: for each time, the points of
/// the particles in id order (2D: x, y).
fn trajectory(dir: &Path) -> Vec<(f64, Vec<[f64; 2]>)> {
    let mut r = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
    let mut out: Vec<(f64, Vec<[f64; 2]>)> = Vec::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        let f = |i: usize| rec[i].parse::<f64>().unwrap();
        let (t, p) = (f(0), [f(2), f(3)]);
        match out.last_mut() {
            Some((tl, pts)) if *tl == t => pts.push(p),
            _ => out.push((t, vec![p])),
        }
    }
    out
}

/// `stiffbench run swing-chain.toml` with `integrator`, t_end 0.2 s and `--set spring.*.ks=KS`.
fn chain_run(dir: &Path, integrator: &str, ks: &str, out: &str) -> Vec<(f64, Vec<[f64; 2]>)> {
    let o = bin()
        .args(["run", dir.join("swing-chain.toml").to_str().unwrap()])
        .args(["--integrator", integrator, "--t-end", "0.2"])
        // the primal matrix M + h^2 K, whose conditioning the test measures (auto would step
        // these stiffnesses compliant)
        .args(["--formulation", "primal", "--set"])
        .arg(format!("spring.*.ks={ks}"))
        .args(["--out", dir.join(out).to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    trajectory(&dir.join(out))
}

/// RMS over the moving beads (1..10; bead 0 is fixed) of the distance between two recorded states.
fn rms(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let s: f64 = (1..10)
        .map(|k| (a[k][0] - b[k][0]).powi(2) + (a[k][1] - b[k][1]).powi(2))
        .sum();
    (s / 9.0).sqrt()
}

const SMALL: &str = r#"
scene = "swing-chain.toml"
integrators = ["implicit-euler", "bdf2"]
dt = [0.03333333333333333]
t_end = 0.2
error_norm = "NORM"
[sweep]
"spring.*.ks" = [1e4]
[reference]
scene = "swing-chain.toml"
set = { "spring.*.ks" = 1e3 }
integrator = "same"
"#;

#[test]
fn reference_scene_error_is_the_rms_distance_between_the_two_trajectories() {
    for norm in ["final-rms", "max-sampled"] {
        let (dir, file) = setup(&SMALL.replace("NORM", norm));
        let (code, err) = experiment(&file, &dir.path().join("out"));
        assert_eq!(code, 0, "{err}");
        let rows = results(&dir.path().join("out"));
        assert_eq!(rows.len(), 2);
        for row in &rows {
            let name = &row["integrator"];
            let run = chain_run(dir.path(), name, "1e4", "a");
            let reference = chain_run(dir.path(), name, "1e3", "b");
            assert_eq!(run.len(), 7, "0.2 s at 1/30 s: 6 steps and the initial state");
            let dists: Vec<f64> = run
                .iter()
                .zip(&reference)
                .map(|((ta, a), (tb, b))| {
                    assert_eq!(ta, tb);
                    rms(a, b)
                })
                .collect();
            let expected = match norm {
                "final-rms" => *dists.last().unwrap(),
                _ => dists.iter().copied().fold(0.0, f64::max),
            };
            let got = num(row, "error");
            assert!(expected > 1e-4, "the two chains differ visibly: {expected}");
            assert!(
                (got - expected).abs() <= 1e-9 * expected,
                "{norm} {name}: experiment {got} against the trajectories' {expected}"
            );
        }
    }
    // the reference scene with the run's own values: distance exactly 0
    let (dir, file) = setup(&SMALL.replace("NORM", "max-sampled").replace("= 1e3 }", "= 1e4 }"));
    let (code, err) = experiment(&file, &dir.path().join("out"));
    assert_eq!(code, 0, "{err}");
    for row in results(&dir.path().join("out")) {
        assert_eq!(num(&row, "error"), 0.0, "{row:?}");
    }
}

/// Bad input: exit 2, a message naming the experiment file and `key`, no output folder.
fn refused(text: &str, key: &str, words: &[&str]) {
    let (dir, file) = setup(text);
    let out = dir.path().join("out");
    let (code, err) = experiment(&file, &out);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("exp.toml") && err.contains(key), "{key}: {err}");
    for w in words {
        assert!(err.contains(w), "{w}: {err}");
    }
    assert!(!out.exists(), "nothing is written on bad input");
}

#[test]
fn a_reference_scene_that_does_not_match_is_bad_input() {
    let base = SMALL.replace("NORM", "final-rms");
    // one bead fewer that moves: 8 against 9
    refused(
        &base.replace(
            "set = { \"spring.*.ks\" = 1e3 }",
            "set = { \"particle.9.fixed\" = true }",
        ),
        "reference.scene",
        &["8 moving particles", "has 9"],
    );
    refused(
        &base.replace("\"spring.*.ks\" = 1e3", "\"springs.*.ks\" = 1e3"),
        "reference.set.\"springs.*.ks\"",
        &[],
    );
    refused(
        &base.replace("swing-chain.toml\"\nset", "nowhere.toml\"\nset"),
        "reference.scene",
        &["nowhere.toml"],
    );
    refused(
        &base.replace("integrator = \"same\"", "integrator = \"same\"\ndt = 0.01"),
        "reference.dt",
        &["same"],
    );
    refused(
        &base.replace("integrator = \"same\"", "integrator = \"rk4\""),
        "reference.dt",
        &["missing"],
    );
    refused(
        &base.replace(
            "integrator = \"same\"",
            "integrator = \"same\"\nclosed_form = \"free-fall\"",
        ),
        "reference.closed_form",
        &[],
    );
    refused(
        &format!("{base}[plot]\nladder = \"spring.*.kd\"\n"),
        "plot.ladder",
        &["not a key of [sweep]"],
    );
}

const METHODS: &str = r#"
scene = "swing-rods.toml"
integrators = ["implicit-euler"]
dt = [0.01]
t_end = 0.1
[sweep]
"constraints.method" = ["kkt", "projection"]
"#;

#[test]
fn string_sweep_values_reach_the_scene() {
    let (dir, file) = setup(METHODS);
    let out = dir.path().join("out");
    let (code, err) = experiment(&file, &out);
    assert_eq!(code, 0, "{err}");
    let rows = results(&out);
    let methods: Vec<&str> = rows.iter().map(|r| r["constraints.method"].as_str()).collect();
    assert_eq!(methods, ["kkt", "projection"]);
    // the KKT step solves the rods inside Newton; projection runs SHAKE sweeps after the step
    assert_eq!(num(&rows[0], "projection_sweeps"), 0.0, "{:?}", rows[0]);
    assert!(num(&rows[1], "projection_sweeps") > 0.0, "{:?}", rows[1]);
    refused(
        &METHODS.replace("\"projection\"]", "\"sideways\"]"),
        "constraints.method",
        &[
            "constraints.method=\"sideways\"",
            "swing-rods.toml",
            "unknown method \"sideways\"",
        ],
    );
}

#[test]
fn inf_sweep_values_parse_and_reach_the_scene() {
    let text = r#"
scene = "swing-chain.toml"
integrators = ["implicit-euler"]
dt = [0.03333333333333333]
t_end = 0.1
[sweep]
"spring.*.ks" = [1e4, inf]
"#;
    let spec = stiffbench::experiment::Spec::parse(text, Path::new("exp.toml")).unwrap();
    assert_eq!(spec.overrides(&spec.combinations()[1]), ["spring.*.ks=inf"]);
    let (dir, file) = setup(text);
    let out = dir.path().join("out");
    let (code, err) = experiment(&file, &out);
    if code == 0 {
        // the compliant formulation takes ks = inf (the rigid limit): the row names it
        let rows = results(&out);
        assert_eq!(rows[1]["spring.*.ks"], "inf");
    } else {
        // without it, the scene's validator refuses inf, naming the combination and the key
        assert_eq!(code, 2, "{err}");
        for w in ["exp.toml", "spring.*.ks=inf", "swing-chain.toml", "spring[0].ks"] {
            assert!(err.contains(w), "{w}: {err}");
        }
        assert!(!out.exists());
    }
    // NaN and -inf are never sweep values
    for bad in ["nan", "-inf"] {
        refused(
            &text.replace("inf]", &format!("{bad}]")),
            "sweep.\"spring.*.ks\"[1]",
            &["sweep values must be finite numbers, inf or strings"],
        );
    }
}

/// The largest pivot ratio of the run of `integrator` on the chain at `ks` (summary.json's
/// `stats.condition_estimate`), None when null.
fn condition(dir: &Path, integrator: &str, ks: f64) -> Option<f64> {
    let out = dir.join(format!("c-{integrator}-{ks}"));
    let o = bin()
        .args(["run", dir.join("swing-chain.toml").to_str().unwrap()])
        .args(["--integrator", integrator, "--t-end", "0.2"])
        // the primal matrix M + h^2 K, whose conditioning the test measures (auto would step
        // these stiffnesses compliant)
        .args(["--formulation", "primal", "--set"])
        .arg(format!("spring.*.ks={ks:e}"))
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    s["stats"]["condition_estimate"].as_f64()
}

#[test]
fn condition_estimate_grows_like_h2_ks_over_m_on_the_chain() {
    let (dir, _) = setup("");
    let (h, m) = (1.0 / 30.0, 1e-3);
    for integrator in ["implicit-euler", "bdf2"] {
        let ks = [1e3, 1e4, 1e5, 1e6];
        let c: Vec<f64> = ks
            .iter()
            .map(|&k| condition(dir.path(), integrator, k).expect("the Newton matrix is factorized"))
            .collect();
        for (&k, &ci) in ks.iter().zip(&c) {
            let scale = h * h * k / m;
            assert!(ci >= 1.0, "{integrator} ks = {k}: {ci}");
            assert!(
                (0.1..=10.0).contains(&(ci / scale)),
                "{integrator} ks = {k}: condition estimate {ci} against h^2 ks / m = {scale}"
            );
        }
        let growth = c[3] / c[0];
        assert!(
            (100.0..=1e4).contains(&growth),
            "{integrator}: three decades of ks grow the estimate by {growth}"
        );
    }
    // nothing is factorized by an explicit method: null
    assert_eq!(condition(dir.path(), "symplectic-euler", 1e3), None);
}

#[test]
fn condition_estimate_follows_divergence_kind_in_results_csv() {
    let (dir, file) = setup(&SMALL.replace("NORM", "final-rms"));
    let out = dir.path().join("out");
    assert_eq!(experiment(&file, &out).0, 0);
    let mut r = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    // after them only the columns appended since (experiment::data::EXTRA), none moved
    let extra = stiffbench::experiment::data::EXTRA.len();
    let k = h.len() - extra;
    assert_eq!(&h[k - 2..k], ["divergence_kind", "condition_estimate"]);
    assert_eq!(&h[k..], stiffbench::experiment::data::EXTRA);
    for row in results(&out) {
        assert!(num(&row, "condition_estimate") >= 1.0, "{row:?}");
    }
}

#[test]
fn distance_to_the_rod_chain_shrinks_as_ks_grows() {
    // at h = 0.01 s the rod chain completes on every branch; the springs' stretch, and so the
    // distance, falls like 1/ks
    let (dir, file) = setup(
        r#"
scene = "swing-chain.toml"
integrators = ["implicit-euler", "bdf2"]
dt = [0.01]
t_end = 0.5
error_norm = "max-sampled"
[sweep]
"spring.*.ks" = [1e3, 1e4, 1e5, 1e6]
[reference]
scene = "swing-rods.toml"
integrator = "same"
"#,
    );
    let out = dir.path().join("out");
    let (code, err) = experiment(&file, &out);
    assert_eq!(code, 0, "{err}");
    let rows = results(&out);
    for name in ["implicit-euler", "bdf2"] {
        let e: Vec<f64> = rows
            .iter()
            .filter(|r| r["integrator"] == name)
            .map(|r| num(r, "error"))
            .collect();
        assert_eq!(e.len(), 4);
        for w in e.windows(2) {
            let ratio = w[0] / w[1];
            assert!((5.0..=20.0).contains(&ratio), "{name}: {e:?}");
        }
        assert!(e[3] < 1e-5, "{name}: {e:?}");
    }
}

/// Whether the scene takes `formulation` on a spring (the compliant formulation, issue 11 item 2).
fn compliant_formulation_available() -> bool {
    let dir = tempfile::tempdir().unwrap();
    bin()
        .args([
            "run",
            repo()
                .join("experiments/scenes/swing-chain.toml")
                .to_str()
                .unwrap(),
        ])
        .args(["--t-end", "0.04", "--set", "spring.*.formulation=\"compliant\""])
        .args(["--out", dir.path().join("o").to_str().unwrap()])
        .output()
        .unwrap()
        .status
        .success()
}

#[test]
fn spring_chain_at_1e12_moves_as_the_rod_chain() {
    if !compliant_formulation_available() {
        eprintln!(
            "SKIPPED spring_chain_at_1e12_moves_as_the_rod_chain: needs the compliant formulation (spring.*.formulation)"
        );
        return;
    }
    let (dir, file) = setup(
        r#"
scene = "swing-chain.toml"
integrators = ["implicit-euler", "bdf2"]
dt = [0.03333333333333333]
t_end = 2.0
error_norm = "max-sampled"
[sweep]
"spring.*.ks" = [1e12]
"spring.*.formulation" = ["compliant"]
[reference]
scene = "swing-rods.toml"
integrator = "same"
"#,
    );
    let out = dir.path().join("out");
    let (code, err) = experiment(&file, &out);
    assert_eq!(code, 0, "{err}");
    for row in results(&out) {
        assert_eq!(row["status"], "completed", "{row:?}");
        assert!(num(&row, "error") <= 1e-3, "{row:?}");
    }
}

#[test]
fn the_shipped_ladders_run_and_write_their_plots() {
    let dir = tempfile::tempdir().unwrap();
    for (name, curves) in [("stiffness-ladder", 4), ("stiffness-ladder-cloth", 4)] {
        let out = dir.path().join(name);
        let (code, err) = experiment(&repo().join(format!("experiments/{name}.toml")), &out);
        assert_eq!(code, 0, "{name}: {err}");
        for svg in stiffbench::experiment::report_ladder::PLOTS {
            let text = std::fs::read_to_string(out.join(svg)).unwrap();
            assert!(text.starts_with("<svg") || text.contains("<svg"), "{name} {svg}");
            assert!(!text.contains("the plot failed"), "{name} {svg}");
        }
        let iterations = std::fs::read_to_string(out.join("ladder_iterations.svg")).unwrap();
        for integrator in ["implicit-euler", "bdf2", "implicit-midpoint"] {
            assert!(
                iterations.contains(integrator),
                "{name}: legend lacks {integrator}"
            );
        }
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(report.contains("## The stiffness ladder"), "{name}");
        assert!(report.contains("![iterations against stiffness](ladder_iterations.svg)"));
        let lines = report
            .lines()
            .filter(|l| l.starts_with("| implicit-") || l.starts_with("| bdf2"))
            .count();
        assert!(lines >= curves, "{name}: {lines} table lines");
        // the ladder's low rung completes under implicit Euler at about 4 Newton iterations a step
        let rows = results(&out);
        let first = &rows[0];
        assert_eq!(first["integrator"], "implicit-euler");
        assert_eq!(first["status"], "completed", "{first:?}");
        assert!(
            num(first, "newton_iterations") / num(first, "steps") <= 15.0,
            "{first:?}"
        );
    }
}
