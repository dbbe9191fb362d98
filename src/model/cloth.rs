//! Baraff & Witkin cloth: the stretch and shear conditions of a triangle with rest `(u, v)`
//! coordinates per vertex (Baraff & Witkin, "Large Steps in Cloth Simulation", SIGGRAPH 1998,
//! sections 4.1-4.2). The bend condition is in [`super::bend`].
//!
//! # The deformation map
//! A triangle `x0, x1, x2` (`dim = 2` or `3`) with rest coordinates `(u_i, v_i)`;
//! `dx1 = x1 - x0`, `dx2 = x2 - x0`, `du1 = u1 - u0`, ... The map `w(u, v)` from the rest plane to
//! space is linear on the triangle, with derivatives `w_u`, `w_v`:
//!
//! ```text
//! [w_u w_v] = [dx1 dx2] [du1 du2; dv1 dv2]^-1,     D = du1 dv2 - du2 dv1
//! w_u = sum_i alpha_i x_i,   alpha_1 = dv2/D,  alpha_2 = -dv1/D,  alpha_0 = -(alpha_1 + alpha_2)
//! w_v = sum_i beta_i x_i,    beta_1 = -du2/D,  beta_2 = du1/D,    beta_0 = -(beta_1 + beta_2)
//! a   = |D| / 2                                   (the rest area in (u, v))
//! ```
//! `alpha`, `beta` and `a` depend on the rest coordinates only ([`ClothRest`]), so `dw_u/dx_i =
//! alpha_i I` and `dw_v/dx_i = beta_i I` are constant.
//!
//! # Stretch ([`ClothStretch`]): `C = a (|w_u| - b_u, |w_v| - b_v)`
//! With `w^ = w / |w|` for the row's `w` (`w_u` or `w_v`), `gamma` its coefficients (`alpha` or
//! `beta`) and `b` its rest stretch (`b_u` or `b_v`, default 1):
//!
//! ```text
//! C_r        = a (|w| - b)
//! dC_r/dx_i  = a gamma_i w^
//! d2C_r/dx_i dx_j = a gamma_i gamma_j (I - w^ w^^T) / |w|
//! f_i        = -ks a gamma_i w^ C_r - kd a gamma_i w^ Cdot_r
//! K_ij (row r)   = ks a^2 gamma_i gamma_j [ w^ w^^T + (1 - b/|w|) (I - w^ w^^T) ]
//! projected (one row) = ks a^2 gamma_i gamma_j [ w^ w^^T + max(0, 1 - b/|w|) (I - w^ w^^T) ]
//! ```
//! A one-row stiffness is `(gamma gamma^T) (x) S` with `gamma gamma^T` PSD of rank one, so its exact
//! PSD projection clamps the 3x3 factor `S` alone: that is the closed form above (the spring's
//! Baraff–Witkin clamp). The two-row condition is the sum of two such terms, whose projection has no
//! such form: it is projected numerically (`model::project_psd`), as the [`super::condition::Condition`]
//! contract asks for the projection of the element's whole stiffness. When `|w| = 0` (the triangle is
//! collapsed along that direction) `w^` is taken as zero: no force, zero Hessian, finite values.
//!
//! **Separate stiffness along u and v.** [`StretchAxes`] chooses the rows: `Both` is Baraff &
//! Witkin's 2-row condition (one `ks`, one `kd` for both directions); `U` and `V` are its single rows.
//! To give the two directions different stiffness (or damping), make two elements per triangle, one
//! `U` and one `V`, each with its own `ks`/`kd`, in the same `SoftCondition<ClothStretch>`. This
//! keeps `C` the geometric quantity (so the same condition serves as a hard constraint, and the
//! damping `kd jac^T Cdot` of each direction is its own), rather than scaling rows by hidden weights
//! `sqrt(k_u/ks)`, which would change `C`, the multipliers and the meaning of `kd`. The cost is one
//! more 9x9 block per triangle (same stencil) and the deformation map computed twice; in exchange each
//! single-row block has the closed-form projection.
//!
//! # Shear ([`ClothShear`]): `C = a w_u . w_v`
//! ```text
//! C          = a w_u . w_v                          (one row)
//! dC/dx_i    = a (alpha_i w_v + beta_i w_u)
//! d2C/dx_i dx_j = a (alpha_i beta_j + beta_i alpha_j) I       (constant)
//! K          = ks (jac^T jac + C H)                 (indefinite; projected numerically)
//! ```
//! Shear is polynomial: finite and exact everywhere, including collapsed triangles.
//!
//! Rest coordinates: given explicitly, or from a flat rest triangle in space
//! ([`ClothRest::from_positions`]: `u` along `x1 - x0`, `v` normal to it in the triangle's plane, so
//! that the rest configuration is unstretched and unsheared).

use super::condition::{Condition, NormTerm};

/// The rest data of a cloth triangle: the deformation-map coefficients `alpha`, `beta` and the rest
/// area `a` (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClothRest {
    /// `w_u = sum_i alpha_i x_i`
    pub alpha: [f64; 3],
    /// `w_v = sum_i beta_i x_i`
    pub beta: [f64; 3],
    /// rest area in `(u, v)`, `|D| / 2`
    pub area: f64,
}

impl ClothRest {
    /// From the rest `(u, v)` of the three vertices; `None` when the rest triangle is degenerate
    /// (`D = du1 dv2 - du2 dv1` zero or not finite).
    pub fn new(uv: [[f64; 2]; 3]) -> Option<Self> {
        let (du1, dv1) = (uv[1][0] - uv[0][0], uv[1][1] - uv[0][1]);
        let (du2, dv2) = (uv[2][0] - uv[0][0], uv[2][1] - uv[0][1]);
        let d = du1 * dv2 - du2 * dv1;
        if d == 0.0 || !d.is_finite() {
            return None;
        }
        let (a1, a2) = (dv2 / d, -dv1 / d);
        let (b1, b2) = (-du2 / d, du1 / d);
        let r = ClothRest {
            alpha: [-(a1 + a2), a1, a2],
            beta: [-(b1 + b2), b1, b2],
            area: 0.5 * d.abs(),
        };
        let finite = r.alpha.iter().chain(r.beta.iter()).all(|c| c.is_finite());
        finite.then_some(r)
    }

    /// From rest positions in space (3D, or 2D with `z = 0`): `u` along `x1 - x0`, `v` along the
    /// part of `x2 - x0` normal to it. `None` for a degenerate rest triangle.
    pub fn from_positions(p: [[f64; 3]; 3]) -> Option<Self> {
        let e1 = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
        let e2 = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
        let l1 = (e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]).sqrt();
        if l1 == 0.0 || !l1.is_finite() {
            return None;
        }
        let t = [e1[0] / l1, e1[1] / l1, e1[2] / l1];
        let u2 = e2[0] * t[0] + e2[1] * t[1] + e2[2] * t[2];
        let perp = [e2[0] - u2 * t[0], e2[1] - u2 * t[1], e2[2] - u2 * t[2]];
        let v2 = (perp[0] * perp[0] + perp[1] * perp[1] + perp[2] * perp[2]).sqrt();
        Self::new([[0.0, 0.0], [l1, 0.0], [u2, v2]])
    }

    /// `(w_u, w_v)` at the local positions `xl` (`3 * dim` values).
    #[inline]
    pub fn map(&self, dim: usize, xl: &[f64]) -> ([f64; 3], [f64; 3]) {
        let mut wu = [0.0; 3];
        let mut wv = [0.0; 3];
        for i in 0..3 {
            for d in 0..dim {
                wu[d] += self.alpha[i] * xl[i * dim + d];
                wv[d] += self.beta[i] * xl[i * dim + d];
            }
        }
        (wu, wv)
    }
}

/// Which rows a [`ClothStretch`] has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum StretchAxes {
    /// both rows `a (|w_u| - b_u)`, `a (|w_v| - b_v)` (Baraff & Witkin's condition)
    #[default]
    Both,
    /// the row `a (|w_u| - b_u)` alone
    U,
    /// the row `a (|w_v| - b_v)` alone
    V,
}

/// Baraff & Witkin stretch: `C = a (|w_u| - b_u, |w_v| - b_v)`, or one of its rows.
#[derive(Clone, Debug)]
pub struct ClothStretch {
    parts: [usize; 3],
    dim: usize,
    /// rest data
    pub rest: ClothRest,
    /// rest stretch `(b_u, b_v)` (1 = unstretched)
    pub b: [f64; 2],
    /// the rows
    pub axes: StretchAxes,
}

/// `|w|` and `w / |w|` (zero when `|w| = 0`).
#[inline]
fn norm_dir(w: &[f64; 3]) -> (f64, [f64; 3]) {
    let l = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    if l > 0.0 {
        (l, [w[0] / l, w[1] / l, w[2] / l])
    } else {
        (0.0, [0.0; 3])
    }
}

impl ClothStretch {
    /// Stretch of the triangle `tri` (`dim` = 2 or 3) with rest data `rest`, rest stretch
    /// `b = [b_u, b_v]` and rows `axes`.
    pub fn new(dim: usize, tri: [usize; 3], rest: ClothRest, b: [f64; 2], axes: StretchAxes) -> Self {
        assert!(dim == 2 || dim == 3, "cloth stretch: dim must be 2 or 3");
        ClothStretch {
            parts: tri,
            dim,
            rest,
            b,
            axes,
        }
    }

    /// The axes (0 = u, 1 = v) of the rows, and their number.
    #[inline]
    fn row_axes(&self) -> ([usize; 2], usize) {
        match self.axes {
            StretchAxes::Both => ([0, 1], 2),
            StretchAxes::U => ([0, 0], 1),
            StretchAxes::V => ([1, 1], 1),
        }
    }

    /// `(w, gamma, b)` of axis `ax` at `xl`.
    #[inline]
    fn axis(&self, xl: &[f64], ax: usize) -> ([f64; 3], [f64; 3], f64) {
        let (wu, wv) = self.rest.map(self.dim, xl);
        if ax == 0 {
            (wu, self.rest.alpha, self.b[0])
        } else {
            (wv, self.rest.beta, self.b[1])
        }
    }
}

impl Condition for ClothStretch {
    /// Row `r` is `a (|w| - b)` with `w = sum_i gamma_i x_i` (`gamma = alpha` for `u`, `beta` for
    /// `v`): one term per row, weights `gamma`, radius `b`, scale `a` (a triangle strain energy in
    /// projective dynamics' sense: the distance of each stretch direction to its rest length).
    fn norm_terms(&self, out: &mut [NormTerm; 2]) -> usize {
        let (axes, rows) = self.row_axes();
        for r in 0..rows {
            let (g, b) = if axes[r] == 0 {
                (self.rest.alpha, self.b[0])
            } else {
                (self.rest.beta, self.b[1])
            };
            out[r] = NormTerm {
                weights: [g[0], g[1], g[2], 0.0],
                offset: [0.0; 3],
                rest: b,
                scale: self.rest.area,
            };
        }
        rows
    }
    fn rows(&self) -> usize {
        self.row_axes().1
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        let k = 3 * d;
        let a = self.rest.area;
        let (wu, wv) = self.rest.map(d, xl);
        let (axes, rows) = self.row_axes();
        for r in 0..rows {
            let (w, g, b) = if axes[r] == 0 {
                (&wu, &self.rest.alpha, self.b[0])
            } else {
                (&wv, &self.rest.beta, self.b[1])
            };
            let (l, wh) = norm_dir(w);
            c[r] = a * (l - b);
            for i in 0..3 {
                for e in 0..d {
                    jac[r * k + i * d + e] = a * g[i] * wh[e];
                }
            }
        }
    }

    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]) {
        let d = self.dim;
        let k = 3 * d;
        out[..k * k].iter_mut().for_each(|o| *o = 0.0);
        let (w, g, _) = self.axis(xl, self.row_axes().0[row]);
        let (l, wh) = norm_dir(&w);
        if l == 0.0 {
            return;
        }
        let a = self.rest.area;
        for i in 0..3 {
            for j in 0..3 {
                let s = a * g[i] * g[j] / l;
                for e in 0..d {
                    for f in 0..d {
                        let id = if e == f { 1.0 } else { 0.0 };
                        out[(i * d + e) * k + j * d + f] = s * (id - wh[e] * wh[f]);
                    }
                }
            }
        }
    }

    fn projected_stiffness(&self, xl: &[f64], s_row: &[f64], _jac: &[f64], ks: f64, out: &mut [f64]) -> bool {
        let (axes, rows) = self.row_axes();
        if rows != 1 {
            return false;
        }
        let d = self.dim;
        let k = 3 * d;
        let (w, g, b) = self.axis(xl, axes[0]);
        let (l, wh) = norm_dir(&w);
        // K = ks a^2 g g^T (x) w^ w^T + max(0, s a / |w|) g g^T (x) (I - w^ w^T), s = ks C + kd Cdot
        // (without damping s a / |w| = ks a^2 (1 - b/|w|))
        let _ = b;
        let a = self.rest.area;
        let tr = if l > 0.0 { (s_row[0] * a / l).max(0.0) } else { 0.0 };
        let a2 = a * a;
        for i in 0..3 {
            for j in 0..3 {
                let gg = g[i] * g[j];
                for e in 0..d {
                    for f in 0..d {
                        let id = if e == f { 1.0 } else { 0.0 };
                        let ww = wh[e] * wh[f];
                        out[(i * d + e) * k + j * d + f] = gg * (ks * a2 * ww + tr * (id - ww));
                    }
                }
            }
        }
        true
    }
}

/// Baraff & Witkin shear: `C = a w_u . w_v`.
#[derive(Clone, Debug)]
pub struct ClothShear {
    parts: [usize; 3],
    dim: usize,
    /// rest data
    pub rest: ClothRest,
}

impl ClothShear {
    /// Shear of the triangle `tri` (`dim` = 2 or 3) with rest data `rest`.
    pub fn new(dim: usize, tri: [usize; 3], rest: ClothRest) -> Self {
        assert!(dim == 2 || dim == 3, "cloth shear: dim must be 2 or 3");
        ClothShear {
            parts: tri,
            dim,
            rest,
        }
    }
}

impl Condition for ClothShear {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        let a = self.rest.area;
        let (wu, wv) = self.rest.map(d, xl);
        c[0] = a * (wu[0] * wv[0] + wu[1] * wv[1] + wu[2] * wv[2]);
        for i in 0..3 {
            for e in 0..d {
                jac[i * d + e] = a * (self.rest.alpha[i] * wv[e] + self.rest.beta[i] * wu[e]);
            }
        }
    }

    fn hessian(&self, _xl: &[f64], _row: usize, out: &mut [f64]) {
        let d = self.dim;
        let k = 3 * d;
        out[..k * k].iter_mut().for_each(|o| *o = 0.0);
        let (al, be, a) = (&self.rest.alpha, &self.rest.beta, self.rest.area);
        for i in 0..3 {
            for j in 0..3 {
                let s = a * (al[i] * be[j] + be[i] * al[j]);
                for e in 0..d {
                    out[(i * d + e) * k + j * d + e] = s;
                }
            }
        }
    }
}
