//! Tetrahedron volume preservation.
//!
//! Stencil `a, b, c, d` (`dim = 3`, 12 coordinates); edges from `a`: `e1 = b - a`, `e2 = c - a`,
//! `e3 = d - a`; `[v]x` the skew matrix of `v` (`[v]x w = v x w`):
//!
//! ```text
//! C      = det[e1, e2, e3] / 6 - V0 = e1 . (e2 x e3) / 6 - V0        (one row, signed)
//! dC/db  = (e2 x e3) / 6    dC/dc = (e3 x e1) / 6    dC/dd = (e1 x e2) / 6
//! dC/da  = -(dC/db + dC/dc + dC/dd)
//! d2C/dp dq = [x_r - x_s]x / 6   for every even permutation (p, q, r, s) of (a, b, c, d):
//!         H_ab = [c - d]x/6   H_ac = [d - b]x/6   H_ad = [b - c]x/6
//!         H_bc = [a - d]x/6   H_bd = [c - a]x/6   H_cd = [a - b]x/6
//!         H_qp = H_pq^T = -H_pq,   H_pp = 0
//! f      = -ks C jac - kd jac (jac . v),   K = ks (jac^T jac + C H)   (projected numerically)
//! ```
//! The volume is signed: positive when `e1, e2, e3` are right-handed, negative for an inverted
//! tetrahedron, zero for a flat one. `V0` is the signed rest volume, by default the initial one
//! ([`Tetra::at_rest`]); with `V0 > 0` the energy resists inversion. `C` is a cubic polynomial of the
//! positions: every configuration (flat, inverted, coincident points) has finite, exact values, and
//! the Hessian entries are the skew matrices of edge vectors (each `H_pq` is linear in the two
//! other vertices).
//!
//! Sources: Teschner et al., "A Versatile and Robust Model for Geometrically Complex Deformable
//! Solids" (CGI 2004), volume conservation; Müller et al., "Position Based Dynamics" (2007), the
//! volume constraint and its gradients. The Hessian is derived here (the determinant is trilinear in
//! the edges) and checked against finite differences in `tests/model_energies.rs`.

use super::condition::Condition;
use super::triangle::{add_block3, cross3, dot3, skew, sub3};
use crate::state::ParticleCoords;

/// The volume condition `C = det[b - a, c - a, d - a] / 6 - V0` (see the module documentation).
#[derive(Clone, Debug)]
pub struct Tetra {
    parts: [usize; 4],
    /// signed rest volume `V0` (m^3)
    pub rest: f64,
}

impl Tetra {
    /// The tetrahedron `a, b, c, d` with signed rest volume `rest`.
    pub fn new(a: usize, b: usize, c: usize, d: usize, rest: f64) -> Self {
        Tetra {
            parts: [a, b, c, d],
            rest,
        }
    }

    /// The tetrahedron `a, b, c, d` at rest in the configuration `x` (global 3D positions).
    pub fn at_rest(a: usize, b: usize, c: usize, d: usize, x: &[f64]) -> Self {
        let mut xl = [0.0; 12];
        ParticleCoords::new(3).gather_x(&[a, b, c, d], x, &mut xl);
        Self::new(a, b, c, d, Self::volume(&xl))
    }

    /// The signed volume `det[b - a, c - a, d - a] / 6` of the local positions `[a, b, c, d]`.
    pub fn volume(xl: &[f64]) -> f64 {
        let a = &xl[0..3];
        let (e1, e2, e3) = (sub3(&xl[3..6], a), sub3(&xl[6..9], a), sub3(&xl[9..12], a));
        dot3(&e1, &cross3(&e2, &e3)) / 6.0
    }
}

impl Condition for Tetra {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        &self.parts
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let a = &xl[0..3];
        let (e1, e2, e3) = (sub3(&xl[3..6], a), sub3(&xl[6..9], a), sub3(&xl[9..12], a));
        let gb = cross3(&e2, &e3);
        let gc = cross3(&e3, &e1);
        let gd = cross3(&e1, &e2);
        c[0] = dot3(&e1, &gb) / 6.0 - self.rest;
        for i in 0..3 {
            jac[i] = -(gb[i] + gc[i] + gd[i]) / 6.0;
            jac[3 + i] = gb[i] / 6.0;
            jac[6 + i] = gc[i] / 6.0;
            jac[9 + i] = gd[i] / 6.0;
        }
    }

    fn hessian(&self, xl: &[f64], _row: usize, out: &mut [f64]) {
        out[..144].iter_mut().for_each(|o| *o = 0.0);
        let x = |p: usize| &xl[3 * p..3 * p + 3];
        // (p, q, r, s) even permutations of (0, 1, 2, 3) = (a, b, c, d)
        for (p, q, r, s) in [
            (0, 1, 2, 3),
            (0, 2, 3, 1),
            (0, 3, 1, 2),
            (1, 2, 0, 3),
            (1, 3, 2, 0),
            (2, 3, 0, 1),
        ] {
            let m = skew(&sub3(x(r), x(s)));
            add_block3(out, 12, p, q, 1.0 / 6.0, &m);
            add_block3(out, 12, q, p, -1.0 / 6.0, &m);
        }
    }
}
