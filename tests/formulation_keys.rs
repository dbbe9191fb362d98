//! The per-term `formulation` keys of the generated and element soft terms (docs/scene.md,
//! docs/compliant.md): `[[area]]`, `[[volume]]`, `[[chain]]` (and its `bend`), each spring family
//! of `[[cloth]]`, `[[lattice]]` and `[[mesh]]`, and the cloth's and lattice's element energies.
//!
//! - each term is stepped as its own key asks, else as `[integrator] formulation`; summary.json's
//!   `provenance.options.formulation_used` reports it, and `--set` reaches the same keys;
//! - an `[[area]]` or `[[volume]]` term stepped compliant takes the primal step at moderate ks
//!   (the same state to Newton's tolerance after a few implicit-euler steps);
//! - a bad value is bad input: exit 2, the file and the key named, no file written.

use std::path::{Path, PathBuf};
use std::process::Command;
use stiffbench::run::{simulate, Outcome, RunConfig};
use stiffbench::scene;

const H: f64 = 1.0 / 60.0;

/// A small damped cloth; `families` are its spring family and energy lines.
fn cloth(default: &str, families: &str) -> String {
    format!(
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[integrator]
name = "implicit-euler"
dt = 0.016666666666666666
t_end = 0.05
formulation = "{default}"
[[cloth]]
width = 0.5
height = 0.5
nx = 4
ny = 4
mass = 0.2
plane = "xz"
pin = ["top-left", "top-right"]
{families}
"#
    )
}

const SPRINGS: &str = r#"structural = { ks = 1000.0, kd = 0.5, formulation = "compliant" }
shear = { ks = 500.0, kd = 0.25 }
bend = { ks = 50.0, kd = 0.05, formulation = "primal" }"#;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stiffbench-fkeys-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `stiffbench run scene --out out extra...`.
fn cli(scene: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stiffbench"))
        .arg("run")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// summary.json's `provenance.options.formulation_used` of a run of `text`.
fn formulation_used(tag: &str, text: &str, extra: &[&str]) -> serde_json::Value {
    let dir = temp_dir(tag);
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let out_dir = dir.join("out");
    let out = cli(&path, &out_dir, extra);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    let used = summary["provenance"]["options"]["formulation_used"].clone();
    std::fs::remove_dir_all(&dir).ok();
    used
}

#[test]
fn cloth_spring_families_are_stepped_as_each_asks() {
    // [integrator] primal; structural asks compliant, bend primal, shear nothing (primal)
    let used = formulation_used("mix", &cloth("primal", SPRINGS), &[]);
    assert_eq!(used["structural"], "compliant", "{used}");
    assert_eq!(used["shear"], "primal", "{used}");
    assert_eq!(used["bend"], "primal", "{used}");
    // [integrator] compliant: shear follows it, bend keeps its own primal
    let used = formulation_used("mix2", &cloth("compliant", SPRINGS), &[]);
    assert_eq!(used["structural"], "compliant", "{used}");
    assert_eq!(used["shear"], "compliant", "{used}");
    assert_eq!(used["bend"], "primal", "{used}");
    // --set reaches the same keys: a new key in a family, and an existing one changed
    let used = formulation_used(
        "set",
        &cloth("primal", SPRINGS),
        &[
            "--set",
            "cloth.0.shear.formulation=compliant",
            "--set",
            "cloth.0.structural.formulation=primal",
        ],
    );
    assert_eq!(used["structural"], "primal", "{used}");
    assert_eq!(used["shear"], "compliant", "{used}");
    assert_eq!(used["bend"], "primal", "{used}");
}

#[test]
fn cloth_energies_are_stepped_as_each_asks() {
    let energies = r#"stretch_energy = { ks_u = 1000.0, ks_v = 800.0, kd = 0.1, formulation = "compliant" }
shear_energy = { ks = 100.0, kd = 0.1, formulation = "primal" }
bend_energy = { ks = 1.0, kd = 0.01 }"#;
    let used = formulation_used("bw", &cloth("compliant", energies), &[]);
    assert_eq!(used["stretch"], "compliant", "{used}");
    assert_eq!(used["cloth-shear"], "primal", "{used}");
    assert_eq!(used["cloth-bend"], "compliant", "{used}");
    let used = formulation_used("bw2", &cloth("primal", energies), &[]);
    assert_eq!(used["stretch"], "compliant", "{used}");
    assert_eq!(used["cloth-shear"], "primal", "{used}");
    assert_eq!(used["cloth-bend"], "primal", "{used}");
}

/// The terms (by name) with a compliant element at step `H`.
fn compliant_terms(text: &str, overrides: &[&str]) -> Vec<String> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let sc = scene::load_str(text, "test.toml", &o).unwrap();
    let mask = sc.system.compliant_mask(Some(H));
    let mut names: Vec<String> = mask
        .iter()
        .enumerate()
        .filter(|(_, m)| m.iter().any(|&c| c))
        .map(|(t, _)| sc.system.forces[t].name().to_string())
        .collect();
    names.sort();
    names
}

#[test]
fn chain_lattice_and_volume_keys_reach_their_terms() {
    let chain = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[integrator]
formulation = "primal"
[[chain]]
n = 5
start = [0.0, 0.0, 0.0]
direction = [1.0, 0.0, 0.0]
spacing = 0.1
mass = 0.01
ks = 1000.0
formulation = "compliant"
bend = { ks = 10.0 }
"#;
    assert_eq!(compliant_terms(chain, &[]), ["structural"]);
    assert_eq!(
        compliant_terms(chain, &["chain.0.bend.formulation=compliant"]),
        ["bend", "structural"]
    );
    assert!(compliant_terms(chain, &["chain.0.formulation=primal"]).is_empty());
    let lattice = r#"
dim = 3
[integrator]
formulation = "compliant"
[[lattice]]
n = [2, 2, 2]
size = [0.1, 0.1, 0.1]
mass = 0.1
structural = { ks = 1000.0, formulation = "primal" }
braces = { ks = 500.0 }
volume_energy = { ks = 100.0, formulation = "primal" }
[[volume]]
a = 0
b = 1
c = 2
d = 4
ks = 100.0
"#;
    // braces (the shear springs) follow [integrator]; the explicit [[volume]] asks nothing, so
    // the volume term is mixed (compliant on its last element only)
    assert_eq!(compliant_terms(lattice, &[]), ["shear", "volume"]);
    let o: Vec<String> = Vec::new();
    let sc = scene::load_str(lattice, "test.toml", &o).unwrap();
    let mask = sc.system.compliant_mask(Some(H));
    let t = sc
        .system
        .forces
        .iter()
        .position(|f| f.name() == "volume")
        .unwrap();
    let n = sc.system.forces[t].len();
    assert!(n > 1);
    assert!(
        mask[t][..n - 1].iter().all(|&c| !c) && mask[t][n - 1],
        "{:?}",
        mask[t]
    );
    assert_eq!(
        compliant_terms(lattice, &["volume.0.formulation=primal"]),
        ["shear"]
    );
}

/// Two triangles (2D) hanging from their top edge: `[[area]]` elements and primal springs.
fn area_scene(ks: &str, area_formulation: &str) -> String {
    let mut s = String::from("dim = 2\ngravity = [0.0, -9.81]\n[integrator]\nformulation = \"primal\"\n");
    for (x, y, fixed) in [
        (0.0, 0.0, true),
        (0.2, 0.0, true),
        (0.05, -0.2, false),
        (0.25, -0.15, false),
    ] {
        let f = if fixed { "fixed = true\n" } else { "" };
        s += &format!("[[particle]]\nx = [{x}, {y}]\nmass = 0.01\n{f}");
    }
    s += "[[spring]]\na = 2\nb = 3\nks = 50.0\nkd = 0.01\n";
    for (a, b, c) in [(0, 2, 1), (1, 2, 3)] {
        s += &format!(
            "[[area]]\na = {a}\nb = {b}\nc = {c}\nks = {ks}\nkd = 0.05\nformulation = \"{area_formulation}\"\n"
        );
    }
    s
}

fn run_text(text: &str, h: f64, steps: f64) -> Outcome {
    let o: Vec<String> = Vec::new();
    let sc = scene::load_str(text, "test.toml", &o).unwrap();
    let cfg = RunConfig::new("implicit-euler", h, steps * h);
    let out = simulate(&sc.system, sc.state.clone(), &cfg);
    assert!(out.summary.divergence.is_none(), "{:?}", out.summary.divergence);
    out
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn an_area_term_asked_compliant_takes_the_primal_step() {
    let (p_text, c_text) = (area_scene("2e3", "primal"), area_scene("2e3", "compliant"));
    assert!(compliant_terms(&p_text, &[]).is_empty());
    assert_eq!(compliant_terms(&c_text, &[]), ["area"]);
    let p = run_text(&p_text, H, 5.0);
    let c = run_text(&c_text, H, 5.0);
    let start = scene::load_str(&p_text, "t.toml", &[]).unwrap().state.x;
    assert!(max_diff(&p.state.x, &start) > 1e-3, "the triangles moved");
    let (dx, dv) = (max_diff(&p.state.x, &c.state.x), max_diff(&p.state.v, &c.state.v));
    assert!(dx < 1e-10 && dv < 1e-9, "dx {dx:e} dv {dv:e}");
    // a different ks gives a different state (the comparison can fail)
    let other = run_text(&area_scene("4e3", "compliant"), H, 5.0);
    assert!(max_diff(&other.state.x, &c.state.x) > 1e-6);
}

#[test]
fn a_volume_term_asked_compliant_takes_the_primal_step() {
    let text = |f: &str| {
        let mut s =
            String::from("dim = 3\ngravity = [0.0, 0.0, -9.81]\n[integrator]\nformulation = \"primal\"\n");
        let pts = [
            (0.0, 0.0, 0.0, true),
            (0.2, 0.0, 0.0, true),
            (0.0, 0.2, 0.0, true),
            (0.05, 0.05, -0.2, false),
        ];
        for (x, y, z, fixed) in pts {
            let fx = if fixed { "fixed = true\n" } else { "" };
            s += &format!("[[particle]]\nx = [{x}, {y}, {z}]\nmass = 0.01\n{fx}");
        }
        s + &format!("[[volume]]\na = 0\nb = 1\nc = 2\nd = 3\nks = 1e4\nkd = 0.1\nformulation = \"{f}\"\n")
    };
    assert_eq!(compliant_terms(&text("compliant"), &[]), ["volume"]);
    let p = run_text(&text("primal"), H, 5.0);
    let c = run_text(&text("compliant"), H, 5.0);
    let start = scene::load_str(&text("primal"), "t.toml", &[]).unwrap().state.x;
    assert!(max_diff(&p.state.x, &start) > 1e-4, "the tetrahedron moved");
    let (dx, dv) = (max_diff(&p.state.x, &c.state.x), max_diff(&p.state.v, &c.state.v));
    assert!(dx < 1e-10 && dv < 1e-9, "dx {dx:e} dv {dv:e}");
}

#[test]
fn bad_values_name_the_file_and_the_key() {
    let cases: Vec<(String, Vec<&str>, &str)> = vec![
        (area_scene("2e3", "stiff"), vec![], "area[0].formulation"),
        (
            cloth("primal", SPRINGS),
            vec!["--set", "cloth.0.shear.formulation=rigid"],
            "cloth[0].shear.formulation",
        ),
        (
            cloth("primal", &SPRINGS.replace("\"primal\"", "3")),
            vec![],
            "cloth[0].bend.formulation",
        ),
        (
            cloth(
                "primal",
                "stretch_energy = { ks_u = 1.0, ks_v = 1.0, formulation = \"Compliant\" }",
            ),
            vec![],
            "cloth[0].stretch_energy.formulation",
        ),
        (
            // a formulation key on a table that is not a soft term is an unknown key
            cloth(
                "primal",
                "structural = { ks = 1.0 }\nfoo = { formulation = \"primal\" }",
            ),
            vec![],
            "cloth[0].foo",
        ),
    ];
    let dir = temp_dir("bad");
    for (i, (text, extra, key)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out_dir = dir.join(format!("out{i}"));
        let out = cli(&path, &out_dir, extra);
        assert_eq!(out.status.code(), Some(2), "{key}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("bad{i}.toml")) && err.contains(key),
            "{key}: {err}"
        );
        assert!(!out_dir.exists(), "{key}: a folder was written");
    }
    // the library names the same keys (no panic)
    let chain = "dim = 2\n[[chain]]\nn = 3\nstart = [0.0, 0.0]\nspacing = 0.1\nmass = 0.1\nks = 1.0\nformulation = \"none\"\n";
    let e = scene::load_str(chain, "c.toml", &[]).unwrap_err();
    assert_eq!(e.key, "chain[0].formulation");
    let e = scene::load_str(&area_scene("inf", "compliant"), "a.toml", &[]).unwrap_err();
    assert_eq!(
        e.key, "area[0].ks",
        "ks = inf is the rigid limit of [[spring]] only"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn mesh_families_are_stepped_as_each_asks() {
    let dir = temp_dir("mesh");
    std::fs::write(
        dir.join("square.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[integrator]
name = "implicit-euler"
dt = 0.016666666666666666
t_end = 0.05
formulation = "compliant"
[[mesh]]
file = "square.obj"
density = 0.1
structural = { ks = 100.0 }
bend = { ks = 1.0, formulation = "primal" }
pin = [0]
"#;
    let path = dir.join("mesh.toml");
    std::fs::write(&path, text).unwrap();
    for (extra, structural) in [
        (vec![], "compliant"),
        (vec!["--set", "mesh.0.structural.formulation=primal"], "primal"),
    ] {
        let out_dir = dir.join(format!("out-{structural}"));
        let out = cli(&path, &out_dir, &extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
        let used = &summary["provenance"]["options"]["formulation_used"];
        assert_eq!(used["structural"], structural, "{used}");
        assert_eq!(used["bend"], "primal", "{used}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
