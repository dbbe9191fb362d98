//! Finite-difference checks of every model's force, potential gradient and force Jacobians.
//!
//! For each [`Force`]:
//! - `add_force == -grad potential` (central differences, where a potential exists);
//! - `dfdx` (`Stiffness::Exact`) against central differences of `add_force` in `x`, `dfdv` against
//!   central differences in `v`;
//! - the analytic values are never bit-identical to the finite differences (so a test cannot pass by
//!   comparing a value with itself, as in MuJoCo's derivative tests);
//! - the blocks come in the order `jacobian_pattern` declared, `symmetric(mode)` tells the truth;
//! - `Stiffness::Projected` gives a symmetric positive semi-definite `-dfdx`, equal to the closed
//!   forms of `src/model/spring.rs` and to the eigenvalue-clamped projection computed by nalgebra.
//!
//! Particle `p` occupies `x[p*dim .. p*dim+dim]`.
#![allow(clippy::needless_range_loop)]

mod common;

use common::fd::{
    all_finite, assert_close, assert_psd, clamp_psd, fd_dfdv, fd_dfdx, fd_gradient, force, jacobians,
    min_eigenvalue, rand_vec, rel_err, rng, vec_as_mat,
};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use stiffbench::model::drag::Drag;
use stiffbench::model::field::{Field, FieldKind};
use stiffbench::model::gravity::Gravity;
use stiffbench::model::soft::{Element, SoftCondition};
use stiffbench::model::spring::{Damping, Spring};
use stiffbench::model::{project_psd, Force, JacobianSink, Stiffness};

/// Finite-difference step.
const H: f64 = 1e-6;
/// Relative tolerance of Jacobians against finite differences (Frobenius norm).
const TOL_JAC: f64 = 1e-5;
/// Relative tolerance of forces against finite differences of the potential.
const TOL_GRAD: f64 = 1e-6;
/// Number of random configurations per case.
const N_CONFIGS: usize = 24;

// ---------------------------------------------------------------------------------------------------
// Finite-difference helpers
// ---------------------------------------------------------------------------------------------------

/// `add_force(t, x, 0) == -grad potential(x)`.
fn check_gradient(label: &str, term: &dyn Force, t: f64, x: &[f64]) {
    let zero = vec![0.0; x.len()];
    let f = force(term, t, x, &zero);
    let g = fd_gradient(term, x, H);
    assert_close(
        &format!("{label}: force vs -grad E"),
        &vec_as_mat(&f),
        &vec_as_mat(&(-g)),
        TOL_GRAD,
    );
}

/// `dfdx` (exact) against central differences in `x`.
fn check_dfdx(label: &str, term: &dyn Force, t: f64, x: &[f64], v: &[f64], h: f64) -> f64 {
    let (dfdx, _) = jacobians(term, t, x, v, Stiffness::Exact);
    let fd = fd_dfdx(term, t, x, v, h);
    assert_close(&format!("{label}: dfdx"), &dfdx, &fd, TOL_JAC)
}

/// `dfdv` against central differences in `v` (the same in both stiffness modes).
fn check_dfdv(label: &str, term: &dyn Force, t: f64, x: &[f64], v: &[f64]) -> f64 {
    let (_, dfdv) = jacobians(term, t, x, v, Stiffness::Exact);
    let (_, dfdv_p) = jacobians(term, t, x, v, Stiffness::Projected);
    assert_eq!(dfdv, dfdv_p, "{label}: dfdv depends on the stiffness mode");
    let fd = fd_dfdv(term, t, x, v, H);
    assert_close(&format!("{label}: dfdv"), &dfdv, &fd, TOL_JAC)
}

/// Records the stencils of the blocks as they arrive.
struct PatternSink(Vec<Vec<usize>>);
impl JacobianSink for PatternSink {
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
        let k2 = dofs.len() * dofs.len();
        if let Some(a) = dfdx {
            assert!(a.len() >= k2);
        }
        if let Some(a) = dfdv {
            assert!(a.len() >= k2);
        }
        self.0.push(dofs.to_vec());
    }
}

/// The blocks arrive in the order `jacobian_pattern` declared (in both modes); `symmetric(mode)` is
/// true only if the assembled `dfdx` and `dfdv` are symmetric.
fn check_pattern_and_symmetry(label: &str, term: &dyn Force, t: f64, x: &[f64], v: &[f64]) {
    let mut declared = Vec::new();
    term.jacobian_pattern(&mut |d: &[usize]| declared.push(d.to_vec()));
    for mode in [Stiffness::Exact, Stiffness::Projected] {
        let mut sink = PatternSink(Vec::new());
        term.add_jacobians(t, x, v, mode, &mut sink);
        assert_eq!(
            sink.0, declared,
            "{label}: blocks not in the declared order ({mode:?})"
        );
        let (dfdx, dfdv) = jacobians(term, t, x, v, mode);
        if term.symmetric(mode) {
            let s = (dfdx.norm() + dfdv.norm()).max(1e-300);
            let asym = (&dfdx - dfdx.transpose()).norm() + (&dfdv - dfdv.transpose()).norm();
            assert!(
                asym <= 1e-12 * s,
                "{label}: declared symmetric in {mode:?} but asymmetry {asym:e}"
            );
        }
    }
}

/// `-dfdx` in projected mode is symmetric PSD.
fn check_projected_psd(label: &str, term: &dyn Force, t: f64, x: &[f64], v: &[f64]) -> DMatrix<f64> {
    let (dfdx, _) = jacobians(term, t, x, v, Stiffness::Projected);
    let k = -dfdx;
    assert_psd(&format!("{label}: projected -dfdx"), &k);
    k
}

// ---------------------------------------------------------------------------------------------------
// Random configurations
// ---------------------------------------------------------------------------------------------------

fn rand_unit(r: &mut ChaCha8Rng, dim: usize) -> [f64; 3] {
    loop {
        let v = rand_vec(r, dim, -1.0, 1.0);
        let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if n > 0.1 {
            let mut u = [0.0; 3];
            for k in 0..dim {
                u[k] = v[k] / n;
            }
            return u;
        }
    }
}

fn arr3(v: &[f64]) -> [f64; 3] {
    let mut a = [0.0; 3];
    a[..v.len()].copy_from_slice(v);
    a
}

/// What the test knows of a spring, independently of `Spring`'s internals.
#[derive(Clone, Debug)]
struct Spec {
    a: usize,
    /// the other particle, or `None` for an anchored spring
    b: Option<usize>,
    anchor: [f64; 3],
    rest: f64,
    ks: f64,
    kd: f64,
    damping: Damping,
}

impl Spec {
    /// `d = x_a - x_b` (or `x_a - anchor`).
    fn d(&self, dim: usize, x: &[f64]) -> Vec<f64> {
        (0..dim)
            .map(|k| x[self.a * dim + k] - self.b.map_or(self.anchor[k], |b| x[b * dim + k]))
            .collect()
    }
    /// `v_a - v_b` (or `v_a`).
    fn vrel(&self, dim: usize, v: &[f64]) -> Vec<f64> {
        (0..dim)
            .map(|k| v[self.a * dim + k] - self.b.map_or(0.0, |b| v[b * dim + k]))
            .collect()
    }
    fn length(&self, dim: usize, x: &[f64]) -> f64 {
        self.d(dim, x).iter().map(|a| a * a).sum::<f64>().sqrt()
    }
    fn spring(&self, dim: usize) -> Spring {
        match self.b {
            Some(b) => Spring::between(dim, self.a, b, self.rest),
            None => Spring::anchored(dim, self.a, &self.anchor[..dim], self.rest),
        }
        .with_damping(self.damping)
    }
    fn along(&self) -> bool {
        self.damping == Damping::Along
    }
}

fn soft(dim: usize, specs: &[Spec]) -> SoftCondition<Spring> {
    SoftCondition::new(
        "springs",
        dim,
        specs
            .iter()
            .map(|s| Element {
                cond: s.spring(dim),
                ks: s.ks,
                kd: s.kd,
            })
            .collect(),
    )
}

/// How a random spring's rest length is chosen.
#[derive(Clone, Copy, Debug)]
enum Rest {
    /// zero-length springs
    Zero,
    /// `L = ratio * l` with `ratio` uniform in the range (stretched if < 1, compressed if > 1)
    Ratio(f64, f64),
    /// half zero-length, half `Ratio(0.5, 1.5)`
    Mixed,
}

/// `n` particles in `[-1, 1]^dim`, `n_between` springs between distinct particles and `n_anchored`
/// anchored ones, each at least 0.2 long (so finite differences resolve the curvature `1/l`);
/// every third one damped isotropically, the others along their length.
fn random_springs(
    r: &mut ChaCha8Rng,
    dim: usize,
    n: usize,
    n_between: usize,
    n_anchored: usize,
    rest: Rest,
    damped: bool,
) -> (Vec<Spec>, Vec<f64>, Vec<f64>) {
    let x = rand_vec(r, n * dim, -1.0, 1.0);
    let v = rand_vec(r, n * dim, -1.0, 1.0);
    let mut specs = Vec::new();
    let mut count = 0;
    while specs.len() < n_between + n_anchored {
        let anchored = specs.len() >= n_between;
        let a = r.random_range(0..n);
        let (b, anchor) = if anchored {
            (None, arr3(&rand_vec(r, dim, -1.0, 1.0)))
        } else {
            let b = r.random_range(0..n);
            if b == a {
                continue;
            }
            (Some(b), [0.0; 3])
        };
        let mut s = Spec {
            a,
            b,
            anchor,
            rest: 0.0,
            ks: r.random_range(1.0..100.0),
            kd: if damped { r.random_range(0.1..5.0) } else { 0.0 },
            damping: if specs.len() % 3 == 2 {
                Damping::Isotropic
            } else {
                Damping::Along
            },
        };
        let l = s.length(dim, &x);
        if l < 0.2 {
            continue;
        }
        s.rest = match rest {
            Rest::Zero => 0.0,
            Rest::Ratio(lo, hi) => r.random_range(lo..hi) * l,
            Rest::Mixed => {
                if count % 2 == 0 {
                    0.0
                } else {
                    r.random_range(0.5..1.5) * l
                }
            }
        };
        count += 1;
        specs.push(s);
    }
    (specs, x, v)
}

/// The spring's `dim x dim` stiffness block `K` (`-dfdx = [[K, -K], [-K, K]]`), in closed form:
/// `ks u u^T + tr (I - u u^T)` with the tension over the length `tr = T / l`,
/// `T = ks (l - L) + kd u.(v_a - v_b)` (damped along; `T = ks (l - L)` damped isotropically)
/// (exact) or `max(0, T / l)` (projected), for every `L`; `ks I` for an isotropic zero-length
/// spring.
fn spring_block(s: &Spec, dim: usize, x: &[f64], v: &[f64], projected: bool) -> DMatrix<f64> {
    if s.rest == 0.0 && !s.along() {
        return DMatrix::identity(dim, dim) * s.ks;
    }
    let d = DVector::from_vec(s.d(dim, x));
    let l = d.norm();
    let u = &d / l;
    let uu = &u * u.transpose();
    let ldot = u.dot(&DVector::from_vec(s.vrel(dim, v)));
    let damping = if s.along() { s.kd * ldot } else { 0.0 };
    let mut tr = (s.ks * (l - s.rest) + damping) / l;
    if projected {
        tr = tr.max(0.0);
    }
    &uu * s.ks + (DMatrix::identity(dim, dim) - &uu) * tr
}

/// The part of the damping's position derivative that `dfdx` leaves out (not symmetric):
/// on the `a` block `-kd/l u (P v_rel)^T`, `P = I - u u^T`, for a spring damped along its length
/// (any `L`); zero for isotropic damping (no position derivative).
fn spring_damping_left_out(s: &Spec, dim: usize, x: &[f64], v: &[f64]) -> DMatrix<f64> {
    if !s.along() {
        return DMatrix::zeros(dim, dim);
    }
    let d = DVector::from_vec(s.d(dim, x));
    let l = d.norm();
    let u = &d / l;
    let p = DMatrix::identity(dim, dim) - &u * u.transpose();
    let pv = &p * DVector::from_vec(s.vrel(dim, v));
    &u * pv.transpose() * (-s.kd / l)
}

/// The spring's damping block `C` (`-dfdv = [[C, -C], [-C, C]]`): `kd u u^T` along the length,
/// `kd I` isotropic.
fn spring_damping_block(s: &Spec, dim: usize, x: &[f64]) -> DMatrix<f64> {
    if s.along() {
        let d = DVector::from_vec(s.d(dim, x));
        let u = &d / d.norm();
        &u * u.transpose() * s.kd
    } else {
        DMatrix::identity(dim, dim) * s.kd
    }
}

/// Assembles the blocks of `specs` into the global `n x n` stiffness.
fn assemble(specs: &[Spec], dim: usize, n: usize, block: impl Fn(&Spec) -> DMatrix<f64>) -> DMatrix<f64> {
    let mut k = DMatrix::zeros(n, n);
    for s in specs {
        let b = block(s);
        let (ia, ib) = (s.a * dim, s.b.map(|b| b * dim));
        for i in 0..dim {
            for j in 0..dim {
                k[(ia + i, ia + j)] += b[(i, j)];
                if let Some(ib) = ib {
                    k[(ib + i, ib + j)] += b[(i, j)];
                    k[(ia + i, ib + j)] -= b[(i, j)];
                    k[(ib + i, ia + j)] -= b[(i, j)];
                }
            }
        }
    }
    k
}

// ---------------------------------------------------------------------------------------------------
// Springs: closed forms
// ---------------------------------------------------------------------------------------------------

#[test]
fn spring_energy_and_force_match_closed_form() {
    for dim in [2, 3] {
        for rest in [Rest::Zero, Rest::Ratio(0.5, 1.5), Rest::Mixed] {
            let mut r = rng(100 + dim as u64);
            for cfg in 0..N_CONFIGS {
                let (specs, x, v) = random_springs(&mut r, dim, 5, 5, 2, rest, true);
                let term = soft(dim, &specs);
                let n = x.len();
                // E = sum ks/2 (l - L)^2 (for L = 0 that is ks/2 |d|^2)
                let e_closed: f64 = specs
                    .iter()
                    .map(|s| 0.5 * s.ks * (s.length(dim, &x) - s.rest).powi(2))
                    .sum();
                let e = term.potential(&x).unwrap();
                assert!(
                    (e - e_closed).abs() <= 1e-12 * e_closed,
                    "dim {dim} {rest:?} cfg {cfg}: energy {e} vs closed form {e_closed}"
                );
                // f_a = -ks (l - L) u - kd u (u . (v_a - v_b)) (along) or - kd (v_a - v_b)
                // (isotropic),  f_b = -f_a
                let mut f_closed = DVector::zeros(n);
                for s in &specs {
                    let d = DVector::from_vec(s.d(dim, &x));
                    let l = d.norm();
                    let u = &d / l;
                    let mut dv = DVector::from_vec(v[s.a * dim..s.a * dim + dim].to_vec());
                    if let Some(b) = s.b {
                        dv -= DVector::from_vec(v[b * dim..b * dim + dim].to_vec());
                    }
                    let elastic = &u * (-s.ks * (l - s.rest));
                    let fa = if s.along() {
                        elastic - &u * (s.kd * u.dot(&dv))
                    } else {
                        elastic - &dv * s.kd
                    };
                    for k in 0..dim {
                        f_closed[s.a * dim + k] += fa[k];
                        if let Some(b) = s.b {
                            f_closed[b * dim + k] -= fa[k];
                        }
                    }
                }
                let f = force(&term, 0.0, &x, &v);
                let err = (&f - &f_closed).norm() / f_closed.norm();
                assert!(
                    err < 1e-12,
                    "dim {dim} {rest:?} cfg {cfg}: force vs closed form {err:e}"
                );
            }
        }
    }
}

#[test]
fn spring_exact_stiffness_matches_closed_form() {
    for dim in [2, 3] {
        let mut r = rng(200 + dim as u64);
        for cfg in 0..2 * N_CONFIGS {
            let rest = if cfg % 2 == 0 { Rest::Mixed } else { Rest::Zero };
            let (specs, x, v) = random_springs(&mut r, dim, 5, 5, 2, rest, true);
            let term = soft(dim, &specs);
            let (dfdx, dfdv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            let k_closed = assemble(&specs, dim, x.len(), |s| spring_block(s, dim, &x, &v, false));
            let e = rel_err(&(-dfdx), &k_closed);
            assert!(
                e < 1e-12,
                "dim {dim} cfg {cfg}: exact stiffness vs closed form {e:e}"
            );
            // dfdv = -kd D^T D: blocks kd u u^T (along, any L) or kd I (isotropic, any L)
            let c_closed = assemble(&specs, dim, x.len(), |s| spring_damping_block(s, dim, &x));
            let e = rel_err(&(-dfdv), &c_closed);
            assert!(
                e < 1e-12,
                "dim {dim} cfg {cfg}: damping Jacobian vs closed form {e:e}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Springs: finite differences on random configurations
// ---------------------------------------------------------------------------------------------------

#[test]
fn spring_force_is_minus_potential_gradient() {
    for dim in [2, 3] {
        for rest in [Rest::Zero, Rest::Ratio(0.5, 1.5), Rest::Mixed] {
            let mut r = rng(300 + dim as u64);
            for cfg in 0..N_CONFIGS {
                let (specs, x, _) = random_springs(&mut r, dim, 5, 6, 2, rest, true);
                let term = soft(dim, &specs);
                check_gradient(&format!("springs dim {dim} {rest:?} cfg {cfg}"), &term, 0.0, &x);
            }
        }
    }
}

#[test]
fn spring_dfdx_matches_finite_differences() {
    let mut worst: f64 = 0.0;
    for dim in [2, 3] {
        for rest in [
            Rest::Zero,
            Rest::Ratio(0.5, 1.5),
            Rest::Ratio(0.3, 0.95),
            Rest::Ratio(1.05, 2.0),
            Rest::Mixed,
        ] {
            let mut r = rng(400 + dim as u64);
            for cfg in 0..N_CONFIGS {
                let label = format!("springs dim {dim} {rest:?} cfg {cfg}");
                // kd = 0: dfdx is the whole position derivative, at any velocity
                let (specs, x, v) = random_springs(&mut r, dim, 5, 6, 2, rest, false);
                let term = soft(dim, &specs);
                worst = worst.max(check_dfdx(&format!("{label} kd=0"), &term, 0.0, &x, &v, H));
                check_pattern_and_symmetry(&label, &term, 0.0, &x, &v);
                // kd > 0 at v = 0: the omitted damping term -kd d(jac^T jac v)/dx vanishes
                let (specs, x, _) = random_springs(&mut r, dim, 5, 6, 2, rest, true);
                let term = soft(dim, &specs);
                let zero = vec![0.0; x.len()];
                worst = worst.max(check_dfdx(&format!("{label} kd>0 v=0"), &term, 0.0, &x, &zero, H));
            }
        }
    }
    assert!(worst > 0.0 && worst < TOL_JAC, "worst dfdx error {worst:e}");
}

#[test]
fn spring_dfdv_matches_finite_differences() {
    for dim in [2, 3] {
        for rest in [Rest::Zero, Rest::Ratio(0.5, 1.5), Rest::Mixed] {
            let mut r = rng(500 + dim as u64);
            for cfg in 0..N_CONFIGS {
                let (specs, x, v) = random_springs(&mut r, dim, 5, 6, 2, rest, true);
                let term = soft(dim, &specs);
                assert!(term.velocity_dependent());
                let label = format!("springs dim {dim} {rest:?} cfg {cfg}");
                check_dfdv(&label, &term, 0.0, &x, &v);
                check_pattern_and_symmetry(&label, &term, 0.0, &x, &v);
            }
        }
        // undamped springs: dfdv is zero, and so are its finite differences
        let mut r = rng(510 + dim as u64);
        let (specs, x, v) = random_springs(&mut r, dim, 4, 4, 1, Rest::Mixed, false);
        let term = soft(dim, &specs);
        assert!(!term.velocity_dependent());
        let (_, dfdv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
        assert_eq!(dfdv.norm(), 0.0);
        assert_eq!(fd_dfdv(&term, 0.0, &x, &v, H).norm(), 0.0);
    }
}

/// `dfdx` keeps the symmetric part of the position derivative of the damping force and leaves out
/// the rest by design (src/model/soft.rs): for a spring damped along its length (any `L`, zero
/// included) the full derivative differs from it by that term; isotropic damping has no position
/// derivative at all.
#[test]
fn spring_dfdx_keeps_the_symmetric_damping_derivative() {
    // dfdx = -(ks J^T J + T H) with the whole tension T = ks (l - L) + kd ldot: the full finite
    // difference of the damped force differs from it exactly by the non-symmetric part left out,
    // -kd/l u (P v_rel)^T per block
    for dim in [2, 3] {
        let mut r = rng(600 + dim as u64);
        for cfg in 0..N_CONFIGS {
            for rest in [Rest::Ratio(0.5, 1.5), Rest::Zero] {
                let label = format!("dim {dim} {rest:?} cfg {cfg}");
                let (specs, x, v) = random_springs(&mut r, dim, 4, 4, 2, rest, true);
                let undamped: Vec<Spec> = specs.iter().map(|s| Spec { kd: 0.0, ..s.clone() }).collect();
                let (t_d, t_u) = (soft(dim, &specs), soft(dim, &undamped));
                let (dfdx_d, _) = jacobians(&t_d, 0.0, &x, &v, Stiffness::Exact);
                let (dfdx_u, _) = jacobians(&t_u, 0.0, &x, &v, Stiffness::Exact);
                assert!(
                    (&dfdx_d - &dfdx_u).norm() > 1e-6 * dfdx_u.norm(),
                    "{label}: dfdx ignores kd"
                );
                let left_out = assemble(&specs, dim, x.len(), |s| spring_damping_left_out(s, dim, &x, &v));
                let fd = fd_dfdx(&t_d, 0.0, &x, &v, H);
                assert_close(
                    &format!("damped dfdx + left-out part, {label}"),
                    &(&dfdx_d + &left_out),
                    &fd,
                    1e-5,
                );
                // the part left out is genuinely there, and not symmetric
                assert!(left_out.norm() > 1e-3 * dfdx_d.norm());
                assert!((&left_out - left_out.transpose()).norm() > 1e-6 * left_out.norm());
            }

            // isotropic damping (the old zero-length spring, and L > 0): dfdx is the whole derivative
            let (specs0, x0, v0) = random_springs(&mut r, dim, 4, 4, 2, Rest::Mixed, true);
            let iso: Vec<Spec> = specs0
                .into_iter()
                .map(|s| Spec {
                    damping: Damping::Isotropic,
                    ..s
                })
                .collect();
            let t0 = soft(dim, &iso);
            check_dfdx(
                &format!("isotropic damped dim {dim} cfg {cfg}"),
                &t0,
                0.0,
                &x0,
                &v0,
                H,
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Springs: projected stiffness
// ---------------------------------------------------------------------------------------------------

/// One spring as its own term.
fn single(dim: usize, s: &Spec) -> SoftCondition<Spring> {
    soft(dim, std::slice::from_ref(s))
}

/// The local (stencil) part of a global matrix for a spring.
fn local(s: &Spec, dim: usize, m: &DMatrix<f64>) -> DMatrix<f64> {
    let idx: Vec<usize> = std::iter::once(s.a)
        .chain(s.b)
        .flat_map(|p| (0..dim).map(move |k| p * dim + k))
        .collect();
    DMatrix::from_fn(idx.len(), idx.len(), |i, j| m[(idx[i], idx[j])])
}

#[test]
fn spring_projected_is_psd_and_matches_closed_form() {
    for dim in [2, 3] {
        for rest in [Rest::Zero, Rest::Ratio(0.5, 1.5), Rest::Mixed] {
            let mut r = rng(700 + dim as u64);
            for cfg in 0..N_CONFIGS {
                let label = format!("springs dim {dim} {rest:?} cfg {cfg}");
                let (specs, x, v) = random_springs(&mut r, dim, 5, 6, 2, rest, true);
                let term = soft(dim, &specs);
                let kp = check_projected_psd(&label, &term, 0.0, &x, &v);
                let k_closed = assemble(&specs, dim, x.len(), |s| spring_block(s, dim, &x, &v, true));
                let e = rel_err(&kp, &k_closed);
                assert!(e < 1e-12, "{label}: projected vs closed form {e:e}");
                // each element's closed-form projection is the eigenvalue clamp of its exact stiffness,
                // by project_psd and by nalgebra
                for (i, s) in specs.iter().enumerate() {
                    let one = single(dim, s);
                    let (ex, _) = jacobians(&one, 0.0, &x, &v, Stiffness::Exact);
                    let (pr, _) = jacobians(&one, 0.0, &x, &v, Stiffness::Projected);
                    let (ex, pr) = (local(s, dim, &(-ex)), local(s, dim, &(-pr)));
                    let k = ex.nrows();
                    let mut a: Vec<f64> = ex.transpose().as_slice().to_vec(); // row-major
                    project_psd(&mut a, k);
                    let num = DMatrix::from_row_slice(k, k, &a);
                    let scale = ex.norm();
                    assert!(
                        (&num - &pr).norm() <= 1e-10 * scale,
                        "{label} spring {i}: project_psd(exact) != projected"
                    );
                    assert!(
                        (clamp_psd(&ex) - &pr).norm() <= 1e-10 * scale,
                        "{label} spring {i}: nalgebra clamp(exact) != projected"
                    );
                }
            }
        }
    }
}

#[test]
fn spring_projected_equals_exact_when_stretched() {
    for dim in [2, 3] {
        let mut r = rng(800 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let (specs, x, v) = random_springs(&mut r, dim, 5, 6, 2, Rest::Ratio(0.2, 0.99), true);
            // undamped: with damping the tension (hence the clamp) also depends on the velocities
            let specs: Vec<Spec> = specs.into_iter().map(|s| Spec { kd: 0.0, ..s }).collect();
            let term = soft(dim, &specs);
            let (ex, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            let (pr, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Projected);
            let e = rel_err(&ex, &pr);
            assert!(
                e < 1e-13,
                "dim {dim} cfg {cfg}: stretched, projected != exact ({e:e})"
            );
            assert_psd(&format!("dim {dim} cfg {cfg}: stretched exact"), &(-ex));
        }
        // zero-length springs damped isotropically (or undamped): K = ks I, already PSD
        let (specs, x, v) = random_springs(&mut r, dim, 5, 6, 2, Rest::Zero, true);
        let specs: Vec<Spec> = specs
            .into_iter()
            .map(|s| match s.damping {
                Damping::Along => Spec { kd: 0.0, ..s },
                Damping::Isotropic => s,
            })
            .collect();
        let term = soft(dim, &specs);
        let (ex, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
        let (pr, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Projected);
        assert!(rel_err(&ex, &pr) < 1e-14);
    }
}

#[test]
fn spring_projected_clamps_when_compressed() {
    for dim in [2, 3] {
        let mut r = rng(900 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let (specs, x, v) = random_springs(&mut r, dim, 5, 6, 2, Rest::Ratio(1.05, 2.0), true);
            // undamped: with damping the tension (hence the clamp) also depends on the velocities
            let specs: Vec<Spec> = specs.into_iter().map(|s| Spec { kd: 0.0, ..s }).collect();
            let term = soft(dim, &specs);
            let (pr, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Projected);
            // compressed: max(0, 1 - L/l) = 0, K = ks u u^T
            let k_closed = assemble(&specs, dim, x.len(), |s| {
                let d = DVector::from_vec(s.d(dim, &x));
                let u = &d / d.norm();
                &u * u.transpose() * s.ks
            });
            let e = rel_err(&(-&pr), &k_closed);
            assert!(
                e < 1e-12,
                "dim {dim} cfg {cfg}: compressed projected vs ks u u^T ({e:e})"
            );
            // the exact stiffness of each compressed spring is indefinite: its smallest eigenvalue is
            // ks (1 - L/l) (anchored) or 2 ks (1 - L/l) (between particles)
            for s in &specs {
                let one = single(dim, s);
                let (ex, _) = jacobians(&one, 0.0, &x, &v, Stiffness::Exact);
                let l = s.length(dim, &x);
                let expected = s.ks * (1.0 - s.rest / l) * if s.b.is_some() { 2.0 } else { 1.0 };
                assert!(expected < 0.0);
                let lmin = min_eigenvalue(&(-ex));
                assert!(
                    (lmin - expected).abs() <= 1e-10 * s.ks,
                    "dim {dim} cfg {cfg}: min eigenvalue {lmin} vs {expected}"
                );
                let (pr1, _) = jacobians(&one, 0.0, &x, &v, Stiffness::Projected);
                assert_psd("compressed single projected", &(-pr1));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Springs: degenerate configurations
// ---------------------------------------------------------------------------------------------------

/// Two particles (0, 1) and an anchored spring on particle 2, all at the given offsets.
fn degenerate_specs(dim: usize, rest: f64, kd: f64) -> Vec<Spec> {
    degenerate_specs_with(dim, rest, kd, Damping::Along)
}

/// [`degenerate_specs`] with the damping `mode`.
fn degenerate_specs_with(dim: usize, rest: f64, kd: f64, mode: Damping) -> Vec<Spec> {
    vec![
        Spec {
            a: 0,
            b: Some(1),
            anchor: [0.0; 3],
            rest,
            ks: 30.0,
            kd,
            damping: mode,
        },
        Spec {
            a: 2,
            b: None,
            anchor: [0.25, -0.5, 0.75],
            rest,
            ks: 7.0,
            kd,
            damping: mode,
        },
    ]
    .into_iter()
    .map(|mut s| {
        for k in dim..3 {
            s.anchor[k] = 0.0;
        }
        s
    })
    .collect()
}

/// Positions with particle 1 at `x_0 + sep` and particle 2 at `anchor + sep`.
fn degenerate_x(dim: usize, base: &[f64], sep: &[f64]) -> Vec<f64> {
    let anchor = [0.25, -0.5, 0.75];
    let mut x = vec![0.0; 3 * dim];
    for k in 0..dim {
        x[k] = base[k];
        x[dim + k] = base[k] + sep[k];
        x[2 * dim + k] = anchor[k] + sep[k];
    }
    x
}

#[test]
fn spring_coincident_rest_zero_is_smooth_and_exact() {
    for dim in [2, 3] {
        for mode in [Damping::Along, Damping::Isotropic] {
            let specs = degenerate_specs_with(dim, 0.0, 1.5, mode);
            let term = soft(dim, &specs);
            let x = degenerate_x(dim, &[0.3, -0.2, 0.1], &[0.0; 3]);
            let mut r = rng(1000 + dim as u64);
            let v = rand_vec(&mut r, x.len(), -1.0, 1.0);
            assert_eq!(term.potential(&x).unwrap(), 0.0);
            let f0 = force(&term, 0.0, &x, &vec![0.0; x.len()]);
            assert_eq!(
                f0.norm(),
                0.0,
                "coincident zero-length spring at rest exerts a force"
            );
            // with velocities: damped along the spring, u is undefined and taken as zero (no
            // force); isotropically, -kd (v_a - v_b)
            let f = force(&term, 0.0, &x, &v);
            let mut f_closed = DVector::zeros(x.len());
            if mode == Damping::Isotropic {
                for s in &specs {
                    let dv = s.vrel(dim, &v);
                    for k in 0..dim {
                        f_closed[s.a * dim + k] -= s.kd * dv[k];
                        if let Some(b) = s.b {
                            f_closed[b * dim + k] += s.kd * dv[k];
                        }
                    }
                }
            }
            assert!((&f - &f_closed).norm() <= 1e-15, "{mode:?}: force {f}");
            // FD across the coincidence: the elastic force is linear, the Jacobian constant; the
            // along-damping -kd u (u.v_rel) is even in u, so its differences across cancel
            let label = format!("coincident L=0 dim {dim} {mode:?}");
            check_dfdx(&label, &term, 0.0, &x, &v, H);
            check_dfdv(&label, &term, 0.0, &x, &v);
            let g = fd_gradient(&term, &x, H);
            assert!(g.norm() < 1e-9, "{label}: gradient at the minimum {}", g.norm());
            let kp = check_projected_psd(&label, &term, 0.0, &x, &v);
            let k_closed = assemble(&specs, dim, x.len(), |s| DMatrix::identity(dim, dim) * s.ks);
            assert_eq!(kp, k_closed, "{label}: projected stiffness is not ks I blocks");
            let (ex, dfdv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            assert_eq!(-ex, k_closed, "{label}: exact stiffness is not ks I blocks");
            let c_closed = match mode {
                Damping::Along => DMatrix::zeros(x.len(), x.len()),
                Damping::Isotropic => assemble(&specs, dim, x.len(), |s| DMatrix::identity(dim, dim) * s.kd),
            };
            assert_eq!(-dfdv, c_closed, "{label}: damping Jacobian");
        }
    }
}

#[test]
fn spring_coincident_rest_positive_is_finite_and_forceless() {
    for dim in [2, 3] {
        let rest = 0.4;
        let specs = degenerate_specs(dim, rest, 1.5);
        let term = soft(dim, &specs);
        let x = degenerate_x(dim, &[0.3, -0.2, 0.1], &[0.0; 3]);
        let mut r = rng(1100 + dim as u64);
        let v = rand_vec(&mut r, x.len(), -1.0, 1.0);
        let f = force(&term, 0.0, &x, &v);
        assert!(f.iter().all(|a| a.is_finite()));
        assert_eq!(
            f.norm(),
            0.0,
            "coincident spring with L > 0 exerts a force (damping included)"
        );
        let e = term.potential(&x).unwrap();
        let e_closed: f64 = specs.iter().map(|s| 0.5 * s.ks * rest * rest).sum();
        assert!(
            (e - e_closed).abs() <= 1e-14 * e_closed,
            "energy {e} vs {e_closed}"
        );
        for mode in [Stiffness::Exact, Stiffness::Projected] {
            let (dfdx, dfdv) = jacobians(&term, 0.0, &x, &v, mode);
            assert!(
                all_finite(&dfdx) && all_finite(&dfdv),
                "{mode:?}: non-finite Jacobian"
            );
            assert_psd(&format!("coincident L>0 dim {dim} {mode:?} -dfdv"), &(-&dfdv));
        }
        check_projected_psd(&format!("coincident L>0 dim {dim}"), &term, 0.0, &x, &v);
    }
}

#[test]
fn spring_nearly_coincident() {
    for dim in [2, 3] {
        let mut r = rng(1200 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let sep_len = 1e-7;
            let dir = rand_unit(&mut r, dim);
            let sep: Vec<f64> = dir[..dim].iter().map(|a| a * sep_len).collect();

            // zero-length, damped isotropically: smooth, usual FD step
            let specs = degenerate_specs_with(dim, 0.0, 1.5, Damping::Isotropic);
            let term = soft(dim, &specs);
            let base = rand_vec(&mut r, dim, -1.0, 1.0);
            let x = degenerate_x(dim, &base, &sep);
            let v = rand_vec(&mut r, x.len(), -1.0, 1.0);
            let label = format!("nearly coincident L=0 dim {dim} cfg {cfg}");
            check_dfdx(&label, &term, 0.0, &x, &v, H);
            check_dfdv(&label, &term, 0.0, &x, &v);
            let f = force(&term, 0.0, &x, &vec![0.0; x.len()]);
            assert!((f[0] - 30.0 * sep[0]).abs() <= 1e-12, "{label}: force {f}");

            // L > 0, near the origin (no cancellation in x_a - x_b): the transverse stiffness is
            // -ks L / l ~ 1e7 ks; FD with a step much smaller than the separation resolves it
            let rest = 0.4;
            let specs = vec![Spec {
                a: 0,
                b: Some(1),
                anchor: [0.0; 3],
                rest,
                ks: 30.0,
                kd: 0.0,
                damping: Damping::Along,
            }];
            let term = soft(dim, &specs);
            let base: Vec<f64> = rand_vec(&mut r, dim, -1.0, 1.0)
                .iter()
                .map(|a| a * sep_len)
                .collect();
            let mut x = vec![0.0; 2 * dim];
            for k in 0..dim {
                x[k] = base[k] + sep[k];
                x[dim + k] = base[k];
            }
            let v = rand_vec(&mut r, x.len(), -1.0, 1.0);
            let label = format!("nearly coincident L>0 dim {dim} cfg {cfg}");
            let f = force(&term, 0.0, &x, &v);
            // pushes a away from b along dir with ks (L - l)
            let l = specs[0].length(dim, &x);
            for k in 0..dim {
                let expected = 30.0 * (rest - l) * dir[k];
                assert!(
                    (f[k] - expected).abs() <= 1e-6 * 30.0 * rest,
                    "{label}: force {f}"
                );
                assert_eq!(f[dim + k], -f[k]);
            }
            check_dfdx(&label, &term, 0.0, &x, &v, 1e-4 * sep_len);
            check_gradient_with_step(&label, &term, &x, 1e-2 * sep_len);
            let (ex, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            assert!(
                ex.norm() > 1e6 * 30.0,
                "{label}: transverse stiffness not resolved"
            );
            let kp = check_projected_psd(&label, &term, 0.0, &x, &v);
            assert!(
                (kp.norm() - 2.0 * 30.0).abs() <= 1e-9 * 30.0,
                "{label}: projected is not ks u u^T blocks"
            );

            // L > 0 far from the origin: values finite, force ~ ks L, projection PSD
            let specs = degenerate_specs(dim, rest, 1.5);
            let term = soft(dim, &specs);
            let x = degenerate_x(dim, &[0.7, -0.3, 0.5], &sep);
            let f = force(&term, 0.0, &x, &vec![0.0; x.len()]);
            assert!(f.iter().all(|a| a.is_finite()));
            let fa: f64 = (0..dim).map(|k| f[k] * f[k]).sum::<f64>().sqrt();
            assert!(
                (fa - 30.0 * (rest - sep_len)).abs() <= 1e-6 * 30.0 * rest,
                "{label}: |f_a| = {fa}"
            );
            for mode in [Stiffness::Exact, Stiffness::Projected] {
                let v = rand_vec(&mut r, x.len(), -1.0, 1.0);
                let (dfdx, dfdv) = jacobians(&term, 0.0, &x, &v, mode);
                assert!(all_finite(&dfdx) && all_finite(&dfdv));
            }
            check_projected_psd(&label, &term, 0.0, &x, &vec![0.0; x.len()]);
        }
    }
}

/// A zero-length spring damped along itself, nearly coincident (`l = 1e-7` and `1e-12`, near the
/// origin so that `x_a - x_b` has no cancellation), and both modes: the force is the course's
/// `-ks d - kd u (u . v_rel)`, bounded, tending to `-kd e (e . v_rel)` along the direction `e`; the
/// transverse damping term `kd ldot / l` grows like `1/l` and finite differences with a step much
/// smaller than `l` resolve it.
#[test]
fn spring_zero_rest_damping_near_coincidence() {
    for dim in [2, 3] {
        let mut r = rng(1300 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let l = if cfg % 2 == 0 { 1e-7 } else { 1e-12 };
            let dir = rand_unit(&mut r, dim);
            let base: Vec<f64> = rand_vec(&mut r, dim, -1.0, 1.0).iter().map(|a| a * l).collect();
            // particle 0 at base + l dir, particle 1 at base; particle 2 at l dir from the origin
            let mut x = vec![0.0; 3 * dim];
            for k in 0..dim {
                x[k] = base[k] + l * dir[k];
                x[dim + k] = base[k];
                x[2 * dim + k] = l * dir[k];
            }
            let v = rand_vec(&mut r, x.len(), -1.0, 1.0);
            for mode in [Damping::Along, Damping::Isotropic] {
                let specs = vec![
                    Spec {
                        a: 0,
                        b: Some(1),
                        anchor: [0.0; 3],
                        rest: 0.0,
                        ks: 30.0,
                        kd: 1.5,
                        damping: mode,
                    },
                    Spec {
                        a: 2,
                        b: None,
                        anchor: [0.0; 3],
                        rest: 0.0,
                        ks: 7.0,
                        kd: 0.5,
                        damping: mode,
                    },
                ];
                let term = soft(dim, &specs);
                let label = format!("zero-length l={l:e} dim {dim} cfg {cfg} {mode:?}");
                let f = force(&term, 0.0, &x, &v);
                for s in &specs {
                    let d = DVector::from_vec(s.d(dim, &x));
                    let dv = DVector::from_vec(s.vrel(dim, &v));
                    let e = DVector::from_vec(dir[..dim].to_vec());
                    let damp = match mode {
                        Damping::Along => &e * (s.kd * e.dot(&dv)),
                        Damping::Isotropic => &dv * s.kd,
                    };
                    let fa = &d * (-s.ks) - damp;
                    for k in 0..dim {
                        assert!(
                            (f[s.a * dim + k] - fa[k]).abs() <= 1e-9 * s.kd,
                            "{label}: force {f} vs {fa}"
                        );
                    }
                }
                let left_out = assemble(&specs, dim, x.len(), |s| spring_damping_left_out(s, dim, &x, &v));
                let (dfdx, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
                // along: the derivative is ~ kd |v| / l, resolved by a step much smaller than l;
                // isotropic: the force is linear in x, the usual step
                let step = if mode == Damping::Along { 1e-4 * l } else { H };
                let fd = fd_dfdx(&term, 0.0, &x, &v, step);
                assert_close(
                    &format!("{label}: dfdx + left-out"),
                    &(&dfdx + &left_out),
                    &fd,
                    TOL_JAC,
                );
                if mode == Damping::Along {
                    assert!(
                        dfdx.norm() > 1e-2 / l,
                        "{label}: transverse damping term not resolved"
                    );
                }
                let k_closed = assemble(&specs, dim, x.len(), |s| spring_block(s, dim, &x, &v, false));
                assert!(
                    rel_err(&(-&dfdx), &k_closed) < 1e-12,
                    "{label}: exact vs closed form"
                );
                let (_, dfdv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
                let c_closed = assemble(&specs, dim, x.len(), |s| spring_damping_block(s, dim, &x));
                assert!(
                    rel_err(&(-&dfdv), &c_closed) < 1e-14,
                    "{label}: dfdv vs closed form"
                );
                if mode == Damping::Along {
                    check_dfdv(&label, &term, 0.0, &x, &v);
                } else {
                    // linear in v: the finite difference may be bit-identical to kd I
                    assert!(rel_err(&dfdv, &fd_dfdv(&term, 0.0, &x, &v, H)) < TOL_JAC);
                }
                check_pattern_and_symmetry(&label, &term, 0.0, &x, &v);
                let kp = check_projected_psd(&label, &term, 0.0, &x, &v);
                let kp_closed = assemble(&specs, dim, x.len(), |s| spring_block(s, dim, &x, &v, true));
                assert!(
                    rel_err(&kp, &kp_closed) < 1e-12,
                    "{label}: projected vs closed form"
                );
                check_gradient_with_step(&label, &term, &x, 1e-2 * l);
            }
        }
    }
}

/// Like [`check_gradient`] with a fourth-order stencil of step `h`: where the energy curves on the
/// scale `l ~ 1e-7`, the central difference cannot balance truncation and rounding to 1e-6.
fn check_gradient_with_step(label: &str, term: &dyn Force, x: &[f64], h: f64) {
    let zero = vec![0.0; x.len()];
    let f = force(term, 0.0, x, &zero);
    let e_at = |j: usize, s: f64| {
        let mut y = x.to_vec();
        y[j] += s * h;
        term.potential(&y).unwrap()
    };
    let g = DVector::from_fn(x.len(), |j, _| {
        (8.0 * (e_at(j, 1.0) - e_at(j, -1.0)) - (e_at(j, 2.0) - e_at(j, -2.0))) / (12.0 * h)
    });
    assert_close(
        &format!("{label}: force vs -grad E"),
        &vec_as_mat(&f),
        &vec_as_mat(&(-g)),
        TOL_GRAD,
    );
}

/// At exactly the rest length `C = 0`: no force, and the transverse term `(1 - L/l)(I - u u^T)`
/// vanishes: `K = ks u u^T` exactly, in both modes.
#[test]
fn spring_at_rest_length() {
    // integer Pythagorean vectors: l is computed exactly
    for (dim, d, rest) in [(2, [3.0, 4.0, 0.0], 5.0), (3, [2.0, 3.0, 6.0], 7.0)] {
        let anchor = [1.0, -2.0, 0.5];
        let ks = 12.0;
        let specs = vec![
            Spec {
                a: 1,
                b: Some(0),
                anchor: [0.0; 3],
                rest,
                ks,
                kd: 0.0,
                damping: Damping::Along,
            },
            Spec {
                a: 2,
                b: None,
                anchor,
                rest,
                ks,
                kd: 0.0,
                damping: Damping::Along,
            },
        ];
        let term = soft(dim, &specs);
        let mut x = vec![0.0; 3 * dim];
        for k in 0..dim {
            x[k] = 0.5; // particle 0
            x[dim + k] = 0.5 + d[k]; // particle 1: x_1 - x_0 = d
            x[2 * dim + k] = anchor[k] + d[k];
        }
        for s in &specs {
            assert_eq!(s.length(dim, &x), rest);
        }
        let zero = vec![0.0; x.len()];
        assert_eq!(force(&term, 0.0, &x, &zero).norm(), 0.0);
        assert_eq!(term.potential(&x).unwrap(), 0.0);
        let (ex, _) = jacobians(&term, 0.0, &x, &zero, Stiffness::Exact);
        let (pr, _) = jacobians(&term, 0.0, &x, &zero, Stiffness::Projected);
        let k_closed = assemble(&specs, dim, x.len(), |s| {
            let dd = DVector::from_vec(s.d(dim, &x));
            let u = &dd / rest;
            &u * u.transpose() * ks
        });
        assert!(
            rel_err(&(-&ex), &k_closed) < 1e-15,
            "exact at rest is not ks u u^T"
        );
        assert!(
            rel_err(&(-&pr), &k_closed) < 1e-15,
            "projected at rest is not ks u u^T"
        );
        // transverse part: P K P = 0 with P = I - u u^T, block by block
        let u = DVector::from_vec(d[..dim].iter().map(|a| a / rest).collect());
        let p = DMatrix::identity(dim, dim) - &u * u.transpose();
        let blk = (-&ex).view((2 * dim, 2 * dim), (dim, dim)).into_owned();
        assert!(
            (&p * blk * &p).norm() <= 1e-14 * ks,
            "transverse stiffness does not vanish at rest"
        );
        let label = format!("at rest dim {dim}");
        check_dfdx(&label, &term, 0.0, &x, &zero, H);
        let g = fd_gradient(&term, &x, H);
        assert!(
            g.norm() <= 1e-9 * ks,
            "{label}: energy gradient at rest {}",
            g.norm()
        );
        // and slightly off rest, the transverse term is ks (1 - L/l), tiny but FD-consistent
        let mut x2 = x.clone();
        x2[dim] += 1e-3;
        check_dfdx(&format!("{label} +1e-3"), &term, 0.0, &x2, &zero, H);
    }
}

// ---------------------------------------------------------------------------------------------------
// Gravity and drag
// ---------------------------------------------------------------------------------------------------

fn random_fixed(r: &mut ChaCha8Rng, n: usize) -> Vec<bool> {
    let mut fixed: Vec<bool> = (0..n).map(|_| r.random_bool(0.25)).collect();
    fixed[0] = false;
    fixed[n - 1] = true;
    fixed
}

#[test]
fn gravity_force_potential_and_jacobians() {
    for dim in [2, 3] {
        let mut r = rng(1300 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let n = 6;
            let m = rand_vec(&mut r, n, 0.1, 3.0);
            let fixed = random_fixed(&mut r, n);
            let g = rand_vec(&mut r, dim, -10.0, 10.0);
            let term = Gravity::new(dim, &g, &m, &fixed);
            let x = rand_vec(&mut r, n * dim, -2.0, 2.0);
            let v = rand_vec(&mut r, n * dim, -1.0, 1.0);
            let label = format!("gravity dim {dim} cfg {cfg}");
            let f = force(&term, 0.3, &x, &v);
            for p in 0..n {
                for k in 0..dim {
                    let expected = if fixed[p] { 0.0 } else { m[p] * g[k] };
                    assert_eq!(f[p * dim + k], expected, "{label}: force on particle {p}");
                }
            }
            let e: f64 = (0..n)
                .filter(|&p| !fixed[p])
                .map(|p| (0..dim).map(|k| -m[p] * g[k] * x[p * dim + k]).sum::<f64>())
                .sum();
            assert!((term.potential(&x).unwrap() - e).abs() <= 1e-12 * e.abs().max(1.0));
            check_gradient(&label, &term, 0.3, &x);
            // no Jacobians, and the force does not depend on x or v
            let (dfdx, dfdv) = jacobians(&term, 0.3, &x, &v, Stiffness::Exact);
            assert_eq!(dfdx.norm() + dfdv.norm(), 0.0);
            assert_eq!(fd_dfdx(&term, 0.3, &x, &v, H).norm(), 0.0);
            assert_eq!(fd_dfdv(&term, 0.3, &x, &v, H).norm(), 0.0);
            check_pattern_and_symmetry(&label, &term, 0.3, &x, &v);
            assert!(!term.velocity_dependent());
        }
    }
}

#[test]
fn drag_force_and_jacobians() {
    for dim in [2, 3] {
        let mut r = rng(1400 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let n = 6;
            let fixed = random_fixed(&mut r, n);
            let kd = r.random_range(0.1..5.0);
            let term = Drag::new(dim, kd, &fixed);
            let x = rand_vec(&mut r, n * dim, -2.0, 2.0);
            let v = rand_vec(&mut r, n * dim, -1.0, 1.0);
            let label = format!("drag dim {dim} cfg {cfg}");
            assert!(term.potential(&x).is_none());
            assert!(term.velocity_dependent());
            let f = force(&term, 0.0, &x, &v);
            for p in 0..n {
                for k in 0..dim {
                    let i = p * dim + k;
                    let expected = if fixed[p] { 0.0 } else { -kd * v[i] };
                    assert_eq!(f[i], expected, "{label}: force on particle {p}");
                }
            }
            let d = check_dfdv(&label, &term, 0.0, &x, &v);
            assert!(d > 0.0);
            let (dfdx, dfdv) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            assert_eq!(dfdx.norm(), 0.0);
            assert_eq!(fd_dfdx(&term, 0.0, &x, &v, H).norm(), 0.0);
            for p in 0..n {
                for k in 0..dim {
                    let i = p * dim + k;
                    assert_eq!(dfdv[(i, i)], if fixed[p] { 0.0 } else { -kd });
                }
            }
            check_pattern_and_symmetry(&label, &term, 0.0, &x, &v);
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Fields
// ---------------------------------------------------------------------------------------------------

/// The common checks of a field: gradient (if conservative), dfdx and dfdv against FD, pattern,
/// symmetry flag, the projected `-dfdx` PSD and equal to the eigenvalue clamp of the symmetric part
/// of the exact `-dfdx` (the blocks are per particle, so the global clamp is the blockwise one), and
/// fixed particles untouched.
fn check_field(label: &str, term: &Field, t: f64, x: &[f64], v: &[f64], fixed: &[bool], dim: usize) {
    if term.potential(x).is_some() {
        check_gradient(label, term, t, x);
    }
    check_dfdx(label, term, t, x, v, H);
    if term.velocity_dependent() {
        check_dfdv(label, term, t, x, v);
    } else {
        let (_, dfdv) = jacobians(term, t, x, v, Stiffness::Exact);
        assert_eq!(dfdv.norm(), 0.0);
        assert_eq!(
            fd_dfdv(term, t, x, v, H).norm(),
            0.0,
            "{label}: force depends on v"
        );
    }
    check_pattern_and_symmetry(label, term, t, x, v);
    let kp = check_projected_psd(label, term, t, x, v);
    let (ex, _) = jacobians(term, t, x, v, Stiffness::Exact);
    let clamp = clamp_psd(&(-&ex));
    assert!(
        (&kp - &clamp).norm() <= 1e-10 * ex.norm().max(1e-300),
        "{label}: projected != clamp(sym(-dfdx)): {kp} vs {clamp}"
    );
    let f = force(term, t, x, v);
    let (dfdx, dfdv) = jacobians(term, t, x, v, Stiffness::Projected);
    for (p, &fx) in fixed.iter().enumerate() {
        if fx {
            for k in 0..dim {
                let i = p * dim + k;
                assert_eq!(f[i], 0.0, "{label}: force on fixed particle {p}");
                assert!(dfdx.row(i).norm() + dfdv.row(i).norm() + ex.row(i).norm() == 0.0);
            }
        }
    }
}

#[test]
fn wind_with_gust() {
    for dim in [2, 3] {
        let mut r = rng(1500 + dim as u64);
        for cfg in 0..N_CONFIGS {
            let n = 5;
            let m = rand_vec(&mut r, n, 0.1, 3.0);
            let fixed = random_fixed(&mut r, n);
            let w0 = arr3(&rand_vec(&mut r, dim, -5.0, 5.0));
            let (gust, frequency, kd) = (
                r.random_range(0.1..0.9),
                r.random_range(0.5..3.0),
                r.random_range(0.1..2.0),
            );
            let t = r.random_range(0.05..2.0);
            let term = Field::new(
                dim,
                FieldKind::Wind {
                    velocity: w0,
                    gust,
                    frequency,
                },
                kd,
                &m,
                &fixed,
            );
            let x = rand_vec(&mut r, n * dim, -2.0, 2.0);
            let v = rand_vec(&mut r, n * dim, -3.0, 3.0);
            let label = format!("wind dim {dim} cfg {cfg}");
            assert!(term.potential(&x).is_none());
            let f = force(&term, t, &x, &v);
            let s = 1.0 + gust * (2.0 * std::f64::consts::PI * frequency * t).sin();
            assert!((s - 1.0).abs() > 1e-3, "{label}: the gust is not exercised");
            for p in 0..n {
                for k in 0..dim {
                    let i = p * dim + k;
                    let expected = if fixed[p] { 0.0 } else { kd * (w0[k] * s - v[i]) };
                    assert!(
                        (f[i] - expected).abs() <= 1e-13 * (1.0 + expected.abs()),
                        "{label}: f[{i}] {} vs {expected}",
                        f[i]
                    );
                }
            }
            // time derivative of the force: kd w0 gust 2 pi freq cos(2 pi freq t), by differences
            let ht = 1e-6;
            let dfdt = (force(&term, t + ht, &x, &v) - force(&term, t - ht, &x, &v)) / (2.0 * ht);
            let c = kd
                * gust
                * 2.0
                * std::f64::consts::PI
                * frequency
                * (2.0 * std::f64::consts::PI * frequency * t).cos();
            for p in (0..n).filter(|&p| !fixed[p]) {
                for k in 0..dim {
                    let expected = c * w0[k];
                    assert!(
                        (dfdt[p * dim + k] - expected).abs() <= 1e-6 * (1.0 + expected.abs()),
                        "{label}: df/dt"
                    );
                }
            }
            check_field(&label, &term, t, &x, &v, &fixed, dim);
            let (dfdx, _) = jacobians(&term, t, &x, &v, Stiffness::Exact);
            assert_eq!(dfdx.norm(), 0.0);
        }
    }
}

fn vortex(r: &mut ChaCha8Rng, dim: usize) -> (FieldKind, [f64; 3], [f64; 3], f64, f64) {
    let centre = arr3(&rand_vec(r, dim, -0.5, 0.5));
    let axis = if dim == 3 {
        rand_unit(r, 3)
    } else {
        [0.0, 0.0, 1.0]
    };
    let strength = r.random_range(-3.0..3.0);
    let core = r.random_range(0.1..0.5);
    (
        FieldKind::Vortex {
            centre,
            axis,
            strength,
            core,
        },
        centre,
        axis,
        strength,
        core,
    )
}

#[test]
fn vortex_2d_and_3d() {
    for dim in [2, 3] {
        let mut r = rng(1600 + dim as u64);
        let mut max_asym: f64 = 0.0;
        for cfg in 0..N_CONFIGS {
            let n = 5;
            let m = rand_vec(&mut r, n, 0.1, 3.0);
            let fixed = random_fixed(&mut r, n);
            let (kind, centre, axis, strength, core) = vortex(&mut r, dim);
            let kd = r.random_range(0.1..2.0);
            let term = Field::new(dim, kind, kd, &m, &fixed);
            let mut x = rand_vec(&mut r, n * dim, -1.5, 1.5);
            // particle 1 on the axis (through the centre, plus some distance along the axis in 3D)
            for k in 0..dim {
                x[dim + k] = centre[k] + 0.7 * axis[k] * if dim == 3 { 1.0 } else { 0.0 };
            }
            let v = rand_vec(&mut r, n * dim, -1.0, 1.0);
            let label = format!("vortex dim {dim} cfg {cfg}");
            assert!(term.potential(&x).is_none());
            assert!(!term.symmetric(Stiffness::Exact) && term.symmetric(Stiffness::Projected));
            check_field(&label, &term, 0.0, &x, &v, &fixed, dim);
            let (ex, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            max_asym = max_asym.max((&ex - ex.transpose()).norm() / ex.norm());

            // w = f(v = 0)/kd is tangential: orthogonal to r_perp and to the axis
            let zero = vec![0.0; x.len()];
            let f = force(&term, 0.0, &x, &zero);
            for p in (0..n).filter(|&p| !fixed[p]) {
                let rr: Vec<f64> = (0..dim).map(|k| x[p * dim + k] - centre[k]).collect();
                let w: Vec<f64> = (0..dim).map(|k| f[p * dim + k] / kd).collect();
                let ar: f64 = if dim == 3 {
                    (0..3).map(|k| axis[k] * rr[k]).sum()
                } else {
                    0.0
                };
                let rp: Vec<f64> = (0..dim)
                    .map(|k| rr[k] - ar * if dim == 3 { axis[k] } else { 0.0 })
                    .collect();
                let wn = w.iter().map(|a| a * a).sum::<f64>().sqrt();
                let rpn = rp.iter().map(|a| a * a).sum::<f64>().sqrt();
                let dot: f64 = (0..dim).map(|k| w[k] * rp[k]).sum();
                assert!(
                    dot.abs() <= 1e-12 * (1.0 + wn * rpn),
                    "{label}: wind not tangential"
                );
                if dim == 3 {
                    let wa: f64 = (0..3).map(|k| w[k] * axis[k]).sum();
                    assert!(wa.abs() <= 1e-12 * (1.0 + wn), "{label}: wind along the axis");
                }
                // |w| = |s| |r_perp| / (|r_perp|^2 + core^2)
                let expected = strength.abs() * rpn / (rpn * rpn + core * core);
                assert!(
                    (wn - expected).abs() <= 1e-12 * (1.0 + expected),
                    "{label}: |w| {wn} vs {expected}"
                );
            }
        }
        assert!(
            max_asym > 1e-3,
            "dim {dim}: exact vortex dfdx unexpectedly symmetric"
        );

        // far from the core, the circulation |w| 2 pi |r_perp| is 2 pi s
        let (kind, centre, axis, strength, core) = vortex(&mut r, dim);
        let term = Field::new(dim, kind, 1.0, &[1.0], &[false]);
        let e = rand_unit(&mut r, dim);
        // a unit direction orthogonal to the axis
        let ea: f64 = (0..3).map(|k| e[k] * axis[k]).sum::<f64>() * if dim == 3 { 1.0 } else { 0.0 };
        let mut e_perp: Vec<f64> = (0..dim).map(|k| e[k] - ea * axis[k]).collect();
        let en = e_perp.iter().map(|a| a * a).sum::<f64>().sqrt();
        e_perp.iter_mut().for_each(|a| *a /= en);
        let dist = 1e3 * core;
        let x: Vec<f64> = (0..dim).map(|k| centre[k] + dist * e_perp[k]).collect();
        let f = force(&term, 0.0, &x, &vec![0.0; dim]);
        let circ = f.norm() * 2.0 * std::f64::consts::PI * dist;
        let expected = 2.0 * std::f64::consts::PI * strength.abs();
        assert!(
            (circ - expected).abs() <= 1e-5 * expected,
            "dim {dim}: circulation {circ} vs {expected}"
        );
    }
}

#[test]
fn attractor_and_repeller() {
    for dim in [2, 3] {
        let mut r = rng(1700 + dim as u64);
        let mut indefinite = 0;
        for cfg in 0..N_CONFIGS {
            let n = 5;
            let m = rand_vec(&mut r, n, 0.1, 3.0);
            let fixed = random_fixed(&mut r, n);
            let centre = arr3(&rand_vec(&mut r, dim, -0.5, 0.5));
            let strength = if cfg % 2 == 0 {
                r.random_range(0.5..5.0)
            } else {
                -r.random_range(0.5..5.0)
            };
            let eps = r.random_range(0.1..0.5);
            let kind = FieldKind::Attractor {
                centre,
                strength,
                eps,
            };
            let term = Field::new(dim, kind, 0.7, &m, &fixed);
            let mut x = rand_vec(&mut r, n * dim, -1.5, 1.5);
            // particle 1 exactly at the centre: smooth thanks to eps
            x[dim..2 * dim].copy_from_slice(&centre[..dim]);
            let v = rand_vec(&mut r, n * dim, -1.0, 1.0);
            let label = format!("attractor dim {dim} cfg {cfg} s {strength:.2}");
            assert!(!term.velocity_dependent());
            let e: f64 = (0..n)
                .filter(|&p| !fixed[p])
                .map(|p| {
                    let r2: f64 = (0..dim).map(|k| (x[p * dim + k] - centre[k]).powi(2)).sum();
                    -m[p] * strength / (r2 + eps * eps).sqrt()
                })
                .sum();
            assert!((term.potential(&x).unwrap() - e).abs() <= 1e-12 * e.abs());
            check_field(&label, &term, 0.0, &x, &v, &fixed, dim);
            let f = force(&term, 0.0, &x, &v);
            assert_eq!(f.rows(dim, dim).norm(), 0.0, "{label}: force at the centre");
            let (ex, _) = jacobians(&term, 0.0, &x, &v, Stiffness::Exact);
            if min_eigenvalue(&(-&ex)) < -1e-6 * ex.norm() {
                indefinite += 1;
            }
            if !fixed[1] {
                // at the centre: dfdx = -m s I / eps^3
                for i in 0..dim {
                    for j in 0..dim {
                        let expected = if i == j {
                            -m[1] * strength / eps.powi(3)
                        } else {
                            0.0
                        };
                        let got = ex[(dim + i, dim + j)];
                        assert!(
                            (got - expected).abs() <= 1e-12 * expected.abs().max(1.0),
                            "{label}: dfdx at centre"
                        );
                    }
                }
            }
        }
        // the clamping in check_field must have had something to clamp
        assert!(
            indefinite > N_CONFIGS / 2,
            "dim {dim}: only {indefinite} indefinite attractor stiffnesses"
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// project_psd
// ---------------------------------------------------------------------------------------------------

fn random_symmetric(r: &mut ChaCha8Rng, k: usize) -> DMatrix<f64> {
    let a = DMatrix::from_fn(k, k, |_, _| r.random_range(-1.0..1.0));
    (&a + a.transpose()) * 0.5
}

fn project(a: &DMatrix<f64>) -> DMatrix<f64> {
    let k = a.nrows();
    let mut buf: Vec<f64> = a.transpose().as_slice().to_vec(); // row-major
    project_psd(&mut buf, k);
    DMatrix::from_row_slice(k, k, &buf)
}

#[test]
fn project_psd_random_symmetric_matches_nalgebra_clamp() {
    let mut r = rng(1800);
    let mut indefinite = 0;
    for k in 2..=12 {
        for cfg in 0..N_CONFIGS {
            let scale = 10f64.powi(r.random_range(-3..4));
            let a = random_symmetric(&mut r, k) * scale;
            if min_eigenvalue(&a) < -1e-3 * a.norm() {
                indefinite += 1;
            }
            let p = project(&a);
            let label = format!("project_psd k {k} cfg {cfg}");
            assert_psd(&label, &p);
            let c = clamp_psd(&a);
            let e = (&p - &c).norm() / a.norm();
            assert!(e < 1e-12, "{label}: vs nalgebra clamp {e:e}");
            // idempotent
            let pp = project(&p);
            assert!((&pp - &p).norm() <= 1e-12 * a.norm(), "{label}: not idempotent");
        }
    }
    assert!(
        indefinite > 10 * N_CONFIGS,
        "only {indefinite} indefinite test matrices"
    );
}

#[test]
fn project_psd_keeps_psd_input() {
    let mut r = rng(1900);
    for k in 2..=12 {
        for cfg in 0..N_CONFIGS {
            // B B^T, of full rank or rank-deficient
            let rank = if cfg % 2 == 0 { k } else { r.random_range(1..k) };
            let b = DMatrix::from_fn(k, rank, |_, _| r.random_range(-1.0..1.0));
            let a = &b * b.transpose();
            let p = project(&a);
            let e = (&p - &a).norm() / a.norm();
            assert!(
                e < 1e-12,
                "k {k} rank {rank} cfg {cfg}: PSD input changed ({e:e})"
            );
        }
        // negative semi-definite -> zero; zero -> zero
        let b = DMatrix::from_fn(k, k, |_, _| r.random_range(-1.0..1.0));
        let a = -(&b * b.transpose());
        assert!(
            project(&a).norm() <= 1e-12 * a.norm(),
            "k {k}: NSD input not sent to zero"
        );
        assert_eq!(project(&DMatrix::zeros(k, k)).norm(), 0.0);
        // diagonal: entries clamped
        let d = DVector::from_fn(k, |_, _| r.random_range(-1.0..1.0));
        let p = project(&DMatrix::from_diagonal(&d));
        assert!((p - DMatrix::from_diagonal(&d.map(|a| a.max(0.0)))).norm() <= 1e-15);
    }
}

/// Non-symmetric input: the projection of its symmetric part (what the fields rely on).
#[test]
fn project_psd_projects_the_symmetric_part() {
    let mut r = rng(2000);
    for k in 2..=12 {
        for cfg in 0..N_CONFIGS / 2 {
            let a = DMatrix::from_fn(k, k, |_, _| r.random_range(-1.0..1.0));
            let p = project(&a);
            assert_psd(&format!("nonsymmetric k {k} cfg {cfg}"), &p);
            let e = (&p - clamp_psd(&a)).norm() / a.norm();
            assert!(e < 1e-12, "k {k} cfg {cfg}: {e:e}");
        }
    }
}

/// An antisymmetric input has a zero symmetric part: its projection is zero (the exact Jacobian of a
/// vortex on its axis is `kd s S / core^2`, antisymmetric).
#[test]
fn project_psd_of_antisymmetric_is_zero() {
    let mut r = rng(2100);
    for k in 2..=12 {
        for cfg in 0..4 {
            let b = DMatrix::from_fn(k, k, |_, _| r.random_range(-1.0..1.0));
            let a = &b - b.transpose();
            let p = project(&a);
            assert!(
                p.norm() <= 1e-15 * a.norm(),
                "k {k} cfg {cfg}: projection of antisymmetric input {p}"
            );
        }
    }
}
