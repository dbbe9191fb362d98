//! Points of bodies: where a force acts, and how it moves with the body's coordinates.
//!
//! A point is a particle, a point `r` fixed in a rigid body (body frame, from the centre of mass),
//! or a fixed anchor. For a 3D body at centre `c` and orientation `R` (body-frame angular velocity
//! `Omega`, perturbation `R <- R exp([dtheta]x)`):
//! ```text
//! p = c + R r          pdot = v + R (Omega x r)
//! G = dp/dq = dpdot/dv = [ 1  -R [r]x ]                       (3 x 6)
//! dpdot/dq = [ 0  -R [Omega x r]x ]                            (the velocity's turn with the body)
//! G^T f = (f, r x R^T f)                                        (force and body-frame torque)
//! d(G^T f)/dq at fixed f = [ 0 0 ; 0 [r]x [R^T f]x ]            (the lever's geometric stiffness)
//! ```
//! In 2D (`theta`, `omega`, `R90` the quarter turn): `p = c + R r`, `pdot = v + omega R90 R r`,
//! `G = [1 | R90 R r]`, `dpdot/dq = [0 | -omega R r]`, torque `(R r) x f`, its geometric stiffness
//! `-(R r).f`. A particle has `G = 1`; an anchor has no coordinates.

use crate::state::{quaternion, BodyKind, Layout};
use nalgebra::{Matrix3, Vector3};

/// Where a force acts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Attach {
    /// a particle (its index)
    Particle(usize),
    /// a point `at` (body frame, m from the centre of mass) of layout body `body`
    Body {
        /// the layout's body index (particles first)
        body: usize,
        /// the point in the body frame
        at: [f64; 3],
    },
    /// a fixed point in the world
    Anchor([f64; 3]),
}

/// A point's position, velocity and derivatives at one state (at most 6 coordinates).
#[derive(Clone, Copy, Debug, Default)]
pub struct PointState {
    /// world position (m; z = 0 in 2D)
    pub p: [f64; 3],
    /// world velocity (m/s)
    pub pdot: [f64; 3],
    /// number of velocity coordinates (0 anchor, dim particle, 3 or 6 body)
    pub n: usize,
    /// those coordinates
    pub dofs: [usize; 6],
    /// `G = dp/dq` (row `a`, column `j`)
    pub g: [[f64; 6]; 3],
    /// `dpdot/dq`
    pub gdot: [[f64; 6]; 3],
    /// the body's lever: `r` in the body frame and `R` (3D), or `R r` in `lever_r` (2D)
    lever_r: [f64; 3],
    rot: [[f64; 3]; 3],
    kind: Option<BodyKind>,
}

fn cross_matrix(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The world position of the point `at` at `x` alone (the `p` of [`PointState::eval`], computed
/// by the same operations, without its derivatives): SHAKE's Newton steps read only `C`.
pub fn position(layout: &Layout, at: &Attach, x: &[f64]) -> [f64; 3] {
    match *at {
        Attach::Anchor(p) => p,
        Attach::Particle(i) => {
            let xr = layout.positions(i);
            let mut p = [0.0; 3];
            p[..layout.dim].copy_from_slice(&x[xr.start..xr.start + layout.dim]);
            p
        }
        Attach::Body { body, at } => {
            let xo = layout.positions(body).start;
            if layout.kind(body) == BodyKind::Rigid2 {
                let (s, c) = x[xo + 2].sin_cos();
                let rr = [c * at[0] - s * at[1], s * at[0] + c * at[1]];
                return [x[xo] + rr[0], x[xo + 1] + rr[1], 0.0];
            }
            let rot = quaternion(&x[xo + 3..xo + 7]).to_rotation_matrix().into_inner();
            let rr = rot * Vector3::from(at);
            [x[xo] + rr[0], x[xo + 1] + rr[1], x[xo + 2] + rr[2]]
        }
    }
}

impl PointState {
    /// The point `at` at the state `(x, v)` of `layout`.
    pub fn eval(layout: &Layout, at: &Attach, x: &[f64], v: &[f64]) -> Self {
        let d = layout.dim;
        let mut s = PointState::default();
        match *at {
            Attach::Anchor(p) => s.p = p,
            Attach::Particle(i) => {
                let (xr, vr) = (layout.positions(i), layout.dofs(i));
                for k in 0..d {
                    s.p[k] = x[xr.start + k];
                    s.pdot[k] = v[vr.start + k];
                    s.dofs[k] = vr.start + k;
                    s.g[k][k] = 1.0;
                }
                s.n = d;
            }
            Attach::Body { body, at } => s.body(layout, body, &at, x, v),
        }
        s
    }

    fn body(&mut self, layout: &Layout, b: usize, at: &[f64; 3], x: &[f64], v: &[f64]) {
        let (xo, vo) = (layout.positions(b).start, layout.dofs(b).start);
        let kind = layout.kind(b);
        self.kind = Some(kind);
        self.n = kind.nv(layout.dim);
        for j in 0..self.n {
            self.dofs[j] = vo + j;
        }
        if kind == BodyKind::Rigid2 {
            let (s, c) = x[xo + 2].sin_cos();
            let w = v[vo + 2];
            let rr = [c * at[0] - s * at[1], s * at[0] + c * at[1]];
            self.lever_r = [rr[0], rr[1], 0.0];
            let perp = [-rr[1], rr[0]];
            for k in 0..2 {
                self.p[k] = x[xo + k] + rr[k];
                self.pdot[k] = v[vo + k] + w * perp[k];
                self.g[k][k] = 1.0;
                self.g[k][2] = perp[k];
                self.gdot[k][2] = -w * rr[k];
            }
            return;
        }
        let q = quaternion(&x[xo + 3..xo + 7]);
        let rot = q.to_rotation_matrix().into_inner();
        let r = Vector3::from(*at);
        let omega = Vector3::new(v[vo + 3], v[vo + 4], v[vo + 5]);
        let rr = rot * r;
        let vr = rot * omega.cross(&r);
        let lever = -rot * cross_matrix(&r);
        let turn = -rot * cross_matrix(&omega.cross(&r));
        for k in 0..3 {
            self.p[k] = x[xo + k] + rr[k];
            self.pdot[k] = v[vo + k] + vr[k];
            self.g[k][k] = 1.0;
            for j in 0..3 {
                self.g[k][3 + j] = lever[(k, j)];
                self.gdot[k][3 + j] = turn[(k, j)];
                self.rot[k][j] = rot[(k, j)];
            }
        }
        self.lever_r = *at;
    }

    /// `out[i][j] += d(G^T f)_i / dq_j` at fixed `f` (the lever's geometric stiffness), on this
    /// point's own `n x n` block starting at `(o, o)` of a `k`-wide row-major `out`.
    pub fn add_lever_stiffness(&self, f: &[f64; 3], out: &mut [f64], k: usize, o: usize) {
        match self.kind {
            Some(BodyKind::Rigid2) => {
                out[(o + 2) * k + o + 2] -= self.lever_r[0] * f[0] + self.lever_r[1] * f[1];
            }
            Some(BodyKind::Rigid) => {
                let rot = Matrix3::from_fn(|i, j| self.rot[i][j]);
                let h = cross_matrix(&Vector3::from(self.lever_r))
                    * cross_matrix(&(rot.transpose() * Vector3::from(*f)));
                for i in 0..3 {
                    for j in 0..3 {
                        out[(o + 3 + i) * k + o + 3 + j] += h[(i, j)];
                    }
                }
            }
            _ => {}
        }
    }
}
