//! A rigid rod between two body points (or a body point and a particle or an anchor): the
//! `[[constraint]] kind = "distance"` with a body point at an end.
//!
//! With `d = p_a - p_b`, `u = pdot_a - pdot_b`, `l = |d|`, `n = d / l`, `P = (1 - n n^T) / l`,
//! `S = [G_a, -G_b]` (the points' Jacobians, [`crate::rigid::point`]) and the rod length `L`:
//! ```text
//! C      = l - L                                       (one row, m)
//! J      = n^T S
//! Cdot   = n . u,     Jdot v = u^T P u + n . (Gdot_a v_a - Gdot_b v_b)
//! K(mu)  = mu S^T P S + H_a(mu n) + H_b(-mu n)          (H the levers' geometric stiffness)
//! ```
//! Coincident points (`l = 0`) have no direction: the row is then taken along `x` (`n = e_1`,
//! `P = 0`), every value finite, as the particles' rods and limits do.
//! Source: Witkin 2001 (the rod), on body points as in [`super::ball`].

use super::RowOut;
use crate::rigid::point::{position, Attach, PointState};
use crate::state::Layout;

/// A rod of length `length` between two points.
#[derive(Clone, Debug, PartialEq)]
pub struct PointDistance {
    /// first point
    pub a: Attach,
    /// second point
    pub b: Attach,
    /// the length `L` (m, > 0)
    pub length: f64,
}

/// `(l, n, P)` of `d`.
fn geometry(d: &[f64; 3]) -> (f64, [f64; 3], [[f64; 3]; 3]) {
    let l = d.iter().map(|c| c * c).sum::<f64>().sqrt();
    if l < 1e-300 {
        return (0.0, [1.0, 0.0, 0.0], [[0.0; 3]; 3]);
    }
    let n = d.map(|c| c / l);
    let p = [0, 1, 2].map(|a| [0, 1, 2].map(|b| ((a == b) as u8 as f64 - n[a] * n[b]) / l));
    (l, n, p)
}

impl PointDistance {
    fn points(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>) -> (PointState, PointState) {
        let v = v.unwrap_or(x);
        (
            PointState::eval(layout, &self.a, x, v),
            PointState::eval(layout, &self.b, x, v),
        )
    }

    /// `S = [G_a, -G_b]` (3 x k) and `Sdot v`.
    fn stencil(pa: &PointState, pb: &PointState, v: Option<&[f64]>) -> ([[f64; 12]; 3], [f64; 3]) {
        let mut s = [[0.0; 12]; 3];
        let mut sv = [0.0; 3];
        for (o, p, sign) in [(0, pa, 1.0), (pa.n, pb, -1.0)] {
            for a in 0..3 {
                for j in 0..p.n {
                    s[a][o + j] = sign * p.g[a][j];
                    if let Some(v) = v {
                        sv[a] += sign * p.gdot[a][j] * v[p.dofs[j]];
                    }
                }
            }
        }
        (s, sv)
    }

    /// `C`, `J`, and the rates.
    pub fn eval(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>, out: RowOut) {
        let (pa, pb) = self.points(layout, x, v);
        let k = pa.n + pb.n;
        let d = [0, 1, 2].map(|a| pa.p[a] - pb.p[a]);
        let (l, n, p) = geometry(&d);
        let (s, sv) = Self::stencil(&pa, &pb, v);
        out.c[0] = l - self.length;
        for j in 0..k {
            out.jac[j] = (0..3).map(|a| n[a] * s[a][j]).sum();
        }
        if let (Some((cdot, jdot)), Some(_)) = (out.rates, v) {
            let u = [0, 1, 2].map(|a| pa.pdot[a] - pb.pdot[a]);
            cdot[0] = (0..3).map(|a| n[a] * u[a]).sum();
            let upu: f64 = (0..3)
                .map(|a| (0..3).map(|b| u[a] * p[a][b] * u[b]).sum::<f64>())
                .sum();
            jdot[0] = upu + (0..3).map(|a| n[a] * sv[a]).sum::<f64>();
        }
    }

    /// `C` alone at `x`.
    pub fn value(&self, layout: &Layout, x: &[f64], c: &mut [f64]) {
        let (pa, pb) = (position(layout, &self.a, x), position(layout, &self.b, x));
        let d = [0, 1, 2].map(|a| pa[a] - pb[a]);
        c[0] = geometry(&d).0 - self.length;
    }

    /// `out += d(J^T mu)/dq`.
    pub fn geometric(&self, layout: &Layout, x: &[f64], mu: &[f64], out: &mut [f64]) {
        let (pa, pb) = self.points(layout, x, None);
        let k = pa.n + pb.n;
        let d = [0, 1, 2].map(|a| pa.p[a] - pb.p[a]);
        let (_, n, p) = geometry(&d);
        let (s, _) = Self::stencil(&pa, &pb, None);
        let m = mu[0];
        for i in 0..k {
            for j in 0..k {
                let mut acc = 0.0;
                for a in 0..3 {
                    for b in 0..3 {
                        acc += s[a][i] * p[a][b] * s[b][j];
                    }
                }
                out[i * k + j] += m * acc;
            }
        }
        let f = n.map(|c| m * c);
        pa.add_lever_stiffness(&f, out, k, 0);
        pb.add_lever_stiffness(&f.map(|c| -c), out, k, pa.n);
    }
}
