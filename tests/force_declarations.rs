//! Every force term a scene can build, its declaration ([`ForceDecl`]) against its behaviour:
//! - `velocity_dependent == false`: `add_force` gives the same bits for any `v`, and `dfdv` is
//!   zero; `true`: the force does change with `v` (the declaration is not merely safe but tight);
//! - `variational`: `f = -dU/dx - dPsi/dv` by central differences of `potential` and
//!   `dissipation`; the vortex is the one term that is not;
//! - `symmetric(mode)`: the assembled blocks are symmetric in that mode, and not symmetric where
//!   the declaration says they are not;
//! - no Jacobian capability (`jacobian() == None`): the implicit path takes the term's Jacobians as
//!   zero, so its force must depend on neither `x` nor `v` (same bits after random changes);
//!   with one, the blocks come in the declared order and `dfdv` (and `dfdx` at `v = 0`, where the
//!   omitted damping term vanishes) match central differences;
//! - `elements` is what `stiffbench check` prints, and the counts known from the scene text;
//! - with a rigid body after the particles (7 positions, 6 velocities, all NaN), every term
//!   leaves the body's coordinates untouched and gives the same bits on the particles.
#![allow(clippy::needless_range_loop)]

mod common;

use common::fd::{fd_dfdv, fd_dfdx, force, jacobians, rand_vec, rel_err, rng};
use nalgebra::DMatrix;
use rand_chacha::ChaCha8Rng;
use stiffbench::model::{Force, ForceDecl, JacobianSink, Stiffness};
use stiffbench::scene::Scene;
use stiffbench::system::{DenseJacobians, Mass, System};

/// Central-difference step.
const H: f64 = 1e-6;
/// Relative tolerance of the central differences.
const TOL: f64 = 1e-5;

/// A 3D scene that builds every force term a 3D scene can name (the tables of
/// `tests/list_check.rs`, with three kinds of spring, a fixed particle and damping `kd` on every
/// soft term).
fn scene_3d(kd: f64) -> String {
    format!(
        r#"
dim = 3
gravity = [0.0, 0.5, -9.81]
[constraints]
method = "penalty"
penalty_kd = {kd}
[[particle]]
x = [0.0, 0.0, 5.0]
mass = 1.0
[[particle]]
x = [1.0, 0.0, 5.0]
mass = 2.0
[[particle]]
x = [0.0, 1.0, 5.0]
mass = 0.5
[[particle]]
x = [0.0, 0.0, 6.0]
mass = 1.5
[[particle]]
x = [0.3, 0.2, 7.0]
mass = 1.0
fixed = true
[[spring]]
a = 0
b = 1
ks = 10.0
kd = {kd}
rest = 0.8
[[spring]]
a = 3
b = 4
ks = 20.0
kd = {kd}
damping = "isotropic"
[[spring]]
a = 2
anchor = [0.5, 0.5, 5.5]
ks = 5.0
kd = {kd}
rest = 0.0
[[drag]]
kd = 0.1
[[field]]
kind = "wind"
velocity = [1.0, 0.0, 0.0]
gust = 0.5
frequency = 2.0
kd = 0.1
[[field]]
kind = "vortex"
centre = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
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
kd = {kd}
[[volume]]
a = 0
b = 1
c = 2
d = 3
ks = 10.0
kd = {kd}
[[chain]]
n = 3
start = [3.0, 0.0, 0.0]
spacing = 0.1
mass = 1.0
ks = 10.0
kd = {kd}
bend = {{ ks = 1.0, kd = {kd} }}
[[cloth]]
width = 1.0
height = 1.0
nx = 3
ny = 3
mass = 1.0
structural = {{ ks = 10.0, kd = {kd} }}
shear = {{ ks = 10.0, kd = {kd} }}
bend = {{ ks = 1.0, kd = {kd} }}
stretch_energy = {{ ks_u = 10.0, ks_v = 20.0, kd = {kd} }}
shear_energy = {{ ks = 1.0, kd = {kd} }}
bend_energy = {{ ks = 0.1, kd = {kd} }}
[[lattice]]
n = [2, 2, 2]
size = [1.0, 1.0, 1.0]
origin = [5.0, 0.0, 0.0]
mass = 1.0
structural = {{ ks = 10.0, kd = {kd} }}
volume_energy = {{ ks = 10.0, kd = {kd} }}
strain_energy = {{ ks = 10.0 }}
"#
    )
}

/// The 2D counterpart: the signed-area triangle, the 2D vortex, a chain with bend springs.
fn scene_2d(kd: f64) -> String {
    format!(
        r#"
dim = 2
gravity = [0.3, -9.81]
[constraints]
method = "penalty"
penalty_kd = {kd}
[[particle]]
x = [0.0, 0.0]
mass = 1.0
[[particle]]
x = [1.0, 0.1]
mass = 2.0
[[particle]]
x = [0.2, 1.0]
mass = 0.5
[[particle]]
x = [1.0, 1.0]
mass = 1.0
fixed = true
[[spring]]
a = 0
b = 1
ks = 10.0
kd = {kd}
[[spring]]
a = 2
b = 3
ks = 10.0
kd = {kd}
rest = 0.0
damping = "isotropic"
[[spring]]
a = 1
anchor = [2.0, 0.0]
ks = 3.0
kd = {kd}
rest = 0.5
[[drag]]
kd = 0.2
[[field]]
kind = "wind"
velocity = [1.0, 0.5]
kd = 0.1
[[field]]
kind = "vortex"
centre = [0.5, 0.5]
strength = 1.0
core = 0.2
kd = 0.1
[[field]]
kind = "attractor"
centre = [0.5, 0.4]
strength = -1.0
eps = 0.1
[[constraint]]
kind = "distance"
a = 0
b = 2
[[area]]
a = 0
b = 1
c = 2
ks = 10.0
kd = {kd}
[[chain]]
n = 4
start = [3.0, 0.0]
spacing = 0.2
mass = 1.0
ks = 10.0
kd = {kd}
bend = {{ ks = 1.0, kd = {kd} }}
"#
    )
}

/// Every scene of this file: 3D and 2D, undamped and damped soft terms.
fn scenes() -> Vec<(String, String)> {
    let mut out = Vec::new();
    for kd in [0.0, 0.3] {
        out.push((format!("3d kd {kd}"), scene_3d(kd)));
        out.push((format!("2d kd {kd}"), scene_2d(kd)));
    }
    out
}

/// A random configuration near the scene's initial one (positions moved by up to 5 cm, so no
/// element is at rest) and random velocities.
fn random_state(sc: &Scene, r: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    let x: Vec<f64> = sc
        .state
        .x
        .iter()
        .zip(rand_vec(r, sc.state.x.len(), -0.05, 0.05))
        .map(|(a, b)| a + b)
        .collect();
    (x, rand_vec(r, sc.system.nv(), -1.0, 1.0))
}

/// `|a - a^T| <= tol |a|` in the Frobenius norm.
fn asymmetry(a: &DMatrix<f64>) -> f64 {
    (a - a.transpose()).norm() / a.norm().max(1e-300)
}

/// `f` as a plain vector.
fn f_of(term: &dyn Force, t: f64, x: &[f64], v: &[f64]) -> Vec<f64> {
    force(term, t, x, v).as_slice().to_vec()
}

/// `velocity_dependent`: false -> the same bits for another `v` and `dfdv == 0`; true -> the force
/// changes with `v`.
fn check_velocity(label: &str, term: &dyn Force, d: &ForceDecl, x: &[f64], v: &[f64], r: &mut ChaCha8Rng) {
    let t = 0.3;
    let v2 = rand_vec(r, v.len(), -2.0, 2.0);
    let (f1, f2) = (f_of(term, t, x, v), f_of(term, t, x, &v2));
    if d.velocity_dependent {
        let diff: f64 = f1.iter().zip(&f2).map(|(a, b)| (a - b).abs()).sum();
        assert!(
            diff > 1e-3,
            "{label}: declared velocity-dependent, but f changes by {diff:e}"
        );
    } else {
        assert_eq!(
            f1, f2,
            "{label}: declared velocity-independent, but f changes with v"
        );
        for mode in [Stiffness::Exact, Stiffness::Projected] {
            let (_, dfdv) = jacobians(term, t, x, v, mode);
            assert_eq!(
                dfdv.norm(),
                0.0,
                "{label}: velocity-independent with dfdv ({mode:?})"
            );
        }
    }
}

/// `variational`: `f = -dU/dx - dPsi/dv` by central differences (`U`, `Psi` zero when `None`).
fn check_variational(label: &str, term: &dyn Force, d: &ForceDecl, x: &[f64], v: &[f64]) {
    if !d.variational {
        assert_eq!(
            term.name(),
            "vortex",
            "{label}: an unexpected non-variational term"
        );
        return;
    }
    let t = 0.7;
    let u = |x: &[f64]| term.potential(x).unwrap_or(0.0);
    let psi = |v: &[f64]| term.dissipation(t, x, v).unwrap_or(0.0);
    let mut g = vec![0.0; v.len()];
    for j in 0..x.len() {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[j] += H;
        xm[j] -= H;
        g[j] -= (u(&xp) - u(&xm)) / (xp[j] - xm[j]);
    }
    for j in 0..v.len() {
        let (mut vp, mut vm) = (v.to_vec(), v.to_vec());
        vp[j] += H;
        vm[j] -= H;
        g[j] -= (psi(&vp) - psi(&vm)) / (vp[j] - vm[j]);
    }
    let f = f_of(term, t, x, v);
    let (fm, gm) = (
        DMatrix::from_column_slice(f.len(), 1, &f),
        DMatrix::from_column_slice(g.len(), 1, &g),
    );
    assert!(fm.norm() > 0.0, "{label}: zero force");
    let e = rel_err(&fm, &gm);
    assert!(
        e < TOL,
        "{label}: declared variational, f against -dU/dx - dPsi/dv: {e:e}"
    );
}

/// `symmetric(mode)`: the assembled blocks are symmetric exactly where declared.
fn check_symmetry(label: &str, term: &dyn Force, d: &ForceDecl, x: &[f64], v: &[f64]) {
    for mode in [Stiffness::Exact, Stiffness::Projected] {
        let (dfdx, dfdv) = jacobians(term, 0.2, x, v, mode);
        let asym = asymmetry(&dfdx).max(asymmetry(&dfdv));
        if d.symmetric(mode) {
            assert!(
                asym <= 1e-12,
                "{label}: declared symmetric in {mode:?}, asymmetry {asym:e}"
            );
        } else {
            assert!(
                asym > 1e-6,
                "{label}: declared non-symmetric in {mode:?}, asymmetry {asym:e}"
            );
        }
    }
}

/// Records the stencils of the blocks.
struct Stencils(Vec<Vec<usize>>);
impl JacobianSink for Stencils {
    fn add_block(&mut self, dofs: &[usize], _dfdx: Option<&[f64]>, _dfdv: Option<&[f64]>) {
        self.0.push(dofs.to_vec());
    }
}

/// No Jacobian: the force depends on neither `x` nor `v`. A Jacobian: blocks in the declared
/// order, `dfdv` and `dfdx` at `v = 0` against central differences.
fn check_jacobian(label: &str, term: &dyn Force, x: &[f64], v: &[f64], r: &mut ChaCha8Rng) {
    let t = 0.4;
    let Some(jac) = term.jacobian() else {
        let x2: Vec<f64> = x.iter().map(|a| a + 0.1).collect();
        let v2 = rand_vec(r, v.len(), -2.0, 2.0);
        let f = f_of(term, t, x, v);
        assert_eq!(
            f,
            f_of(term, t, &x2, &v2),
            "{label}: no Jacobian, but f depends on x or v"
        );
        assert_eq!(
            term.name(),
            "gravity",
            "{label}: an unexpected term without a Jacobian"
        );
        return;
    };
    let mut declared = Vec::new();
    jac.pattern(&mut |d: &[usize]| declared.push(d.to_vec()));
    assert!(!declared.is_empty() || term.is_empty(), "{label}: no blocks");
    for mode in [Stiffness::Exact, Stiffness::Projected] {
        let mut s = Stencils(Vec::new());
        jac.add_blocks(t, x, v, mode, &mut s);
        assert_eq!(
            s.0, declared,
            "{label}: blocks not in the declared order ({mode:?})"
        );
    }
    let (_, dfdv) = jacobians(term, t, x, v, Stiffness::Exact);
    let e = rel_err(&dfdv, &fd_dfdv(term, t, x, v, H));
    assert!(e < TOL, "{label}: dfdv against central differences: {e:e}");
    let zero = vec![0.0; v.len()];
    let (dfdx, _) = jacobians(term, t, x, &zero, Stiffness::Exact);
    let e = rel_err(&dfdx, &fd_dfdx(term, t, x, &zero, H));
    assert!(
        e < TOL,
        "{label}: dfdx (v = 0) against central differences: {e:e}"
    );
}

#[test]
fn every_term_behaves_as_it_declares() {
    let mut r = rng(9);
    let mut seen = std::collections::BTreeSet::new();
    for (name, text) in scenes() {
        let sc = common::load_scene(&text);
        for cfg in 0..3 {
            let (x, v) = random_state(&sc, &mut r);
            for term in &sc.system.forces {
                let term: &dyn Force = term.as_ref();
                let d = term.declared();
                let label = format!("{name} cfg {cfg} {}", term.name());
                check_velocity(&label, term, &d, &x, &v, &mut r);
                check_variational(&label, term, &d, &x, &v);
                check_symmetry(&label, term, &d, &x, &v);
                check_jacobian(&label, term, &x, &v, &mut r);
                seen.insert((term.name().to_string(), d.velocity_dependent));
            }
        }
        // the system's flags are the terms' (the vortex makes every scene non-variational)
        assert!(!sc.system.variational(), "{name}");
        assert!(!sc.system.symmetric(Stiffness::Exact) && sc.system.symmetric(Stiffness::Projected));
    }
    // every model of `stiffbench list` was seen (the point mass is no force term), and the soft
    // terms both with and without damping
    for m in stiffbench::model::MODELS.iter().filter(|m| m.term != "particle") {
        assert!(seen.iter().any(|(n, _)| n == m.term), "{} never built", m.term);
    }
    for soft in [
        "spring",
        "area",
        "volume",
        "structural",
        "shear",
        "bend",
        "stretch",
        "cloth-shear",
    ] {
        for damped in [false, true] {
            assert!(
                seen.contains(&(soft.to_string(), damped)),
                "{soft} damped {damped}"
            );
        }
    }
}

/// The `term NAME: COUNT` lines of `stiffbench check`.
fn check_output(text: &str, name: &str) -> Vec<(String, usize)> {
    let dir = common::tmp_dir("force-declarations", name);
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let out = common::bin().arg("check").arg(&path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    stdout
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("term "))
        .map(|l| {
            let (n, c) = l.rsplit_once(": ").unwrap();
            (n.to_string(), c.parse().unwrap())
        })
        .collect()
}

#[test]
fn declared_element_counts_are_what_check_prints() {
    for (i, (name, text)) in scenes().into_iter().enumerate() {
        let sc = common::load_scene(&text);
        let declared: Vec<(String, usize)> = sc
            .system
            .forces
            .iter()
            .map(|f| (f.name().to_string(), f.declared().elements))
            .collect();
        assert_eq!(check_output(&text, &format!("s{i}")), declared, "{name}");
        // the counts the scene text fixes: one element per moving particle for gravity, drag and
        // fields; one per table for the springs, the area, the volume and the penalty
        let moving = sc.counts.particles - sc.counts.fixed;
        for (term, n) in &declared {
            match term.as_str() {
                "gravity" | "drag" | "wind" | "vortex" | "attractor" => {
                    assert_eq!(*n, moving, "{name}: {term}")
                }
                "spring" => assert_eq!(*n, 3, "{name}"),
                "constraint-penalty" | "area" => assert_eq!(*n, 1, "{name}: {term}"),
                // the [[volume]] table and the lattice's tetrahedra
                "volume" => assert!(*n > 1, "{name}: volume {n}"),
                _ => assert!(*n > 0, "{name}: {term}"),
            }
        }
    }
}

/// A layout with a rigid body after the particles: every term leaves the body's coordinates
/// (NaN here) untouched, gives the same bits on the particles, and declares no block on them.
#[test]
fn no_term_touches_a_rigid_body_after_the_particles() {
    let mut r = rng(12);
    let sc = common::load_scene(&scene_3d(0.3));
    let (x, v) = random_state(&sc, &mut r);
    let mut layout = sc.system.layout.clone();
    let body = layout.push_rigid(false);
    let (xb, vb) = (layout.positions(body), layout.dofs(body));
    assert_eq!((xb.len(), vb.len()), (7, 6));
    let mut x2 = x.clone();
    x2.extend([f64::NAN; 7]);
    let mut v2 = v.clone();
    v2.extend([f64::NAN; 6]);
    assert_eq!((x2.len(), v2.len()), (layout.nx(), layout.nv()));
    let t = 0.25;
    for term in &sc.system.forces {
        let term: &dyn Force = term.as_ref();
        let name = term.name();
        let f = f_of(term, t, &x, &v);
        let mut f2 = vec![0.0; layout.nv()];
        term.add_force(t, &x2, &v2, &mut f2);
        assert_eq!(&f2[..f.len()], &f[..], "{name}: force on the particles");
        assert!(
            f2[vb.clone()].iter().all(|&a| a == 0.0),
            "{name}: force on the body {:?}",
            &f2[vb.clone()]
        );
        assert_eq!(
            term.potential(&x2).map(f64::to_bits),
            term.potential(&x).map(f64::to_bits),
            "{name}"
        );
        let (p1, p2) = (term.dissipation(t, &x, &v), term.dissipation(t, &x2, &v2));
        assert_eq!(p2.map(f64::to_bits), p1.map(f64::to_bits), "{name}: dissipation");
        assert_eq!(
            term.energy_scale(&x2).to_bits(),
            term.energy_scale(&x).to_bits(),
            "{name}"
        );
        term.jacobian_pattern(&mut |dofs: &[usize]| {
            assert!(
                dofs.iter().all(|&i| i < vb.start),
                "{name}: a block on the body {dofs:?}"
            );
        });
        for mode in [Stiffness::Exact, Stiffness::Projected] {
            let mut dense = DenseJacobians::new(layout.nv());
            term.add_jacobians(t, &x2, &v2, mode, &mut dense);
            let mut small = DenseJacobians::new(v.len());
            term.add_jacobians(t, &x, &v, mode, &mut small);
            let n = v.len();
            for i in 0..layout.nv() {
                for j in 0..layout.nv() {
                    let (a, b) = (dense.dfdx[i * layout.nv() + j], dense.dfdv[i * layout.nv() + j]);
                    let (ea, eb) = if i < n && j < n {
                        (small.dfdx[i * n + j], small.dfdv[i * n + j])
                    } else {
                        (0.0, 0.0)
                    };
                    assert!(
                        a.to_bits() == ea.to_bits() && b.to_bits() == eb.to_bits(),
                        "{name} ({i}, {j})"
                    );
                }
            }
        }
    }
}

/// The same through [`System`]: the force, the potentials and the Jacobians of a system whose
/// layout has a rigid body after the particles (finite coordinates now: the kinetic energy reads
/// them) equal the particle system's, and are zero on the body.
#[test]
fn a_system_with_a_rigid_body_has_the_particle_forces() {
    let mut r = rng(13);
    let mut sc = common::load_scene(&scene_3d(0.3));
    let (x, v) = random_state(&sc, &mut r);
    let n = v.len();
    let mut f = vec![0.0; n];
    sc.system.force(0.5, &x, &v, &mut f);
    let pd = sc.system.potential_and_dissipation(0.5, &x, &v, 0.01);
    let mut dense = DenseJacobians::new(n);
    sc.system
        .add_jacobians(0.5, &x, &v, Stiffness::Projected, &mut dense);

    let mut layout = sc.system.layout.clone();
    layout.push_rigid(false);
    let mut mass: Mass = sc.system.mass.clone();
    mass.m.extend([2.0, 2.0, 2.0, 0.1, 0.2, 0.3]);
    mass.inv_m.extend([0.5, 0.5, 0.5, 10.0, 5.0, 1.0 / 0.3]);
    let sys = System::new(layout, mass, std::mem::take(&mut sc.system.forces));
    let mut x2 = x.clone();
    x2.extend([1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]);
    let mut v2 = v.clone();
    v2.extend([0.1, -0.2, 0.3, 0.4, 0.5, -0.6]);
    let mut f2 = vec![1.0; sys.nv()];
    sys.force(0.5, &x2, &v2, &mut f2);
    assert_eq!(&f2[..n], &f[..]);
    assert_eq!(&f2[n..], &[0.0; 6]);
    assert_eq!(
        sys.potential_and_dissipation(0.5, &x2, &v2, 0.01).to_bits(),
        pd.to_bits()
    );
    let mut dense2 = DenseJacobians::new(sys.nv());
    sys.add_jacobians(0.5, &x2, &v2, Stiffness::Projected, &mut dense2);
    for i in 0..sys.nv() {
        for j in 0..sys.nv() {
            let e = if i < n && j < n {
                dense.dfdx[i * n + j]
            } else {
                0.0
            };
            assert_eq!(dense2.dfdx[i * sys.nv() + j].to_bits(), e.to_bits(), "({i}, {j})");
        }
    }
}
