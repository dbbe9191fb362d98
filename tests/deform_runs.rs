//! Runs of the deformable-structure scene tables under implicit Euler: a stiff constant-area
//! triangle keeps its area under a load, a hanging cloth comes to rest with its energy never
//! increasing, a jelly cube hanging by its top face keeps its volume.

mod common;

use common::{load_scene as load, run_completed as run};
use stiffbench::generate::Lattice;
use stiffbench::run::Outcome;

fn frames(o: &Outcome) -> impl Iterator<Item = &[f64]> {
    let nx = o.state.x.len();
    o.record.x.chunks(nx)
}

/// Twice the signed area of the 2D triangle (a, b, c).
fn cross2(x: &[f64], a: usize, b: usize, c: usize) -> f64 {
    let (ax, ay) = (x[2 * a], x[2 * a + 1]);
    (x[2 * b] - ax) * (x[2 * c + 1] - ay) - (x[2 * c] - ax) * (x[2 * b + 1] - ay)
}

fn triangle_scene(load: &str) -> String {
    format!(
        r#"
dim = 2
gravity = [0.0, -9.81]

[[particle]]
x = [0.0, 0.0]
mass = 1.0
fixed = true

[[particle]]
x = [1.0, 0.0]
mass = 1.0

[[particle]]
x = [0.0, 1.0]
mass = 1.0

# soft springs from the fixed vertex hold the triangle up; the area element keeps its shape's area
[[spring]]
a = 0
b = 1
ks = 50.0
kd = 0.5

[[spring]]
a = 0
b = 2
ks = 50.0
kd = 0.5

[[area]]
a = 0
b = 1
c = 2
ks = 1e6
kd = 10.0

{load}
"#
    )
}

#[test]
fn stiff_area_triangle_keeps_its_area_under_load() {
    // gravity alone, then gravity and a spring pulling the free corner 1 m away sideways
    let pull = "[[spring]]\na = 1\nanchor = [2.5, -0.5]\nks = 40.0\nrest = 0.0\n";
    for extra in ["", pull] {
        let sc = load(&triangle_scene(extra));
        assert_eq!(sc.counts.terms.iter().find(|t| t.0 == "area").unwrap().1, 1);
        let o = run(&sc, "implicit-euler", 0.01, 3.0);
        let a0 = cross2(&sc.state.x, 0, 1, 2);
        let mut worst: f64 = 0.0;
        let mut moved: f64 = 0.0;
        for x in frames(&o) {
            worst = worst.max((cross2(x, 0, 1, 2) - a0).abs() / a0.abs());
            moved = moved.max((x[2] - 1.0).hypot(x[3]));
        }
        assert!(worst < 1e-3, "relative area error {worst:e} (load: {extra:?})");
        // the load did deform the triangle: the area is kept while its shape changes
        assert!(moved > 0.05, "the free corner moved only {moved} m");
    }
}

#[test]
fn softer_area_triangle_loses_more_area() {
    // the area error falls with ks (the triangle-area experiment measures how fast)
    let mut errors = Vec::new();
    for ks in ["1e2", "1e4", "1e6"] {
        let sc = load(&triangle_scene("").replace("ks = 1e6", &format!("ks = {ks}")));
        let o = run(&sc, "implicit-euler", 0.01, 2.0);
        let a0 = cross2(&sc.state.x, 0, 1, 2);
        let worst = frames(&o)
            .map(|x| (cross2(x, 0, 1, 2) - a0).abs() / a0)
            .fold(0.0, f64::max);
        errors.push(worst);
    }
    assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
}

#[test]
fn hanging_cloth_comes_to_rest_with_energy_never_increasing() {
    let sc = load(
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]

[[cloth]]
width = 1.0
height = 1.0
nx = 8
ny = 8
mass = 1.0
pin = ["top-left", "top-right"]
structural = { ks = 300.0, kd = 1.0 }
shear = { ks = 300.0, kd = 1.0 }
bend = { ks = 30.0, kd = 0.2 }
"#,
    );
    assert_eq!(sc.counts.particles, 64);
    assert_eq!(sc.counts.fixed, 2);
    let o = run(&sc, "implicit-euler", 1.0 / 60.0, 8.0);
    let rec = &o.record;
    let w = rec.energy_width();
    let total: Vec<f64> = rec.energy.chunks(w).map(|r| r[3]).collect();
    let kinetic: Vec<f64> = rec.energy.chunks(w).map(|r| r[1]).collect();
    let scale = total.iter().fold(0.0f64, |m, e| m.max(e.abs())).max(1e-12);
    for k in 1..total.len() {
        assert!(
            total[k] <= total[k - 1] + 1e-9 * scale,
            "energy rose at record {k}: {} -> {} J",
            total[k - 1],
            total[k]
        );
    }
    // it sagged: the energy went down (the springs stretch under the weight of the curtain)
    assert!(
        total[total.len() - 1] < total[0] - 0.01,
        "{} -> {}",
        total[0],
        total[total.len() - 1]
    );
    // and came to rest
    let ke = kinetic[kinetic.len() - 1];
    assert!(
        ke < 1e-6 * scale,
        "kinetic energy at the end {ke:e} J (scale {scale:e})"
    );
    let vmax = o.state.v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(vmax < 1e-2, "largest speed at the end {vmax} m/s");
}

/// Signed volume of the tetrahedron (a, b, c, d) of 3D positions `x`.
fn tet_volume(x: &[f64], t: [usize; 4]) -> f64 {
    let p = |i: usize| [x[3 * t[i]], x[3 * t[i] + 1], x[3 * t[i] + 2]];
    let (a, b, c, d) = (p(0), p(1), p(2), p(3));
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
        + u[2] * (v[0] * w[1] - v[1] * w[0]))
        / 6.0
}

#[test]
fn jelly_cube_hanging_by_its_top_face_keeps_its_volume() {
    // 3 x 3 x 3 particles; the top face (k = 2) is particles 18..27
    let top: Vec<String> = (18..27).map(|p| p.to_string()).collect();
    let text = format!(
        r#"
dim = 3
gravity = [0.0, 0.0, -9.81]

[[lattice]]
n = [3, 3, 3]
size = [0.3, 0.3, 0.3]
mass = 1.0
structural = {{ ks = 100.0, kd = 0.5 }}
braces = {{ ks = 50.0, kd = 0.25 }}
volume_energy = {{ ks = 1e9, kd = 1e3 }}
pin = [{}]
"#,
        top.join(", ")
    );
    let sc = load(&text);
    assert_eq!(sc.counts.particles, 27);
    assert_eq!(sc.counts.fixed, 9);
    assert_eq!(sc.counts.terms.iter().find(|t| t.0 == "volume").unwrap().1, 5 * 8);
    // the same lattice from the generator gives the tetrahedra to measure
    let tets = Lattice::new([3, 3, 3], [0.3, 0.3, 0.3], 1.0)
        .build()
        .unwrap()
        .tetrahedra;
    let v0: Vec<f64> = tets.iter().map(|&t| tet_volume(&sc.state.x, t)).collect();
    let total0: f64 = v0.iter().sum();
    assert!((total0 - 0.027).abs() < 1e-12);
    let o = run(&sc, "implicit-euler", 0.01, 2.0);
    let (mut worst_total, mut worst_tet, mut sag) = (0.0f64, 0.0f64, 0.0f64);
    for x in frames(&o) {
        let v: Vec<f64> = tets.iter().map(|&t| tet_volume(x, t)).collect();
        worst_total = worst_total.max((v.iter().sum::<f64>() - total0).abs() / total0);
        for (a, b) in v.iter().zip(&v0) {
            worst_tet = worst_tet.max((a - b).abs() / b);
        }
        sag = sag.max(-x[2]); // the bottom corner, particle 0, starts at z = 0
    }
    // the bounds: 1e-3 of the cube's volume, 1e-2 of each tetrahedron's
    assert!(worst_total < 1e-3, "relative volume error {worst_total:e}");
    assert!(
        worst_tet < 1e-2,
        "worst relative tetrahedron volume error {worst_tet:e}"
    );
    // while the soft springs let it sag under its weight
    assert!(sag > 1e-3, "the bottom sagged only {sag} m");
    eprintln!("jelly cube: sag {sag:.4} m, volume error {worst_total:.2e} (cube), {worst_tet:.2e} (worst tetrahedron)");
}

/// Regression: a flat, damped cloth pinned by two corners and falling under gravity made Newton
/// crawl (residual shrinking by 0.87 an iteration, energy merit oscillating) and then fail at
/// h = 1/30: the damping's position derivative was left out of dfdx (as large as the mass in the
/// out-of-plane directions there) and the projection of compressed springs made the Jacobian
/// inexact. Now the tension includes the damping and slow iterations switch to the exact stiffness.
#[test]
fn falling_flat_damped_cloth_converges_at_large_steps() {
    let text = r#"
dim = 3
gravity = [0.0, 0.0, -9.81]
[[cloth]]
width = 1.0
height = 1.0
nx = 12
ny = 12
mass = 0.5
plane = "xy"
pin = ["top-left", "top-right"]
structural = { ks = 1000.0, kd = 0.5 }
shear = { ks = 500.0, kd = 0.25 }
bend = { ks = 50.0, kd = 0.05 }
"#;
    let sc = load(text);
    for dt in [1.0 / 30.0, 1.0 / 60.0] {
        let o = run(&sc, "implicit-euler", dt, 1.5);
        assert_eq!(o.summary.status, "completed", "dt {dt}: {:?}", o.summary.reason);
        let per_step = o.summary.stats.newton_iterations as f64 / o.summary.steps as f64;
        assert!(per_step < 12.0, "dt {dt}: {per_step} Newton iterations a step");
    }
}
