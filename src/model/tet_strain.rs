//! Tetrahedral strain: the as-rigid-as-possible (co-rotated) energy of a linear tetrahedron, the
//! projective-dynamics strain constraint of Bouaziz et al. 2014.
//!
//! Stencil `a, b, c, d` (`dim = 3`, 12 coordinates, local index `k = 0..3`). Rest edges
//! `Dm = [X_b - X_a, X_c - X_a, X_d - X_a]` (invertible), rest volume `V = |det Dm| / 6`,
//! deformed edges `Ds` likewise, deformation gradient and energy
//!
//! ```text
//! F  = Ds Dm^-1 = sum_k x_k g_k^T      g_b, g_c, g_d = rows 0, 1, 2 of Dm^-1, g_a = -(g_b + g_c + g_d)
//! E  = ks V / 2 |F - R(F)|_F^2          R(F) = argmin_{R in SO(3)} |F - R|_F  (the polar rotation)
//!                                       (or its strain-limited T(F), below)
//! ```
//! `R` from the SVD `F = U S V^T` made proper: `U`, `V` rotations and `S = diag(s1, s2, s3)`
//! with `s1 >= s2 >= |s3|`, `s3 < 0` for an inverted tetrahedron (a reflection in `U` or `V`
//! flips the column of the smallest singular value and the sign of `s3`; Irving, Teran & Fedkiw
//! 2004), `R = U V^T`. Then `s_p + s_q >= 0` for every pair.
//!
//! **Strain limits** `[s_min, s_max]` (`s_min <= 1 <= s_max`, both 1 by default): the projection is
//! `T(F) = U clamp(S, s_min, s_max) V^T`, the closest matrix with singular values in the limits
//! (Bouaziz et al.'s strain constraint), and `E = ks V / 2 |F - T(F)|^2 = ks V / 2 sum_i d(s_i)^2`,
//! `d(s) = s - clamp(s, s_min, s_max)`: an isotropic energy of the singular values, `R = T` with
//! the default limits. With `d_i = d(s_i)`, `d'_i = 0` strictly inside the limits and 1 elsewhere:
//!
//! ```text
//! dE/dF   = P = ks V (F - T) = ks V U diag(d) V^T     (envelope theorem: T minimises |F - T|)
//! f_k     = -P g_k                                    (force on vertex k)
//! d2E/dF2 = ks V sum_m lambda_m n_m n_m^T             (nine eigenpairs, |n_m|_F = 1)
//!   scaling  n = U e_i e_i^T V^T                                  lambda = d'_i
//!   twist    n = U (e_p e_q^T - e_q e_p^T) V^T / sqrt 2  (p < q)   lambda = (d_p + d_q) / (s_p + s_q)
//!   flip     n = U (e_p e_q^T + e_q e_p^T) V^T / sqrt 2  (p < q)   lambda = (d_p - d_q) / (s_p - s_q)
//! K_kl    = ks V [ (g_k . g_l) I_3 - sum_m (1 - lambda_m) (n_m g_k)(n_m g_l)^T ]   (3 x 3 block)
//!   exact:        lambda_m as above (the co-rotated twist 1 - 2/(s_p + s_q) is negative when
//!                 s_p + s_q < 2: compressed or bent)
//!   projected:    max(lambda_m, 0)  (analytic: the eigenvectors are known)
//!   Gauss-Newton: lambda_m = 1, `K = ks V A^T A` (projective dynamics' constant matrix)
//! ```
//! (The eigensystem of an isotropic energy: Smith, de Goes & Kim 2019, "Analytic Eigensystems for
//! Isotropic Distortion Energies"; for the co-rotated energy it is `I - dR/dF` with `dR/dF`'s
//! three twist modes, from `dF' = U^T dF V = w S + dS'`, `w_pq = (dF'_pq - dF'_qp)/(s_p + s_q)`.
//! The flip's divided difference becomes the mean of `d'_p, d'_q` when `s_p = s_q`.) `E` is C1
//! only at `s_i = s_min, s_max` (`d'` jumps there) when the limits differ. `A` is the linear map
//! `x -> vec F` (`vec F = A x`); the projective-dynamics term is `ks V / 2 |A x - vec T|^2`, its
//! global matrix gets `ks V A^T A = ks V (g_k . g_l) I_3` blocks and its local step is `T`
//! (`crate::integrate::pbd::projective`). Rigid motions leave `F` a rotation: `E = 0`, `f = 0`.
//!
//! Degenerate shapes: a flat tetrahedron (`s3 = 0`) and an inverted one are smooth points of `E`;
//! where `s_p + s_q = 0` (two singular values of opposite sign and equal size, `F = 0` among
//! them) `R` is not unique, `E` has a ridge and the twist's `s_p + s_q` is floored at 1e-12. Nothing is
//! non-finite for finite positions.
//!
//! Sources: Bouaziz, Martin, Liu, Kavan & Pauly 2014, "Projective Dynamics", section 5
//! (strain constraint); Müller et al. 2005 / Sorkine & Alexa 2007 for the co-rotated (ARAP)
//! energy. Derivatives checked against finite differences in `tests/tet_strain.rs`.

use super::{Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness};
use crate::state::ParticleCoords;
use nalgebra::{Matrix3, Vector3};

/// One tetrahedron of a [`TetStrain`] term.
#[derive(Clone, Debug)]
pub struct TetElement {
    /// the particles `a, b, c, d`
    pub parts: [usize; 4],
    /// `g_k`: the rows of the map `F = sum_k x_k g_k^T`
    pub g: [[f64; 3]; 4],
    /// rest volume `V` (m^3, > 0)
    pub volume: f64,
    /// stiffness `ks` (Pa = J/m^3)
    pub ks: f64,
    /// the strain limits `[s_min, s_max]` of the singular values (`s_min <= 1 <= s_max`; both 1:
    /// the rotations, the co-rotated energy)
    pub limits: [f64; 2],
}

impl TetElement {
    /// The tetrahedron `parts` at rest at the local positions `rest` (`[a, b, c, d]`, 12
    /// values), stiffness `ks`; `None` when the rest shape is degenerate (`|det Dm|` at most
    /// `1e-12` times the cube of its longest edge) or not finite.
    pub fn at_rest(parts: [usize; 4], rest: &[f64], ks: f64) -> Option<Self> {
        let p = |k: usize| Vector3::new(rest[3 * k], rest[3 * k + 1], rest[3 * k + 2]);
        let dm = Matrix3::from_columns(&[p(1) - p(0), p(2) - p(0), p(3) - p(0)]);
        let longest = dm.column_iter().map(|c| c.norm()).fold(0.0, f64::max);
        let det = dm.determinant();
        if !det.is_finite() || det.abs() <= 1e-12 * longest.powi(3) {
            return None;
        }
        let inv = dm.try_inverse()?;
        let mut g = [[0.0; 3]; 4];
        for j in 0..3 {
            for i in 0..3 {
                g[j + 1][i] = inv[(j, i)];
                g[0][i] -= inv[(j, i)];
            }
        }
        Some(TetElement {
            parts,
            g,
            volume: det.abs() / 6.0,
            ks,
            limits: [1.0, 1.0],
        })
    }

    /// The same element with strain limits `[s_min, s_max]`.
    pub fn with_limits(mut self, s_min: f64, s_max: f64) -> Self {
        self.limits = [s_min, s_max];
        self
    }

    /// The projection `T = U clamp(S) V^T` of `F` onto the strain set (`R` when `s_min = s_max
    /// = 1`) from its proper SVD.
    pub fn projection(&self, pol: &Polar) -> Matrix3<f64> {
        pol.clamped(self.limits)
    }

    /// `F = sum_k x_k g_k^T` at the local positions `xl` (12 values).
    pub fn deformation(&self, xl: &[f64]) -> Matrix3<f64> {
        let mut f = Matrix3::zeros();
        for k in 0..4 {
            for a in 0..3 {
                for i in 0..3 {
                    f[(a, i)] += xl[3 * k + a] * self.g[k][i];
                }
            }
        }
        f
    }

    /// `E = ks V / 2 |F - R|^2` at `xl`.
    pub fn energy(&self, xl: &[f64]) -> f64 {
        let f = self.deformation(xl);
        let t = self.projection(&Polar::of(&f));
        0.5 * self.ks * self.volume * (f - t).norm_squared()
    }

    /// `grad = dE/dx` (12 values) at `xl`.
    pub fn gradient(&self, xl: &[f64], grad: &mut [f64]) {
        let f = self.deformation(xl);
        let p = (f - self.projection(&Polar::of(&f))) * (self.ks * self.volume);
        for k in 0..4 {
            let pg = p * Vector3::from(self.g[k]);
            grad[3 * k..3 * k + 3].copy_from_slice(pg.as_slice());
        }
    }

    /// The stiffness `K = d2E/dx2` (12 x 12, row-major) at `xl` in `mode` (see the module
    /// documentation: exact, projected, Gauss-Newton).
    pub fn stiffness(&self, xl: &[f64], mode: Stiffness, out: &mut [f64]) {
        let w = self.ks * self.volume;
        let pol = Polar::of(&self.deformation(xl));
        // the nine eigenpairs of d2E/dF2 / w: I - sum c_m n_m n_m^T with c_m = 1 - eigenvalue
        let modes = self.modes(&pol);
        let mut ng = [[Vector3::zeros(); 4]; 9];
        let mut coef = [0.0; 9];
        for (m, (n, lambda)) in modes.iter().enumerate() {
            let lambda = match mode {
                Stiffness::Exact => *lambda,
                Stiffness::Projected => lambda.max(0.0),
                Stiffness::GaussNewton => 1.0,
            };
            coef[m] = 1.0 - lambda;
            if coef[m] != 0.0 {
                for k in 0..4 {
                    ng[m][k] = n * Vector3::from(self.g[k]);
                }
            }
        }
        for k in 0..4 {
            for l in 0..4 {
                let gg: f64 = (0..3).map(|i| self.g[k][i] * self.g[l][i]).sum();
                for a in 0..3 {
                    for b in 0..3 {
                        let mut v = if a == b { gg } else { 0.0 };
                        for m in 0..9 {
                            if coef[m] != 0.0 {
                                v -= coef[m] * ng[m][k][a] * ng[m][l][b];
                            }
                        }
                        out[(3 * k + a) * 12 + 3 * l + b] = w * v;
                    }
                }
            }
        }
    }

    /// The eigenpairs `(n_m, lambda_m)` of `d2E/dF2 / (ks V)` (`|n_m|_F = 1`): three scaling
    /// modes `U e_i e_i^T V^T` with `d'(s_i)`, and for each pair `p < q` a twist
    /// `U (e_p e_q^T - e_q e_p^T) V^T / sqrt 2` with `(d_p + d_q)/(s_p + s_q)` and a flip
    /// `U (e_p e_q^T + e_q e_p^T) V^T / sqrt 2` with `(d_p - d_q)/(s_p - s_q)` (`d'` averaged
    /// when `s_p = s_q`); `d(s) = s - clamp(s, s_min, s_max)`.
    pub fn modes(&self, pol: &Polar) -> [(Matrix3<f64>, f64); 9] {
        let [lo, hi] = self.limits;
        let d = pol.s.map(|si| si - si.clamp(lo, hi));
        // d' = 0 strictly inside the limits, 1 elsewhere (everywhere when s_min = s_max)
        let dd = pol.s.map(|si| if lo < si && si < hi { 0.0 } else { 1.0 });
        let frame = |e: Matrix3<f64>| pol.u * e * pol.v.transpose();
        let mut out = [(Matrix3::zeros(), 0.0); 9];
        for i in 0..3 {
            let mut e = Matrix3::zeros();
            e[(i, i)] = 1.0;
            out[i] = (frame(e), dd[i]);
        }
        let r = std::f64::consts::FRAC_1_SQRT_2;
        for (m, (p, q)) in [(0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
            let (mut tw, mut fl) = (Matrix3::zeros(), Matrix3::zeros());
            (tw[(p, q)], tw[(q, p)]) = (r, -r);
            (fl[(p, q)], fl[(q, p)]) = (r, r);
            let sum = (pol.s[p] + pol.s[q]).max(1e-12);
            let diff = pol.s[p] - pol.s[q];
            let flip = if diff.abs() > 1e-9 * (1.0 + pol.s[p].abs()) {
                (d[p] - d[q]) / diff
            } else {
                0.5 * (dd[p] + dd[q])
            };
            out[3 + m] = (frame(tw), (d[p] + d[q]) / sum);
            out[6 + m] = (frame(fl), flip);
        }
        out
    }
}

/// The proper SVD `F = U diag(s) V^T` (`U`, `V` rotations, `s1 >= s2 >= |s3|`).
#[derive(Clone, Copy, Debug)]
pub struct Polar {
    /// left rotation
    pub u: Matrix3<f64>,
    /// signed singular values, sorted by decreasing magnitude (only `s3` may be negative)
    pub s: [f64; 3],
    /// right rotation
    pub v: Matrix3<f64>,
}

impl Polar {
    /// The proper SVD of `f`; the identity rotations with zero values when the SVD fails (a
    /// non-finite `f`).
    pub fn of(f: &Matrix3<f64>) -> Self {
        let failed = Polar {
            u: Matrix3::identity(),
            s: [0.0; 3],
            v: Matrix3::identity(),
        };
        if !f.iter().all(|e| e.is_finite()) {
            return failed;
        }
        let Some(svd) = f.try_svd(true, true, 1e-15, 1000) else {
            return failed;
        };
        let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
            return failed;
        };
        let sv = svd.singular_values;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| sv[j].total_cmp(&sv[i]));
        let mut pu = Matrix3::from_columns(&[u.column(order[0]), u.column(order[1]), u.column(order[2])]);
        let vv = vt.transpose();
        let mut pv = Matrix3::from_columns(&[vv.column(order[0]), vv.column(order[1]), vv.column(order[2])]);
        let mut s = [sv[order[0]], sv[order[1]], sv[order[2]]];
        if pu.determinant() < 0.0 {
            pu.column_mut(2).neg_mut();
            s[2] = -s[2];
        }
        if pv.determinant() < 0.0 {
            pv.column_mut(2).neg_mut();
            s[2] = -s[2];
        }
        Polar { u: pu, s, v: pv }
    }

    /// `U clamp(S, s_min, s_max) V^T` with `limits = [s_min, s_max]`: the closest matrix with
    /// singular values in the limits and a positive determinant (`R` for `[1, 1]`).
    pub fn clamped(&self, limits: [f64; 2]) -> Matrix3<f64> {
        let c = self.s.map(|si| si.clamp(limits[0], limits[1]));
        self.u * Matrix3::from_diagonal(&Vector3::from(c)) * self.v.transpose()
    }

    /// The closest rotation `R = U V^T`.
    pub fn rotation(&self) -> Matrix3<f64> {
        self.u * self.v.transpose()
    }
}

/// The tetrahedral strain term (`tet-strain`): a list of [`TetElement`]s, undamped.
pub struct TetStrain {
    name: String,
    coords: ParticleCoords,
    elements: Vec<TetElement>,
}

impl TetStrain {
    /// The term `name` over `elements` (3D).
    pub fn new(name: impl Into<String>, elements: Vec<TetElement>) -> Self {
        TetStrain {
            name: name.into(),
            coords: ParticleCoords::new(3),
            elements,
        }
    }

    /// The elements.
    pub fn elements(&self) -> &[TetElement] {
        &self.elements
    }

    fn gather(&self, e: &TetElement, x: &[f64], xl: &mut [f64; 12]) {
        self.coords.gather_x(&e.parts, x, xl);
    }
}

super::derived_accessors!([] TetStrain);

impl Force for TetStrain {
    fn name(&self) -> &str {
        &self.name
    }
    /// Variational (`E` above, no dissipation), position-only, symmetric in every mode.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.elements.len(),
            variational: true,
            velocity_dependent: false,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    fn add_force(&self, _t: f64, x: &[f64], _v: &[f64], f: &mut [f64]) {
        let (mut xl, mut grad, mut dofs) = ([0.0; 12], [0.0; 12], [0usize; 12]);
        for e in &self.elements {
            self.gather(e, x, &mut xl);
            e.gradient(&xl, &mut grad);
            self.coords.stencil_dofs(&e.parts, &mut dofs);
            for (d, g) in dofs.iter().zip(&grad) {
                f[*d] -= g;
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut xl = [0.0; 12];
        Some(
            self.elements
                .iter()
                .map(|e| {
                    self.gather(e, x, &mut xl);
                    e.energy(&xl)
                })
                .sum(),
        )
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn tet_strain(&self) -> Option<&TetStrain> {
        Some(self)
    }
}

impl ForceJacobian for TetStrain {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let mut dofs = [0usize; 12];
        for e in &self.elements {
            self.coords.stencil_dofs(&e.parts, &mut dofs);
            block(&dofs);
        }
    }
    fn add_blocks(&self, _t: f64, x: &[f64], _v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        let (mut xl, mut dofs, mut k) = ([0.0; 12], [0usize; 12], [0.0; 144]);
        for e in &self.elements {
            self.gather(e, x, &mut xl);
            e.stiffness(&xl, mode, &mut k);
            k.iter_mut().for_each(|a| *a = -*a);
            self.coords.stencil_dofs(&e.parts, &mut dofs);
            sink.add_block(&dofs, Some(&k), None);
        }
    }
}
