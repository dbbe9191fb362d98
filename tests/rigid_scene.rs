//! `[[body]]` scenes (issue 13): shapes, `inertia = [...]`, mass or density, the OBJ mesh's
//! inertia by the divergence theorem through the loader, bad keys named with the file (exit 2,
//! nothing written), and bodies.csv / energy.csv of a run from the command line.

mod common;

use stiffbench::scene::{self, InputError};

const FILE: &str = "test.toml";

fn body(lines: &str) -> String {
    format!("dim = 3\n[[body]]\n{lines}\n")
}

fn bad(text: &str, key: &str) -> InputError {
    let e = scene::load_str(text, FILE, &[]).expect_err(&format!("accepted, but {key} is wrong:\n{text}"));
    assert_eq!((e.file.as_str(), e.key.as_str()), (FILE, key), "{e}");
    assert!(e.to_string().starts_with(&format!("{FILE}: {key}: ")), "{e}");
    e
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs()
}

/// Every shape's moments through the loader; density gives `rho V`; `inertia` overrides.
#[test]
fn shapes_mass_density_and_inertia_override() {
    let sc = common::load_scene(&body(
        "shape = \"box\"\nsize = [0.2, 0.4, 0.6]\ndensity = 1000.0\nx = [0.0, 0.0, 0.0]",
    ));
    let p = &sc.bodies[0].props;
    assert!(close(p.mass, 48.0));
    assert!(close(p.moments[0], 48.0 * (0.16 + 0.36) / 12.0));
    let sc = common::load_scene(&body(
        "shape = \"sphere\"\nradius = 0.5\nmass = 2.0\nx = [0.0, 0.0, 1.0]",
    ));
    assert!(close(sc.bodies[0].props.moments[1], 0.4 * 2.0 * 0.25));
    let sc = common::load_scene(&body("shape = \"cylinder\"\nradius = 0.1\nlength = 1.0\nmass = 3.0\nx = [0.0, 0.0, 0.0]\ninertia = [1.0, 2.0, 3.0]"));
    assert_eq!(sc.bodies[0].props.moments, [1.0, 2.0, 3.0]);
    let m = &sc.system.mass.m;
    assert_eq!(&m[m.len() - 6..], &[3.0, 3.0, 3.0, 1.0, 2.0, 3.0]);
    let sc = common::load_scene("dim = 2\n[[body]]\nshape = \"rectangle\"\nsize = [0.6, 0.4]\nmass = 2.0\nx = [0.0, 0.0]\nangle = 0.3\nomega = 1.5\n");
    assert!(close(sc.bodies[0].props.moments[2], 2.0 * (0.09 + 0.04) / 3.0));
    assert_eq!(sc.system.layout.nv(), 3);
    assert_eq!(&sc.state.x[..], &[0.0, 0.0, 0.3]);
    assert_eq!(&sc.state.v[..], &[0.0, 0.0, 1.5]);
    let sc = common::load_scene(
        "dim = 2\n[[body]]\nshape = \"disk\"\nradius = 0.5\nmass = 4.0\nx = [0.0, 0.0]\ninertia = 7.0\n",
    );
    assert_eq!(sc.bodies[0].props.moments[2], 7.0);
}

/// The loader's mesh: a closed OBJ box offset from its origin has the box's principal moments
/// (Mirtich's volume integrals by the divergence theorem), its centre of mass at the offset, and
/// `x` places that centre; an open mesh is refused.
#[test]
fn an_obj_mesh_body_has_the_closed_form_inertia() {
    let dir = common::tmp_dir("rigid", "mesh");
    let (a, b, c) = (0.2, 0.5, 0.9);
    let mut obj = String::new();
    for i in 0..8 {
        let p = [
            if i & 1 == 0 { -a } else { a },
            if i & 2 == 0 { -b } else { b },
            if i & 4 == 0 { -c } else { c },
        ];
        // offset by (1, 2, 3): the centre of mass is not the mesh origin
        obj += &format!(
            "v {} {} {}\n",
            0.5 * p[0] + 1.0,
            0.5 * p[1] + 2.0,
            0.5 * p[2] + 3.0
        );
    }
    for q in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        obj += &format!("f {} {} {} {}\n", q[0], q[1], q[2], q[3]);
    }
    std::fs::write(dir.join("box.obj"), obj).unwrap();
    let path = dir.join("scene.toml");
    std::fs::write(
        &path,
        body("shape = \"mesh\"\npath = \"box.obj\"\nmass = 3.0\nx = [0.0, 0.0, 1.0]"),
    )
    .unwrap();
    let sc = scene::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
    let p = &sc.bodies[0].props;
    // the mesh's principal moments come in ascending order
    let want = [
        3.0 * (a * a + b * b) / 12.0,
        3.0 * (a * a + c * c) / 12.0,
        3.0 * (b * b + c * c) / 12.0,
    ];
    for k in 0..3 {
        assert!(
            (p.moments[k] - want[k]).abs() < 1e-12,
            "{:?} against {want:?}",
            p.moments
        );
        assert!((p.centre[k] - [1.0, 2.0, 3.0][k]).abs() < 1e-12);
    }
    assert_eq!(&sc.state.x[..3], &[0.0, 0.0, 1.0]);
    // an inside-out mesh is refused, naming the key
    let flipped = std::fs::read_to_string(dir.join("box.obj"))
        .unwrap()
        .replace("f 1 3 4 2", "f 2 4 3 1");
    std::fs::write(
        dir.join("open.obj"),
        flipped
            .lines()
            .filter(|l| !l.starts_with("f 5"))
            .collect::<Vec<_>>()
            .join("\n"),
    )
    .unwrap();
    std::fs::write(
        &path,
        body("shape = \"mesh\"\npath = \"open.obj\"\nmass = 3.0\nx = [0.0, 0.0, 1.0]"),
    )
    .unwrap();
    let e = scene::load(&path, &[]).expect_err("an open mesh");
    assert_eq!(e.key, "body[0].path", "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Bad body input names the key.
#[test]
fn bad_bodies_name_the_key() {
    bad(
        &body("shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\ncolour = 1"),
        "body[0].colour",
    );
    bad(
        &body("shape = \"cone\"\nmass = 1.0\nx = [0.0, 0.0, 0.0]"),
        "body[0].shape",
    );
    bad(
        &body("shape = \"sphere\"\nmass = 1.0\nx = [0.0, 0.0, 0.0]"),
        "body[0].radius",
    );
    bad(
        &body("shape = \"sphere\"\nradius = -1.0\nmass = 1.0\nx = [0.0, 0.0, 0.0]"),
        "body[0].radius",
    );
    bad(
        &body("shape = \"box\"\nsize = [1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]"),
        "body[0].size",
    );
    bad(
        &body("shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 0.0\nx = [0.0, 0.0, 0.0]"),
        "body[0].mass",
    );
    bad(&body("shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\nq = [0.0, 0.0, 0.0, 0.0]"), "body[0].q");
    bad(&body("shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\ninertia = [1.0, -2.0, 3.0]"), "body[0].inertia");
    bad(
        &body("shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]\nomega = [1.0, 2.0]"),
        "body[0].omega",
    );
    bad(
        &body("shape = \"mesh\"\npath = \"no-such-file.obj\"\nmass = 1.0\nx = [0.0, 0.0, 0.0]"),
        "body[0].path",
    );
    bad(
        "dim = 2\n[[body]]\nshape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0]\n",
        "body[0].shape",
    );
    let two = body("shape = \"box\"\nsize = [1.0, 1.0, 1.0]\nmass = 1.0\nx = [0.0, 0.0, 0.0]");
    bad(
        &format!(
            "{two}[[spring]]\na = {{ body = 3, at = [0.0, 0.0, 0.0] }}\nanchor = [0.0, 0.0, 1.0]\nks = 1.0\n"
        ),
        "spring[0].a.body",
    );
    bad(
        &format!(
            "{two}[[spring]]\na = {{ body = 0, at = [0.0, 0.0] }}\nanchor = [0.0, 0.0, 1.0]\nks = 1.0\n"
        ),
        "spring[0].a.at",
    );
    bad(
        &format!("{two}[[spring]]\na = {{ body = 0, where = 1 }}\nanchor = [0.0, 0.0, 1.0]\nks = 1.0\n"),
        "spring[0].a.where",
    );
    bad(
        &format!("{two}[rigid]\ngyroscopic = \"sometimes\"\n"),
        "rigid.gyroscopic",
    );
    bad("dim = 3\n[[particle]]\nx = [0.0, 0.0, 0.0]\nmass = 1.0\n[[spring]]\na = { body = 0 }\nanchor = [0.0, 0.0, 1.0]\nks = 1.0\n", "spring[0]");
}

const SCENE: &str = r#"
dim = 3
[integrator]
name = "rk4"
dt = 0.01
t_end = 0.1
[[particle]]
x = [0.0, 0.0, 1.0]
mass = 1.0
fixed = true
[[body]]
shape = "box"
size = [1.0, 2.0, 3.0]
mass = 1.0
x = [0.5, 0.0, 0.0]
q = [2.0, 0.0, 0.0, 0.0]
v = [0.1, 0.0, 0.0]
omega = [0.0, 0.0, 2.0]
"#;

/// The command line writes bodies.csv (the contract's header, one row per body per step, the
/// world angular velocity), trajectory.csv with the particles only, and the rotational kinetic
/// energy `1/2 J3 w^2 + 1/2 m v^2` in `kinetic`; bad input exits 2 and writes nothing.
#[test]
fn run_writes_bodies_csv_and_bad_input_exits_2() {
    let dir = common::tmp_dir("rigid", "cli");
    let scene = dir.join("top.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.join("out");
    let st = common::bin()
        .args(["run", scene.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let csv = std::fs::read_to_string(out.join("bodies.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,body,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 11);
    let first = &rows[0];
    assert_eq!(&first[..9], &[0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    assert_eq!(&first[9..], &[0.1, 0.0, 0.0, 0.0, 0.0, 2.0]);
    let last = &rows[10];
    // a spin about z at 2 rad/s for 0.1 s: q = (cos 0.1, 0, 0, sin 0.1)
    assert!(
        (last[5] - 0.1f64.cos()).abs() < 1e-9 && (last[8] - 0.1f64.sin()).abs() < 1e-9,
        "{last:?}"
    );
    assert!((last[2] - 0.51).abs() < 1e-12 && (last[14] - 2.0).abs() < 1e-12);
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(traj.lines().count(), 1 + 11);
    let energy = std::fs::read_to_string(out.join("energy.csv")).unwrap();
    let header: Vec<&str> = energy.lines().next().unwrap().split(',').collect();
    let row: Vec<f64> = energy
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|c| c.parse().unwrap())
        .collect();
    let kinetic = 0.5 * 0.01 + 0.5 * (5.0 / 12.0) * 4.0;
    assert!(
        (row[1] - kinetic).abs() < 1e-12,
        "kinetic {} against {kinetic}",
        row[1]
    );
    let lz = header.iter().position(|h| *h == "lz").unwrap();
    assert!((row[lz] - 5.0 / 12.0 * 2.0).abs() < 1e-12, "lz {}", row[lz]);
    // bad input: exit 2, the file and the key named, nothing written
    std::fs::write(
        &scene,
        SCENE.replace("mass = 1.0\nx = [0.5", "mass = 1.0\nmood = 1\nx = [0.5"),
    )
    .unwrap();
    let out2 = dir.join("out2");
    let st = common::bin()
        .args(["run", scene.to_str().unwrap(), "--out", out2.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("top.toml") && err.contains("body[0].mood"), "{err}");
    assert!(!out2.exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// `stiffbench check` lists the bodies and their principal moments.
#[test]
fn check_lists_the_bodies() {
    let dir = common::tmp_dir("rigid", "check");
    let scene = dir.join("top.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let st = common::bin()
        .args(["check", scene.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&st.stdout);
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(
        text.contains("bodies: 1 (0 fixed)") && text.contains("body 0: box, mass 1.000000e0 kg"),
        "{text}"
    );
    assert!(text.contains("term gyroscopic: 1"), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}
