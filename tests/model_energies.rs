//! Finite-difference and closed-form checks of the area, volume, cloth and bending conditions
//! (`src/model/{triangle,tetra,cloth,bend}.rs`).
//!
//! For each condition, on random configurations (fixed seeds; 2D for [`Triangle2`], 3D otherwise):
//! - `jac` against central differences of `c`, and each row's `hessian` against central differences
//!   of that row of `jac` (the condition alone, on its stencil);
//! - used as a soft energy (`SoftCondition`, several elements sharing particles): `add_force` against
//!   `-grad potential`, `dfdx` (`Stiffness::Exact`, assembled in `DenseJacobians`) against central
//!   differences of the force (`kd = 0`, or `kd > 0` at `v = 0`), `dfdv` against differences in `v`;
//! - `Stiffness::Projected` gives a symmetric PSD `-dfdx`, and each element's projected block is the
//!   eigenvalue clamp (by nalgebra) of its exact block (closed form or `project_psd`);
//! - the analytic values are never bit-identical to the finite differences (a test must not compare
//!   a value with itself).
//!
//! Degenerate configurations (flat, zero-area, inverted, collinear, coincident; bends folded near
//! `+-pi` and coplanar) give finite values without panicking, and closed forms are checked: areas,
//! volumes, the angle of known hinges, and a stretched square cloth patch `C = a (s - 1)`.

mod common;

use common::fd::{
    all_finite, assert_close, assert_psd, clamp_psd, fd_dfdv, fd_dfdx, fd_gradient, force, jacobians,
    min_eigenvalue, rand_vec, rel_err, rng,
};
use core::f64::consts::PI;
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use stiffbench::model::bend::Bend;
use stiffbench::model::cloth::{ClothRest, ClothShear, ClothStretch, StretchAxes};
use stiffbench::model::soft::{Condition, Element, SoftCondition};
use stiffbench::model::tetra::Tetra;
use stiffbench::model::triangle::{Triangle2, Triangle3};
use stiffbench::model::{Force, Stiffness};

/// Finite-difference step.
const H: f64 = 1e-6;
/// Relative tolerance of `jac` against differences of `c`, and of forces against `-grad E`.
const TOL_GRAD: f64 = 1e-6;
/// Relative tolerance of Hessians and `dfdx`/`dfdv` against differences (Frobenius norm).
const TOL_HESS: f64 = 1e-5;
/// Number of random configurations per case.
const N_CONFIGS: usize = 16;

// ---------------------------------------------------------------------------------------------------
// The condition alone: c, jac, hessian
// ---------------------------------------------------------------------------------------------------

/// `(c, jac)` of a condition at local positions `xl` (`jac` as a `rows x k` matrix).
fn eval<C: Condition>(cond: &C, xl: &[f64]) -> (DVector<f64>, DMatrix<f64>) {
    let (rows, k) = (cond.rows(), xl.len());
    let mut c = vec![f64::NAN; rows];
    let mut jac = vec![f64::NAN; rows * k];
    cond.eval(xl, &mut c, &mut jac);
    (DVector::from_vec(c), DMatrix::from_row_slice(rows, k, &jac))
}

fn hessian<C: Condition>(cond: &C, xl: &[f64], row: usize) -> DMatrix<f64> {
    let k = xl.len();
    let mut h = vec![f64::NAN; k * k];
    cond.hessian(xl, row, &mut h);
    DMatrix::from_row_slice(k, k, &h)
}

/// Checks `jac` against central differences of `c` (along the coordinates), and each row's Hessian
/// `H` against central differences of that row of `jac` along the columns `d_j` of a fixed, well
/// conditioned random matrix `D = I + R/4` (`H D` against `(jac(x + h d_j) - jac(x - h d_j)) / 2h`;
/// `D` invertible, so they agree iff `H` does). Directions rather than coordinates because `jac` is
/// linear for the polynomial conditions and its coordinate differences can reproduce the constant
/// entries of `H` bit for bit. Also checks symmetry. Returns the worst `(jac, hessian)` errors.
fn check_condition<C: Condition>(label: &str, cond: &C, xl: &[f64]) -> (f64, f64) {
    let (rows, k) = (cond.rows(), xl.len());
    let (c, jac) = eval(cond, xl);
    assert!(c.iter().all(|v| v.is_finite()), "{label}: c not finite {c}");
    let mut fd_jac = DMatrix::zeros(rows, k);
    for j in 0..k {
        let (mut xp, mut xm) = (xl.to_vec(), xl.to_vec());
        xp[j] += H;
        xm[j] -= H;
        let (cp, _) = eval(cond, &xp);
        let (cm, _) = eval(cond, &xm);
        let dx = xp[j] - xm[j];
        for r in 0..rows {
            fd_jac[(r, j)] = (cp[r] - cm[r]) / dx;
        }
    }
    let ej = assert_close(&format!("{label}: jac vs dc/dx"), &jac, &fd_jac, TOL_GRAD);
    let mut rd = rng(0xD1);
    let dirs = DMatrix::identity(k, k) + DMatrix::from_fn(k, k, |_, _| 0.25 * rd.random_range(-1.0..1.0));
    let mut fd_hd = vec![DMatrix::zeros(k, k); rows];
    for j in 0..k {
        let xp: Vec<f64> = (0..k).map(|i| xl[i] + H * dirs[(i, j)]).collect();
        let xm: Vec<f64> = (0..k).map(|i| xl[i] - H * dirs[(i, j)]).collect();
        let (_, jp) = eval(cond, &xp);
        let (_, jm) = eval(cond, &xm);
        for r in 0..rows {
            for i in 0..k {
                fd_hd[r][(i, j)] = (jp[(r, i)] - jm[(r, i)]) / (2.0 * H);
            }
        }
    }
    let mut eh: f64 = 0.0;
    for (r, fd) in fd_hd.iter().enumerate() {
        let h = hessian(cond, xl, r);
        let asym = (&h - h.transpose()).norm();
        assert!(
            asym <= 1e-13 * h.norm().max(1e-300),
            "{label}: hessian row {r} not symmetric ({asym:e})"
        );
        eh = eh.max(assert_close(
            &format!("{label}: hessian row {r} D vs djac/dx along D"),
            &(&h * &dirs),
            fd,
            TOL_HESS,
        ));
    }
    (ej, eh)
}

/// `c`, `jac`, every Hessian and both stiffness modes are finite (no panic): for degenerate
/// configurations.
fn check_finite<C: Condition + Clone>(label: &str, dim: usize, cond: &C, xl: &[f64]) {
    let (c, jac) = eval(cond, xl);
    assert!(c.iter().all(|v| v.is_finite()), "{label}: c not finite {c}");
    assert!(all_finite(&jac), "{label}: jac not finite {jac}");
    for r in 0..cond.rows() {
        let h = hessian(cond, xl, r);
        assert!(all_finite(&h), "{label}: hessian row {r} not finite {h}");
    }
    let term = SoftCondition::new(
        "t",
        dim,
        vec![Element {
            cond: Relabeled::new(cond.clone()),
            ks: 10.0,
            kd: 0.5,
        }],
    );
    let v = vec![0.3; xl.len()];
    let f = force(&term, 0.0, xl, &v);
    assert!(f.iter().all(|a| a.is_finite()), "{label}: force not finite {f}");
    assert!(term.potential(xl).unwrap().is_finite());
    for mode in [Stiffness::Exact, Stiffness::Projected] {
        let (dfdx, dfdv) = jacobians(&term, 0.0, xl, &v, mode);
        assert!(
            all_finite(&dfdx) && all_finite(&dfdv),
            "{label}: Jacobians not finite ({mode:?})"
        );
    }
    let (dfdx, _) = jacobians(&term, 0.0, xl, &v, Stiffness::Projected);
    assert_psd(&format!("{label}: projected"), &(-dfdx));
}

// ---------------------------------------------------------------------------------------------------
// The condition as a soft energy
// ---------------------------------------------------------------------------------------------------

/// A condition seen through a renumbering of its particles to `0..particles`: lets a single element
/// be checked as a system whose coordinates are exactly its stencil.
#[derive(Clone)]
struct Relabeled<C> {
    inner: C,
    parts: Vec<usize>,
}
impl<C: Condition> Relabeled<C> {
    fn new(inner: C) -> Self {
        let parts = (0..inner.particles().len()).collect();
        Relabeled { inner, parts }
    }
}
impl<C: Condition> Condition for Relabeled<C> {
    fn rows(&self) -> usize {
        self.inner.rows()
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        self.inner.eval(xl, c, jac)
    }
    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]) {
        self.inner.hessian(xl, row, out)
    }
    fn projected_stiffness(&self, xl: &[f64], c: &[f64], jac: &[f64], ks: f64, out: &mut [f64]) -> bool {
        self.inner.projected_stiffness(xl, c, jac, ks, out)
    }
}

/// Gathers the stencil positions of `cond` from global `x`.
fn gather<C: Condition>(cond: &C, dim: usize, x: &[f64]) -> Vec<f64> {
    cond.particles()
        .iter()
        .flat_map(|&p| x[p * dim..p * dim + dim].iter().cloned())
        .collect()
}

/// Worst errors and the smallest eigenvalue of an element's exact stiffness seen by [`check_soft`].
#[derive(Default, Debug)]
struct Stats {
    grad: f64,
    dfdx: f64,
    dfdv: f64,
    min_exact_eig: f64,
}

/// All soft-energy checks of `elements` (conditions on the global particles of `x`, in `dim`):
/// force vs `-grad E`, exact `dfdx` vs differences of the force (undamped at `v`, damped at `v = 0`),
/// `dfdv`, projected PSD, and each element's projected block == nalgebra clamp of its exact block.
fn check_soft<C: Condition + Clone>(
    label: &str,
    dim: usize,
    x: &[f64],
    v: &[f64],
    elements: &[Element<C>],
) -> Stats {
    let mut st = Stats {
        min_exact_eig: f64::INFINITY,
        ..Stats::default()
    };
    let zero = vec![0.0; x.len()];
    let damped = SoftCondition::new("damped", dim, elements.to_vec());
    let undamped = SoftCondition::new(
        "undamped",
        dim,
        elements
            .iter()
            .map(|e| Element { kd: 0.0, ..e.clone() })
            .collect(),
    );
    // force vs -grad E (the damping vanishes at v = 0)
    let f = force(&damped, 0.0, x, &zero);
    let g = fd_gradient(&damped, x, H);
    let fm = DMatrix::from_column_slice(f.len(), 1, f.as_slice());
    let gm = DMatrix::from_column_slice(g.len(), 1, (-g).as_slice());
    // at (or very near) equilibrium the force vanishes and the differences of E are rounding and
    // O(h^2) terms: the error is then measured against a force scale |K| * 1e-4 (m)
    let (k_exact, _) = jacobians(&undamped, 0.0, x, &zero, Stiffness::Exact);
    let floor = 1e-4 * k_exact.norm();
    if fm.norm().max(gm.norm()) >= floor {
        st.grad = assert_close(&format!("{label}: force vs -grad E"), &fm, &gm, TOL_GRAD);
    } else {
        let e = (&fm - &gm).norm() / floor.max(1e-300);
        assert!(
            e < TOL_GRAD,
            "{label}: force vs -grad E near equilibrium: {e:e} (|f| {:e})",
            fm.norm()
        );
    }
    // exact dfdx: undamped at v, damped at v = 0
    let (dfdx, _) = jacobians(&undamped, 0.0, x, v, Stiffness::Exact);
    st.dfdx = assert_close(
        &format!("{label}: dfdx kd=0"),
        &dfdx,
        &fd_dfdx(&undamped, 0.0, x, v, H),
        TOL_HESS,
    );
    let (dfdx, _) = jacobians(&damped, 0.0, x, &zero, Stiffness::Exact);
    st.dfdx = st.dfdx.max(assert_close(
        &format!("{label}: dfdx kd>0 v=0"),
        &dfdx,
        &fd_dfdx(&damped, 0.0, x, &zero, H),
        TOL_HESS,
    ));
    // dfdv
    let (_, dfdv) = jacobians(&damped, 0.0, x, v, Stiffness::Exact);
    st.dfdv = assert_close(
        &format!("{label}: dfdv"),
        &dfdv,
        &fd_dfdv(&damped, 0.0, x, v, H),
        TOL_HESS,
    );
    // projected: PSD globally, and each element's block is the clamp of its exact block
    let (pr, _) = jacobians(&damped, 0.0, x, v, Stiffness::Projected);
    assert_psd(&format!("{label}: projected -dfdx"), &(-pr));
    for (i, e) in elements.iter().enumerate() {
        let xl = gather(&e.cond, dim, x);
        let one = SoftCondition::new(
            "one",
            dim,
            vec![Element {
                cond: Relabeled::new(e.cond.clone()),
                ks: e.ks,
                kd: e.kd,
            }],
        );
        let vl = vec![0.0; xl.len()];
        let (ex, _) = jacobians(&one, 0.0, &xl, &vl, Stiffness::Exact);
        let (pr, _) = jacobians(&one, 0.0, &xl, &vl, Stiffness::Projected);
        let (ex, pr) = (-ex, -pr);
        assert_psd(&format!("{label} element {i}: projected"), &pr);
        let scale = ex.norm().max(1e-300);
        let d = (clamp_psd(&ex) - &pr).norm();
        assert!(
            d <= 1e-9 * scale,
            "{label} element {i}: projected != clamp(exact) ({:e})",
            d / scale
        );
        st.min_exact_eig = st.min_exact_eig.min(min_eigenvalue(&ex) / scale);
    }
    st
}

/// [`check_condition`] on each element alone, at its stencil's positions in `x` (labelled
/// `"{label} el {i}"`); returns the worst `(jac, hessian)` errors.
fn check_each<C: Condition>(label: &str, dim: usize, x: &[f64], els: &[Element<C>]) -> (f64, f64) {
    let mut worst = (0.0f64, 0.0f64);
    for (i, e) in els.iter().enumerate() {
        let (a, b) = check_condition(&format!("{label} el {i}"), &e.cond, &gather(&e.cond, dim, x));
        worst = (worst.0.max(a), worst.1.max(b));
    }
    worst
}

/// Picks `m` distinct particles out of `n`.
fn pick(r: &mut ChaCha8Rng, n: usize, m: usize) -> Vec<usize> {
    let mut out = Vec::new();
    while out.len() < m {
        let p = r.random_range(0..n);
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

/// Builds `count` elements on random stencils of `m` of the `n` particles of `x`, rejecting the
/// stencils `make` refuses (returns `None`).
fn random_elements<C>(
    r: &mut ChaCha8Rng,
    n: usize,
    m: usize,
    count: usize,
    mut make: impl FnMut(&mut ChaCha8Rng, &[usize]) -> Option<C>,
) -> Vec<Element<C>> {
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < count {
        tries += 1;
        assert!(tries < 100_000, "could not build random elements");
        let s = pick(r, n, m);
        if let Some(cond) = make(r, &s) {
            out.push(Element {
                cond,
                ks: r.random_range(1.0..100.0),
                kd: r.random_range(0.1..5.0),
            });
        }
    }
    out
}

fn v3(x: &[f64], p: usize) -> Vector3<f64> {
    Vector3::new(x[3 * p], x[3 * p + 1], x[3 * p + 2])
}

// ---------------------------------------------------------------------------------------------------
// Triangle2: constant area in 2D
// ---------------------------------------------------------------------------------------------------

#[test]
fn triangle2_random_derivatives() {
    let mut r = rng(1);
    let mut worst = (0.0f64, 0.0f64);
    let mut indefinite = false;
    for cfg in 0..N_CONFIGS {
        let n = 6;
        let x = rand_vec(&mut r, 2 * n, -1.0, 1.0);
        let v = rand_vec(&mut r, 2 * n, -1.0, 1.0);
        // rest: either side of the current value (stretched, compressed, or the opposite sign)
        let els = random_elements(&mut r, n, 3, 5, |r, s| {
            let t = Triangle2::at_rest(s[0], s[1], s[2], &x);
            Some(Triangle2::new(
                s[0],
                s[1],
                s[2],
                t.rest * r.random_range(-1.5..1.5),
            ))
        });
        let label = format!("tri2 cfg {cfg}");
        let (a, b) = check_each(&label, 2, &x, &els);
        worst = (worst.0.max(a), worst.1.max(b));
        let st = check_soft(&label, 2, &x, &v, &els);
        indefinite |= st.min_exact_eig < -1e-6;
    }
    assert!(
        worst.0 > 0.0 && worst.1 > 0.0,
        "finite differences suspiciously exact: {worst:?}"
    );
    assert!(
        indefinite,
        "the exact stiffness of a constant-area triangle should be indefinite somewhere"
    );
}

#[test]
fn triangle2_closed_forms_and_sign_convention() {
    let r90 = |u: [f64; 2]| [-u[1], u[0]];
    // unit right triangle, counter-clockwise: cross = +1; clockwise (inverted): -1
    let ccw = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let cw = [0.0, 0.0, 0.0, 1.0, 1.0, 0.0];
    let t = Triangle2::new(0, 1, 2, 0.25);
    assert_eq!(eval(&t, &ccw).0[0], 1.0 - 0.25);
    assert_eq!(eval(&t, &cw).0[0], -1.0 - 0.25);
    assert_eq!(Triangle2::at_rest(0, 1, 2, &ccw).rest, 1.0);
    assert_eq!(Triangle2::at_rest(0, 1, 2, &cw).rest, -1.0);
    // the course's gradients with R90 the counter-clockwise quarter turn, and a constant Hessian
    let mut r = rng(2);
    let h0 = hessian(&t, &ccw, 0);
    for _ in 0..N_CONFIGS {
        let x = rand_vec(&mut r, 6, -2.0, 2.0);
        let (a, b, c) = ([x[0], x[1]], [x[2], x[3]], [x[4], x[5]]);
        let ga = r90([c[0] - b[0], c[1] - b[1]]);
        let gb = r90([a[0] - c[0], a[1] - c[1]]);
        let gc = r90([b[0] - a[0], b[1] - a[1]]);
        let expected = DMatrix::from_row_slice(1, 6, &[ga[0], ga[1], gb[0], gb[1], gc[0], gc[1]]);
        let (cv, jac) = eval(&t, &x);
        assert!(rel_err(&jac, &expected) < 1e-15);
        // twice the signed area by the shoelace formula
        let shoelace =
            (a[0] * b[1] - b[0] * a[1]) + (b[0] * c[1] - c[0] * b[1]) + (c[0] * a[1] - a[0] * c[1]);
        assert!((cv[0] + 0.25 - shoelace).abs() < 1e-13);
        assert_eq!(
            hessian(&t, &x, 0),
            h0,
            "the Hessian of the cross product is constant"
        );
        // C + A = x^T H x / 2 and jac = H x (a quadratic form)
        let xv = DVector::from_column_slice(&x);
        assert!(((xv.transpose() * &h0 * &xv)[0] * 0.5 - shoelace).abs() < 1e-12);
        let hx = &h0 * &xv;
        assert!(rel_err(&DMatrix::from_row_slice(1, 6, hx.as_slice()), &expected) < 1e-14);
    }
    // eigenvalues of the Hessian: 0, 0, +-sqrt(3) twice
    let mut eig: Vec<f64> = h0.symmetric_eigen().eigenvalues.iter().cloned().collect();
    eig.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let s3 = 3f64.sqrt();
    for (e, want) in eig.iter().zip([-s3, -s3, 0.0, 0.0, s3, s3]) {
        assert!((e - want).abs() < 1e-12, "eigenvalues {eig:?}");
    }
}

#[test]
fn triangle2_degenerate() {
    let cases: [(&str, [f64; 6]); 5] = [
        ("flat (collinear)", [0.0, 0.0, 1.0, 0.5, 2.0, 1.0]),
        ("zero-area (two coincident)", [0.3, -0.2, 0.3, -0.2, 1.0, 0.7]),
        ("all coincident", [0.3, -0.2, 0.3, -0.2, 0.3, -0.2]),
        ("inverted", [0.0, 0.0, 0.2, 1.0, 1.0, 0.1]),
        ("nearly flat", [0.0, 0.0, 1.0, 1e-9, 2.0, 0.0]),
    ];
    for (label, xl) in cases {
        let t = Triangle2::new(0, 1, 2, 0.8);
        check_finite(label, 2, &t, &xl);
        // polynomial: the derivatives are exact everywhere
        check_condition(label, &t, &xl);
        if label != "all coincident" {
            check_soft(
                label,
                2,
                &xl,
                &[0.1, -0.2, 0.3, 0.0, -0.1, 0.2],
                &[Element {
                    cond: t,
                    ks: 20.0,
                    kd: 1.0,
                }],
            );
        }
    }
    // all coincident: no force, and the stiffness is ks C H = -ks A H exactly (the force's
    // differences reproduce it bit for bit there, so it is checked against the closed form instead)
    let xl = cases[2].1;
    let t = Triangle2::new(0, 1, 2, 0.8);
    let term = SoftCondition::new(
        "t",
        2,
        vec![Element {
            cond: t.clone(),
            ks: 20.0,
            kd: 0.0,
        }],
    );
    assert_eq!(force(&term, 0.0, &xl, &[0.0; 6]).norm(), 0.0);
    let (dfdx, _) = jacobians(&term, 0.0, &xl, &[0.0; 6], Stiffness::Exact);
    assert_eq!(-dfdx, hessian(&t, &xl, 0) * (-20.0 * 0.8));
    // the inverted triangle has a negative cross product; with a positive rest the force pushes it
    // back: the energy decreases along the force
    let xl = [0.0, 0.0, 0.2, 1.0, 1.0, 0.1];
    let t = Triangle2::new(0, 1, 2, 0.8);
    assert!(eval(&t, &xl).0[0] < -0.8);
    let term = SoftCondition::new(
        "t",
        2,
        vec![Element {
            cond: t,
            ks: 20.0,
            kd: 0.0,
        }],
    );
    let f = force(&term, 0.0, &xl, &[0.0; 6]);
    let x2: Vec<f64> = xl.iter().zip(f.iter()).map(|(x, f)| x + 1e-4 * f).collect();
    assert!(term.potential(&x2).unwrap() < term.potential(&xl).unwrap());
}

// ---------------------------------------------------------------------------------------------------
// Triangle3: area in 3D
// ---------------------------------------------------------------------------------------------------

/// Rejects thin triangles, so that differences resolve the `1/|n|` curvature.
fn good_triangle3(x: &[f64], s: &[usize]) -> bool {
    let (a, b, c) = (v3(x, s[0]), v3(x, s[1]), v3(x, s[2]));
    let n = (b - a).cross(&(c - a)).norm();
    n > 0.2
}

#[test]
fn triangle3_random_derivatives() {
    let mut r = rng(3);
    let mut indefinite = false;
    for cfg in 0..N_CONFIGS {
        let n = 6;
        let x = rand_vec(&mut r, 3 * n, -1.0, 1.0);
        let v = rand_vec(&mut r, 3 * n, -1.0, 1.0);
        let els = random_elements(&mut r, n, 3, 5, |r, s| {
            good_triangle3(&x, s).then(|| {
                let t = Triangle3::at_rest(s[0], s[1], s[2], &x);
                Triangle3::new(s[0], s[1], s[2], t.rest * r.random_range(0.5..1.5))
            })
        });
        let label = format!("tri3 cfg {cfg}");
        check_each(&label, 3, &x, &els);
        let st = check_soft(&label, 3, &x, &v, &els);
        indefinite |= st.min_exact_eig < -1e-6;
    }
    assert!(indefinite);
}

#[test]
fn triangle3_closed_forms() {
    // a right triangle with legs 2 and 3: area 3, in any orientation (the area is unsigned)
    let xl = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0, 0.0];
    assert_eq!(Triangle3::area(&xl), 3.0);
    let flipped = [0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 2.0, 0.0, 0.0];
    assert_eq!(Triangle3::area(&flipped), 3.0);
    let t = Triangle3::new(0, 1, 2, 1.0);
    assert_eq!(eval(&t, &xl).0[0], 2.0);
    // gradient of vertex a: (1/2) n^ x (c - b), in the plane, normal to the opposite edge, |bc|/2 long
    let (_, jac) = eval(&t, &xl);
    let ga = Vector3::new(jac[(0, 0)], jac[(0, 1)], jac[(0, 2)]);
    let bc = Vector3::<f64>::new(-2.0, 3.0, 0.0);
    assert!((ga.norm() - bc.norm() / 2.0).abs() < 1e-15 && ga.dot(&bc).abs() < 1e-15 && ga.z == 0.0);
    assert!(
        ga.x < 0.0 && ga.y < 0.0,
        "moving a away from bc grows the area: {ga}"
    );
    // random: Heron's formula
    let mut r = rng(4);
    for _ in 0..N_CONFIGS {
        let xl = rand_vec(&mut r, 9, -1.0, 1.0);
        let (a, b, c) = (v3(&xl, 0), v3(&xl, 1), v3(&xl, 2));
        let (la, lb, lc) = ((b - c).norm(), (c - a).norm(), (a - b).norm());
        let s = 0.5 * (la + lb + lc);
        let heron = (s * (s - la) * (s - lb) * (s - lc)).max(0.0).sqrt();
        assert!((Triangle3::area(&xl) - heron).abs() < 1e-12);
        assert_eq!(Triangle3::at_rest(0, 1, 2, &xl).rest, Triangle3::area(&xl));
    }
}

#[test]
fn triangle3_degenerate() {
    let cases: [(&str, [f64; 9]); 5] = [
        ("collinear", [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0]),
        ("two coincident", [0.1, 0.2, 0.3, 0.1, 0.2, 0.3, 1.0, 0.0, 0.0]),
        ("all coincident", [0.1, 0.2, 0.3, 0.1, 0.2, 0.3, 0.1, 0.2, 0.3]),
        ("nearly collinear", [0.0, 0.0, 0.0, 1.0, 1e-9, 0.0, 2.0, 0.0, 0.0]),
        ("tiny", [0.0, 0.0, 0.0, 1e-200, 0.0, 0.0, 0.0, 1e-200, 0.0]),
    ];
    for (label, xl) in cases {
        let t = Triangle3::new(0, 1, 2, 0.5);
        check_finite(label, 3, &t, &xl);
    }
    // exactly collinear: C = -A0, no force, zero Hessian
    let t = Triangle3::new(0, 1, 2, 0.5);
    let (c, jac) = eval(&t, &cases[0].1);
    assert_eq!(c[0], -0.5);
    assert_eq!(jac.norm(), 0.0);
    assert_eq!(hessian(&t, &cases[0].1, 0).norm(), 0.0);
    // a flat (z = 0) triangle and its mirror image: same area, both differentiable
    let xl = [0.1, 0.2, 0.0, 1.0, 0.1, 0.0, 0.3, 0.9, 0.0];
    let mirrored = [0.1, 0.2, 0.0, 0.3, 0.9, 0.0, 1.0, 0.1, 0.0];
    assert!((Triangle3::area(&xl) - Triangle3::area(&mirrored)).abs() < 1e-15);
    check_condition("flat", &t, &xl);
    check_condition("flat mirrored", &t, &mirrored);
}

// ---------------------------------------------------------------------------------------------------
// Tetra: volume
// ---------------------------------------------------------------------------------------------------

#[test]
fn tetra_random_derivatives() {
    let mut r = rng(5);
    let mut indefinite = false;
    for cfg in 0..N_CONFIGS {
        let n = 6;
        let x = rand_vec(&mut r, 3 * n, -1.0, 1.0);
        let v = rand_vec(&mut r, 3 * n, -1.0, 1.0);
        let els = random_elements(&mut r, n, 4, 4, |r, s| {
            let t = Tetra::at_rest(s[0], s[1], s[2], s[3], &x);
            Some(Tetra::new(
                s[0],
                s[1],
                s[2],
                s[3],
                t.rest * r.random_range(-1.5..1.5),
            ))
        });
        let label = format!("tetra cfg {cfg}");
        check_each(&label, 3, &x, &els);
        let st = check_soft(&label, 3, &x, &v, &els);
        indefinite |= st.min_exact_eig < -1e-6;
    }
    assert!(indefinite);
}

#[test]
fn tetra_closed_forms() {
    let unit = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    assert_eq!(Tetra::volume(&unit), 1.0 / 6.0);
    // inverted: swap two vertices
    let inverted = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    assert_eq!(Tetra::volume(&inverted), -1.0 / 6.0);
    let t = Tetra::at_rest(0, 1, 2, 3, &unit);
    assert_eq!(t.rest, 1.0 / 6.0);
    assert_eq!(eval(&t, &unit).0[0], 0.0);
    assert_eq!(eval(&t, &inverted).0[0], -1.0 / 3.0);
    // gradient of d: (e1 x e2)/6 = z/6 (the face abc's area-weighted normal / 3)
    let (_, jac) = eval(&t, &unit);
    assert_eq!(&jac.as_slice()[9..12], &[0.0, 0.0, 1.0 / 6.0]);
    let mut r = rng(6);
    for _ in 0..N_CONFIGS {
        let xl = rand_vec(&mut r, 12, -1.0, 1.0);
        let a = v3(&xl, 0);
        let m = Matrix3::from_columns(&[v3(&xl, 1) - a, v3(&xl, 2) - a, v3(&xl, 3) - a]);
        assert!((Tetra::volume(&xl) - m.determinant() / 6.0).abs() < 1e-14);
        // a rigid motion keeps the volume
        let rot = Rotation3::from_euler_angles(
            r.random_range(-3.0..3.0),
            r.random_range(-1.5..1.5),
            r.random_range(-3.0..3.0),
        );
        let moved: Vec<f64> = (0..4)
            .flat_map(|p| {
                let q = rot * v3(&xl, p) + Vector3::new(0.5, -2.0, 1.0);
                [q.x, q.y, q.z]
            })
            .collect();
        assert!((Tetra::volume(&moved) - Tetra::volume(&xl)).abs() < 1e-13);
        // the Hessian is linear in the positions and its blocks are skew: H(x) = sum of skew blocks
        let h = hessian(&t, &xl, 0);
        for p in 0..4 {
            for q in 0..4 {
                let blk = h.view((3 * p, 3 * q), (3, 3));
                assert!((blk + blk.transpose()).norm() < 1e-15, "block ({p},{q}) not skew");
            }
        }
    }
}

#[test]
fn tetra_degenerate() {
    let cases: [(&str, [f64; 12]); 4] = [
        (
            "flat",
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.7, 0.4, 0.0],
        ),
        (
            "inverted",
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.2, 0.3, 0.8],
        ),
        (
            "two coincident",
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        ),
        ("all coincident", [0.5; 12]),
    ];
    for (label, xl) in &cases[..3] {
        let t = Tetra::new(0, 1, 2, 3, 0.1);
        check_finite(label, 3, &t, xl);
        check_condition(label, &t, xl);
        check_soft(
            label,
            3,
            xl,
            &[0.1; 12],
            &[Element {
                cond: t,
                ks: 30.0,
                kd: 1.0,
            }],
        );
    }
    // all coincident: C = -V0, and the gradient and Hessian (quadratic and linear in the edges)
    // vanish exactly
    let t = Tetra::new(0, 1, 2, 3, 0.1);
    check_finite("all coincident", 3, &t, &cases[3].1);
    let (c, jac) = eval(&t, &cases[3].1);
    assert_eq!(
        (c[0], jac.norm(), hessian(&t, &cases[3].1, 0).norm()),
        (-0.1, 0.0, 0.0)
    );
    assert_eq!(Tetra::volume(&cases[0].1), 0.0);
    assert!(Tetra::volume(&cases[1].1) < 0.0);
}

// ---------------------------------------------------------------------------------------------------
// Cloth: Baraff & Witkin stretch and shear
// ---------------------------------------------------------------------------------------------------

/// A random rest triangle in `(u, v)` with `|D| > 0.2`.
fn random_rest(r: &mut ChaCha8Rng) -> ClothRest {
    loop {
        let uv: [[f64; 2]; 3] = [
            [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)],
            [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)],
            [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)],
        ];
        let d = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1]) - (uv[2][0] - uv[0][0]) * (uv[1][1] - uv[0][1]);
        if d.abs() > 0.2 {
            return ClothRest::new(uv).unwrap();
        }
    }
}

/// `(|w_u|, |w_v|)` at global `x`, computed by the test from the rest data.
fn w_norms(rest: &ClothRest, dim: usize, tri: &[usize], x: &[f64]) -> (f64, f64) {
    let mut wu = [0.0; 3];
    let mut wv = [0.0; 3];
    for i in 0..3 {
        for d in 0..dim {
            wu[d] += rest.alpha[i] * x[tri[i] * dim + d];
            wv[d] += rest.beta[i] * x[tri[i] * dim + d];
        }
    }
    let n = |w: [f64; 3]| (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    (n(wu), n(wv))
}

#[test]
fn cloth_stretch_random_derivatives() {
    for dim in [3, 2] {
        for axes in [StretchAxes::Both, StretchAxes::U, StretchAxes::V] {
            let mut r = rng(7 + dim as u64);
            let mut indefinite = false;
            for cfg in 0..N_CONFIGS {
                let n = 6;
                let x = rand_vec(&mut r, dim * n, -1.0, 1.0);
                let v = rand_vec(&mut r, dim * n, -1.0, 1.0);
                let els = random_elements(&mut r, n, 3, 4, |r, s| {
                    let rest = random_rest(r);
                    let (lu, lv) = w_norms(&rest, dim, s, &x);
                    // |w| resolved by differences; b around |w| (stretched and compressed)
                    (lu > 0.3 && lv > 0.3).then(|| {
                        let b = [lu * r.random_range(0.5..1.5), lv * r.random_range(0.5..1.5)];
                        ClothStretch::new(dim, [s[0], s[1], s[2]], rest, b, axes)
                    })
                });
                let label = format!("stretch dim {dim} {axes:?} cfg {cfg}");
                for (i, e) in els.iter().enumerate() {
                    assert_eq!(e.cond.rows(), if axes == StretchAxes::Both { 2 } else { 1 });
                    check_condition(&format!("{label} el {i}"), &e.cond, &gather(&e.cond, dim, &x));
                }
                let st = check_soft(&label, dim, &x, &v, &els);
                indefinite |= st.min_exact_eig < -1e-6;
            }
            assert!(
                indefinite,
                "dim {dim} {axes:?}: compressed stretch should be indefinite somewhere"
            );
        }
    }
}

#[test]
fn cloth_shear_random_derivatives() {
    for dim in [3, 2] {
        let mut r = rng(20 + dim as u64);
        let mut indefinite = false;
        for cfg in 0..N_CONFIGS {
            let n = 6;
            let x = rand_vec(&mut r, dim * n, -1.0, 1.0);
            let v = rand_vec(&mut r, dim * n, -1.0, 1.0);
            let els = random_elements(&mut r, n, 3, 4, |r, s| {
                Some(ClothShear::new(dim, [s[0], s[1], s[2]], random_rest(r)))
            });
            let label = format!("shear dim {dim} cfg {cfg}");
            check_each(&label, dim, &x, &els);
            let st = check_soft(&label, dim, &x, &v, &els);
            indefinite |= st.min_exact_eig < -1e-6;
        }
        assert!(indefinite);
    }
}

/// The unit square `[0,1]^2` in `(u, v)` as two triangles `(0,1,2)`, `(0,2,3)`.
const SQUARE_UV: [[f64; 2]; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
const SQUARE_TRIS: [[usize; 3]; 2] = [[0, 1, 2], [0, 2, 3]];

/// The square's vertices mapped by `(u, v) -> rot (su u + g v, sv v, 0) + t`.
fn square_positions(su: f64, sv: f64, g: f64, rot: &Rotation3<f64>) -> Vec<f64> {
    SQUARE_UV
        .iter()
        .flat_map(|&[u, v]| {
            let q = rot * Vector3::new(su * u + g * v, sv * v, 0.0) + Vector3::new(0.3, -0.7, 1.1);
            [q.x, q.y, q.z]
        })
        .collect()
}

fn tri_rest(t: &[usize; 3]) -> ClothRest {
    ClothRest::new([SQUARE_UV[t[0]], SQUARE_UV[t[1]], SQUARE_UV[t[2]]]).unwrap()
}

#[test]
fn cloth_closed_forms_on_a_square_patch() {
    let mut r = rng(30);
    for _ in 0..N_CONFIGS {
        let rot = Rotation3::from_euler_angles(
            r.random_range(-3.0..3.0),
            r.random_range(-1.5..1.5),
            r.random_range(-3.0..3.0),
        );
        let (su, sv) = (r.random_range(0.5..2.0), r.random_range(0.5..2.0));
        // stretched by (su, sv): C_stretch = a (s - 1), a = 1/2; no shear
        let x = square_positions(su, sv, 0.0, &rot);
        for tri in SQUARE_TRIS {
            let rest = tri_rest(&tri);
            assert_eq!(rest.area, 0.5);
            let xl = gather(&ClothShear::new(3, tri, rest), 3, &x);
            let st = ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::Both);
            let c = eval(&st, &xl).0;
            assert!(
                (c[0] - 0.5 * (su - 1.0)).abs() < 1e-14 && (c[1] - 0.5 * (sv - 1.0)).abs() < 1e-14,
                "{c}"
            );
            let c_u = eval(&ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::U), &xl).0;
            let c_v = eval(&ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::V), &xl).0;
            assert_eq!((c_u.len(), c_v.len()), (1, 1));
            assert_eq!((c_u[0], c_v[0]), (c[0], c[1]));
            // rest stretch b: C = a (s - b)
            let c_b = eval(
                &ClothStretch::new(3, tri, rest, [su, 0.5], StretchAxes::Both),
                &xl,
            )
            .0;
            assert!(c_b[0].abs() < 1e-14 && (c_b[1] - 0.5 * (sv - 0.5)).abs() < 1e-14);
            let sh = eval(&ClothShear::new(3, tri, rest), &xl).0;
            assert!(sh[0].abs() < 1e-14, "no shear: {sh}");
        }
        // sheared by g: w_u = (1,0,0), w_v = (g,1,0): shear a g, stretch_v a (sqrt(1 + g^2) - 1)
        let g = r.random_range(-0.8..0.8);
        let x = square_positions(1.0, 1.0, g, &rot);
        for tri in SQUARE_TRIS {
            let rest = tri_rest(&tri);
            let xl = gather(&ClothShear::new(3, tri, rest), 3, &x);
            let sh = eval(&ClothShear::new(3, tri, rest), &xl).0[0];
            assert!((sh - 0.5 * g).abs() < 1e-14);
            let c = eval(
                &ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::Both),
                &xl,
            )
            .0;
            assert!(c[0].abs() < 1e-14 && (c[1] - 0.5 * ((1.0 + g * g).sqrt() - 1.0)).abs() < 1e-14);
        }
    }
}

#[test]
fn cloth_separate_stiffness_along_u_and_v() {
    // one U element and one V element per triangle, each with its own ks: the energy is
    // ku/2 C_u^2 + kv/2 C_v^2, and the pair's force equals the 2-row condition's when ku = kv
    let rot = Rotation3::from_euler_angles(0.3, -0.4, 1.2);
    let x = square_positions(1.3, 0.8, 0.2, &rot);
    let (ku, kv) = (50.0, 5.0);
    let mut split = Vec::new();
    let mut both = Vec::new();
    let mut e_closed = 0.0;
    for tri in SQUARE_TRIS {
        let rest = tri_rest(&tri);
        split.push(Element {
            cond: ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::U),
            ks: ku,
            kd: 0.0,
        });
        split.push(Element {
            cond: ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::V),
            ks: kv,
            kd: 0.0,
        });
        both.push(Element {
            cond: ClothStretch::new(3, tri, rest, [1.0, 1.0], StretchAxes::Both),
            ks: ku,
            kd: 0.0,
        });
        let (lu, lv) = w_norms(&rest, 3, &tri, &x);
        e_closed += 0.5 * ku * (0.5 * (lu - 1.0)).powi(2) + 0.5 * kv * (0.5 * (lv - 1.0)).powi(2);
    }
    let t_split = SoftCondition::new("split", 3, split.clone());
    assert!((t_split.potential(&x).unwrap() - e_closed).abs() < 1e-12 * e_closed);
    let mut v = vec![0.0; x.len()];
    v[4] = 0.5;
    check_soft("split stretch", 3, &x, &v, &split);
    let same: Vec<_> = split.iter().map(|e| Element { ks: ku, ..e.clone() }).collect();
    let (t_same, t_both) = (
        SoftCondition::new("same", 3, same),
        SoftCondition::new("both", 3, both),
    );
    let zero = vec![0.0; x.len()];
    let (fa, fb) = (force(&t_same, 0.0, &x, &zero), force(&t_both, 0.0, &x, &zero));
    assert!((&fa - &fb).norm() < 1e-12 * fb.norm());
    let (ja, _) = jacobians(&t_same, 0.0, &x, &zero, Stiffness::Exact);
    let (jb, _) = jacobians(&t_both, 0.0, &x, &zero, Stiffness::Exact);
    assert!(rel_err(&ja, &jb) < 1e-12);
}

#[test]
fn cloth_stretch_projected_closed_form() {
    // single row: ks a^2 gamma gamma^T (x) [w^ w^^T + max(0, 1 - b/|w|)(I - w^ w^^T)], which is the
    // eigenvalue clamp of the exact block (checked in check_soft); here: equal to exact when stretched,
    // and rank one (ks a^2 |gamma|^2 along w^) when compressed
    let mut r = rng(31);
    for cfg in 0..N_CONFIGS {
        let rest = random_rest(&mut r);
        let xl = rand_vec(&mut r, 9, -1.0, 1.0);
        for axes in [StretchAxes::U, StretchAxes::V] {
            let (lu, lv) = w_norms(&rest, 3, &[0, 1, 2], &xl);
            let l = if axes == StretchAxes::U { lu } else { lv };
            for (ratio, stretched) in [(0.7, true), (1.4, false)] {
                let cond = ClothStretch::new(3, [0, 1, 2], rest, [l * ratio, l * ratio], axes);
                let term = SoftCondition::new(
                    "s",
                    3,
                    vec![Element {
                        cond,
                        ks: 10.0,
                        kd: 0.0,
                    }],
                );
                let (ex, _) = jacobians(&term, 0.0, &xl, &[0.0; 9], Stiffness::Exact);
                let (pr, _) = jacobians(&term, 0.0, &xl, &[0.0; 9], Stiffness::Projected);
                if stretched {
                    assert!(
                        rel_err(&ex, &pr) < 1e-14,
                        "cfg {cfg}: stretched projected != exact"
                    );
                } else {
                    assert!(
                        min_eigenvalue(&(-&ex)) < -1e-9,
                        "cfg {cfg}: compressed exact should be indefinite"
                    );
                    let svd = (-&pr).singular_values();
                    assert!(
                        svd[1] <= 1e-12 * svd[0],
                        "cfg {cfg}: compressed projected not rank one: {svd}"
                    );
                }
            }
        }
    }
}

#[test]
fn cloth_rest_from_positions_is_unstretched() {
    let mut r = rng(32);
    for _ in 0..N_CONFIGS {
        let x = rand_vec(&mut r, 9, -1.0, 1.0);
        let p = [[x[0], x[1], x[2]], [x[3], x[4], x[5]], [x[6], x[7], x[8]]];
        let rest = ClothRest::from_positions(p).unwrap();
        let area = Triangle3::area(&x);
        assert!((rest.area - area).abs() < 1e-13);
        let c = eval(
            &ClothStretch::new(3, [0, 1, 2], rest, [1.0, 1.0], StretchAxes::Both),
            &x,
        )
        .0;
        let s = eval(&ClothShear::new(3, [0, 1, 2], rest), &x).0;
        assert!(c.norm() < 1e-13 && s[0].abs() < 1e-13, "{c} {s}");
    }
    assert!(ClothRest::new([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]).is_none());
    assert!(ClothRest::from_positions([[0.0; 3]; 3]).is_none());
}

#[test]
fn cloth_degenerate() {
    let rest = ClothRest::new([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]).unwrap();
    let cases: [(&str, [f64; 9]); 5] = [
        ("all coincident", [0.2, 0.3, 0.4, 0.2, 0.3, 0.4, 0.2, 0.3, 0.4]),
        (
            "x1 = x0 (|w_u| = 0)",
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        ),
        ("collinear", [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0]),
        (
            "inverted (flipped in its plane)",
            [0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        ),
        (
            "nearly collapsed",
            [0.0, 0.0, 0.0, 1e-12, 0.0, 0.0, 0.0, 1e-12, 0.0],
        ),
    ];
    for (label, xl) in cases {
        for axes in [StretchAxes::Both, StretchAxes::U, StretchAxes::V] {
            check_finite(
                &format!("{label} stretch {axes:?}"),
                3,
                &ClothStretch::new(3, [0, 1, 2], rest, [1.0, 1.0], axes),
                &xl,
            );
        }
        check_finite(
            &format!("{label} shear"),
            3,
            &ClothShear::new(3, [0, 1, 2], rest),
            &xl,
        );
        // shear is polynomial: exact derivatives even here
        check_condition(
            &format!("{label} shear"),
            &ClothShear::new(3, [0, 1, 2], rest),
            &xl,
        );
    }
    // collapsed: C = -a b, no force
    let st = ClothStretch::new(3, [0, 1, 2], rest, [1.0, 1.0], StretchAxes::Both);
    let (c, jac) = eval(&st, &cases[0].1);
    assert_eq!((c[0], c[1], jac.norm()), (-0.5, -0.5, 0.0));
    // the inverted triangle is not penalized by stretch (|w_u| = |w_v| = 1), and it is differentiable
    let (c, _) = eval(&st, &cases[3].1);
    assert!(c.norm() < 1e-15);
    check_condition("inverted stretch", &st, &cases[3].1);
}

// ---------------------------------------------------------------------------------------------------
// Bend: dihedral angle
// ---------------------------------------------------------------------------------------------------

/// An independent reference angle: `sign((n1 x n2) . e) acos(n1^ . n2^)`.
fn theta_ref(xl: &[f64]) -> f64 {
    let (e0, e1, p1, p2) = (v3(xl, 0), v3(xl, 1), v3(xl, 2), v3(xl, 3));
    let e = e1 - e0;
    let n1 = e.cross(&(p1 - e0)).normalize();
    let n2 = (p2 - e0).cross(&e).normalize();
    let s = n1.cross(&n2).dot(&e).signum();
    s * n1.dot(&n2).clamp(-1.0, 1.0).acos()
}

/// A hinge on the x axis from `e0 = (-l0, 0, 0)` to `e1 = (l1, 0, 0)`, wing 1 at `(s1, r1, 0)` and
/// wing 2 at `(s2, -r2 cos phi, -r2 sin phi)`: `theta = phi` (a mountain fold for `phi > 0`).
fn hinge(l: [f64; 2], s: [f64; 2], rr: [f64; 2], phi: f64) -> [f64; 12] {
    [
        -l[0],
        0.0,
        0.0,
        l[1],
        0.0,
        0.0,
        s[0],
        rr[0],
        0.0,
        s[1],
        -rr[1] * phi.cos(),
        -rr[1] * phi.sin(),
    ]
}

/// Applies a rigid motion to local 3D positions.
fn moved(xl: &[f64], rot: &Rotation3<f64>, t: Vector3<f64>) -> Vec<f64> {
    (0..xl.len() / 3)
        .flat_map(|p| {
            let q = rot * v3(xl, p) + t;
            [q.x, q.y, q.z]
        })
        .collect()
}

/// Accepts hinges whose derivatives differences resolve: edge >= 0.3, wing heights >= 0.2, angle
/// away from the branch cut.
fn good_hinge(xl: &[f64]) -> bool {
    let (e0, e1, p1, p2) = (v3(xl, 0), v3(xl, 1), v3(xl, 2), v3(xl, 3));
    let e = e1 - e0;
    let l = e.norm();
    let h1 = e.cross(&(p1 - e0)).norm() / l;
    let h2 = e.cross(&(p2 - e0)).norm() / l;
    l > 0.3 && h1 > 0.2 && h2 > 0.2 && theta_ref(xl).abs() < PI - 0.2
}

#[test]
fn bend_random_derivatives() {
    let mut r = rng(40);
    let mut indefinite = false;
    let mut worst = (0.0f64, 0.0f64);
    for cfg in 0..N_CONFIGS {
        let n = 6;
        let x = rand_vec(&mut r, 3 * n, -1.0, 1.0);
        let v = rand_vec(&mut r, 3 * n, -1.0, 1.0);
        let els = random_elements(&mut r, n, 4, 4, |r, s| {
            let xl = gather(&Bend::new(s[0], s[1], s[2], s[3], 0.0), 3, &x);
            let rest = if r.random_bool(0.5) {
                0.0
            } else {
                r.random_range(-2.5..2.5)
            };
            let b = Bend::new(s[0], s[1], s[2], s[3], rest);
            // keep C = wrap(theta - theta0) away from its own jump at +-pi too
            (good_hinge(&xl) && eval(&b, &xl).0[0].abs() < PI - 0.2).then_some(b)
        });
        for (i, e) in els.iter().enumerate() {
            let xl = gather(&e.cond, 3, &x);
            let (a, b) = check_condition(&format!("bend cfg {cfg} el {i}"), &e.cond, &xl);
            worst = (worst.0.max(a), worst.1.max(b));
            let th = Bend::angle(&xl);
            assert!(
                (th - theta_ref(&xl)).abs() < 1e-10,
                "bend cfg {cfg} el {i}: {th} vs {}",
                theta_ref(&xl)
            );
        }
        let st = check_soft(&format!("bend cfg {cfg}"), 3, &x, &v, &els);
        indefinite |= st.min_exact_eig < -1e-6;
    }
    assert!(worst.0 > 0.0 && worst.1 > 0.0);
    assert!(indefinite);
}

#[test]
fn bend_known_hinges() {
    let b = Bend::new(0, 1, 2, 3, 0.0);
    let mut r = rng(41);
    for cfg in 0..N_CONFIGS {
        let rot = Rotation3::from_euler_angles(
            r.random_range(-3.0..3.0),
            r.random_range(-1.5..1.5),
            r.random_range(-3.0..3.0),
        );
        let t = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        );
        let l = [r.random_range(0.2..1.0), r.random_range(0.2..1.0)];
        let s = [r.random_range(-0.5..0.5), r.random_range(-0.5..0.5)];
        let rr = [r.random_range(0.3..1.0), r.random_range(0.3..1.0)];
        // 90 degrees, mountain (+) and valley (-)
        for phi in [PI / 2.0, -PI / 2.0, PI / 3.0, -2.0] {
            let xl = moved(&hinge(l, s, rr, phi), &rot, t);
            let th = Bend::angle(&xl);
            assert!((th - phi).abs() < 1e-12, "cfg {cfg}: theta {th} vs {phi}");
            assert!((eval(&b, &xl).0[0] - phi).abs() < 1e-12);
            check_condition(&format!("hinge cfg {cfg} phi {phi}"), &b, &xl);
            // rest angle: C = theta - theta0 (wrapped to (-pi, pi])
            let b0 = Bend::at_rest(0, 1, 2, 3, &xl);
            assert!((b0.rest - phi).abs() < 1e-12 && eval(&b0, &xl).0[0].abs() < 1e-12);
        }
        // coplanar, wings on opposite sides: theta = 0, C = 0, derivatives still fine
        let xl = moved(&hinge(l, s, rr, 0.0), &rot, t);
        let th = Bend::angle(&xl);
        assert!(th.abs() < 1e-12, "coplanar: {th}");
        check_condition(&format!("coplanar cfg {cfg}"), &b, &xl);
        check_soft(
            &format!("coplanar cfg {cfg}"),
            3,
            &xl,
            &[0.1; 12],
            &[Element {
                cond: b.clone(),
                ks: 5.0,
                kd: 0.5,
            }],
        );
        // the energy is minimal (zero) there and the exact stiffness is PSD (C = 0)
        let term = SoftCondition::new(
            "b",
            3,
            vec![Element {
                cond: b.clone(),
                ks: 5.0,
                kd: 0.0,
            }],
        );
        let (ex, _) = jacobians(&term, 0.0, &xl, &[0.0; 12], Stiffness::Exact);
        assert!(min_eigenvalue(&(-ex)) > -1e-10);
    }
    // exactly the 90-degree hinge of the documentation, no rotation
    let xl = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.3, 1.0, 0.0, 0.6, 0.0, -1.0];
    assert!((Bend::angle(&xl) - PI / 2.0).abs() < 1e-15);
    // wing gradients: -L n_i / |n_i|^2 (here: p1 along -z, p2 along +y, each 1/h = 1)
    let (_, jac) = eval(&b, &xl);
    let js = jac.as_slice();
    assert!(
        (js[6] - 0.0).abs() < 1e-15 && (js[7] - 0.0).abs() < 1e-15 && (js[8] + 1.0).abs() < 1e-15,
        "{jac}"
    );
    assert!(
        (js[9] - 0.0).abs() < 1e-15 && (js[10] - 1.0).abs() < 1e-15 && (js[11] - 0.0).abs() < 1e-15,
        "{jac}"
    );
}

#[test]
fn bend_near_pi_and_the_atan2_branch() {
    let b = Bend::new(0, 1, 2, 3, 0.0);
    let (l, s, rr) = ([0.6, 0.7], [0.1, -0.2], [0.8, 0.5]);
    for eps in [1e-1, 1e-3] {
        let xp = hinge(l, s, rr, PI - eps);
        let xm = hinge(l, s, rr, -PI + eps);
        let (tp, tm) = (Bend::angle(&xp), Bend::angle(&xm));
        assert!((tp - (PI - eps)).abs() < 1e-12, "near +pi: {tp}");
        assert!((tm - (-PI + eps)).abs() < 1e-12, "near -pi: {tm}");
        // derivatives are fine on each side of the cut (h << eps)
        check_condition(&format!("near +pi eps {eps}"), &b, &xp);
        check_condition(&format!("near -pi eps {eps}"), &b, &xm);
        check_soft(
            &format!("near +pi eps {eps}"),
            3,
            &xp,
            &[0.1; 12],
            &[Element {
                cond: b.clone(),
                ks: 5.0,
                kd: 0.5,
            }],
        );
        check_soft(
            &format!("near -pi eps {eps}"),
            3,
            &xm,
            &[0.1; 12],
            &[Element {
                cond: b.clone(),
                ks: 5.0,
                kd: 0.5,
            }],
        );
        // a rest angle near pi: C wraps to (-pi, pi], so both sides of the cut are near rest
        let b_pi = Bend::new(0, 1, 2, 3, PI);
        let (cp, cm) = (eval(&b_pi, &xp).0[0], eval(&b_pi, &xm).0[0]);
        assert!(
            (cp + eps).abs() < 1e-12 && (cm - eps).abs() < 1e-12,
            "wrapped C: {cp}, {cm}"
        );
        check_condition(&format!("rest pi, near -pi, eps {eps}"), &b_pi, &xm);
    }
    // across the cut: the angle jumps by 2 pi, its gradient (and Hessian) do not
    let eps = 1e-9;
    let (xp, xm) = (hinge(l, s, rr, PI - eps), hinge(l, s, rr, -PI + eps));
    let ((cp, jp), (cm, jm)) = (eval(&b, &xp), eval(&b, &xm));
    assert!(
        (cp[0] - cm[0] - 2.0 * PI).abs() < 1e-8,
        "jump {} - {}",
        cp[0],
        cm[0]
    );
    assert!(
        rel_err(&jp, &jm) < 1e-7,
        "gradient jumps across the cut: {jp} vs {jm}"
    );
    let (hp, hm) = (hessian(&b, &xp, 0), hessian(&b, &xm, 0));
    assert!(rel_err(&hp, &hm) < 1e-7, "Hessian jumps across the cut");
    // folded exactly flat onto itself: theta = +-pi, finite
    let xf = hinge(l, s, rr, PI);
    let th = Bend::angle(&xf);
    assert!((th.abs() - PI).abs() < 1e-12, "folded: {th}");
    check_finite("folded flat", 3, &b, &xf);
}

#[test]
fn bend_degenerate() {
    let b = Bend::new(0, 1, 2, 3, 0.3);
    let cases: [(&str, [f64; 12]); 5] = [
        (
            "wing 1 on the hinge line",
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.3, -1.0, 0.2],
        ),
        (
            "wing 2 at an edge vertex",
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 1.0, 0.0, 1.0, 0.0, 0.0],
        ),
        (
            "coincident edge vertices",
            [0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.5, 1.0, 0.0, 0.3, -1.0, 0.2],
        ),
        ("all coincident", [0.4; 12]),
        (
            "nearly collinear wing",
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 1e-9, 0.0, 0.3, -1.0, 0.2],
        ),
    ];
    for (label, xl) in cases {
        check_finite(label, 3, &b, &xl);
    }
    // undefined angle: theta = 0, no force
    for (label, xl) in &cases[..4] {
        let (c, jac) = eval(&b, xl);
        assert_eq!(c[0], -0.3, "{label}");
        assert_eq!(jac.norm(), 0.0, "{label}");
    }
}
