//! Output folders never lose a user's file (issue 10, "Data loss"), signals clean up, shards of
//! different scenes are not mixed, and results carry their provenance.

mod common;

use common::bin;
use sha2::{Digest, Sha256};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("safety", name)
}

const SCENE: &str = common::OSC_SCENE;

const EXPERIMENT: &str = r#"
scene = "scene.toml"
integrators = ["symplectic-euler", "rk4"]
dt = [0.1, 0.05]
t_end = 1.0
"#;

/// A folder with scene.toml and e.toml.
fn project(name: &str) -> PathBuf {
    let d = tmp(name);
    fs::write(d.join("scene.toml"), SCENE).unwrap();
    fs::write(d.join("e.toml"), EXPERIMENT).unwrap();
    d
}

fn sb(cwd: &Path, args: &[&str]) -> Output {
    bin().current_dir(cwd).args(args).output().unwrap()
}

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every file under `dir`, relative, sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_string_lossy().into_owned());
            }
        }
    }
    out.sort();
    out
}

fn sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn experiment_out_keeps_a_users_file() {
    let d = project("keep");
    fs::create_dir_all(d.join("DIR/data")).unwrap();
    fs::write(d.join("DIR/data/keep.csv"), "1,2,3\n").unwrap();
    let o = sb(&d, &["experiment", "e.toml", "--out", "DIR"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    assert_eq!(
        files(&d.join("DIR")),
        ["data/keep.csv"],
        "bad input writes nothing"
    );
    let o = sb(&d, &["experiment", "e.toml", "--out", "DIR", "--force"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(d.join("DIR/data/keep.csv")).unwrap(),
        "1,2,3\n"
    );
    assert!(d.join("DIR/results.csv").exists());
    // again, now an earlier output of the same command with a user's file beside it
    let o = sb(&d, &["experiment", "e.toml", "--out", "DIR"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(d.join("DIR/data/keep.csv")).unwrap(),
        "1,2,3\n"
    );
}

#[test]
fn experiment_out_holding_the_experiment_is_refused_and_the_files_survive() {
    let d = project("own-folder");
    for out in ["e2", "."] {
        fs::create_dir_all(d.join("e2")).unwrap();
        fs::write(d.join("e2/scene.toml"), SCENE).unwrap();
        fs::write(d.join("e2/e.toml"), EXPERIMENT).unwrap();
        let o = sb(&d, &["experiment", "e2/e.toml", "--out", out]);
        assert_eq!(code(&o), 2, "--out {out}: {}", stderr(&o));
        assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
        assert_eq!(files(&d.join("e2")), ["e.toml", "scene.toml"]);
        assert_eq!(fs::read_to_string(d.join("e2/e.toml")).unwrap(), EXPERIMENT);
    }
    // --out "$PWD" (absolute) with --force: still refused
    let o = sb(
        &d.join("e2"),
        &[
            "experiment",
            "e.toml",
            "--out",
            d.join("e2").to_str().unwrap(),
            "--force",
        ],
    );
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert_eq!(files(&d.join("e2")), ["e.toml", "scene.toml"]);
}

#[test]
fn experiment_out_naming_a_file_is_refused() {
    let d = project("out-file");
    for extra in [&[][..], &["--force"][..]] {
        let mut args = vec!["experiment", "e.toml", "--out", "e.toml"];
        args.extend(extra);
        let o = sb(&d, &args);
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(d.join("e.toml").is_file());
        assert_eq!(fs::read_to_string(d.join("e.toml")).unwrap(), EXPERIMENT);
    }
    let o = sb(&d, &["run", "scene.toml", "--out", "scene.toml"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert_eq!(fs::read_to_string(d.join("scene.toml")).unwrap(), SCENE);
}

#[test]
fn merge_out_into_an_input_shard_is_refused() {
    let d = project("merge-into-shard");
    for (i, dir) in ["a", "b"].iter().enumerate() {
        let shard = format!("{i}/2");
        let o = sb(&d, &["experiment", "e.toml", "--shard", &shard, "--out", dir]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
    }
    let before = fs::read_to_string(d.join("a/results.csv")).unwrap();
    for extra in [&[][..], &["--force"][..]] {
        let mut args = vec!["merge", "a", "b", "--out", "a"];
        args.extend(extra);
        let o = sb(&d, &args);
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
        assert_eq!(fs::read_to_string(d.join("a/results.csv")).unwrap(), before);
        assert!(!d.join("a/report.md").exists(), "a shard has no report");
    }
    // merging twice into its own earlier output needs no --force
    for _ in 0..2 {
        let o = sb(&d, &["merge", "a", "b", "--out", "m"]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
    }
    assert_eq!(
        fs::read_to_string(d.join("m/results.csv"))
            .unwrap()
            .lines()
            .count(),
        5
    );
    // an experiment's folder is not a merge's: --force is needed, and the shard files stay
    let o = sb(&d, &["merge", "a", "b", "--out", "b/../m2"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let o = sb(&d, &["experiment", "e.toml", "--out", "m2"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
}

#[test]
fn rerunning_a_command_into_its_own_output_needs_no_force() {
    let d = project("rerun");
    for _ in 0..2 {
        let o = sb(&d, &["experiment", "e.toml", "--out", "E"]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
        let o = sb(&d, &["run", "scene.toml", "--out", "R"]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
    }
    let m = json(&d.join("R/.stiffbench-manifest.json"));
    assert_eq!(m["command"], "run");
    // a run's folder is not an experiment's
    let o = sb(&d, &["experiment", "e.toml", "--out", "R"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    // a run into a folder of someone else's files is refused, nothing written
    fs::create_dir_all(d.join("mine")).unwrap();
    fs::write(d.join("mine/summary.json"), "{}").unwrap();
    let o = sb(&d, &["run", "scene.toml", "--out", "mine"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    // ... also with --force, since summary.json would be replaced
    let o = sb(&d, &["run", "scene.toml", "--out", "mine", "--force"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert_eq!(fs::read_to_string(d.join("mine/summary.json")).unwrap(), "{}");
    assert_eq!(files(&d.join("mine")), ["summary.json"]);
}

#[test]
fn run_frames_twice_leaves_no_stale_frames() {
    let d = project("frames");
    let args = |dt: &'static str| {
        vec![
            "run",
            "scene.toml",
            "--integrator",
            "rk4",
            "--dt",
            dt,
            "--t-end",
            "1",
            "--frames",
            "vtk",
            "--out",
            "R",
        ]
    };
    let o = sb(&d, &args("0.01"));
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    // 101 frames and their ParaView index frame.pvd
    assert_eq!(fs::read_dir(d.join("R/frames")).unwrap().count(), 102);
    assert!(d.join("R/frames/frame.pvd").is_file());
    fs::write(d.join("R/notes.txt"), "mine").unwrap();
    fs::write(d.join("R/frames/camera.pvsm"), "mine").unwrap();
    let o = sb(&d, &args("0.1"));
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let mut frames: Vec<String> = fs::read_dir(d.join("R/frames"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".vtk"))
        .collect();
    frames.sort();
    assert_eq!(frames.len(), 11, "old frames left beside the new ones");
    assert_eq!(frames[10], "frame_00010.vtk");
    assert_eq!(fs::read_to_string(d.join("R/notes.txt")).unwrap(), "mine");
    assert_eq!(
        fs::read_to_string(d.join("R/frames/camera.pvsm")).unwrap(),
        "mine"
    );
}

#[test]
fn run_image_does_not_replace_a_users_file() {
    let d = project("image");
    fs::write(d.join("pic.png"), "not a png of ours").unwrap();
    let o = sb(&d, &["run", "scene.toml", "--out", "R", "--image", "pic.png"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("--image"), "{}", stderr(&o));
    assert!(!d.join("R").exists(), "bad input writes nothing");
    assert_eq!(
        fs::read_to_string(d.join("pic.png")).unwrap(),
        "not a png of ours"
    );
    // a new file, then the same command again: its own picture is replaced without --force
    for _ in 0..2 {
        let o = sb(&d, &["run", "scene.toml", "--out", "R", "--image", "new.png"]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
        assert_eq!(&fs::read(d.join("new.png")).unwrap()[1..4], b"PNG");
    }
    let o = sb(
        &d,
        &["run", "scene.toml", "--out", "R", "--image", "pic.png", "--force"],
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(&fs::read(d.join("pic.png")).unwrap()[1..4], b"PNG");
}

#[test]
fn default_run_folder_names_the_step() {
    let d = project("default-dir");
    for dt in ["0.1", "0.05"] {
        let o = sb(&d, &["run", "scene.toml", "--dt", dt]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
    }
    let a = json(&d.join("results/scene-symplectic-euler-dt0.1/summary.json"));
    let b = json(&d.join("results/scene-symplectic-euler-dt0.05/summary.json"));
    assert_eq!(a["dt"], 0.1);
    assert_eq!(b["dt"], 0.05);
}

#[test]
fn merge_refuses_shards_of_different_scenes() {
    let d = project("mixed-scenes");
    let o = sb(&d, &["experiment", "e.toml", "--shard", "0/2", "--out", "a"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    // the same experiment text beside a stiffer scene
    fs::create_dir_all(d.join("other")).unwrap();
    fs::write(d.join("other/e.toml"), EXPERIMENT).unwrap();
    fs::write(d.join("other/scene.toml"), SCENE.replace("ks = 1.0", "ks = 4.0")).unwrap();
    let o = sb(
        &d,
        &["experiment", "other/e.toml", "--shard", "1/2", "--out", "b"],
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let o = sb(&d, &["merge", "a", "b", "--out", "m"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("b: meta.json") && e.contains("scene_sha256"), "{e}");
    assert!(!d.join("m").exists());
}

#[test]
fn provenance_records_the_scene_sha256_and_options() {
    let d = project("provenance");
    let o = sb(
        &d,
        &[
            "run",
            "scene.toml",
            "--set",
            "spring.0.ks=2",
            "--integrator",
            "implicit-euler",
            "--newton-tol",
            "1e-9",
            "--out",
            "R",
        ],
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let s = json(&d.join("R/summary.json"));
    let p = &s["provenance"];
    assert_eq!(p["scene_sha256"], sha256(SCENE.as_bytes()));
    assert_eq!(p["scene"], "scene.toml");
    assert_eq!(p["version"], env!("CARGO_PKG_VERSION"));
    assert!(p["git_commit"].is_null() || p["git_commit"].as_str().unwrap().len() == 40);
    assert_eq!(p["overrides"], serde_json::json!(["spring.0.ks=2"]));
    let opts = &p["options"];
    assert_eq!(opts["integrator"], "implicit-euler");
    assert_eq!(opts["newton_atol"], 1e-9);
    assert_eq!(opts["newton_rtol"], 1e-9);
    assert_eq!(opts["newton_max_iter"], 50);
    assert_eq!(opts["solver"]["kind"], "direct");
    assert_eq!(opts["stiffness"], "projected");
    assert_eq!(opts["parallel"], false);
    for k in [
        "rtol",
        "atol",
        "every",
        "energy_factor",
        "constraints",
        "contact",
        "dt",
        "t_end",
    ] {
        assert!(!opts[k].is_null(), "options.{k} missing");
    }
    assert!(p["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(p["machine"].get("cpu_model").is_some());
    let o = sb(&d, &["experiment", "e.toml", "--out", "E"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let m = json(&d.join("E/meta.json"));
    assert_eq!(m["provenance"]["scene_sha256"], sha256(SCENE.as_bytes()));
    assert_eq!(
        m["provenance"]["experiment_sha256"],
        sha256(EXPERIMENT.as_bytes())
    );
}

#[test]
fn negative_dt_is_a_bad_time_step_not_a_flag() {
    let d = project("negative-dt");
    let o = sb(&d, &["run", "scene.toml", "--dt", "-0.1", "--out", "R"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--dt: the time step must be a positive number"),
        "{}",
        stderr(&o)
    );
    let o = sb(&d, &["run", "scene.toml", "--t-end", "-1", "--out", "R"]);
    assert!(
        stderr(&o).contains("--t-end: the end time must be a positive number"),
        "{}",
        stderr(&o)
    );
    let o = sb(&d, &["run", "scene.toml", "--newton-tol", "-1e-9", "--out", "R"]);
    assert!(
        stderr(&o).contains("--newton-tol: must be a positive number"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("R").exists());
}

#[test]
fn jobs_out_of_range_exits_2() {
    let d = project("jobs");
    let t = Instant::now();
    let o = sb(&d, &["experiment", "e.toml", "--jobs", "100000", "--out", "E"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("--jobs"), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(10));
    assert!(!d.join("E").exists());
}

/// Starts a long experiment, waits for its temporary folder, sends `sig`, returns the exit code
/// and the leftover `.stiffbench-*` entries beside `--out`.
fn interrupt(name: &str, sig: i32) -> (i32, Vec<String>) {
    let d = project(name);
    // 1e8 steps of rk4: minutes, far longer than the test waits
    fs::write(
        d.join("slow.toml"),
        "scene = \"scene.toml\"\nintegrators = [\"rk4\"]\ndt = [1e-5]\nt_end = 1000.0\n",
    )
    .unwrap();
    fs::create_dir_all(d.join("outs")).unwrap();
    let mut child = bin()
        .current_dir(&d)
        .args(["experiment", "slow.toml", "--jobs", "1", "--out", "outs/E"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let temp = || -> Vec<String> {
        fs::read_dir(d.join("outs"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".stiffbench-"))
            .collect()
    };
    let t = Instant::now();
    while temp().is_empty() && t.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    if temp().is_empty() {
        let _ = child.kill();
        let _ = child.wait();
        panic!("no temporary folder appeared");
    }
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: sending a signal to our own child process
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("the signal did not end the run");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code().unwrap_or(-1), temp())
}

#[test]
fn sigint_removes_the_temporary_folder_and_exits_130() {
    let (code, left) = interrupt("sigint", libc::SIGINT);
    assert_eq!(code, 130);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn sigterm_removes_the_temporary_folder_and_exits_143() {
    let (code, left) = interrupt("sigterm", libc::SIGTERM);
    assert_eq!(code, 143);
    assert!(left.is_empty(), "left behind: {left:?}");
}
