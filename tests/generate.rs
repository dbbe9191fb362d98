//! Generators: the documented counts of particles, springs, triangles and tetrahedra
//! (docs/generators.md), OBJ meshes and their errors, and a hanging cloth that comes to rest under
//! implicit Euler with its energy never increasing.

use std::collections::HashSet;
use std::path::PathBuf;
use stiffbench::generate::ClothPin as Pin;
use stiffbench::generate::{
    parse_obj, read_obj, Chain, ClothGrid, Corner, Lattice, ObjError, ObjOptions, Plane, SpringKind,
    SpringParams, Structure, SystemOptions, TetSplit,
};
use stiffbench::run::{simulate, RunConfig};

fn assert_springs_at_rest_and_distinct(s: &Structure) {
    s.validate().unwrap();
    let mut seen = HashSet::new();
    for l in &s.springs {
        assert!(
            (l.rest - s.distance(l.a, l.b)).abs() <= 1e-12 * (1.0 + l.rest),
            "{l:?}"
        );
        assert!(l.rest > 0.0, "{l:?}");
        assert!(
            seen.insert((l.a.min(l.b), l.a.max(l.b))),
            "duplicate spring {l:?}"
        );
    }
}

fn tet_volume(s: &Structure, t: [usize; 4]) -> f64 {
    let p = t.map(|i| s.point3(i));
    let e = |k: usize| [p[k][0] - p[0][0], p[k][1] - p[0][1], p[k][2] - p[0][2]];
    let (a, b, c) = (e(1), e(2), e(3));
    (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0]))
        / 6.0
}

#[test]
fn chain_counts_positions_and_pin() {
    for n in [2usize, 3, 10] {
        let mut c = Chain::new(n, &[0.0, 0.0, 1.0], &[3.0, 0.0, -4.0], 0.1, 2.0);
        c.bend = Some(SpringParams::new(10.0, 0.1));
        let s = c.build().unwrap();
        assert_eq!(s.dim, 3);
        assert_eq!(s.n_particles(), n);
        assert_eq!(s.count(SpringKind::Structural), n - 1);
        assert_eq!(s.count(SpringKind::Bend), n - 2);
        assert_eq!(s.count(SpringKind::Shear), 0);
        assert!((s.total_mass() - 2.0).abs() < 1e-12);
        assert!(s.fixed[0] && s.fixed[1..].iter().all(|f| !f));
        let last = s.point(n - 1);
        let len = 0.1 * (n - 1) as f64;
        assert!((last[0] - 0.6 * len).abs() < 1e-12 && (last[2] - (1.0 - 0.8 * len)).abs() < 1e-12);
        assert_springs_at_rest_and_distinct(&s);
        assert_eq!(s.param(SpringKind::Bend), SpringParams::new(10.0, 0.1));
    }
    // 2D, no bend, free first particle
    let mut c = Chain::new(5, &[1.0, 2.0], &[0.0, -1.0], 0.5, 1.0);
    c.pin_first = false;
    let s = c.build().unwrap();
    assert_eq!((s.dim, s.n_particles(), s.springs.len()), (2, 5, 4));
    assert!(s.fixed.iter().all(|f| !f));
    assert_eq!(s.point(4), &[1.0, 0.0]);
    // bad descriptions
    assert!(Chain::new(1, &[0.0, 0.0], &[1.0, 0.0], 0.1, 1.0).build().is_err());
    assert!(Chain::new(3, &[0.0, 0.0], &[0.0, 0.0], 0.1, 1.0).build().is_err());
    assert!(Chain::new(3, &[0.0, 0.0], &[1.0, 0.0, 0.0], 0.1, 1.0)
        .build()
        .is_err());
    assert!(Chain::new(3, &[0.0, 0.0], &[1.0, 0.0], -0.1, 1.0)
        .build()
        .is_err());
}

#[test]
fn cloth_grid_counts() {
    for (nx, ny) in [(2usize, 2usize), (2, 3), (3, 5), (5, 2), (8, 8), (17, 9)] {
        let s = ClothGrid::new(2.0, 1.0, nx, ny, 1.5).build().unwrap();
        assert_eq!(s.n_particles(), nx * ny);
        assert_eq!(
            s.count(SpringKind::Structural),
            ny * (nx - 1) + nx * (ny - 1),
            "{nx}x{ny}"
        );
        assert_eq!(s.count(SpringKind::Shear), 2 * (nx - 1) * (ny - 1), "{nx}x{ny}");
        assert_eq!(
            s.count(SpringKind::Bend),
            ny * (nx.saturating_sub(2)) + nx * (ny.saturating_sub(2)),
            "{nx}x{ny}"
        );
        assert_eq!(s.triangles.len(), 2 * (nx - 1) * (ny - 1));
        assert!(s.tetrahedra.is_empty());
        assert!((s.total_mass() - 1.5).abs() < 1e-12);
        assert!(s.mass.iter().all(|m| (m - 1.5 / (nx * ny) as f64).abs() < 1e-15));
        assert_springs_at_rest_and_distinct(&s);
        // the triangles are counter-clockwise in (u, v) and tile the rectangle
        let area: f64 = s.triangles.iter().map(|t| t.rest_area()).sum();
        assert!(s.triangles.iter().all(|t| t.rest_area() > 0.0));
        assert!((area - 2.0).abs() < 1e-12);
        // rest (u, v) are the in-plane coordinates: XZ plane, u = x, v = z
        for t in &s.triangles {
            for k in 0..3 {
                let p = s.point(t.v[k]);
                assert!(
                    (p[0] - t.uv[k][0]).abs() < 1e-12 && (p[2] - t.uv[k][1]).abs() < 1e-12 && p[1] == 0.0
                );
            }
        }
    }
}

#[test]
fn cloth_grid_kinds_pins_and_planes() {
    let (nx, ny) = (4, 3);
    let mut g = ClothGrid::new(1.0, 1.0, nx, ny, 1.0);
    g.shear = None;
    g.bend = None;
    g.structural = Some(SpringParams::new(500.0, 2.0));
    g.pins = vec![
        Pin::Corner(Corner::TopLeft),
        Pin::Corner(Corner::BottomRight),
        Pin::Index(5),
    ];
    let s = g.build().unwrap();
    assert_eq!(s.springs.len(), ny * (nx - 1) + nx * (ny - 1));
    assert_eq!(s.param(SpringKind::Structural), SpringParams::new(500.0, 2.0));
    let pinned: Vec<usize> = (0..s.n_particles()).filter(|&p| s.fixed[p]).collect();
    assert_eq!(pinned, vec![3, 5, 8]);
    // corner names and positions: top = far end of v
    assert_eq!(Corner::parse("top-right"), Some(Corner::TopRight));
    assert_eq!(Corner::parse("middle"), None);
    assert_eq!(Pin::parse("bottom-left"), Some(Pin::Corner(Corner::BottomLeft)));
    assert_eq!(Pin::parse("7"), Some(Pin::Index(7)));
    assert_eq!(Pin::parse("left"), None);
    assert_eq!(Corner::TopRight.index(nx, ny), 11);
    assert_eq!(Corner::BottomLeft.index(nx, ny), 0);
    assert_eq!(s.point(Corner::TopRight.index(nx, ny)), &[1.0, 0.0, 1.0]);
    for name in ["top-left", "top-right", "bottom-left", "bottom-right"] {
        assert_eq!(Corner::parse(name).unwrap().name(), name);
    }
    // a pin out of range
    let mut g2 = ClothGrid::new(1.0, 1.0, 2, 2, 1.0);
    g2.pins = vec![Pin::Index(4)];
    assert!(g2.build().is_err());
    // planes: XY and custom axes with an origin; 2D
    let mut g3 = ClothGrid::new(2.0, 1.0, 3, 3, 1.0);
    g3.plane = Plane::Axes {
        u: [0.0, 2.0, 0.0],
        v: [1.0, 1.0, 0.0],
    };
    g3.origin = [1.0, 1.0, 1.0];
    let s3 = g3.build().unwrap();
    assert_eq!(s3.point(2), &[1.0, 3.0, 1.0]);
    let top_left = s3.point(6);
    assert!((top_left[0] - 2.0).abs() < 1e-12 && (top_left[1] - 1.0).abs() < 1e-12);
    let mut g4 = ClothGrid::new(2.0, 1.0, 3, 3, 1.0);
    g4.plane = Plane::Axes {
        u: [1.0, 0.0, 0.0],
        v: [2.0, 0.0, 0.0],
    };
    assert!(g4.build().is_err());
    let mut g5 = ClothGrid::new(2.0, 1.0, 3, 3, 1.0);
    g5.dim = 2;
    g5.plane = Plane::XY;
    let s5 = g5.build().unwrap();
    assert_eq!((s5.dim, s5.x.len()), (2, 18));
    assert_eq!(s5.point(8), &[2.0, 1.0]);
    assert!(ClothGrid::new(1.0, 1.0, 1, 4, 1.0).build().is_err());
}

#[test]
fn lattice_counts_and_tetrahedra() {
    for [nx, ny, nz] in [[2usize, 2, 2], [3, 4, 5], [2, 3, 2], [4, 4, 4]] {
        for split in [TetSplit::Five, TetSplit::Six] {
            let mut l = Lattice::new([nx, ny, nz], [1.0, 2.0, 3.0], 2.0);
            l.bend = Some(SpringParams::new(50.0, 0.0));
            l.tets = Some(split);
            let s = l.build().unwrap();
            let cells = (nx - 1) * (ny - 1) * (nz - 1);
            assert_eq!(s.n_particles(), nx * ny * nz);
            assert_eq!(
                s.count(SpringKind::Structural),
                (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
            );
            let faces = (nx - 1) * (ny - 1) * nz + (nx - 1) * ny * (nz - 1) + nx * (ny - 1) * (nz - 1);
            assert_eq!(
                s.count(SpringKind::Shear),
                2 * faces + 4 * cells,
                "{nx}x{ny}x{nz}"
            );
            let bend = (nx - 2) * ny * nz + nx * (ny - 2) * nz + nx * ny * (nz - 2);
            assert_eq!(s.count(SpringKind::Bend), bend);
            let per = if split == TetSplit::Five { 5 } else { 6 };
            assert_eq!(s.tetrahedra.len(), per * cells);
            assert_springs_at_rest_and_distinct(&s);
            assert!((s.total_mass() - 2.0).abs() < 1e-12);
            // positive orientation, filling the box exactly
            let vols: Vec<f64> = s.tetrahedra.iter().map(|&t| tet_volume(&s, t)).collect();
            assert!(vols.iter().all(|v| *v > 0.0));
            assert!((vols.iter().sum::<f64>() - 6.0).abs() < 1e-9);
            // conforming: every interior triangle face is shared by exactly two tetrahedra
            let mut faces_seen = std::collections::HashMap::new();
            for t in &s.tetrahedra {
                for skip in 0..4 {
                    let mut f: Vec<usize> = (0..4).filter(|&k| k != skip).map(|k| t[k]).collect();
                    f.sort();
                    *faces_seen.entry(f).or_insert(0) += 1;
                }
            }
            assert!(faces_seen.values().all(|&c| c == 1 || c == 2));
            let boundary = faces_seen.values().filter(|&&c| c == 1).count();
            // each boundary square is cut into two triangles
            let squares = 2 * ((nx - 1) * (ny - 1) + (nx - 1) * (nz - 1) + (ny - 1) * (nz - 1));
            assert_eq!(boundary, 2 * squares, "{nx}x{ny}x{nz} {split:?}");
        }
    }
    // switches
    let mut l = Lattice::new([3, 3, 3], [1.0, 1.0, 1.0], 1.0);
    l.face_diagonals = false;
    l.body_diagonals = false;
    l.tets = None;
    l.pins = vec![0, 26];
    let s = l.build().unwrap();
    assert_eq!(s.springs.len(), 54);
    assert!(s.tetrahedra.is_empty());
    assert!(s.fixed[0] && s.fixed[26] && s.fixed.iter().filter(|f| **f).count() == 2);
    assert_eq!(s.point(l.index(2, 1, 0)), &[1.0, 0.5, 0.0]);
    l.pins = vec![27];
    assert!(l.build().is_err());
}

const QUAD_AND_TRIANGLE: &str = "\
# a unit square (one quad) and a triangle sharing its right edge
o square
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 5 5 5   # unused: dropped
vt 0 0
vn 0 0 1
f 1/1/1 2/1/1 3/1/1 4/1/1
v 2 0.5 0
f -5//1 -1 -4
";

#[test]
fn obj_mesh_counts_masses_and_bend() {
    let opts = ObjOptions {
        density: 0.3,
        structural: SpringParams::new(100.0, 1.0),
        bend: Some(SpringParams::new(5.0, 0.0)),
    };
    let s = parse_obj(QUAD_AND_TRIANGLE, "quad.obj", &opts).unwrap();
    // vertices 1-4 and 6 (the fifth is unused)
    assert_eq!(s.n_particles(), 5);
    assert_eq!(s.point(4), &[2.0, 0.5, 0.0]);
    assert_eq!(s.triangles.len(), 3);
    assert_eq!(s.triangles[2].v, [1, 4, 2]);
    // edges: square 4 + diagonal 1 + triangle 2 new = 7; interior edges: diagonal and right side
    assert_eq!(s.count(SpringKind::Structural), 7);
    assert_eq!(s.count(SpringKind::Bend), 2);
    assert_springs_at_rest_and_distinct(&s);
    let area = 1.0 + 0.5;
    assert!((s.total_mass() - 0.3 * area).abs() < 1e-12);
    // vertex 0 is in two triangles of area 1/2, vertex 3 in one: m = 0.3 * (sum of areas) / 3
    assert!((s.mass[0] - 0.1).abs() < 1e-12);
    assert!((s.mass[3] - 0.05).abs() < 1e-12);
    // rest uv: counter-clockwise, areas equal to the 3D areas
    for t in &s.triangles {
        assert!(t.rest_area() > 0.0);
    }
    let uv_area: f64 = s.triangles.iter().map(|t| t.rest_area()).sum();
    assert!((uv_area - area).abs() < 1e-12);
    // without bend springs
    let s2 = parse_obj(QUAD_AND_TRIANGLE, "quad.obj", &ObjOptions::default()).unwrap();
    assert_eq!(
        (s2.count(SpringKind::Structural), s2.count(SpringKind::Bend)),
        (7, 0)
    );
    // a closed tetrahedron surface: 4 faces, 6 edges, 6 bend springs (every edge interior)
    let tet = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n";
    let s3 = parse_obj(tet, "tet.obj", &opts).unwrap();
    assert_eq!((s3.n_particles(), s3.triangles.len()), (4, 4));
    assert_eq!(
        (s3.count(SpringKind::Structural), s3.count(SpringKind::Bend)),
        (6, 6)
    );
}

fn temp_obj(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn obj_file_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ObjOptions::default();
    let ok = temp_obj(&dir, "ok.obj", QUAD_AND_TRIANGLE);
    assert_eq!(read_obj(&ok, &opts).unwrap().triangles.len(), 3);

    let cases: [(&str, &str, usize, &str); 10] = [
        (
            "bad_index.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
            4,
            "face index 4 is out of range",
        ),
        (
            "zero_index.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
            4,
            "face index 0",
        ),
        (
            "neg_index.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf -1 -2 -4\n",
            5,
            "face index -4",
        ),
        (
            "forward.obj",
            "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n",
            3,
            "out of range",
        ),
        (
            "collinear.obj",
            "v 0 0 0\nv 1 0 0\nv 2 0 0\n# a comment\nf 1 2 3\n",
            5,
            "degenerate triangle",
        ),
        (
            "repeated.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2\n",
            4,
            "degenerate",
        ),
        (
            "bad_number.obj",
            "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n",
            2,
            "malformed number 'zero'",
        ),
        (
            "bad_face.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x/1\n",
            4,
            "malformed number 'x/1'",
        ),
        (
            "short_face.obj",
            "v 0 0 0\nv 1 0 0\nf 1 2\n",
            3,
            "at least 3 vertices",
        ),
        ("short_vertex.obj", "v 0 0\n", 1, "3 coordinates"),
    ];
    for (name, text, line, what) in cases {
        let p = temp_obj(&dir, name, text);
        let err = read_obj(&p, &opts).expect_err(name);
        assert_eq!(err.line(), Some(line), "{name}: {err}");
        let msg = err.to_string();
        assert!(msg.contains(name), "{msg}");
        assert!(msg.contains(&format!("line {line}:")), "{msg}");
        assert!(msg.contains(what), "{name}: {msg}");
    }
    // a degenerate triangle inside a fan: the second triangle of the polygon
    let p = temp_obj(
        &dir,
        "fan.obj",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 1 2 0\nf 1 2 3 4 1\n",
    );
    let err = read_obj(&p, &opts).unwrap_err();
    assert!(
        matches!(
            err,
            ObjError::Degenerate {
                line: 5,
                vertices: [1, 4, 1],
                ..
            }
        ),
        "{err}"
    );
    // empty meshes: nothing, or vertices only
    for (name, text) in [("empty.obj", ""), ("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")] {
        let p = temp_obj(&dir, name, text);
        let err = read_obj(&p, &opts).unwrap_err();
        assert!(matches!(err, ObjError::Empty { .. }), "{err}");
        assert!(err.to_string().contains(name) && err.to_string().contains("no faces"));
    }
    // a missing file
    let err = read_obj(&dir.path().join("missing.obj"), &opts).unwrap_err();
    assert!(matches!(err, ObjError::Io { .. }) && err.to_string().contains("missing.obj"));
    // a bad density
    let err = parse_obj(QUAD_AND_TRIANGLE, "q.obj", &ObjOptions { density: 0.0, ..opts }).unwrap_err();
    assert!(err.to_string().contains("density"));
}

#[test]
fn to_system_terms() {
    let mut g = ClothGrid::new(1.0, 1.0, 4, 4, 1.0);
    g.shear = None;
    let s = g.pin_top_corners().build().unwrap();
    let (sys, state) = s.to_system(&SystemOptions::with_gravity([0.0, 0.0, -9.81]));
    let names: Vec<(&str, usize)> = sys.forces.iter().map(|f| (f.name(), f.len())).collect();
    assert_eq!(names, vec![("gravity", 14), ("structural", 24), ("bend", 16)]);
    assert_eq!(state.x, s.x);
    assert!(state.v.iter().all(|v| *v == 0.0));
    assert_eq!(sys.layout.n_moving(), 14);
    // at rest, the springs store nothing
    let mut f = vec![0.0; sys.nv()];
    let (sys2, st2) = s.to_system(&SystemOptions::default());
    assert_eq!(sys2.forces.len(), 2);
    sys2.force(0.0, &st2.x, &st2.v, &mut f);
    assert!(f.iter().all(|c| c.abs() < 1e-9));
}

/// A hanging 8x8 cloth (two top corners pinned, gravity, damped springs) under implicit Euler at
/// h = 1/60 comes to rest, with its total energy never increasing by more than 1e-9 of the scale.
#[test]
fn hanging_cloth_comes_to_rest_with_energy_never_increasing() {
    let mut g = ClothGrid::new(1.0, 1.0, 8, 8, 1.0);
    g.structural = Some(SpringParams::new(300.0, 1.0));
    g.shear = Some(SpringParams::new(300.0, 1.0));
    g.bend = Some(SpringParams::new(30.0, 0.2));
    let s = g.pin_top_corners().build().unwrap();
    let (sys, state) = s.to_system(&SystemOptions::with_gravity([0.0, 0.0, -9.81]));
    let scale = sys.energy_scale(&state.x, &state.v);
    let mut cfg = RunConfig::new("implicit-euler", 1.0 / 60.0, 6.0);
    cfg.trajectory = false;
    let out = simulate(&sys, state, &cfg);
    assert_eq!(out.summary.status, "completed", "{:?}", out.summary.reason);
    let rec = &out.record;
    let w = rec.energy_width();
    let total: Vec<f64> = rec.energy.chunks(w).map(|r| r[3]).collect();
    assert_eq!(total.len(), 361);
    let mut worst: f64 = 0.0;
    for k in 1..total.len() {
        worst = worst.max(total[k] - total[k - 1]);
    }
    assert!(
        worst <= 1e-9 * scale,
        "energy rose by {worst:.3e} J (scale {scale:.3e} J)"
    );
    eprintln!(
        "scale {scale:.4e} E0 {:.6e} Eend {:.6e} worst {worst:.3e}",
        total[0],
        total[total.len() - 1]
    );
    // it lost energy by sagging and came to rest
    assert!(total[total.len() - 1] < total[0] - 1e-3 * scale);
    let ke: Vec<f64> = rec.energy.chunks(w).map(|r| r[1]).collect();
    let ke_max = ke.iter().cloned().fold(0.0, f64::max);
    assert!(ke_max > 1e-4 * scale, "it should have moved");
    assert!(
        ke[ke.len() - 1] < 1e-6 * ke_max,
        "still moving: {:.3e} J of {:.3e}",
        ke[ke.len() - 1],
        ke_max
    );
    let vmax = out.state.v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(vmax < 1e-3, "max speed {vmax}");
    // the pinned corners did not move, the bottom sagged
    let top_right = 63;
    assert_eq!(&out.state.x[3 * top_right..3 * top_right + 3], s.point(top_right));
    assert!(out.state.x[2] < s.point(0)[2] - 1e-3);
}
