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
//! ```
//! `R` from the SVD `F = U S V^T` made proper: `U`, `V` rotations and `S = diag(s1, s2, s3)`
//! with `s1 >= s2 >= |s3|`, `s3 < 0` for an inverted tetrahedron (a reflection in `U` or `V`
//! flips the column of the smallest singular value and the sign of `s3`; Irving, Teran & Fedkiw
//! 2004), `R = U V^T`. Then `s_p + s_q >= 0` for every pair.
//!
//! ```text
//! dE/dF   = P = ks V (F - R)                    (envelope theorem: R minimises |F - R|)
//! f_k     = -P g_k                              (force on vertex k)
//! d2E/dF2 = ks V (I_9 - dR/dF),   dR/dF = sum_{p<q} lambda_pq t_pq t_pq^T,
//!           lambda_pq = 2 / (s_p + s_q),   t_pq = U (e_p e_q^T - e_q e_p^T) V^T / sqrt(2)
//! K_kl    = ks V [ (g_k . g_l) I_3 - sum_{p<q} c_pq (t_pq g_k)(t_pq g_l)^T ]    (3 x 3 block)
//!           exact:      c_pq = lambda_pq  (indefinite when s_p + s_q < 2: compressed or bent)
//!           projected:  c_pq = min(lambda_pq, 1)  (the eigenvalues 1 - lambda_pq of the twist
//!                       modes clamped at 0; the six other eigenvalues of d2E/dF2 are ks V)
//!           Gauss-Newton: c_pq = 0, `K = ks V A^T A` (projective dynamics' constant matrix)
//! ```
//! (`dR/dF`: in the SVD frame `dF' = U^T dF V = w S + dS'` with `w` antisymmetric and `dS'`
//! symmetric, so `w_pq = (dF'_pq - dF'_qp) / (s_p + s_q)`; Twistin' and "Analytic Eigensystems for
//! Isotropic Distortion Energies", Smith, de Goes & Kim 2019, give the same three twist
//! eigenpairs.) `A` is the linear map `x -> vec F` (`vec F = A x`); the projective-dynamics term
//! is `ks V / 2 |A x - vec R|^2`, its global matrix gets `ks V A^T A = ks V (g_k . g_l) I_3`
//! blocks and its local step is `R` (`crate::integrate::pbd::projective`). Rigid motions leave
//! `F` a rotation: `E = 0`, `f = 0`.
//!
//! Degenerate shapes: a flat tetrahedron (`s3 = 0`) and an inverted one are smooth points of `E`;
//! where `s_p + s_q = 0` (two singular values of opposite sign and equal size, `F = 0` among
//! them) `R` is not unique, `E` has a ridge and `lambda` is floored at `2 / 1e-12`. Nothing is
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
        })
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
        let r = Polar::of(&f).rotation();
        0.5 * self.ks * self.volume * (f - r).norm_squared()
    }

    /// `grad = dE/dx` (12 values) at `xl`.
    pub fn gradient(&self, xl: &[f64], grad: &mut [f64]) {
        let f = self.deformation(xl);
        let p = (f - Polar::of(&f).rotation()) * (self.ks * self.volume);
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
        let twists = pol.twists();
        let mut tg = [[Vector3::zeros(); 4]; 3];
        let mut coef = [0.0; 3];
        for (m, (t, lambda)) in twists.iter().enumerate() {
            coef[m] = match mode {
                Stiffness::Exact => *lambda,
                Stiffness::Projected => lambda.min(1.0),
                Stiffness::GaussNewton => 0.0,
            };
            for k in 0..4 {
                tg[m][k] = t * Vector3::from(self.g[k]);
            }
        }
        for k in 0..4 {
            for l in 0..4 {
                let gg: f64 = (0..3).map(|i| self.g[k][i] * self.g[l][i]).sum();
                for a in 0..3 {
                    for b in 0..3 {
                        let mut v = if a == b { gg } else { 0.0 };
                        for m in 0..3 {
                            v -= coef[m] * tg[m][k][a] * tg[m][l][b];
                        }
                        out[(3 * k + a) * 12 + 3 * l + b] = w * v;
                    }
                }
            }
        }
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

    /// The closest rotation `R = U V^T`.
    pub fn rotation(&self) -> Matrix3<f64> {
        self.u * self.v.transpose()
    }

    /// The three twist modes `(t_pq, lambda_pq)` of `dR/dF` (`|t_pq|_F = 1`).
    pub fn twists(&self) -> [(Matrix3<f64>, f64); 3] {
        let mode = |p: usize, q: usize| {
            let mut e = Matrix3::zeros();
            e[(p, q)] = std::f64::consts::FRAC_1_SQRT_2;
            e[(q, p)] = -std::f64::consts::FRAC_1_SQRT_2;
            let sum = (self.s[p] + self.s[q]).max(1e-12);
            (self.u * e * self.v.transpose(), 2.0 / sum)
        };
        [mode(0, 1), mode(0, 2), mode(1, 2)]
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
