//! The deformable-structure tables of the scene file (`src/scene/deform.rs`): every generator gives
//! the documented counts through `scene::load_str`, pins by corner and index, the Baraff-Witkin
//! energies of a cloth, meshes read relative to the scene file, bad input naming the file and the
//! key, and `--set` overrides on generator keys.

use stiffbench::model::Force;
use stiffbench::scene::{self, InputError, Scene};

const FILE: &str = "deform.toml";

fn ok(text: &str) -> Scene {
    scene::load_str(text, FILE, &[]).unwrap_or_else(|e| panic!("rejected: {e}\n{text}"))
}

fn ok_with(text: &str, sets: &[&str]) -> Scene {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    scene::load_str(text, FILE, &sets).unwrap_or_else(|e| panic!("rejected: {e}\n{text}"))
}

/// Loads `text` expecting an error at `key`; checks that it names the file and the key.
fn bad(text: &str, key: &str) -> InputError {
    let e = scene::load_str(text, FILE, &[]).expect_err(&format!("accepted, but {key} is wrong:\n{text}"));
    assert_eq!(e.file, FILE, "{e}");
    assert_eq!(e.key, key, "{e}");
    assert!(!e.message.is_empty());
    assert!(e.to_string().starts_with(&format!("{FILE}: {key}: ")), "{e}");
    e
}

/// The element count of the term named `name` (0 when the scene has no such term).
fn term(s: &Scene, name: &str) -> usize {
    s.counts
        .terms
        .iter()
        .filter(|(n, _)| n == name)
        .map(|(_, c)| *c)
        .sum()
}

fn has_term(s: &Scene, name: &str) -> bool {
    s.counts.terms.iter().any(|(n, _)| n == name)
}

/// The force term named `name`.
fn named<'a>(s: &'a Scene, name: &str) -> &'a dyn Force {
    s.system
        .forces
        .iter()
        .find(|f| f.name() == name)
        .unwrap_or_else(|| panic!("no term {name}"))
        .as_ref()
}

fn fixed(s: &Scene) -> Vec<usize> {
    (0..s.counts.particles)
        .filter(|&p| s.system.layout.is_fixed(p))
        .collect()
}

/// Three particles of unit mass at the corners of a right triangle of area 0.5 m^2 (2D), and the
/// start of an `[[area]]` table over them: append its `ks` and any other keys.
const TRIANGLE: &str = r#"dim = 2
[[particle]]
x = [0.0, 0.0]
mass = 1.0
[[particle]]
x = [1.0, 0.0]
mass = 1.0
[[particle]]
x = [0.0, 1.0]
mass = 1.0
[[area]]
a = 0
b = 1
c = 2
"#;

const CLOTH: &str = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]

[[cloth]]
width = 1.0
height = 0.5
nx = 5
ny = 4
mass = 2.0
pin = ["top-left", "top-right"]
structural = { ks = 100.0, kd = 0.5 }
shear = { ks = 50.0 }
bend = { ks = 5.0 }
"#;

#[test]
fn chain_counts() {
    let s = ok(r#"
dim = 3
[[chain]]
n = 10
start = [0.0, 0.0, 0.0]
spacing = 0.1
mass = 1.0
ks = 100.0
kd = 0.1
bend = { ks = 10.0 }
"#);
    assert_eq!(s.counts.particles, 10);
    assert_eq!(s.counts.fixed, 1, "pin_first defaults to true");
    assert_eq!(fixed(&s), vec![0]);
    assert_eq!(term(&s, "structural"), 9);
    assert_eq!(term(&s, "bend"), 8);
    // along -z by default, spacing 0.1
    assert!((s.state.x[3 * 9 + 2] + 0.9).abs() < 1e-12);
    // every particle mass / n
    assert!((s.system.mass.m[3 * 5] - 0.1).abs() < 1e-12);

    // 2D, explicit direction, nothing pinned, no bend springs
    let s = ok(r#"
dim = 2
[[chain]]
n = 4
start = [1.0, 2.0]
direction = [1.0, 0.0]
spacing = 0.5
mass = 2.0
pin_first = false
ks = 10.0
"#);
    assert_eq!((s.counts.particles, s.counts.fixed, s.dim), (4, 0, 2));
    assert_eq!(term(&s, "structural"), 3);
    assert!(!has_term(&s, "bend"));
    assert_eq!(&s.state.x[6..8], &[2.5, 2.0]);
}

#[test]
fn cloth_counts_and_corner_pins() {
    let s = ok(CLOTH);
    let (nx, ny) = (5, 4);
    assert_eq!(s.counts.particles, nx * ny);
    assert_eq!(term(&s, "structural"), ny * (nx - 1) + nx * (ny - 1));
    assert_eq!(term(&s, "shear"), 2 * (nx - 1) * (ny - 1));
    assert_eq!(term(&s, "bend"), ny * (nx - 2) + nx * (ny - 2));
    assert_eq!(term(&s, "gravity"), nx * ny - 2);
    // top-left = (ny-1) nx, top-right = nx ny - 1
    assert_eq!(fixed(&s), vec![(ny - 1) * nx, nx * ny - 1]);
    assert_eq!(s.counts.dofs, 3 * (nx * ny - 2));
    // the XZ plane by default: the top row is at z = height
    assert!((s.state.x[3 * (nx * ny - 1) + 2] - 0.5).abs() < 1e-12);
    assert!((s.state.x[3 * (nx * ny - 1)] - 1.0).abs() < 1e-12);
    let m: f64 = (0..nx * ny).map(|p| s.system.mass.m[3 * p]).sum();
    assert!((m - 2.0).abs() < 1e-12);
}

#[test]
fn cloth_pins_by_index_and_every_corner() {
    let s = ok(&CLOTH.replace(
        r#"pin = ["top-left", "top-right"]"#,
        r#"pin = [7, "12", "bottom-left", "bottom-right"]"#,
    ));
    assert_eq!(fixed(&s), vec![0, 4, 7, 12]);
    // no pins at all; a kind left out has no term
    let s = ok(&CLOTH
        .replace(r#"pin = ["top-left", "top-right"]"#, "")
        .replace("bend = { ks = 5.0 }", ""));
    assert_eq!(s.counts.fixed, 0);
    assert!(!has_term(&s, "bend"));
}

#[test]
fn cloth_after_scene_particles_is_offset() {
    let text = format!("{CLOTH}\n[[particle]]\nx = [5.0, 0.0, 0.0]\nmass = 1.0\n");
    let s = ok(&text);
    assert_eq!(s.counts.particles, 21);
    // the scene's own particle first, the cloth after it: the pins move by one
    assert_eq!(fixed(&s), vec![16, 20]);
    assert_eq!(&s.state.x[..3], &[5.0, 0.0, 0.0]);
}

#[test]
fn structures_follow_one_another_by_kind() {
    let text =
        format!("{CLOTH}\n[[chain]]\nn = 3\nstart = [3.0, 0.0, 0.0]\nspacing = 0.1\nmass = 0.3\nks = 10.0\n");
    let s = ok(&text);
    assert_eq!(s.counts.particles, 23);
    // generated particles come by kind (chain, cloth, lattice, mesh), whatever the order in the
    // file: the chain's three first (its particle 0 pinned), then the cloth
    assert_eq!(fixed(&s), vec![0, 3 + 15, 3 + 19]);
    assert_eq!(term(&s, "structural"), 31 + 2);
}

#[test]
fn cloth_baraff_witkin_energies() {
    let text = CLOTH.replace(
        "bend = { ks = 5.0 }",
        "stretch_energy = { ks_u = 1000.0, ks_v = 500.0, kd = 1.0 }\nshear_energy = { ks = 100.0 }\nbend_energy = { ks = 0.1, kd = 0.01 }",
    );
    let s = ok(&text);
    let (nx, ny) = (5usize, 4usize);
    let tris = 2 * (nx - 1) * (ny - 1);
    // two stretch elements (u and v) per triangle, one shear element per triangle
    assert_eq!(term(&s, "stretch"), 2 * tris);
    assert_eq!(term(&s, "cloth-shear"), tris);
    // one bend element per inner edge: edges of the triangulation minus the boundary
    let edges = ny * (nx - 1) + nx * (ny - 1) + (nx - 1) * (ny - 1);
    let boundary = 2 * (nx - 1) + 2 * (ny - 1);
    assert_eq!(term(&s, "cloth-bend"), edges - boundary);
    // at rest: the energies are zero (rest lengths, areas, angles from the initial state)
    for f in &s.system.forces {
        if ["stretch", "cloth-shear", "cloth-bend", "structural", "shear"].contains(&f.name()) {
            let e = f.potential(&s.state.x).unwrap();
            assert!(e.abs() < 1e-12, "{}: {e}", f.name());
        }
    }
    // b_u, b_v > 1 stretch the rest: a positive energy at the initial state
    let s = ok(&text.replace("kd = 1.0 }", "kd = 1.0, b_u = 0.9, b_v = 0.9 }"));
    let f = named(&s, "stretch");
    assert!(f.potential(&s.state.x).unwrap() > 0.0);
}

#[test]
fn lattice_counts() {
    let s = ok(r#"
dim = 3
[[lattice]]
n = [3, 4, 2]
size = [1.0, 1.5, 0.5]
mass = 3.0
structural = { ks = 1000.0, kd = 1.0 }
braces = { ks = 500.0 }
bend = { ks = 10.0 }
volume_energy = { ks = 1e4 }
pin = [0, 2]
"#);
    let (nx, ny, nz) = (3usize, 4usize, 2usize);
    let cells = (nx - 1) * (ny - 1) * (nz - 1);
    assert_eq!(s.counts.particles, nx * ny * nz);
    assert_eq!(fixed(&s), vec![0, 2]);
    assert_eq!(
        term(&s, "structural"),
        (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
    );
    let faces = 2 * ((nx - 1) * (ny - 1) * nz + (nx - 1) * ny * (nz - 1) + nx * (ny - 1) * (nz - 1));
    assert_eq!(term(&s, "shear"), faces + 4 * cells);
    assert_eq!(
        term(&s, "bend"),
        (nx - 2) * ny * nz + nx * (ny - 2) * nz + nx * ny * (nz.saturating_sub(2))
    );
    assert_eq!(term(&s, "volume"), 5 * cells);
    let vol = named(&s, "volume");
    assert!(vol.potential(&s.state.x).unwrap().abs() < 1e-12);

    // six tetrahedra a cell, no braces: no shear term
    let s = ok(r#"
dim = 3
[[lattice]]
n = [2, 2, 2]
size = [1.0, 1.0, 1.0]
mass = 1.0
structural = { ks = 1000.0 }
volume_energy = { ks = 1e4 }
split = "six"
"#);
    assert_eq!(
        (s.counts.particles, term(&s, "structural"), term(&s, "volume")),
        (8, 12, 6)
    );
    assert!(!has_term(&s, "shear"));
    // only body diagonals
    let s = ok(r#"
dim = 3
[[lattice]]
n = [2, 2, 2]
size = [1.0, 1.0, 1.0]
mass = 1.0
braces = { ks = 100.0 }
face_diagonals = false
"#);
    assert_eq!(term(&s, "shear"), 4);
    assert!(!has_term(&s, "structural"));
    assert!(!has_term(&s, "volume"));
}

#[test]
fn area_and_volume_tables() {
    let s = ok(&format!("{TRIANGLE}ks = 1e4\nkd = 1.0\n"));
    assert_eq!(term(&s, "area"), 1);
    let f = named(&s, "area");
    assert!(f.potential(&s.state.x).unwrap().abs() < 1e-12);
    // rest given: the area of the triangle is 0.5 m^2, a rest of 0.25 m^2 strains it
    let s = ok(&format!("{TRIANGLE}ks = 2.0\nrest = 0.25\n"));
    let f = named(&s, "area");
    let e = f.potential(&s.state.x).unwrap();
    assert!(e > 0.0, "{e}");

    let s = ok(r#"
dim = 3
[[particle]]
x = [0.0, 0.0, 0.0]
mass = 1.0
[[particle]]
x = [1.0, 0.0, 0.0]
mass = 1.0
[[particle]]
x = [0.0, 1.0, 0.0]
mass = 1.0
[[particle]]
x = [0.0, 0.0, 1.0]
mass = 1.0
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
"#);
    assert_eq!((term(&s, "area"), term(&s, "volume")), (1, 1));
}

const TET_OBJ: &str =
    "# a tetrahedron's surface\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n";

fn mesh_scene(obj_name: &str, extra: &str) -> String {
    format!(
        "dim = 3\n[[mesh]]\nfile = \"{obj_name}\"\ndensity = 2.0\nstructural = {{ ks = 100.0, kd = 0.1 }}\nbend = {{ ks = 1.0 }}\n{extra}\n"
    )
}

#[test]
fn mesh_relative_to_the_scene_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("meshes")).unwrap();
    std::fs::write(dir.path().join("meshes/tet.obj"), TET_OBJ).unwrap();
    let scene_path = dir.path().join("scene.toml");
    std::fs::write(
        &scene_path,
        mesh_scene("meshes/tet.obj", "pin = [0]\noffset = [0.0, 0.0, 2.0]"),
    )
    .unwrap();
    // from a file: relative to the scene's folder, whatever the working directory
    let s = scene::load(&scene_path, &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.counts.particles, 4);
    assert_eq!(term(&s, "structural"), 6);
    assert_eq!(term(&s, "bend"), 6);
    assert_eq!(fixed(&s), vec![0]);
    assert!((s.state.x[2] - 2.0).abs() < 1e-12, "offset");
    // masses: density * (a third of each triangle at the vertex); total = density * surface area
    let area = 1.5 + 0.5 * 3f64.sqrt();
    let total: f64 = (0..4).map(|p| s.system.mass.m[3 * p]).sum();
    assert!((total - 2.0 * area).abs() < 1e-12, "{total}");
    // load_str: relative to the folder of the name it is given
    let text = std::fs::read_to_string(&scene_path).unwrap();
    let name = scene_path.display().to_string();
    let s = scene::load_str(&text, &name, &[]).unwrap();
    assert_eq!(s.counts.particles, 4);
    // a missing mesh file names the key
    let e = scene::load_str(&mesh_scene("nope.obj", ""), FILE, &[]).unwrap_err();
    assert_eq!(e.key, "mesh[0].file", "{e}");
}

#[test]
fn mesh_bad_face_index_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n# a comment\nf 1 2 4\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("flat.obj"),
        "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
    )
    .unwrap();
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, mesh_scene("bad.obj", "")).unwrap();
    let e = scene::load(&path, &[]).unwrap_err();
    assert_eq!(e.file, path.display().to_string());
    assert_eq!(e.key, "mesh[0].file", "{e}");
    assert!(e.message.contains("line 5"), "{e}");
    assert!(e.message.contains("bad.obj"), "{e}");
    assert!(e.message.contains('4'), "{e}");
    std::fs::write(&path, mesh_scene("flat.obj", "")).unwrap();
    let e = scene::load(&path, &[]).unwrap_err();
    assert_eq!(e.key, "mesh[0].file", "{e}");
    assert!(
        e.message.contains("line 4") && e.message.contains("degenerate"),
        "{e}"
    );
    // a pin beyond the mesh
    std::fs::write(dir.path().join("tet.obj"), TET_OBJ).unwrap();
    std::fs::write(&path, mesh_scene("tet.obj", "pin = [4]")).unwrap();
    let e = scene::load(&path, &[]).unwrap_err();
    assert_eq!(e.key, "mesh[0].pin[0]", "{e}");
}

#[test]
fn bad_input_names_the_file_and_the_key() {
    // unknown key, at the top of a table and inside a sub-table
    let e = bad(
        &CLOTH.replace("nx = 5", "nx = 5\ncolour = \"red\""),
        "cloth[0].colour",
    );
    assert!(e.message.contains("unknown"), "{e}");
    bad(
        &CLOTH.replace("shear = { ks = 50.0 }", "shear = { ks = 50.0, kdd = 1.0 }"),
        "cloth[0].shear.kdd",
    );
    // a missing key
    let e = bad(&CLOTH.replace("nx = 5\n", ""), "cloth[0].nx");
    assert!(e.message.contains("missing"), "{e}");
    // a wrong type
    bad(&CLOTH.replace("nx = 5", "nx = \"five\""), "cloth[0].nx");
    // a bad corner name
    let e = bad(
        &CLOTH.replace("\"top-right\"", "\"top-middle\""),
        "cloth[0].pin[1]",
    );
    assert!(e.message.contains("top-left"), "{e}");
    // a pin index beyond the grid
    bad(&CLOTH.replace("\"top-right\"", "20"), "cloth[0].pin[1]");
    // negative ks
    let e = bad(
        &CLOTH.replace("shear = { ks = 50.0 }", "shear = { ks = -50.0 }"),
        "cloth[0].shear.ks",
    );
    assert!(e.message.contains("-50"), "{e}");
    bad(&CLOTH.replace("nx = 5", "nx = 1"), "cloth[0].nx");
    bad(&CLOTH.replace("mass = 2.0", "mass = -2.0"), "cloth[0].mass");
    bad(&CLOTH.replace("width = 1.0", "width = 0.0"), "cloth[0].width");
    bad(
        &CLOTH.replace("nx = 5", "nx = 5\nplane = \"xw\""),
        "cloth[0].plane",
    );
    bad(
        &CLOTH.replace("nx = 5", "nx = 5\norigin = [0.0, 1.0]"),
        "cloth[0].origin",
    );
    bad(
        &CLOTH.replace("nx = 5", "nx = 5\nstretch_energy = { ks_u = 1.0, ks_v = -1.0 }"),
        "cloth[0].stretch_energy.ks_v",
    );
    bad(
        &CLOTH.replace("nx = 5", "nx = 5\nbend_energy = { ks = -1.0 }"),
        "cloth[0].bend_energy.ks",
    );
    // a chain's own ks and spacing
    let chain = "dim = 3\n[[chain]]\nn = 3\nstart = [0.0, 0.0, 0.0]\nspacing = 0.1\nmass = 1.0\nks = 10.0\n";
    bad(&chain.replace("ks = 10.0", "ks = -10.0"), "chain[0].ks");
    bad(
        &chain.replace("spacing = 0.1", "spacing = -0.1"),
        "chain[0].spacing",
    );
    bad(&chain.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0]"), "chain[0].start");
    // a lattice in a 2D scene
    let e = bad(
        "dim = 2\n[[lattice]]\nn = [2, 2, 2]\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\n",
        "lattice[0]",
    );
    assert!(e.message.contains("dim = 3"), "{e}");
    bad(
        "dim = 3\n[[lattice]]\nn = [2, 2, 2]\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nsplit = \"seven\"\n",
        "lattice[0].split",
    );
    bad(
        "dim = 3\n[[lattice]]\nn = [2, 2, 2]\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\npin = [8]\n",
        "lattice[0].pin[0]",
    );
    bad(
        "dim = 3\n[[lattice]]\nn = [2, 2, 2]\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nbraces = { ks = -1.0 }\n",
        "lattice[0].braces.ks",
    );
    // a bad index in [[area]]
    let tri = format!("{TRIANGLE}ks = 10.0\n");
    let e = bad(&tri.replace("c = 2", "c = 3"), "area[0].c");
    assert!(e.message.contains('3'), "{e}");
    bad(&tri.replace("c = 2", "c = 1"), "area[0].c");
    bad(&tri.replace("c = 2", "c = -1"), "area[0].c");
    bad(&tri.replace("ks = 10.0", "ks = -10.0"), "area[0].ks");
    bad(&tri.replace("ks = 10.0", "ks = 10.0\nkd = -1.0"), "area[0].kd");
    bad(&tri.replace("ks = 10.0", "ks = 10.0\nrest = nan"), "area[0].rest");
    bad(
        &tri.replace("ks = 10.0", "ks = 10.0\ncolour = 1"),
        "area[0].colour",
    );
    // a volume element in 2D, a bad volume index
    bad(
        &format!("{tri}\n[[volume]]\na = 0\nb = 1\nc = 2\nd = 3\nks = 1.0\n"),
        "volume[0]",
    );
    // a table written as a plain table, not an array of tables
    bad("dim = 3\n[cloth]\nwidth = 1.0\n", "cloth");
}

#[test]
fn overrides_on_generator_keys() {
    let s = ok_with(CLOTH, &["cloth.0.nx=8"]);
    assert_eq!(s.counts.particles, 8 * 4);
    assert_eq!(term(&s, "structural"), 4 * 7 + 8 * 3);
    let s = ok_with(CLOTH, &["cloth[0].ny=6", "cloth.*.structural.ks=1e4"]);
    assert_eq!(s.counts.particles, 5 * 6);
    let s = ok_with(CLOTH, &["cloth.0.pin=[0]"]);
    assert_eq!(fixed(&s), vec![0]);
    // an override giving an optional key that was not in the file
    let s = ok_with(CLOTH, &["cloth.0.shear_energy={ ks = 10.0 }"]);
    assert_eq!(term(&s, "cloth-shear"), 2 * 4 * 3);
    // a bad override value names the generator key
    let e = scene::load_str(CLOTH, FILE, &["cloth.0.nx=0".to_string()]).unwrap_err();
    assert_eq!(e.key, "cloth[0].nx", "{e}");
    // an override on a table the scene does not have
    let e = scene::load_str(CLOTH, FILE, &["chain.0.n=3".to_string()]).unwrap_err();
    assert_eq!(e.key, "chain.0.n", "{e}");
}
