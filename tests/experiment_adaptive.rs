//! Experiments with adaptive integrators (tested with rk45, so that they hold for every
//! integrator whose `IntegratorInfo.adaptive` is true): CVODE-named statistics in summary.json and
//! results.csv, tolerance sweeps, timed repeats and their verdicts, `--cost nfe`, the further error
//! norms, `[reference] file` and the P2 stiff chain against the peers' stored reference.

use std::path::{Path, PathBuf};
use stiffbench::experiment::{self, spec::Cost, RunOptions, Spec};
use stiffbench::integrate::IntegratorKind;
use stiffbench::run::{simulate, CvodeStats, RunConfig};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn quiet(out: &Path) -> RunOptions {
    RunOptions {
        out: Some(out.to_path_buf()),
        jobs: Some(2),
        shard: None,
        quiet: true,
    }
}

/// results.csv as a list of column-name -> cell maps.
fn rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(dir.join("results.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            h.iter().cloned().zip(rec.iter().map(str::to_string)).collect()
        })
        .collect()
}

fn num(r: &std::collections::HashMap<String, String>, k: &str) -> f64 {
    r[k].parse().unwrap_or_else(|_| panic!("{k}: {:?}", r[k]))
}

/// Writes the damped oscillator scene (m = 1, ks = 1, kd = 0.1, x0 = 1) beside an experiment.
fn oscillator(dir: &Path) {
    std::fs::write(
        dir.join("osc.toml"),
        "dim = 2\n[[particle]]\nx = [1.0, 0.0]\nmass = 1.0\n[[spring]]\na = 0\nanchor = [0.0, 0.0]\nks = 1.0\nkd = 0.1\nrest = 0.0\n",
    )
    .unwrap();
}

/// The tests of this file run their experiments one at a time: timed runs must not share a core
/// with another test's runs (the harness runs tests on parallel threads).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn run_text(dir: &Path, text: &str, out: &str) -> PathBuf {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let file = dir.join("exp.toml");
    std::fs::write(&file, text).unwrap();
    experiment::run_text(text, &file, &quiet(&dir.join(out))).unwrap()
}

fn parse_err(text: &str) -> String {
    Spec::parse(text, Path::new("x.toml")).unwrap_err().to_string()
}

#[test]
fn cvode_names_map_the_counters_and_appear_for_adaptive_runs_only() {
    let sc = stiffbench::scene::load(&repo().join("experiments/scenes/p2-chain.toml"), &[]).unwrap();
    let mut cfg = RunConfig::new("rk45", 0.01, 0.2);
    cfg.opts.rtol = 1e-6;
    cfg.opts.atol = 1e-6;
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let s = &o.summary.stats;
    let c = o.summary.cvode.expect("rk45 is adaptive");
    assert_eq!(c, CvodeStats::of(s));
    assert_eq!(
        (c.nst, c.nfe, c.netf),
        (s.accepted_steps, s.force_evals, s.error_test_failures)
    );
    // Dormand-Prince with FSAL: 6 evaluations an accepted or rejected step, plus the first
    assert!(c.nst > 100, "{c:?}");
    assert!(
        c.nfe >= 6 * c.nst && c.nfe <= 6 * (c.nst + s.rejected_steps) + 8,
        "{c:?}"
    );
    assert!(c.nsetups <= c.nni);
    let json = serde_json::to_value(&o.summary).unwrap();
    assert_eq!(json["cvode"]["nfe"], serde_json::json!(c.nfe));
    assert_eq!(json["cvode"]["nst"], serde_json::json!(c.nst));
    let fixed = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("implicit-euler", 0.01, 0.05),
    );
    assert!(fixed.summary.cvode.is_none());
    assert!(serde_json::to_value(&fixed.summary).unwrap()["cvode"].is_null());
}

#[test]
fn tolerance_sweep_runs_adaptive_integrators_once_per_rtol_beside_the_dt_curves() {
    let tmp = tempfile::tempdir().unwrap();
    oscillator(tmp.path());
    let text = "scene = \"osc.toml\"\nintegrators = [\"rk4\", \"rk45\"]\ndt = [1.0, 0.5]\nt_end = 10.0\n\
                rtol = [1e-4, 1e-6, 1e-8]\natol = 1e-10\n[reference]\nclosed_form = \"damped-oscillator\"\n";
    let out = run_text(tmp.path(), text, "out");
    let r = rows(&out);
    // rk4 once per dt, rk45 once per tolerance (at the largest dt as output interval)
    let names: Vec<(&str, &str, &str)> = r
        .iter()
        .map(|x| (x["integrator"].as_str(), x["dt"].as_str(), x["rtol"].as_str()))
        .collect();
    assert_eq!(
        names,
        [
            ("rk4", "1", ""),
            ("rk4", "0.5", ""),
            ("rk45", "1", "0.0001"),
            ("rk45", "1", "0.000001"),
            ("rk45", "1", "0.00000001")
        ]
    );
    let rk45: Vec<_> = r.iter().filter(|x| x["integrator"] == "rk45").collect();
    for x in &rk45 {
        assert_eq!(x["atol"], "0.0000000001");
        assert_eq!(x["nfe"], x["force_evals"]);
        assert_eq!(x["nst"], x["accepted_steps"]);
    }
    // the error falls with the tolerance (about proportionally) and stays within 100 rtol
    let e: Vec<f64> = rk45.iter().map(|x| num(x, "error")).collect();
    assert!(e[0] > 10.0 * e[1] && e[1] > 10.0 * e[2], "{e:?}");
    for (x, tol) in e.iter().zip([1e-4, 1e-6, 1e-8]) {
        assert!(*x < 100.0 * tol, "{e:?}");
    }
    // error_max >= rms in 2D for one particle: |dx|max >= |d|/sqrt(2); error_v against the closed form
    for x in &r {
        let (rms, max, ev) = (num(x, "error"), num(x, "error_max"), num(x, "error_v"));
        assert!(
            max <= rms * (1.0 + 1e-12) && max >= rms / 2f64.sqrt() * (1.0 - 1e-12),
            "{rms} {max}"
        );
        assert!(ev > 0.0 && ev < 1.0);
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("tolerances rtol = 0.0001, 0.000001, 1.0000e-8"),
        "{report}"
    );
    assert!(report.contains("tolerance proportionality (slope of log error against log rtol"));
    assert!(report.contains("`error_max`"));
    // the rk45 curve of the diagram is drawn through its tolerances
    let svg = std::fs::read_to_string(out.join("work_precision.svg")).unwrap();
    assert!(svg.contains("rk45 (rtol sweep)"));
    // merge reads the appended columns back
    let merged = tmp.path().join("merged");
    experiment::merge(std::slice::from_ref(&out), &merged).unwrap();
    assert_eq!(rows(&merged).len(), 5);
    assert_eq!(rows(&merged)[3]["rtol"], "0.000001");
}

#[test]
fn bad_tolerance_repeat_and_cost_keys_name_the_key() {
    let base = "scene = \"s.toml\"\nintegrators = [\"rk45\"]\ndt = [0.1]\n";
    assert_eq!(
        parse_err(&format!("{base}rtol = [1e-3, 1e-5]\natol = [1e-6]\n")),
        "x.toml: atol: a list of absolute tolerances needs one for each rtol: 1 for 2 rtol"
    );
    assert_eq!(
        parse_err(&format!("{base}rtol = [1e-3, -1e-5]\n")),
        "x.toml: rtol[1]: must be a finite number > 0, found -0.00001"
    );
    assert_eq!(
        parse_err(&format!("{base}rtol = [1e-3, 1e-3]\n")),
        "x.toml: rtol[1]: 0.001 is listed twice"
    );
    assert_eq!(
        parse_err(&format!("{base}repeats = 0\n")),
        "x.toml: repeats: expected an integer from 1 to 1000, found 0"
    );
    assert_eq!(
        parse_err(&format!("{base}[plot]\ncost = \"flops\"\n")),
        "x.toml: plot.cost: expected \"wall\" or \"nfe\", found \"flops\""
    );
    assert_eq!(
        parse_err(&format!("{base}error_norm = \"max-sampled\"\n[reference]\nfile = \"r.txt\"\n")),
        "x.toml: error_norm: a stored reference (`reference.file`) holds the state at t_end only: \"max-sampled\" needs a reference run or a closed form"
    );
    assert_eq!(
        parse_err(&format!("{base}[reference]\nfile = \"r.txt\"\nrtol = 1e-9\n")),
        "x.toml: reference.rtol: not allowed with `file`"
    );
    let s = Spec::parse(
        &format!("{base}rtol = 1e-7\nrepeats = 5\n[plot]\ncost = \"nfe\"\n"),
        Path::new("x.toml"),
    )
    .unwrap();
    assert_eq!(
        (s.rtol, s.rtols.len(), s.repeats, s.plot.cost),
        (Some(1e-7), 0, Some(5), Cost::Nfe)
    );
}

#[test]
fn every_adaptive_integrator_is_accepted_as_a_reference_by_tolerance() {
    let base = "scene = \"s.toml\"\nintegrators = [\"rk4\"]\ndt = [0.1]\n";
    let mut adaptive = 0;
    for k in IntegratorKind::ALL {
        let name = k.name();
        let text = format!("{base}[reference]\nintegrator = \"{name}\"\nrtol = 1e-12\n");
        if k.info().adaptive {
            adaptive += 1;
            let s = Spec::parse(&text, Path::new("x.toml")).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(matches!(s.reference, experiment::Reference::Run { rtol: Some(r), .. } if r == 1e-12));
        } else {
            assert_eq!(
                parse_err(&text),
                format!("x.toml: reference.dt: missing (required): the fixed step of the {name} reference")
            );
        }
    }
    assert!(adaptive >= 1, "rk45 at least");
}

/// The verdict lines of a report (the findings that name no measured number).
fn verdicts(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("report.md"))
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("- Verdict"))
        .map(str::to_string)
        .collect()
}

#[test]
fn a_repeated_experiment_gives_the_same_verdicts() {
    let tmp = tempfile::tempdir().unwrap();
    oscillator(tmp.path());
    // at error <= 1e-3 m: explicit-euler needs its smallest step (many times the work of rk4),
    // velocity-verlet and rk4 differ by a few times
    let text = "scene = \"osc.toml\"\nintegrators = [\"rk4\", \"explicit-euler\", \"velocity-verlet\"]\n\
                dt = [0.1, 0.01, 0.0001]\nt_end = 5.0\nrepeats = 5\n\
                [reference]\nclosed_form = \"damped-oscillator\"\n[plot]\ntarget_error = 1e-3\n";
    let a = run_text(tmp.path(), text, "a");
    let b = run_text(tmp.path(), text, "b");
    let (va, vb) = (verdicts(&a), verdicts(&b));
    assert_eq!(va.len(), 1, "{va:?}");
    assert_eq!(va, vb);
    assert!(
        va[0].starts_with("- Verdict at error ≤ 1.000e-3 m (wall time, 5 repeats): rk4 is "),
        "{va:?}"
    );
    assert!(va[0].contains("explicit-euler"), "{va:?}");
    // the timed repeats ran one at a time and their spread holds the median
    for x in rows(&a) {
        assert_eq!((x["repeats"].as_str(), x["timing"].as_str()), ("5", "serial"));
        let (w, lo, hi) = (num(&x, "wall_s"), num(&x, "wall_s_min"), num(&x, "wall_s_max"));
        assert!(lo <= w && w <= hi, "{lo} {w} {hi}");
    }
    // counted in force evaluations, the verdict is exact: rk4 at dt = 0.1 (4 x 50) against
    // explicit-euler at 1e-4 (50000) and velocity-verlet at 0.01 (501)
    let file = tmp.path().join("exp.toml");
    let opts = quiet(&tmp.path().join("nfe"));
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = experiment::run_text_cost(text, &file, &opts, false, Some(Cost::Nfe)).unwrap();
    assert_eq!(
        verdicts(&out),
        ["- Verdict at error ≤ 1.000e-3 m (force evaluations): rk4 is at least 2 times fewer force evaluations than velocity-verlet, at least 100 times fewer force evaluations than explicit-euler."]
    );
    let svg = std::fs::read_to_string(out.join("work_precision.svg")).unwrap();
    assert!(svg.contains("force evaluations"));
}

#[test]
fn overlapping_spreads_are_within_noise() {
    use stiffbench::experiment::report::{verdict, CostPoint};
    let p = |name: &str, lo: f64, hi: f64| CostPoint {
        integrator: name.into(),
        cost: 0.5 * (lo + hi),
        spread: (lo, hi),
        nfe: 1,
        wall_s: 0.5 * (lo + hi),
        dt: 0.1,
        rtol: None,
    };
    assert_eq!(
        verdict(&p("a", 1.0, 1.3), &p("b", 1.2, 1.4), Cost::Wall),
        "within noise of b"
    );
    // apart, but by less than 1.25
    assert_eq!(
        verdict(&p("a", 1.0, 1.1), &p("b", 1.2, 1.4), Cost::Wall),
        "within noise of b"
    );
    assert_eq!(
        verdict(&p("a", 1.0, 1.1), &p("b", 1.5, 1.6), Cost::Wall),
        "faster than b"
    );
    assert_eq!(
        verdict(&p("a", 1.0, 1.1), &p("b", 2.3, 3.0), Cost::Wall),
        "at least 2 times faster than b"
    );
    assert_eq!(
        verdict(&p("a", 1.0, 1.0), &p("b", 9.9, 12.0), Cost::Wall),
        "at least 2 times faster than b"
    );
    assert_eq!(
        verdict(&p("a", 1.0, 1.0), &p("b", 150.0, 160.0), Cost::Wall),
        "at least 100 times faster than b"
    );
    // counts have no noise: 1.1 times fewer is fewer
    assert_eq!(
        verdict(&p("a", 1.0, 1.0), &p("b", 1.1, 1.1), Cost::Nfe),
        "fewer force evaluations than b"
    );
}

#[test]
fn p2_chain_matches_the_peers_reference_and_is_measured_against_it() {
    // rk45 at rtol = atol = 1e-10: the tip at t = 1 s as the README gives it
    let sc = stiffbench::scene::load(&repo().join("experiments/scenes/p2-chain.toml"), &[]).unwrap();
    assert_eq!(sc.system.nv(), 42);
    let mut cfg = RunConfig::new("rk45", 0.01, 1.0);
    cfg.opts.rtol = 1e-10;
    cfg.opts.atol = 1e-10;
    cfg.every = cfg.n_steps();
    let o = {
        let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        simulate(&sc.system, sc.state.clone(), &cfg)
    };
    let x = &o.state.x;
    assert!(
        (x[40] + 0.50412385).abs() < 5e-9 && (x[41] + 2.06858956).abs() < 5e-9,
        "{:?}",
        &x[40..42]
    );
    // every position and velocity against the stored reference
    let text =
        std::fs::read_to_string(repo().join("benches/peers/results/stiff_chain_reference.txt")).unwrap();
    let r: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.trim().parse().unwrap())
        .collect();
    assert_eq!(r.len(), 80);
    let ex = (0..40).map(|k| (x[2 + k] - r[k]).abs()).fold(0.0, f64::max);
    let ev = (0..40)
        .map(|k| (o.state.v[2 + k] - r[40 + k]).abs())
        .fold(0.0, f64::max);
    assert!(ex < 1e-8 && ev < 1e-6, "{ex} {ev}");
    // the experiment's `[reference] file` measures the same largest error
    let tmp = tempfile::tempdir().unwrap();
    let exp = format!(
        "scene = \"{}\"\nintegrators = [\"rk45\"]\ndt = [0.01]\nt_end = 1.0\nrtol = [1e-10]\natol = [1e-10]\n[reference]\nfile = \"{}\"\n",
        repo().join("experiments/scenes/p2-chain.toml").display(),
        repo().join("benches/peers/results/stiff_chain_reference.txt").display()
    );
    let out = run_text(tmp.path(), &exp, "out");
    let row = &rows(&out)[0];
    assert!(
        (num(row, "error_max") - ex).abs() < 1e-15,
        "{} {ex}",
        row["error_max"]
    );
    assert!(num(row, "error_v") > 0.0 && num(row, "error_v") < 1e-6);
    // E(0) is zero up to round-off (released at the anchor's height): no relative energy verdict
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!report.contains("of E(0)"), "{report}");
    assert!(!report.contains("clipped"), "{report}");
}

#[test]
fn a_bad_reference_file_is_bad_input_naming_the_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    oscillator(tmp.path());
    std::fs::write(tmp.path().join("r.txt"), "# x y\n1.0\n2.0\n3.0\n").unwrap();
    let text = "scene = \"osc.toml\"\nintegrators = [\"rk45\"]\ndt = [0.1]\nt_end = 1.0\n[reference]\nfile = \"r.txt\"\n";
    let file = tmp.path().join("exp.toml");
    let out = tmp.path().join("out");
    let e = experiment::run_text(text, &file, &quiet(&out)).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(
        e.to_string().ends_with(
            "exp.toml: reference.file: r.txt: holds 3 numbers; the scene's 1 moving particles need 2 (positions) or 4 (positions and velocities)"
        ),
        "{e}"
    );
    assert!(!out.exists());
    std::fs::write(tmp.path().join("r.txt"), "1.0\nnope\n").unwrap();
    let e = experiment::run_text(text, &file, &quiet(&out)).unwrap_err();
    assert!(
        e.to_string()
            .ends_with("reference.file: r.txt: line 2: not a number: \"nope\""),
        "{e}"
    );
}

#[test]
fn cost_flag_of_the_command_line_is_checked_and_applied() {
    let tmp = tempfile::tempdir().unwrap();
    oscillator(tmp.path());
    let file = tmp.path().join("exp.toml");
    std::fs::write(
        &file,
        "scene = \"osc.toml\"\nintegrators = [\"rk4\", \"rk45\"]\ndt = [0.5]\nt_end = 2.0\n[reference]\nclosed_form = \"damped-oscillator\"\n",
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_stiffbench");
    let out = tmp.path().join("out");
    let bad = std::process::Command::new(exe)
        .args([
            "experiment",
            file.to_str().unwrap(),
            "--cost",
            "flops",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr)
        .contains("exp.toml: --cost: expected wall or nfe, found 'flops'"));
    assert!(!out.exists());
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let ok = std::process::Command::new(exe)
        .args([
            "experiment",
            file.to_str().unwrap(),
            "--cost",
            "nfe",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("cost: force evaluations (nfe)"), "{report}");
    let meta = std::fs::read_to_string(out.join("meta.json")).unwrap();
    assert!(meta.contains("\"cost\": \"nfe\""), "{meta}");
    // merge keeps the cost of the runs
    let merged = tmp.path().join("merged");
    experiment::merge(std::slice::from_ref(&out), &merged).unwrap();
    let report = std::fs::read_to_string(merged.join("report.md")).unwrap();
    assert!(report.contains("cost: force evaluations (nfe)"));
}
