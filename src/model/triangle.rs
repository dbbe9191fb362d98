//! Triangle area conditions: the signed area of a triangle in the plane, and the (unsigned) area of a
//! triangle in space.
//!
//! # Constant-area triangle in 2D ([`Triangle2`], `dim = 2`, stencil `a, b, c`, 6 coordinates)
//!
//! With the scalar cross product `u x w = u_x w_y - u_y w_x` and the counter-clockwise quarter turn
//! `R90 (x, y) = (-y, x)` (so that `u x w = R90(u) . w` and `d(u x w)/dw = R90(u)`):
//!
//! ```text
//! C      = (b - a) x (c - a) - A          (one row; = 2 * signed area - A)
//!        = a x b + b x c + c x a - A
//! dC/da  = R90(c - b)      dC/db = R90(a - c)      dC/dc = R90(b - a)        (sum = 0)
//! d2C/dx2 = [[ 0,  J,  -J ],               J = [[0, 1], [-1, 0]] = -R90 = R90^T
//!            [-J,  0,   J ],               (constant: C is a quadratic form of the positions,
//!            [ J, -J,   0 ]]                C + A = x^T H x / 2, and jac = H x)
//! f      = -ks C jac - kd jac (jac . v)
//! K      = ks (jac^T jac + C H)            (indefinite; projected numerically)
//! ```
//! Sign convention: `C + A > 0` when `a, b, c` turn counter-clockwise; an inverted (clockwise)
//! triangle has a negative cross product, so with a positive rest value `A` the energy pushes it back
//! through zero area. `A` is the rest value of the cross product itself (twice the signed rest area),
//! by default the initial one ([`Triangle2::at_rest`]). The gradients are the course's
//! `dC/da = R90(c - b)`, ... exactly, with `R90` the counter-clockwise turn; with the clockwise turn
//! they would carry a minus sign. Everything is polynomial: every configuration (flat, zero-area,
//! inverted, coincident points) has finite, exact values.
//!
//! # Triangle area in 3D ([`Triangle3`], `dim = 3`, stencil `a, b, c`, 9 coordinates)
//!
//! With `n = (b - a) x (c - a) = a x b + b x c + c x a` (the vector cross product), `[v]x` the skew
//! matrix of `v` (`[v]x w = v x w`), `n^ = n / |n|` and the opposite edges
//! `o_a = c - b`, `o_b = a - c`, `o_c = b - a`:
//!
//! ```text
//! C       = |n| / 2 - A0                                 (one row; A0 the rest area, >= 0)
//! dn/dp   = [o_p]x                                      (p = a, b, c)
//! dC/dp   = 1/2 [o_p]x^T n^ = 1/2 n^ x o_p                (in the plane, normal to the opposite edge)
//! d2C/dp dq = 1/2 ( [o_p]x^T (I - n^ n^^T) [o_q]x / |n|  +  N_pq )
//!         N_ab = N_bc = N_ca = -[n^]x,  N_ba = N_cb = N_ac = [n^]x,  N_pp = 0
//!         (N_pq: the second derivative of the bilinear n, contracted with n^)
//! f       = -ks C jac - kd jac (jac . v),   K = ks (jac^T jac + C H)   (projected numerically)
//! ```
//! When the points are collinear or coincident (`|n| = 0`) the normal is undefined: `n^` is taken as
//! zero, so the force and the Hessian vanish (as for a spring of zero length) and every value stays
//! finite. Near that configuration the Hessian grows like `1/|n|`.
//!
//! Sources: Witkin, "Physically Based Modeling: Constrained Dynamics" (SIGGRAPH 2001 course), the
//! constant-area triangle example; Teschner et al., "A Versatile and Robust Model for Geometrically
//! Complex Deformable Solids" (CGI 2004), area conservation; the Hessians are derived here and checked
//! against finite differences in `tests/model_energies.rs`.

use super::condition::Condition;
use crate::state::ParticleCoords;

// Small vector helpers shared by the area, volume and bending conditions.

#[inline]
pub(crate) fn sub3(a: &[f64], b: &[f64]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn cross3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub(crate) fn scale3(s: f64, a: &[f64; 3]) -> [f64; 3] {
    [s * a[0], s * a[1], s * a[2]]
}

/// `[v]x`, row-major: `[v]x w = v x w`.
#[inline]
pub(crate) fn skew(v: &[f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

/// Adds `s * m` into the `3 x 3` block `(bi, bj)` of a `k x k` row-major matrix.
#[inline]
pub(crate) fn add_block3(out: &mut [f64], k: usize, bi: usize, bj: usize, s: f64, m: &[[f64; 3]; 3]) {
    for i in 0..3 {
        for j in 0..3 {
            out[(3 * bi + i) * k + 3 * bj + j] += s * m[i][j];
        }
    }
}

/// The scalar cross product `u x w = u_x w_y - u_y w_x`.
#[inline]
fn cross2(u: [f64; 2], w: [f64; 2]) -> f64 {
    u[0] * w[1] - u[1] * w[0]
}

/// The counter-clockwise quarter turn `R90 (x, y) = (-y, x)`.
#[inline]
fn r90(u: [f64; 2]) -> [f64; 2] {
    [-u[1], u[0]]
}

/// The constant-area triangle in 2D: `C = (b - a) x (c - a) - A` (see the module documentation).
#[derive(Clone, Debug)]
pub struct Triangle2 {
    parts: [usize; 3],
    /// rest value `A` of the cross product `(b - a) x (c - a)` (twice the signed rest area, m^2)
    pub rest: f64,
}

impl Triangle2 {
    /// The triangle `a, b, c` with rest cross product `rest` (twice the signed rest area).
    pub fn new(a: usize, b: usize, c: usize, rest: f64) -> Self {
        Triangle2 {
            parts: [a, b, c],
            rest,
        }
    }

    /// The triangle `a, b, c` at rest in the configuration `x` (global 2D positions).
    pub fn at_rest(a: usize, b: usize, c: usize, x: &[f64]) -> Self {
        let pc = ParticleCoords::new(2);
        let p = |i: usize| [x[pc.x_dof(i, 0)], x[pc.x_dof(i, 1)]];
        Self::new(a, b, c, Self::cross(p(a), p(b), p(c)))
    }

    /// `(b - a) x (c - a)`, twice the signed area (positive counter-clockwise).
    pub fn cross(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
        cross2([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]])
    }
}

impl Condition for Triangle2 {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let (a, b, cc) = ([xl[0], xl[1]], [xl[2], xl[3]], [xl[4], xl[5]]);
        c[0] = Self::cross(a, b, cc) - self.rest;
        let ga = r90([cc[0] - b[0], cc[1] - b[1]]);
        let gb = r90([a[0] - cc[0], a[1] - cc[1]]);
        let gc = r90([b[0] - a[0], b[1] - a[1]]);
        jac[..6].copy_from_slice(&[ga[0], ga[1], gb[0], gb[1], gc[0], gc[1]]);
    }

    fn hessian(&self, _xl: &[f64], _row: usize, out: &mut [f64]) {
        // blocks (p, q): J for (a,b), (b,c), (c,a); -J for the transposed pairs; J = [[0,1],[-1,0]]
        out[..36].iter_mut().for_each(|o| *o = 0.0);
        for (p, q) in [(0, 1), (1, 2), (2, 0)] {
            // J at (p, q) and J^T = -J at (q, p)
            out[(2 * p) * 6 + 2 * q + 1] = 1.0;
            out[(2 * p + 1) * 6 + 2 * q] = -1.0;
            out[(2 * q) * 6 + 2 * p + 1] = -1.0;
            out[(2 * q + 1) * 6 + 2 * p] = 1.0;
        }
    }
}

/// The area of a triangle in 3D: `C = |(b - a) x (c - a)| / 2 - A0` (see the module documentation).
#[derive(Clone, Debug)]
pub struct Triangle3 {
    parts: [usize; 3],
    /// rest area `A0` (m^2)
    pub rest: f64,
}

/// `(n, |n|, [o_a, o_b, o_c])` of the local 3D positions of a triangle.
#[inline]
fn normal_and_edges(xl: &[f64]) -> ([f64; 3], f64, [[f64; 3]; 3]) {
    let (a, b, c) = (&xl[0..3], &xl[3..6], &xl[6..9]);
    let e1 = sub3(b, a);
    let e2 = sub3(c, a);
    let n = cross3(&e1, &e2);
    let len = dot3(&n, &n).sqrt();
    (n, len, [sub3(c, b), sub3(a, c), e1])
}

impl Triangle3 {
    /// The triangle `a, b, c` with rest area `rest`.
    pub fn new(a: usize, b: usize, c: usize, rest: f64) -> Self {
        Triangle3 {
            parts: [a, b, c],
            rest,
        }
    }

    /// The triangle `a, b, c` at rest in the configuration `x` (global 3D positions).
    pub fn at_rest(a: usize, b: usize, c: usize, x: &[f64]) -> Self {
        let mut xl = [0.0; 9];
        ParticleCoords::new(3).gather_x(&[a, b, c], x, &mut xl);
        Self::new(a, b, c, Self::area(&xl))
    }

    /// The area `|(b - a) x (c - a)| / 2` of the local positions `[a, b, c]` (9 values).
    pub fn area(xl: &[f64]) -> f64 {
        0.5 * normal_and_edges(xl).1
    }
}

impl Condition for Triangle3 {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let (n, len, o) = normal_and_edges(xl);
        c[0] = 0.5 * len - self.rest;
        let nh = if len > 0.0 {
            scale3(1.0 / len, &n)
        } else {
            [0.0; 3]
        };
        for p in 0..3 {
            let g = cross3(&nh, &o[p]);
            for i in 0..3 {
                jac[3 * p + i] = 0.5 * g[i];
            }
        }
    }

    fn hessian(&self, xl: &[f64], _row: usize, out: &mut [f64]) {
        out[..81].iter_mut().for_each(|o| *o = 0.0);
        let (n, len, o) = normal_and_edges(xl);
        if len == 0.0 {
            return;
        }
        let nh = scale3(1.0 / len, &n);
        // P [o_q]x with P = I - n^ n^^T, then [o_p]x^T (P [o_q]x) / (2 |n|)
        let sk: [[[f64; 3]; 3]; 3] = [skew(&o[0]), skew(&o[1]), skew(&o[2])];
        let mut pq = [[[0.0; 3]; 3]; 3];
        for q in 0..3 {
            for i in 0..3 {
                for j in 0..3 {
                    let mut s = 0.0;
                    for l in 0..3 {
                        let pil = if i == l { 1.0 } else { 0.0 } - nh[i] * nh[l];
                        s += pil * sk[q][l][j];
                    }
                    pq[q][i][j] = s;
                }
            }
        }
        let w = 0.5 / len;
        for (p, skp) in sk.iter().enumerate() {
            for (q, pqq) in pq.iter().enumerate() {
                let blk: [[f64; 3]; 3] = core::array::from_fn(|i| {
                    core::array::from_fn(|j| {
                        skp[0][i] * pqq[0][j] + skp[1][i] * pqq[1][j] + skp[2][i] * pqq[2][j]
                    })
                });
                add_block3(out, 9, p, q, w, &blk);
            }
        }
        let sn = skew(&nh);
        for (p, q) in [(0, 1), (1, 2), (2, 0)] {
            add_block3(out, 9, p, q, -0.5, &sn);
            add_block3(out, 9, q, p, 0.5, &sn);
        }
    }
}
