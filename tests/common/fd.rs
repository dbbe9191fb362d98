//! Finite-difference helpers shared by the derivative tests (`model_derivatives`, `model_energies`):
//! dense forces and Jacobians of a [`Force`], their central differences, and the comparisons.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stiffbench::model::{Force, Stiffness};
use stiffbench::system::DenseJacobians;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn rand_vec(r: &mut ChaCha8Rng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n).map(|_| r.random_range(lo..hi)).collect()
}

/// `add_force(t, x, v)` as a vector.
pub fn force(term: &dyn Force, t: f64, x: &[f64], v: &[f64]) -> DVector<f64> {
    let mut f = vec![0.0; v.len()];
    term.add_force(t, x, v, &mut f);
    DVector::from_vec(f)
}

/// The analytic `(dfdx, dfdv)` assembled densely.
pub fn jacobians(
    term: &dyn Force,
    t: f64,
    x: &[f64],
    v: &[f64],
    mode: Stiffness,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = v.len();
    let mut dj = DenseJacobians::new(n);
    term.add_jacobians(t, x, v, mode, &mut dj);
    (
        DMatrix::from_row_slice(n, n, &dj.dfdx),
        DMatrix::from_row_slice(n, n, &dj.dfdv),
    )
}

/// Central differences of the potential: `dE/dx`.
pub fn fd_gradient(term: &dyn Force, x: &[f64], h: f64) -> DVector<f64> {
    let n = x.len();
    let mut g = DVector::zeros(n);
    for j in 0..n {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[j] += h;
        xm[j] -= h;
        let ep = term.potential(&xp).unwrap();
        let em = term.potential(&xm).unwrap();
        g[j] = (ep - em) / (xp[j] - xm[j]);
    }
    g
}

/// Central differences of `add_force` in `x` (column `j` is `df/dx_j`).
pub fn fd_dfdx(term: &dyn Force, t: f64, x: &[f64], v: &[f64], h: f64) -> DMatrix<f64> {
    let n = v.len();
    let mut m = DMatrix::zeros(n, n);
    for j in 0..x.len() {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[j] += h;
        xm[j] -= h;
        let col = (force(term, t, &xp, v) - force(term, t, &xm, v)) / (xp[j] - xm[j]);
        m.set_column(j, &col);
    }
    m
}

/// Central differences of `add_force` in `v`.
pub fn fd_dfdv(term: &dyn Force, t: f64, x: &[f64], v: &[f64], h: f64) -> DMatrix<f64> {
    let n = v.len();
    let mut m = DMatrix::zeros(n, n);
    for j in 0..n {
        let (mut vp, mut vm) = (v.to_vec(), v.to_vec());
        vp[j] += h;
        vm[j] -= h;
        let col = (force(term, t, x, &vp) - force(term, t, x, &vm)) / (vp[j] - vm[j]);
        m.set_column(j, &col);
    }
    m
}

pub fn all_finite(a: &DMatrix<f64>) -> bool {
    a.iter().all(|e| e.is_finite())
}

/// `|a - b| / max(|a|, |b|)` (Frobenius), zero when both are zero.
pub fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let den = a.norm().max(b.norm());
    if den == 0.0 {
        0.0
    } else {
        (a - b).norm() / den
    }
}

/// Asserts `analytic ~ fd` to `tol` and, when the analytic value is not zero, that the two are not
/// bit-identical (the test must not compare a value with itself). Returns the relative error.
pub fn assert_close(label: &str, analytic: &DMatrix<f64>, fd: &DMatrix<f64>, tol: f64) -> f64 {
    assert!(
        all_finite(analytic),
        "{label}: analytic value not finite: {analytic}"
    );
    assert!(all_finite(fd), "{label}: finite difference not finite: {fd}");
    let e = rel_err(analytic, fd);
    assert!(
        e < tol,
        "{label}: relative error {e:e} >= {tol:e}\nanalytic {analytic}\nfd {fd}"
    );
    if analytic.norm() > 0.0 {
        assert!(
            analytic
                .iter()
                .zip(fd.iter())
                .any(|(a, b)| a.to_bits() != b.to_bits()),
            "{label}: analytic and finite-difference values are bit-identical"
        );
    }
    e
}

pub fn vec_as_mat(v: &DVector<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(v.len(), 1, v.as_slice())
}

/// Symmetric part, eigenvalues clamped at zero, by nalgebra.
pub fn clamp_psd(a: &DMatrix<f64>) -> DMatrix<f64> {
    let s = (a + a.transpose()) * 0.5;
    let eig = s.symmetric_eigen();
    let lam = DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0)));
    &eig.eigenvectors * lam * eig.eigenvectors.transpose()
}

/// Smallest eigenvalue of the symmetric part.
pub fn min_eigenvalue(a: &DMatrix<f64>) -> f64 {
    let s = (a + a.transpose()) * 0.5;
    s.symmetric_eigen()
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

/// Symmetric, and min eigenvalue >= -1e-9 |a|.
pub fn assert_psd(label: &str, a: &DMatrix<f64>) {
    assert!(all_finite(a), "{label}: not finite {a}");
    let n = a.norm();
    let asym = (a - a.transpose()).norm();
    assert!(
        asym <= 1e-13 * n.max(1e-300),
        "{label}: not symmetric (asymmetry {asym:e}, norm {n:e})"
    );
    let lmin = min_eigenvalue(a);
    assert!(
        lmin >= -1e-9 * n,
        "{label}: not PSD, min eigenvalue {lmin:e} (norm {n:e})"
    );
}
