//! `stiffbench list` and `stiffbench check` against what the scene parser accepts (issue 10, "Docs
//! that contradict the code"): `list` names every model, generator and constraint kind a scene can
//! use, `check` tells moving handles from fixed particles, and the unknown-key message of the top
//! level names every key it accepts.

use std::path::{Path, PathBuf};
use std::process::Command;
use stiffbench::scene;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stiffbench"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stiffbench-list-check-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The output of `stiffbench list`.
fn list() -> String {
    let out = bin().arg("list").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// Whether `list` has an entry line for `name` (indented, the name first).
fn listed(list: &str, name: &str) -> bool {
    list.lines()
        .any(|l| l.starts_with("  ") && l.split_whitespace().next() == Some(name))
}

/// The names quoted with `quote` in `message` after "expected one of".
fn expected_names(message: &str, quote: char) -> Vec<String> {
    let rest = &message[message
        .find("expected one of")
        .unwrap_or_else(|| panic!("{message}"))..];
    rest.split(quote).skip(1).step_by(2).map(str::to_string).collect()
}

fn load_err(text: &str) -> scene::InputError {
    match scene::load_str(text, "t.toml", &[]) {
        Ok(_) => panic!("loaded:\n{text}"),
        Err(e) => e,
    }
}

/// A 3D scene that builds every force term a scene can name.
const EVERY_MODEL: &str = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[constraints]
method = "penalty"
[[particle]]
x = [0.0, 0.0, 5.0]
mass = 1.0
[[particle]]
x = [1.0, 0.0, 5.0]
mass = 1.0
[[particle]]
x = [0.0, 1.0, 5.0]
mass = 1.0
[[particle]]
x = [0.0, 0.0, 6.0]
mass = 1.0
[[spring]]
a = 0
b = 1
ks = 10.0
[[drag]]
kd = 0.1
[[field]]
kind = "wind"
velocity = [1.0, 0.0, 0.0]
kd = 0.1
[[field]]
kind = "vortex"
centre = [0.0, 0.0, 0.0]
strength = 1.0
core = 0.1
kd = 0.1
[[field]]
kind = "attractor"
centre = [0.0, 0.0, 0.0]
strength = 1.0
eps = 0.1
[[constraint]]
kind = "distance"
a = 2
b = 3
[[area]]
a = 0
b = 1
c = 2
ks = 10.0
[[volume]]
a = 0
b = 1
c = 2
d = 3
ks = 10.0
[[chain]]
n = 3
start = [3.0, 0.0, 0.0]
spacing = 0.1
mass = 1.0
ks = 10.0
bend = { ks = 1.0 }
[[cloth]]
width = 1.0
height = 1.0
nx = 3
ny = 3
mass = 1.0
structural = { ks = 10.0 }
shear = { ks = 10.0 }
bend = { ks = 1.0 }
stretch_energy = { ks_u = 10.0, ks_v = 10.0 }
shear_energy = { ks = 1.0 }
bend_energy = { ks = 0.1 }
[[lattice]]
n = [2, 2, 2]
size = [1.0, 1.0, 1.0]
origin = [5.0, 0.0, 0.0]
mass = 1.0
structural = { ks = 10.0 }
volume_energy = { ks = 10.0 }
strain_energy = { ks = 10.0 }
"#;

/// Issue 10: `list` omitted the area, volume, cloth and bend models and the generators.
#[test]
fn list_names_every_model_term_a_scene_builds() {
    let sc = scene::load_str(EVERY_MODEL, "every.toml", &[]).unwrap();
    let terms: Vec<&str> = sc.counts.terms.iter().map(|t| t.0.as_str()).collect();
    for t in [
        "gravity",
        "spring",
        "drag",
        "wind",
        "vortex",
        "attractor",
        "constraint-penalty",
        "area",
        "volume",
        "structural",
        "shear",
        "bend",
        "stretch",
        "cloth-shear",
        "cloth-bend",
    ] {
        assert!(terms.contains(&t), "the scene builds {t}: {terms:?}");
    }
    let out = list();
    for t in terms.iter().chain(&["particle"]) {
        assert!(listed(&out, t), "model {t} missing from list:\n{out}");
    }
}

/// Issue 10: `list` names every generator and element table, every `[[field]]` kind and every
/// `[[constraint]]` kind the parser accepts (read off the parser's own messages).
#[test]
fn list_names_every_table_and_kind_the_parser_accepts() {
    let out = list();
    // the top level's keys that are generator or element tables (deform.rs reads them)
    let e = load_err("dim = 3\nbogus = 1\n");
    let keys = expected_names(&e.message, '`');
    for t in scene::deform::TABLES {
        assert!(keys.iter().any(|k| k == t), "{t} in {keys:?}");
        assert!(listed(&out, t), "table {t} missing from list:\n{out}");
    }
    let field =
        load_err("dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n[[field]]\nkind = \"bogus\"\n");
    let kinds = expected_names(&field.message, '"');
    assert_eq!(kinds.len(), 3, "{}", field.message);
    for k in &kinds {
        assert!(listed(&out, k), "field kind {k} missing from list:\n{out}");
    }
    let cons = load_err(
        "dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n[[constraint]]\nkind = \"bogus\"\n",
    );
    let kinds = expected_names(&cons.message, '"');
    assert!(kinds.len() >= 6, "{}", cons.message);
    for k in &kinds {
        assert!(listed(&out, k), "constraint kind {k} missing from list:\n{out}");
    }
    for m in [
        "auto",
        "multipliers",
        "kkt",
        "projection",
        "penalty",
        "qp",
        "simple",
    ] {
        assert!(listed(&out, m), "method {m} missing from list:\n{out}");
    }
}

/// Every top-level key of a scene file (docs/scene.md), the generator and element tables included.
const TOP_LEVEL: [&str; 19] = [
    "dim",
    "gravity",
    "integrator",
    "particle",
    "spring",
    "drag",
    "field",
    "constraint",
    "constraints",
    "plane",
    "sphere",
    "contact",
    "divergence",
    "chain",
    "cloth",
    "lattice",
    "mesh",
    "area",
    "volume",
];

/// Issue 10: the unknown-key message of the top level omitted `chain`, `cloth`, `lattice`, `mesh`,
/// `area` and `volume`. It names every accepted key, and every key it names is accepted.
#[test]
fn unknown_top_level_key_names_every_accepted_key() {
    let e = load_err("dim = 3\ncolour = \"red\"\n");
    assert_eq!(e.key, "colour");
    assert!(e.message.contains("unknown key"), "{}", e.message);
    let named = expected_names(&e.message, '`');
    for k in TOP_LEVEL {
        assert!(named.iter().any(|n| n == k), "`{k}` missing from: {}", e.message);
    }
    // the converse: a key the message names is not unknown (its value here is of the wrong type)
    for k in &named {
        let e = load_err(&format!("{k} = \"x\"\n"));
        assert!(!e.message.contains("unknown key"), "{k}: {}", e.message);
    }
}

/// Issue 10: `check` counted moving handles (prescribed particles) as fixed.
#[test]
fn check_counts_moving_handles_apart_from_fixed_particles() {
    let dir = tmp("handles");
    let scene = write(
        &dir,
        "handles.toml",
        r#"
dim = 2
[[particle]]
x = [0.0, 0.0]
mass = 1.0
fixed = true
[[particle]]
x = [1.0, 0.0]
mass = 1.0
prescribed_velocity = [0.5, 0.0]
[[particle]]
x = [2.0, 0.0]
mass = 1.0
prescribed_velocity = [0.0, 0.0]
[[particle]]
x = [3.0, 0.0]
mass = 1.0
[[particle]]
x = [4.0, 0.0]
mass = 1.0
[[spring]]
a = 1
b = 3
ks = 1.0
"#,
    );
    let out = bin().arg("check").arg(&scene).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    // a zero prescribed velocity is a fixed particle
    assert!(
        text.contains("particles: 5 (2 fixed, 1 moving handles, 2 free)"),
        "{text}"
    );
    assert!(text.contains("degrees of freedom: 4 moving"), "{text}");

    // a cloth carried by its two top corners (`pin_velocity`)
    let cloth = write(
        &dir,
        "cloth.toml",
        r#"
dim = 3
[[cloth]]
width = 1.0
height = 1.0
nx = 4
ny = 4
mass = 1.0
pin = ["top-left", "top-right"]
pin_velocity = [1.0, 0.0, 0.0]
structural = { ks = 10.0 }
"#,
    );
    let out = bin().arg("check").arg(&cloth).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("particles: 16 (0 fixed, 2 moving handles, 14 free)"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
