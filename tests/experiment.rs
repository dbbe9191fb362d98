//! End-to-end tests of experiments: expansion, results.csv, report and plots, shards and merge,
//! thread-count independence, the stability frontier, diverging sweeps and bad input.
//!
//! `cargo test --release --test experiment -- --ignored regenerate` regenerates docs/results/.

use std::path::{Path, PathBuf};
use stiffbench::experiment::{self, ExperimentError, RunOptions};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Regenerates docs/results/<name>/ from the shipped experiments (slow: run on demand).
#[test]
#[ignore]
fn regenerate() {
    let only = std::env::var("STIFFBENCH_ONLY").ok();
    for name in [
        "energy-laws",
        "stability-frontier",
        "work-precision",
        "long-run-energy",
        "damping",
    ] {
        if only.as_deref().is_some_and(|o| !o.split(',').any(|x| x == name)) {
            continue;
        }
        let file = repo().join("experiments").join(format!("{name}.toml"));
        let out = repo().join("docs/results").join(name);
        let t = std::time::Instant::now();
        let text = std::fs::read_to_string(&file).unwrap();
        // name the file relative to the repository in the report
        let rel = Path::new("experiments").join(format!("{name}.toml"));
        let _cwd = std::env::set_current_dir(repo());
        experiment::run_text(
            &text,
            &rel,
            &RunOptions {
                out: Some(out),
                jobs: None,
                shard: None,
                quiet: false,
            },
        )
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!("{name}: {:.1} s", t.elapsed().as_secs_f64());
    }
}

#[test]
#[ignore]
fn showcase_runs() {
    let dir = tempfile::tempdir().unwrap();
    let t = std::time::Instant::now();
    stiffbench::showcase::run(&dir.path().join("showcase")).unwrap();
    eprintln!("showcase: {:.1} s", t.elapsed().as_secs_f64());
    assert!(dir.path().join("showcase/report.md").exists());
}

const OSC: &str = r#"
dim = 2
[[particle]]
x = [1.0, 0.0]
mass = 1.0
[[spring]]
a = 0
anchor = [0.0, 0.0]
ks = 1.0
rest = 0.0
"#;

/// Writes the oscillator scene and an experiment into a fresh folder; returns (folder, file).
fn setup(experiment: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("scenes")).unwrap();
    std::fs::write(dir.path().join("scenes/osc.toml"), OSC).unwrap();
    let file = dir.path().join("exp.toml");
    std::fs::write(&file, experiment).unwrap();
    (dir, file)
}

fn quiet(out: &Path, jobs: Option<usize>, shard: Option<(usize, usize)>) -> RunOptions {
    RunOptions {
        out: Some(out.to_path_buf()),
        jobs,
        shard,
        quiet: true,
    }
}

fn run(file: &Path, out: &Path, jobs: Option<usize>, shard: Option<(usize, usize)>) -> PathBuf {
    let text = std::fs::read_to_string(file).unwrap();
    experiment::run_text(&text, file, &quiet(out, jobs, shard)).unwrap()
}

/// results.csv as (header, rows).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().iter().map(|s| s.to_string()).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(|s| s.to_string()).collect())
        .collect();
    (h, rows)
}

/// The rows without the measured times.
fn without_times(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let (h, rows) = read_csv(path);
    // the measured times and how they were taken (serial or parallel: the thread count)
    let timed: Vec<usize> = ["wall_s", "wall_s_min", "wall_s_max", "timing", "wall_per_nfe_us"]
        .iter()
        .map(|c| h.iter().position(|x| x == c).unwrap())
        .collect();
    (
        h.clone(),
        rows.into_iter()
            .map(|mut r| {
                for &w in &timed {
                    r[w] = String::new();
                }
                r
            })
            .collect(),
    )
}

fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let p: Vec<(f64, f64)> = points.iter().map(|(x, y)| (x.ln(), y.ln())).collect();
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n;
    let my = p.iter().map(|q| q.1).sum::<f64>() / n;
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let sxx: f64 = p.iter().map(|q| (q.0 - mx) * (q.0 - mx)).sum();
    sxy / sxx
}

const SMALL: &str = r#"
scene = "scenes/osc.toml"
integrators = ["symplectic-euler", "velocity-verlet", "rk4"]
dt = [0.1, 0.05, 0.025]
t_end = 2.0
[reference]
closed_form = "harmonic-oscillator"
"#;

#[test]
fn end_to_end_small() {
    let (dir, file) = setup(SMALL);
    let out = run(&file, &dir.path().join("out"), Some(2), None);
    let (h, rows) = read_csv(&out.join("results.csv"));
    assert_eq!(
        &h[..8],
        &[
            "integrator",
            "dt",
            "status",
            "steps",
            "wall_s",
            "error",
            "energy_max_rel_drift",
            "max_constraint_violation"
        ]
    );
    for c in [
        "force_evals",
        "newton_iterations",
        "linear_solves",
        "factorizations",
        "rejected_steps",
        "reason",
        "run_index",
    ] {
        assert!(h.iter().any(|x| x == c), "missing column {c}");
    }
    assert_eq!(rows.len(), 9);
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for (name, nominal) in [("symplectic-euler", 1.0), ("velocity-verlet", 2.0), ("rk4", 4.0)] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r[col("integrator")] == name)
            .map(|r| (r[col("dt")].parse().unwrap(), r[col("error")].parse().unwrap()))
            .collect();
        assert_eq!(pts.len(), 3);
        let p = slope(&pts);
        assert!((p - nominal).abs() < 0.3, "{name}: observed order {p}");
        // the report shows the same observed order
        let line = report
            .lines()
            .find(|l| l.starts_with(&format!("| {name} | ")))
            .unwrap();
        assert!(line.contains(&format!("{p:.2}")), "{line} vs {p:.2}");
    }
    assert!(report.contains("final-rms"));
    for f in [
        "report.md",
        "work_precision.svg",
        "error_vs_h.svg",
        "energy.svg",
        "results.csv",
        "meta.json",
    ] {
        let m = std::fs::metadata(out.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(m.len() > 100, "{f} is nearly empty");
    }
    let svg = std::fs::read_to_string(out.join("work_precision.svg")).unwrap();
    assert!(svg.contains("wall time") && svg.contains("velocity-verlet"));
}

const SWEPT: &str = r#"
scene = "scenes/osc.toml"
integrators = ["explicit-euler", "symplectic-euler", "implicit-euler", "rk4"]
dt = [0.5, 0.1, 0.05]
t_end = 3.0
[sweep]
"spring.*.ks" = [1.0, 30.0]
[reference]
integrator = "rk45"
rtol = 1e-10
[stability]
periods = 10
h_max = 1.0
tolerance = 1e-2
"#;

#[test]
fn shards_merge_to_the_unsharded_run() {
    let (dir, file) = setup(SWEPT);
    let whole = run(&file, &dir.path().join("whole"), Some(2), None);
    let s0 = run(&file, &dir.path().join("s0"), Some(1), Some((0, 2)));
    let s1 = run(&file, &dir.path().join("s1"), Some(1), Some((1, 2)));
    assert!(!s0.join("report.md").exists());
    let merged = dir.path().join("merged");
    experiment::merge(&[s1.clone(), s0.clone()], &merged).unwrap();
    assert_eq!(
        without_times(&whole.join("results.csv")),
        without_times(&merged.join("results.csv"))
    );
    assert_eq!(
        read_csv(&whole.join("stability.csv")),
        read_csv(&merged.join("stability.csv"))
    );
    let (h, rows) = read_csv(&merged.join("results.csv"));
    assert_eq!(rows.len(), 2 * 4 * 3);
    assert!(h.iter().any(|c| c == "spring.*.ks"));
    assert!(merged.join("report.md").exists() && merged.join("stability.svg").exists());
    // a missing shard is refused
    let e = experiment::merge(&[s0], &dir.path().join("bad")).unwrap_err();
    assert!(matches!(e, ExperimentError::Input(_)), "{e}");
    assert!(!dir.path().join("bad").exists());
}

#[test]
fn thread_count_does_not_change_results() {
    let (dir, file) = setup(SWEPT);
    let a = run(&file, &dir.path().join("a"), Some(1), None);
    let b = run(&file, &dir.path().join("b"), Some(2), None);
    assert_eq!(
        without_times(&a.join("results.csv")),
        without_times(&b.join("results.csv"))
    );
    assert_eq!(
        read_csv(&a.join("stability.csv")),
        read_csv(&b.join("stability.csv"))
    );
}

#[test]
fn stability_frontier_of_symplectic_euler_is_two_over_omega() {
    let exp = r#"
scene = "scenes/osc.toml"
integrators = ["symplectic-euler"]
[sweep]
"spring.*.ks" = [1.0, 100.0, 1e4]
[stability]
periods = 20
h_min = 1e-6
h_max = 10.0
tolerance = 1e-4
"#;
    let (dir, file) = setup(exp);
    let out = run(&file, &dir.path().join("out"), Some(2), None);
    let (h, rows) = read_csv(&out.join("stability.csv"));
    assert_eq!(
        &h[..5],
        &["integrator", "stiffness", "omega", "h_max_stable", "h_omega"]
    );
    assert_eq!(rows.len(), 3);
    for r in &rows {
        let ks: f64 = r[1].parse().unwrap();
        let omega: f64 = r[2].parse().unwrap();
        let hmax: f64 = r[3].parse().unwrap();
        assert!((omega - ks.sqrt()).abs() < 1e-9 * omega);
        let rel = (hmax * omega / 2.0 - 1.0).abs();
        assert!(rel < 0.01, "ks = {ks}: h_max = {hmax}, 2/omega = {}", 2.0 / omega);
    }
    assert!(std::fs::metadata(out.join("stability.svg")).unwrap().len() > 100);
}

#[test]
fn a_sweep_with_diverging_runs_completes() {
    let exp = r#"
scene = "scenes/osc.toml"
integrators = ["explicit-euler", "symplectic-euler", "velocity-verlet"]
dt = [3.0, 0.5, 0.1]
t_end = 30.0
[sweep]
"spring.*.ks" = [1.0, 100.0]
[reference]
closed_form = "harmonic-oscillator"
"#;
    let (dir, file) = setup(exp);
    let out = run(&file, &dir.path().join("out"), Some(2), None);
    let (h, rows) = read_csv(&out.join("results.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    assert_eq!(rows.len(), 18);
    let diverged: Vec<&Vec<String>> = rows.iter().filter(|r| r[col("status")] == "diverged").collect();
    assert!(diverged.len() >= 3, "expected diverged runs");
    for r in &diverged {
        assert_eq!(r[col("error")], "", "a diverged run has no error");
        assert!(!r[col("reason")].is_empty());
    }
    for r in rows.iter().filter(|r| r[col("status")] == "completed") {
        assert!(r[col("error")].parse::<f64>().is_ok());
    }
    assert!(out.join("report.md").exists());
}

fn input_error(exp: &str, want: &[&str]) {
    let (dir, file) = setup(exp);
    let out = dir.path().join("out");
    let text = std::fs::read_to_string(&file).unwrap();
    let e = experiment::run_text(&text, &file, &quiet(&out, None, None)).unwrap_err();
    let msg = match &e {
        ExperimentError::Input(m) => m.clone(),
        other => panic!("expected bad input, got {other:?}"),
    };
    assert!(msg.contains("exp.toml"), "message does not name the file: {msg}");
    for w in want {
        assert!(msg.contains(w), "message does not name {w}: {msg}");
    }
    assert!(!out.exists(), "bad input wrote {}", out.display());
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn bad_input_names_file_and_key() {
    input_error(&format!("{SMALL}\nspeed = 3\n"), &["speed", "unknown key"]);
    input_error(&SMALL.replace("\"rk4\"", "\"rk5\""), &["integrators[2]", "rk5"]);
    input_error(
        &SMALL.replace("dt = [0.1, 0.05, 0.025]", "dt = [0.1, -1.0]"),
        &["dt[1]"],
    );
    input_error(
        &format!("{SMALL}\n[sweep]\n\"spring.*.kss\" = [1.0]\n"),
        &["spring", "kss"],
    );
    input_error(
        &format!("{SMALL}\n[sweep]\n\"spring.*.ks\" = [-1.0]\n"),
        &["spring[0].ks"],
    );
    input_error(
        &SMALL.replace("harmonic-oscillator", "pendulum"),
        &["reference.closed_form"],
    );
    input_error(&SMALL.replace("scenes/osc.toml", "scenes/none.toml"), &["scene"]);
    input_error(
        &format!("{SMALL}\n[stability]\nperiods = 5\n"),
        &["stability.stiffness_key"],
    );
}

#[test]
fn png_plots_where_asked() {
    let (dir, file) = setup(&format!("{SMALL}\n[plot]\npng = true\n"));
    let out = run(&file, &dir.path().join("out"), Some(1), None);
    let svgs: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
        .collect();
    assert!(svgs.len() >= 2, "{svgs:?}");
    for svg in svgs {
        let png = svg.with_extension("png");
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (1060, 580));
        // not blank: plenty of non-white pixels (axes, text, lines)
        let dark = buf.chunks(3).filter(|p| p.iter().any(|&c| c < 200)).count();
        assert!(dark > 2000, "{}: {dark} dark pixels", png.display());
    }
    // without the option, no PNG
    let (dir2, file2) = setup(SMALL);
    let out2 = run(&file2, &dir2.path().join("out"), Some(1), None);
    assert!(!std::fs::read_dir(&out2).unwrap().any(|e| e
        .unwrap()
        .path()
        .extension()
        .is_some_and(|x| x == "png")));
}

const PENDULUM: &str = r#"
dim = 2
gravity = [0.0, -9.81]
[[particle]]
x = [0.04997916927067833, -0.9987502603949663]   # 0.05 rad from the vertical, L = 1 m
mass = 1.0
[[constraint]]
kind = "distance"
a = 0
anchor = [0.0, 0.0]
"#;

#[test]
fn small_angle_pendulum_closed_form() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("scenes")).unwrap();
    std::fs::write(dir.path().join("scenes/pend.toml"), PENDULUM).unwrap();
    let file = dir.path().join("exp.toml");
    std::fs::write(
        &file,
        r#"
scene = "scenes/pend.toml"
integrators = ["rk4", "velocity-verlet"]
dt = [0.02, 0.01, 0.005]
t_end = 4.0
[reference]
closed_form = "small-angle-pendulum"
"#,
    )
    .unwrap();
    let out = run(&file, &dir.path().join("out"), Some(1), None);
    let (h, rows) = read_csv(&out.join("results.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    for r in &rows {
        assert_eq!(r[col("status")], "completed");
        // the closed form is accurate to O(theta0^3) ~ 1e-4 of L: every run lands within 1e-3 m
        let e: f64 = r[col("error")].parse().unwrap();
        assert!(
            e < 1e-3,
            "{} dt {}: error {e}",
            r[col("integrator")],
            r[col("dt")]
        );
    }
    // the closed form's own frequency: 2 pi / T with T = 2 pi sqrt(L/g) (1 + theta0^2/16)
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("small-angle-pendulum"));
    // a spring in the scene is not a pendulum
    std::fs::write(
        dir.path().join("scenes/pend.toml"),
        format!("{PENDULUM}\n[[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 1.0\n"),
    )
    .unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    let e = experiment::run_text(&text, &file, &quiet(&dir.path().join("out2"), None, None)).unwrap_err();
    assert!(e.to_string().contains("spring"), "{e}");
}

#[test]
fn phase_norm_matches_the_modified_frequency_of_verlet() {
    // velocity Verlet on x'' = -x turns at cos(w h) = 1 - h^2/2: after t the phase lags by
    // (acos(1 - h^2/2)/h - 1) t (plus an O(h^2) distortion of its elliptic orbit, < 1.3e-3 rad here)
    let (dir, file) = setup(
        r#"
scene = "scenes/osc.toml"
integrators = ["velocity-verlet"]
dt = [0.1, 0.05]
t_end = 100.0
error_norm = "phase"
[reference]
closed_form = "harmonic-oscillator"
"#,
    );
    let out = run(&file, &dir.path().join("out"), Some(1), None);
    let (h, rows) = read_csv(&out.join("results.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    for r in &rows {
        let dt: f64 = r[col("dt")].parse().unwrap();
        let e: f64 = r[col("error")].parse().unwrap();
        let theory = ((1.0 - dt * dt / 2.0).acos() / dt - 1.0) * 100.0;
        assert!(
            (e - theory).abs() < 0.05 * theory,
            "dt {dt}: phase error {e} vs {theory}"
        );
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("`phase`"), "the report names the norm");
    // the phase norm needs an oscillating closed form
    let (dir2, file2) = setup(
        r#"
scene = "scenes/osc.toml"
integrators = ["rk4"]
dt = [0.1]
t_end = 1.0
error_norm = "phase"
[reference]
integrator = "rk45"
rtol = 1e-10
"#,
    );
    let text = std::fs::read_to_string(&file2).unwrap();
    let e = experiment::run_text(&text, &file2, &quiet(&dir2.path().join("out"), None, None)).unwrap_err();
    assert!(e.to_string().contains("error_norm"), "{e}");
}

/// Issue 10: docs/integrators.md promised `jacobian_evals`, `accepted_steps` and `cg_iterations`
/// in every run's statistics, but results.csv held only five of them. Every field of the summary's
/// `stats` is now a column, after the contract's columns, the swept keys and the older ones.
#[test]
fn results_csv_has_every_summary_statistic() {
    let (dir, file) = setup(
        r#"
scene = "scenes/osc.toml"
integrators = ["rk45", "implicit-euler", "symplectic-euler"]
dt = [0.1, 0.05]
t_end = 1.0
[reference]
closed_form = "harmonic-oscillator"
"#,
    );
    let out = run(&file, &dir.path().join("out"), Some(1), None);
    let (h, rows) = read_csv(&out.join("results.csv"));
    // the statistics as summary.json names them (serde), independently of how data.rs finds them
    let stats = serde_json::to_value(stiffbench::step::StepStats::default()).unwrap();
    let names: Vec<&String> = stats.as_object().unwrap().keys().collect();
    assert!(names.len() >= 11, "{names:?}");
    for n in names
        .iter()
        .filter(|n| !stiffbench::experiment::data::SUMMARY_ONLY.contains(&n.as_str()))
    {
        assert_eq!(h.iter().filter(|c| c == n).count(), 1, "column {n} once in {h:?}");
    }
    // the older columns keep their places: the new ones come after `t_reached`
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    for n in [
        "jacobian_evals",
        "cg_iterations",
        "accepted_steps",
        "qp_iterations",
    ] {
        assert!(col(n) > col("t_reached"), "{n} after the older columns");
    }
    assert_eq!(rows.len(), 6);
    let num = |r: &Vec<String>, n: &str| -> usize {
        r[col(n)].parse().unwrap_or_else(|_| panic!("{n}: {}", r[col(n)]))
    };
    for r in &rows {
        let steps = num(r, "steps");
        assert!(steps >= 10, "{steps}");
        match r[col("integrator")].as_str() {
            "rk45" => {
                // at least one accepted substep per output step; 6 stages each (FSAL saves one)
                assert!(num(r, "accepted_steps") >= steps, "{r:?}");
                assert!(num(r, "force_evals") >= 5 * num(r, "accepted_steps"), "{r:?}");
                assert_eq!(num(r, "jacobian_evals"), 0, "{r:?}");
            }
            "implicit-euler" => {
                assert!(num(r, "newton_iterations") >= steps, "{r:?}");
                assert!(num(r, "jacobian_evals") >= steps, "{r:?}");
                assert_eq!(num(r, "accepted_steps"), steps, "{r:?}");
                assert_eq!(num(r, "cg_iterations"), 0, "direct solver: {r:?}");
            }
            _ => {
                assert_eq!(num(r, "accepted_steps"), steps, "{r:?}");
                assert_eq!(num(r, "newton_iterations"), 0, "{r:?}");
                assert_eq!(num(r, "jacobian_evals"), 0, "{r:?}");
            }
        }
    }
}
