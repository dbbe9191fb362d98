//! Ball joint: two points coincide (a body point on another body's point, on a particle, or on a
//! fixed anchor; also a body point pinned in place).
//!
//! With the points' states from [`crate::rigid::point`] (`p = c + R r`, `G = dp/dq = [1, -R [r]x]`,
//! `Gdot v = R (Omega x (Omega x r))`):
//! ```text
//! C       = p_a - p_b                          (dim rows, m)
//! J       = [ G_a, -G_b ]
//! Cdot    = pdot_a - pdot_b,       Jdot v = Gdot_a v_a - Gdot_b v_b   (the centripetal terms)
//! K(mu)   = d(J^T mu)/dq = blockdiag( H_a(mu), H_b(-mu) ),   H(f) = [0 0; 0 [r]x [R^T f]x]
//! ```
//! (`H` the lever's geometric stiffness, [`crate::rigid::point::PointState::add_lever_stiffness`];
//! in 2D `-(R r).f` on the angle). The reaction `J^T lambda` is the force `lambda` at `a`'s point
//! and its torque `r_a x R_a^T lambda` in body axes (and the opposite at `b`).
//! Source: Witkin 2001 (points on bodies as constraint stencils); Baraff 1996 (the ball-and-socket
//! rows).

use super::RowOut;
use crate::rigid::point::{position, Attach, PointState};
use crate::state::Layout;

/// Two points that coincide.
#[derive(Clone, Debug, PartialEq)]
pub struct Ball {
    /// first point
    pub a: Attach,
    /// second point
    pub b: Attach,
    /// spatial dimension (rows)
    pub dim: usize,
}

impl Ball {
    /// The two points' states at `(x, v)`; without `v`, `x` stands in for it (only the positions
    /// and `G` are read then; `x` is never shorter than `v`, so nothing is allocated).
    fn points(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>) -> (PointState, PointState) {
        let v = v.unwrap_or(x);
        (
            PointState::eval(layout, &self.a, x, v),
            PointState::eval(layout, &self.b, x, v),
        )
    }

    /// `C`, `J`, and the rates.
    pub fn eval(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>, out: RowOut) {
        let (pa, pb) = self.points(layout, x, v);
        let k = pa.n + pb.n;
        for r in 0..self.dim {
            out.c[r] = pa.p[r] - pb.p[r];
            for j in 0..pa.n {
                out.jac[r * k + j] = pa.g[r][j];
            }
            for j in 0..pb.n {
                out.jac[r * k + pa.n + j] = -pb.g[r][j];
            }
        }
        if let (Some((cdot, jdot)), Some(v)) = (out.rates, v) {
            for r in 0..self.dim {
                cdot[r] = pa.pdot[r] - pb.pdot[r];
                let ga: f64 = (0..pa.n).map(|j| pa.gdot[r][j] * v[pa.dofs[j]]).sum();
                let gb: f64 = (0..pb.n).map(|j| pb.gdot[r][j] * v[pb.dofs[j]]).sum();
                jdot[r] = ga - gb;
            }
        }
    }

    /// `C` alone at `x`.
    pub fn value(&self, layout: &Layout, x: &[f64], c: &mut [f64]) {
        let (pa, pb) = (position(layout, &self.a, x), position(layout, &self.b, x));
        for r in 0..self.dim {
            c[r] = pa[r] - pb[r];
        }
    }

    /// `out += d(J^T mu)/dq`.
    pub fn geometric(&self, layout: &Layout, x: &[f64], mu: &[f64], out: &mut [f64]) {
        let (pa, pb) = self.points(layout, x, None);
        let k = pa.n + pb.n;
        let mut f = [0.0; 3];
        f[..self.dim].copy_from_slice(&mu[..self.dim]);
        pa.add_lever_stiffness(&f, out, k, 0);
        pb.add_lever_stiffness(&f.map(|c| -c), out, k, pa.n);
    }
}
