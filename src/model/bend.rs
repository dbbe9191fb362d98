//! Bending across an inner edge: the dihedral angle of two triangles sharing an edge (Baraff &
//! Witkin, "Large Steps in Cloth Simulation", SIGGRAPH 1998, section 4.3: `C = theta`).
//!
//! Stencil `e0, e1, p1, p2` (`dim = 3`, 12 coordinates): the hinge edge `e0 -> e1` and the two wing
//! vertices, triangle 1 = `(e0, e1, p1)` and triangle 2 = `(e1, e0, p2)` (consistently oriented, so
//! a flat hinge with the wings on opposite sides of the edge has `theta = 0`).
//!
//! ```text
//! e  = e1 - e0,  L = |e|,  e^ = e / L,   f1 = p1 - e0,  f2 = p2 - e0
//! n1 = e x f1,   n2 = f2 x e                     (area-weighted normals, |n_i| = 2 area_i)
//! theta = atan2((n1 x n2) . e^, n1 . n2)         in [-pi, pi]
//! C  = theta - theta0, wrapped to (-pi, pi]      (one row; theta0 = 0 for flat cloth)
//! ```
//! `theta` is the signed angle that turns `n1` into `n2` about `e^` (right-hand rule): positive for a
//! "mountain" fold (the wings bent away from the side the normals point to), negative for a
//! "valley" fold, `+-pi` when folded flat onto each other. The `atan2` form is accurate at every
//! angle (unlike `acos(n1^ . n2^)`, which loses the sign and the accuracy near `0` and `pi`), and both
//! normals being orthogonal to `e`, `(n1 x n2) . e^ = |n1||n2| sin theta`. At `theta = +-pi` the angle
//! jumps by `2 pi` (the `atan2` branch cut, a configuration where the cloth passes through itself):
//! the gradient below is continuous there, `C` and the energy are not.
//!
//! Gradient (Bridson, Marino & Fedkiw 2003, "Simulation of Clothing with Folds and Wrinkles", in this
//! stencil's orientation). With `m_i = n_i / |n_i|^2` and the projections of the wings on the hinge
//! `s_i = (f_i . e) / L^2`:
//!
//! ```text
//! dtheta/dp1 = -L m1          dtheta/dp2 = -L m2
//! dtheta/de0 = (s1 - 1) dtheta/dp1 + (s2 - 1) dtheta/dp2
//! dtheta/de1 = -s1 dtheta/dp1 - s2 dtheta/dp2
//! ```
//! (The wing gradients are normal to their triangles with magnitude `1/h_i`, `h_i = |n_i|/L` the
//! wing's distance to the hinge; the edge gradients make the total translation- and
//! rotation-invariant.)
//!
//! Hessian: the exact derivative of that gradient, by the chain rule on the `3 x 12` Jacobians
//! (`D` = derivative with respect to the 12 stencil coordinates, `[v]x` the skew matrix of `v`):
//!
//! ```text
//! De  = [-I, I, 0, 0],   Df1 = [-I, 0, I, 0],   Df2 = [-I, 0, 0, I]
//! DL  = e^^T De
//! Dn1 = -[f1]x De + [e]x Df1            Dn2 = -[e]x Df2 + [f2]x De
//! Dm_i = (I - 2 n^_i n^_i^T) Dn_i / |n_i|^2
//! Ds_i = (e^T Df_i + (f_i - 2 s_i e)^T De) / L^2
//! D(dtheta/dp_i) = -m_i DL - L Dm_i
//! D(dtheta/de0)  = sum_i (s_i - 1) D(dtheta/dp_i) + (dtheta/dp_i) Ds_i
//! D(dtheta/de1)  = -sum_i  s_i D(dtheta/dp_i) + (dtheta/dp_i) Ds_i
//! d2C/dx2 = [D(dtheta/de0); D(dtheta/de1); D(dtheta/dp1); D(dtheta/dp2)]   (symmetrized)
//! ```
//! The result is symmetric up to rounding (it is a Hessian); it is symmetrized explicitly. It is
//! checked against central differences of the gradient in `tests/model_energies.rs` (no finite
//! differences in the model). The stiffness `ks (jac^T jac + C H)` is indefinite and is projected
//! numerically. Closed forms of the same Hessian: Tamstorf & Grinspun, "Discrete Bending Forces and
//! their Jacobians" (2013).
//!
//! Degenerate hinges (a wing on the hinge line, coincident points: `|n_i| <= 1e-12 L |f_i|` or
//! `L = 0`): the angle is undefined; `theta` is taken as 0 and the gradient and Hessian as zero, so
//! every value stays finite. Near them the gradient grows like `1/h_i` and the Hessian like `1/h_i^2`.

use super::condition::Condition;
use super::triangle::{cross3, dot3, scale3, skew, sub3};
use crate::state::ParticleCoords;
use core::f64::consts::PI;

/// The dihedral-angle condition `C = theta - theta0` (see the module documentation).
#[derive(Clone, Debug)]
pub struct Bend {
    parts: [usize; 4],
    /// rest angle `theta0` in `[-pi, pi]` (rad); 0 for flat cloth
    pub rest: f64,
}

/// The geometry of a hinge.
struct Hinge {
    e: [f64; 3],
    f: [[f64; 3]; 2],
    n: [[f64; 3]; 2],
    l: f64,
    theta: f64,
    degenerate: bool,
}

impl Hinge {
    fn new(xl: &[f64]) -> Self {
        let e0 = &xl[0..3];
        let e = sub3(&xl[3..6], e0);
        let f1 = sub3(&xl[6..9], e0);
        let f2 = sub3(&xl[9..12], e0);
        let n1 = cross3(&e, &f1);
        let n2 = cross3(&f2, &e);
        let l = dot3(&e, &e).sqrt();
        let (ln1, ln2) = (dot3(&n1, &n1).sqrt(), dot3(&n2, &n2).sqrt());
        let (lf1, lf2) = (dot3(&f1, &f1).sqrt(), dot3(&f2, &f2).sqrt());
        let regular = l.is_finite() && l > 0.0 && ln1 > 1e-12 * l * lf1 && ln2 > 1e-12 * l * lf2;
        let degenerate = !regular;
        let theta = if degenerate {
            0.0
        } else {
            let eh = scale3(1.0 / l, &e);
            dot3(&cross3(&n1, &n2), &eh).atan2(dot3(&n1, &n2))
        };
        Hinge {
            e,
            f: [f1, f2],
            n: [n1, n2],
            l,
            theta,
            degenerate,
        }
    }

    /// `(m_i, s_i, dtheta/dp_i)` of both wings.
    fn wings(&self) -> ([[f64; 3]; 2], [f64; 2], [[f64; 3]; 2]) {
        let l2 = self.l * self.l;
        let mut m = [[0.0; 3]; 2];
        let mut s = [0.0; 2];
        let mut g = [[0.0; 3]; 2];
        for i in 0..2 {
            m[i] = scale3(1.0 / dot3(&self.n[i], &self.n[i]), &self.n[i]);
            s[i] = dot3(&self.f[i], &self.e) / l2;
            g[i] = scale3(-self.l, &m[i]);
        }
        (m, s, g)
    }
}

impl Bend {
    /// The hinge `e0 -> e1` with wings `p1` (triangle `e0, e1, p1`) and `p2` (triangle `e1, e0, p2`)
    /// and rest angle `rest` (rad, in `[-pi, pi]`; 0 for flat cloth).
    pub fn new(e0: usize, e1: usize, p1: usize, p2: usize, rest: f64) -> Self {
        assert!(
            (-PI..=PI).contains(&rest),
            "bend: rest angle {rest} not in [-pi, pi]"
        );
        Bend {
            parts: [e0, e1, p1, p2],
            rest,
        }
    }

    /// The hinge at rest in the configuration `x` (global 3D positions).
    pub fn at_rest(e0: usize, e1: usize, p1: usize, p2: usize, x: &[f64]) -> Self {
        let mut xl = [0.0; 12];
        ParticleCoords::new(3).gather_x(&[e0, e1, p1, p2], x, &mut xl);
        Self::new(e0, e1, p1, p2, Self::angle(&xl))
    }

    /// The dihedral angle `theta` of the local positions `[e0, e1, p1, p2]` (0 when degenerate).
    pub fn angle(xl: &[f64]) -> f64 {
        Hinge::new(xl).theta
    }
}

/// `a (3x3) * b (3x12)`.
#[inline]
fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 12]; 3]) -> [[f64; 12]; 3] {
    let mut out = [[0.0; 12]; 3];
    for i in 0..3 {
        for j in 0..12 {
            out[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    out
}

/// `v^T b` for `b` (3x12).
#[inline]
fn vt_mul(v: &[f64; 3], b: &[[f64; 12]; 3]) -> [f64; 12] {
    let mut out = [0.0; 12];
    for j in 0..12 {
        out[j] = v[0] * b[0][j] + v[1] * b[1][j] + v[2] * b[2][j];
    }
    out
}

/// The selector `[.., -I (block 0), .., I (block `blk`), ..]` (3x12).
#[inline]
fn diff_selector(blk: usize) -> [[f64; 12]; 3] {
    let mut out = [[0.0; 12]; 3];
    for i in 0..3 {
        out[i][i] = -1.0;
        out[i][3 * blk + i] = 1.0;
    }
    out
}

impl Condition for Bend {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let h = Hinge::new(xl);
        let mut cv = h.theta - self.rest;
        if cv > PI {
            cv -= 2.0 * PI;
        } else if cv <= -PI {
            cv += 2.0 * PI;
        }
        c[0] = cv;
        jac[..12].iter_mut().for_each(|j| *j = 0.0);
        if h.degenerate {
            return;
        }
        let (_, s, g) = h.wings();
        for i in 0..3 {
            jac[i] = (s[0] - 1.0) * g[0][i] + (s[1] - 1.0) * g[1][i];
            jac[3 + i] = -s[0] * g[0][i] - s[1] * g[1][i];
            jac[6 + i] = g[0][i];
            jac[9 + i] = g[1][i];
        }
    }

    fn hessian(&self, xl: &[f64], _row: usize, out: &mut [f64]) {
        out[..144].iter_mut().for_each(|o| *o = 0.0);
        let h = Hinge::new(xl);
        if h.degenerate {
            return;
        }
        let (m, s, g) = h.wings();
        let l = h.l;
        let l2 = l * l;
        let eh = scale3(1.0 / l, &h.e);
        let de = {
            let mut d = [[0.0; 12]; 3];
            for i in 0..3 {
                d[i][i] = -1.0;
                d[i][3 + i] = 1.0;
            }
            d
        };
        let df = [diff_selector(2), diff_selector(3)];
        let dl = vt_mul(&eh, &de);
        let sk_e = skew(&h.e);
        // Dn1 = -[f1]x De + [e]x Df1,  Dn2 = -[e]x Df2 + [f2]x De
        let mut dn = [[[0.0; 12]; 3]; 2];
        {
            let a = mul3(&skew(&h.f[0]), &de);
            let b = mul3(&sk_e, &df[0]);
            let c = mul3(&sk_e, &df[1]);
            let d = mul3(&skew(&h.f[1]), &de);
            for i in 0..3 {
                for j in 0..12 {
                    dn[0][i][j] = -a[i][j] + b[i][j];
                    dn[1][i][j] = -c[i][j] + d[i][j];
                }
            }
        }
        // D(dtheta/dp_i) and Ds_i
        let mut dg = [[[0.0; 12]; 3]; 2];
        let mut ds = [[0.0; 12]; 2];
        for w in 0..2 {
            let q = dot3(&h.n[w], &h.n[w]);
            let n = &h.n[w];
            let a: [[f64; 3]; 3] = core::array::from_fn(|i| {
                core::array::from_fn(|j| (if i == j { 1.0 } else { 0.0 } - 2.0 * n[i] * n[j] / q) / q)
            });
            let dm = mul3(&a, &dn[w]);
            for i in 0..3 {
                for j in 0..12 {
                    dg[w][i][j] = -m[w][i] * dl[j] - l * dm[i][j];
                }
            }
            let t1 = vt_mul(&h.e, &df[w]);
            let fe = [
                h.f[w][0] - 2.0 * s[w] * h.e[0],
                h.f[w][1] - 2.0 * s[w] * h.e[1],
                h.f[w][2] - 2.0 * s[w] * h.e[2],
            ];
            let t2 = vt_mul(&fe, &de);
            for j in 0..12 {
                ds[w][j] = (t1[j] + t2[j]) / l2;
            }
        }
        for i in 0..3 {
            for j in 0..12 {
                let mut r0 = 0.0;
                let mut r1 = 0.0;
                for w in 0..2 {
                    let t = g[w][i] * ds[w][j];
                    r0 += (s[w] - 1.0) * dg[w][i][j] + t;
                    r1 -= s[w] * dg[w][i][j] + t;
                }
                out[i * 12 + j] = r0;
                out[(3 + i) * 12 + j] = r1;
                out[(6 + i) * 12 + j] = dg[0][i][j];
                out[(9 + i) * 12 + j] = dg[1][i][j];
            }
        }
        for i in 0..12 {
            for j in i + 1..12 {
                let v = 0.5 * (out[i * 12 + j] + out[j * 12 + i]);
                out[i * 12 + j] = v;
                out[j * 12 + i] = v;
            }
        }
    }
}
