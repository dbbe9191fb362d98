//! Limits instead of crashes (issue 10): huge sizes, step counts and records are refused as bad
//! input (exit 2, naming the file and the key, nothing written); malformed `--set` keys, NaN sweep
//! values and tiny plane normals get clear answers; extreme swept values never lose the results of
//! an experiment to its plots.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use stiffbench::generate::{Chain, ClothGrid, Lattice, Size};
use stiffbench::run::{BudgetError, RunConfig};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stiffbench-limits-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scene(name: &str) -> PathBuf {
    Path::new(ROOT).join("experiments/scenes").join(name)
}

/// Runs the binary with `args`, killed after `secs` seconds (a hang fails the test, it does not
/// stall the suite); the memory limit is passed as a flag, never taken from the test machine.
fn stiffbench(args: &[&str], secs: u64) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(secs) {
            child.kill().unwrap();
            let out = child.wait_with_output().unwrap();
            panic!(
                "stiffbench {args:?} still running after {secs} s: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Asserts exit 2 with a message naming `key` (and containing every one of `words`); returns it.
fn refused(args: &[&str], key: &str, words: &[&str]) -> String {
    let out = stiffbench(args, 60);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(&format!(": {key}: ")),
        "{args:?} does not name {key}: {err}"
    );
    for w in words {
        assert!(err.contains(w), "{args:?}: no '{w}' in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn cloth_ny_i64_max_is_refused_not_a_capacity_overflow() {
    let s = scene("cloth-drape.toml");
    let s = s.to_str().unwrap();
    refused(
        &["check", s, "--set", "cloth.0.ny=9223372036854775807"],
        "cloth[0].ny",
        &["overflow"],
    );
}

#[test]
fn generators_over_the_memory_limit_are_refused_naming_the_key() {
    let s = scene("cloth-drape.toml");
    let s = s.to_str().unwrap();
    // 1e10 particles: about 31 TB by the estimate, far over 8 GB
    let err = refused(
        &[
            "check",
            s,
            "--max-memory",
            "8G",
            "--set",
            "cloth.0.nx=100000",
            "--set",
            "cloth.0.ny=100000",
        ],
        "cloth[0].ny",
        &["1.0e10 particles", "--max-memory"],
    );
    assert!(err.contains("TB"), "{err}");
    // products that wrap to 0 at 2^64 (2^32 x 2^32) are overflows, not empty cloths
    refused(
        &[
            "check",
            s,
            "--set",
            "cloth.0.nx=4294967296",
            "--set",
            "cloth.0.ny=4294967296",
        ],
        "cloth[0].ny",
        &["overflow"],
    );
    // the limit is the edge: 100 x 100 fits in 1 GB, 1000 x 1000 (3.1 GB estimated) does not
    let ok = stiffbench(
        &[
            "check",
            s,
            "--max-memory",
            "1G",
            "--set",
            "cloth.0.nx=100",
            "--set",
            "cloth.0.ny=100",
        ],
        60,
    );
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    refused(
        &[
            "check",
            s,
            "--max-memory",
            "1G",
            "--set",
            "cloth.0.nx=1000",
            "--set",
            "cloth.0.ny=1000",
        ],
        "cloth[0].ny",
        &["1.0e6 particles"],
    );
}

#[test]
fn chain_and_lattice_sizes_are_checked() {
    let d = tmp("gen");
    let chain = d.join("chain.toml");
    std::fs::write(
        &chain,
        "dim = 3\n[[chain]]\nn = 1000000000000\nstart = [0.0, 0.0, 0.0]\nspacing = 0.1\nmass = 1.0\nks = 100.0\n",
    )
    .unwrap();
    let c = chain.to_str().unwrap();
    refused(
        &["check", c, "--max-memory", "8G"],
        "chain[0].n",
        &["1.0e12 particles"],
    );
    // non-integer and negative sizes are clear errors
    refused(
        &["check", c, "--set", "chain.0.n=1e12"],
        "chain[0].n",
        &["whole number", "write it as an integer"],
    );
    refused(
        &["check", c, "--set", "chain.0.n=-4"],
        "chain[0].n",
        &["whole number >= 2, found -4"],
    );
    refused(
        &["check", c, "--set", "chain.0.n=2.5"],
        "chain[0].n",
        &["found 2.5"],
    );
    let lattice = d.join("lattice.toml");
    std::fs::write(
        &lattice,
        "dim = 3\n[[lattice]]\nn = [100000, 100000, 100000]\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\n",
    )
    .unwrap();
    let l = lattice.to_str().unwrap();
    refused(
        &["check", l, "--max-memory", "8G"],
        "lattice[0].n",
        &["1.0e15 particles"],
    );
    refused(
        &["check", l, "--set", "lattice.0.n=[4611686018427387904, 4, 2]"],
        "lattice[0].n",
        &["overflow"],
    );
    refused(
        &["check", l, "--set", "lattice.0.n=[3, 1.5, 3]"],
        "lattice[0].n[1]",
        &["found 1.5"],
    );
}

#[test]
fn generator_sizes_count_exactly_what_build_makes() {
    let mut g = ClothGrid::new(1.0, 1.0, 7, 5, 1.0);
    let s = g.build().unwrap();
    let size = g.size().unwrap();
    assert_eq!(size.particles, s.n_particles());
    assert_eq!(size.springs, s.springs.len());
    assert_eq!(size.triangles, s.triangles.len());
    g.bend = None;
    assert_eq!(g.size().unwrap().springs, g.build().unwrap().springs.len());
    let mut l = Lattice::new([4, 3, 5], [1.0, 1.0, 1.0], 1.0);
    l.bend = Some(Default::default());
    let s = l.build().unwrap();
    let size = l.size().unwrap();
    assert_eq!(
        (size.particles, size.springs, size.tetrahedra),
        (s.n_particles(), s.springs.len(), s.tetrahedra.len())
    );
    let mut c = Chain::new(9, &[0.0, 0.0, 0.0], &[0.0, 0.0, -1.0], 0.1, 1.0);
    c.bend = Some(Default::default());
    let s = c.build().unwrap();
    assert_eq!(c.size().unwrap().springs, s.springs.len());
    assert_eq!(c.size().unwrap().particles, 9);
    // the check itself: within and over a limit
    let one = Size {
        particles: 1000,
        ..Size::default()
    };
    assert!(Size::check(Some(one), "x", 0.0, 10_000_000).is_ok());
    assert!(Size::check(Some(one), "x", 0.0, 100_000).is_err());
    assert!(Size::check(None, "x", 0.0, u64::MAX)
        .unwrap_err()
        .contains("overflow"));
}

#[test]
fn obj_bend_springs_of_a_fan_on_one_edge_are_counted_before_they_are_made() {
    // k triangles sharing the edge (1, 2) make k(k-1)/2 bend springs: 3000 give 4.5e6
    let k = 3000;
    let mut text = String::from("v 0 0 0\nv 1 0 0\n");
    for i in 0..k {
        let a = i as f64 * 0.001;
        text += &format!("v 0.5 {} {}\n", a.cos(), a.sin());
    }
    for i in 0..k {
        text += &format!("f 1 2 {}\n", i + 3);
    }
    let d = tmp("obj");
    std::fs::write(d.join("fan.obj"), text).unwrap();
    let sc = d.join("fan.toml");
    std::fs::write(
        &sc,
        "dim = 3\n[[mesh]]\nfile = \"fan.obj\"\ndensity = 1.0\nstructural = { ks = 10.0 }\nbend = { ks = 1.0 }\n",
    )
    .unwrap();
    let s = sc.to_str().unwrap();
    refused(
        &["check", s, "--max-memory", "200M"],
        "mesh[0].file",
        &["4.5e6 springs"],
    );
    assert!(stiffbench(&["check", s, "--max-memory", "4G"], 60)
        .status
        .success());
}

#[test]
fn oscillator_t_end_1e6_dt_1e_6_is_refused_not_an_88_tb_reservation() {
    let out = tmp("steps");
    let o = out.join("run");
    let s = scene("oscillator.toml");
    let s = s.to_str().unwrap();
    let args = [
        "run",
        s,
        "--t-end",
        "1e6",
        "--dt",
        "1e-6",
        "--out",
        o.to_str().unwrap(),
    ];
    refused(&args, "--dt", &["1.000e12 steps", "--max-steps"]);
    assert!(!o.exists(), "bad input wrote {}", o.display());
    // --dt 1e-300 with and without --every: refused, no capacity overflow, no runaway memory
    refused(
        &[
            "run",
            s,
            "--dt",
            "1e-300",
            "--every",
            "2",
            "--out",
            o.to_str().unwrap(),
        ],
        "--dt",
        &["1e-300"],
    );
    refused(
        &["run", s, "--dt", "1e-300", "--out", o.to_str().unwrap()],
        "--dt",
        &["steps"],
    );
    // the budget is settable; the default still runs ordinary scenes
    refused(
        &[
            "run",
            s,
            "--max-steps",
            "99",
            "--dt",
            "0.1",
            "--out",
            o.to_str().unwrap(),
        ],
        "--dt",
        &["1.000e2 steps", "budget of 99"],
    );
    let ok = stiffbench(
        &[
            "run",
            s,
            "--max-steps",
            "100",
            "--dt",
            "0.1",
            "--out",
            o.to_str().unwrap(),
        ],
        60,
    );
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // records over the memory limit: 1e9 steps of 152 bytes
    refused(
        &[
            "run",
            s,
            "--t-end",
            "1e3",
            "--dt",
            "1e-6",
            "--max-memory",
            "100M",
            "--out",
            o.to_str().unwrap(),
        ],
        "--every",
        &["GB", "--max-memory"],
    );
    assert!(!out.join("other").exists());
}

#[test]
fn step_budget_and_records_are_checked_with_the_numbers_given() {
    let cfg = RunConfig::new("rk4", 1e-300, 10.0);
    assert!(matches!(
        cfg.check_limits(0, 4, 1_000_000_000, u64::MAX),
        Err(BudgetError::Steps { .. })
    ));
    let cfg = RunConfig::new("rk4", 0.001, 1.0);
    assert!(cfg.check_limits(0, 4, 1000, u64::MAX).is_ok());
    assert!(cfg.check_limits(0, 4, 999, u64::MAX).is_err());
    // 1002 records of (13 + 0 + 4 + 1) * 8 = 144 bytes
    assert!(cfg.check_limits(0, 4, 1000, 1002 * 144).is_ok());
    assert!(matches!(
        cfg.check_limits(0, 4, 1000, 1002 * 144 - 1),
        Err(BudgetError::Records { .. })
    ));
}

#[test]
fn experiment_runs_over_the_step_budget_are_refused_naming_the_dt_key() {
    let d = tmp("exp");
    let sc = scene("oscillator.toml");
    let e = d.join("big.toml");
    std::fs::write(
        &e,
        format!(
            "scene = {:?}\nintegrators = [\"rk4\"]\ndt = [0.1, 1e-12]\nt_end = 10.0\n",
            sc.to_str().unwrap()
        ),
    )
    .unwrap();
    let o = d.join("out");
    refused(
        &["experiment", e.to_str().unwrap(), "--out", o.to_str().unwrap()],
        "dt[1]",
        &["1.000e13 steps"],
    );
    assert!(!o.exists());
    std::fs::write(
        &e,
        format!(
            "scene = {:?}\nintegrators = [\"rk4\"]\ndt = [0.1]\nt_end = 10.0\n[reference]\nintegrator = \"rk4\"\ndt = 1e-10\n",
            sc.to_str().unwrap()
        ),
    )
    .unwrap();
    refused(
        &["experiment", e.to_str().unwrap(), "--out", o.to_str().unwrap()],
        "reference.dt",
        &["steps"],
    );
}

#[test]
fn set_malformed_brackets_are_refused_naming_the_key() {
    let s = scene("oscillator.toml");
    let s = s.to_str().unwrap();
    // both used to be read as spring[0].ks
    refused(
        &["check", s, "--set", "spring[0.ks=2"],
        "spring[0.ks",
        &["malformed key"],
    );
    refused(
        &["check", s, "--set", "spring[0]]].ks=2"],
        "spring[0]]].ks",
        &["malformed key"],
    );
    let ok = stiffbench(&["check", s, "--set", "spring[0].ks=2"], 60);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
}

#[test]
fn sweep_nan_is_named_not_an_invalid_string() {
    let d = tmp("nan");
    let e = d.join("nan.toml");
    std::fs::write(
        &e,
        format!(
            "scene = {:?}\nintegrators = [\"rk4\"]\ndt = [0.1]\nt_end = 1.0\n[sweep]\n\"spring.*.ks\" = [1.0, nan]\n",
            scene("oscillator.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    let err = refused(
        &[
            "experiment",
            e.to_str().unwrap(),
            "--out",
            d.join("o").to_str().unwrap(),
        ],
        "sweep.\"spring.*.ks\"[1]",
        &["sweep values must be finite numbers"],
    );
    assert!(err.contains("nan.toml"), "{err}");
    assert!(!err.contains("invalid type"), "{err}");
}

#[test]
fn plane_normal_1e_320_is_normalized_not_zero() {
    let d = tmp("plane");
    let p = d.join("plane.toml");
    std::fs::write(
        &p,
        "dim = 3\n[[particle]]\nx = [0.0, 0.0, 1.0]\nmass = 1.0\n[[plane]]\nnormal = [0.0, 0.0, 1e-320]\n",
    )
    .unwrap();
    let s = p.to_str().unwrap();
    let ok = stiffbench(&["check", s], 60);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // the plane holds the particle as z >= 0 would: released from 1 m it stops on it
    let sc = stiffbench::scene::load(&p, &["gravity=[0.0, 0.0, -9.81]".to_string()]).unwrap();
    let o = stiffbench::run::simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("symplectic-euler", 1e-3, 1.0),
    );
    assert_eq!(o.summary.status, "completed");
    assert!(
        o.state.x[2] > -1e-6 && o.state.x[2] < 1e-6,
        "z = {}",
        o.state.x[2]
    );
    refused(
        &["check", s, "--set", "plane.0.normal=[1e-320, 1e-321, 0.0]"],
        "plane[0].normal",
        &["too small to normalize"],
    );
    refused(
        &["check", s, "--set", "plane.0.normal=[0.0, 0.0, 0.0]"],
        "plane[0].normal",
        &["non-zero"],
    );
    refused(
        &["check", s, "--set", "plane.0.offset=1.0"],
        "plane[0].offset",
        &["overflows"],
    );
}

#[test]
fn stability_sweep_of_ks_1e_308_keeps_its_results_and_plots_in_time() {
    let d = tmp("plot");
    let e = d.join("stab.toml");
    std::fs::write(
        &e,
        format!(
            "scene = {:?}\nintegrators = [\"symplectic-euler\"]\ndt = []\n[sweep]\n\"spring.*.ks\" = [1e-308, 1.0]\n[stability]\nstiffness_key = \"spring.*.ks\"\nperiods = 20\nh_min = 1e-10\nh_max = 0.1\ntolerance = 1e-3\nenergy_factor = 1000\n",
            scene("chain.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    let o = d.join("out");
    // the old plot spun for over 100 s (or allocated 4 GB) in the plotting library's grid
    let out = stiffbench(
        &["experiment", e.to_str().unwrap(), "--out", o.to_str().unwrap()],
        90,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows = std::fs::read_to_string(o.join("stability.csv")).unwrap();
    assert_eq!(rows.lines().count(), 3, "{rows}");
    let svg = std::fs::read_to_string(o.join("stability.svg")).unwrap();
    assert!(svg.contains("points outside the axis range not drawn"));
}

#[test]
fn axis_ranges_are_finite_bounded_and_never_degenerate() {
    use stiffbench::experiment::plot::{axis_range, Scale, MAX_DECADES};
    let (lo, hi) = axis_range([1e-308, 1.0].into_iter(), Scale::Log);
    assert!(
        lo > 0.0 && hi > lo && (hi / lo).log10() <= MAX_DECADES * 1.1 + 1e-9,
        "{lo} {hi}"
    );
    let (lo, hi) = axis_range([5.0, 5.0].into_iter(), Scale::Log);
    assert!(lo < 5.0 && hi > 5.0);
    let (lo, hi) = axis_range([f64::NAN, f64::INFINITY, -1.0].into_iter(), Scale::Log);
    assert_eq!((lo, hi), (0.1, 10.0));
    let (lo, hi) = axis_range([-1e308, 1e308].into_iter(), Scale::Linear);
    assert!(
        lo.is_finite() && hi.is_finite() && lo < hi && (hi - lo).is_finite(),
        "{lo} {hi}"
    );
    let (lo, hi) = axis_range([1e-308, 1e-308].into_iter(), Scale::Linear);
    assert!(lo < hi);
    let (lo, hi) = axis_range(std::iter::empty(), Scale::Fixed(f64::NAN, 1.0));
    assert!(lo.is_finite() && hi.is_finite() && lo < hi);
}

/// A scene, experiment or mesh path naming a device or a FIFO (`/dev/zero` never ends) is refused
/// at once, not read until memory runs out.
#[test]
fn input_paths_that_are_not_regular_files_are_refused_not_read_forever() {
    if !Path::new("/dev/zero").exists() {
        return;
    }
    let err = refused(&["check", "/dev/zero"], "file", &["not a regular file"]);
    assert!(err.contains("/dev/zero"), "{err}");
    let out = stiffbench(&["experiment", "/dev/zero"], 20);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("/dev/zero") && err.contains("not a regular file"),
        "{err}"
    );
    let d = tmp("devzero");
    let s = d.join("mesh.toml");
    std::fs::write(
        &s,
        "[[mesh]]\nfile = \"/dev/zero\"\ndensity = 1.0\nstructural = { ks = 10.0 }\n\n[integrator]\nname = \"rk4\"\ndt = 0.01\nt_end = 0.1\n",
    )
    .unwrap();
    let out = stiffbench(&["check", s.to_str().unwrap()], 20);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("not a regular file"), "{err}");
}
