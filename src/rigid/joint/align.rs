//! Rotation rows: directions fixed in two bodies (or one body and the world) kept perpendicular.
//!
//! Row `i` holds a direction `u_i` fixed in body `a` and `w_i` fixed in body `b` (body frames; the
//! world's for an anchored end, `R = 1`). With `A = R_a u_i`, `T = R_b w_i`, `n = A x T` and
//! world angular velocities `omega = R Omega`:
//! ```text
//! C_i    = A . T                                        (dimensionless; 0 when perpendicular)
//! dC_i   = n . (dphi_a - dphi_b)   (world-frame turns):  J_i = [ 0, R_a^T n | 0, -R_b^T n ]
//! Cdot_i = n . (omega_a - omega_b)
//! Jdot v = (omega_a x (omega_a x A)) . T + 2 (omega_a x A) . (omega_b x T) + A . (omega_b x (omega_b x T))
//! K(mu)  = mu [ [u]x [R_a^T T]x          -[u]x R_a^T R_b [w]x ]      (rotation blocks; the
//!             [ -[w]x R_b^T R_a [u]x      [w]x [R_b^T A]x      ]       centre blocks are zero)
//! ```
//! (`d(R u)/dtheta = -R [u]x` for the body-frame turn `R <- R exp([dtheta]x)`, and
//! `d omega/dt = R dOmega/dt`, so `Jdot v` has no other term.) A hinge keeps its axis `u` in `a`
//! perpendicular to two directions `w_1, w_2` of `b` normal to `b`'s copy of the axis (2 rows); a
//! fixed joint keeps three pairs of the start's world axes, `(X_a, Y_b)`, `(Y_a, Z_b)`, `(Z_a,
//! X_b)` (3 rows, whose normals `Z, X, Y` span every relative turn). Each row is a smooth function
//! of the orientations: no singularity at any configuration (the rows only lose rank far from the
//! start, e.g. a hinge axis turned by 90 degrees away from its partner).
//! Source: the "perpendicular axes" rows of Baraff 1996 and of the hinge joints of ODE and Bullet
//! (`btHingeConstraint`'s two angular rows), here as plain holonomic rows.

use super::{end_dofs, turns, RowOut};
use crate::rigid::point::Attach;
use crate::state::{quaternion, Layout};
use nalgebra::{Matrix3, Vector3};

/// Up to three perpendicularity rows between two ends.
#[derive(Clone, Debug, PartialEq)]
pub struct Align {
    /// first body (an `Attach::Body`; its point is ignored) or the world (`Attach::Anchor`)
    pub a: Attach,
    /// second body, or the world
    pub b: Attach,
    /// `(u_i in a's frame, w_i in b's frame)`
    pub pairs: Vec<([f64; 3], [f64; 3])>,
}

fn cross_matrix(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// One end's rotation, world angular velocity and first velocity coordinate.
struct Turn {
    rot: Matrix3<f64>,
    omega: Vector3<f64>,
    n: usize,
}

fn turn(layout: &Layout, at: &Attach, x: &[f64], v: Option<&[f64]>) -> Turn {
    let n = end_dofs(layout, at).len();
    if !turns(layout, at) {
        return Turn {
            rot: Matrix3::identity(),
            omega: Vector3::zeros(),
            n,
        };
    }
    let Attach::Body { body, .. } = *at else {
        unreachable!("turns() is true only for bodies")
    };
    let (xo, vo) = (layout.positions(body).start, layout.dofs(body).start);
    let rot = quaternion(&x[xo + 3..xo + 7]).to_rotation_matrix().into_inner();
    let omega = v.map_or(Vector3::zeros(), |v| {
        rot * Vector3::new(v[vo + 3], v[vo + 4], v[vo + 5])
    });
    Turn { rot, omega, n }
}

impl Align {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.pairs.len()
    }
    /// The two ends.
    pub fn ends(&self) -> [crate::rigid::point::Attach; 2] {
        [self.a, self.b]
    }

    /// `C`, `J`, and the rates.
    pub fn eval(&self, layout: &Layout, x: &[f64], v: Option<&[f64]>, mut out: RowOut) {
        let (ta, tb) = (turn(layout, &self.a, x, v), turn(layout, &self.b, x, v));
        let k = ta.n + tb.n;
        for (i, (u, w)) in self.pairs.iter().enumerate() {
            let a = ta.rot * Vector3::from(*u);
            let t = tb.rot * Vector3::from(*w);
            let n = a.cross(&t);
            out.c[i] = a.dot(&t);
            let row = &mut out.jac[i * k..(i + 1) * k];
            row.iter_mut().for_each(|j| *j = 0.0);
            if ta.n == 6 {
                let ja = ta.rot.transpose() * n;
                row[3..6].copy_from_slice(ja.as_slice());
            }
            if tb.n == 6 {
                let jb = -(tb.rot.transpose() * n);
                row[ta.n + 3..ta.n + 6].copy_from_slice(jb.as_slice());
            }
            if let Some((cdot, jdot)) = out.rates.as_mut() {
                let (wa, wb) = (ta.omega, tb.omega);
                cdot[i] = n.dot(&(wa - wb));
                jdot[i] = wa.cross(&wa.cross(&a)).dot(&t)
                    + 2.0 * wa.cross(&a).dot(&wb.cross(&t))
                    + a.dot(&wb.cross(&wb.cross(&t)));
            }
        }
    }

    /// `C` alone at `x`.
    pub fn value(&self, layout: &Layout, x: &[f64], c: &mut [f64]) {
        let (ta, tb) = (turn(layout, &self.a, x, None), turn(layout, &self.b, x, None));
        for (i, (u, w)) in self.pairs.iter().enumerate() {
            c[i] = (ta.rot * Vector3::from(*u)).dot(&(tb.rot * Vector3::from(*w)));
        }
    }

    /// `out += d(J^T mu)/dq` (the rotation blocks above).
    pub fn geometric(&self, layout: &Layout, x: &[f64], mu: &[f64], out: &mut [f64]) {
        let (ta, tb) = (turn(layout, &self.a, x, None), turn(layout, &self.b, x, None));
        let k = ta.n + tb.n;
        let mut add = |oi: usize, oj: usize, m: &Matrix3<f64>| {
            for i in 0..3 {
                for j in 0..3 {
                    out[(oi + 3 + i) * k + oj + 3 + j] += m[(i, j)];
                }
            }
        };
        for ((u, w), &m) in self.pairs.iter().zip(mu) {
            let (u, w) = (Vector3::from(*u), Vector3::from(*w));
            let (a, t) = (ta.rot * u, tb.rot * w);
            let (cu, cw) = (cross_matrix(&u), cross_matrix(&w));
            let ra_rb = ta.rot.transpose() * tb.rot;
            if ta.n == 6 {
                add(0, 0, &(cu * cross_matrix(&(ta.rot.transpose() * t)) * m));
            }
            if tb.n == 6 {
                add(ta.n, ta.n, &(cw * cross_matrix(&(tb.rot.transpose() * a)) * m));
            }
            if ta.n == 6 && tb.n == 6 {
                add(0, ta.n, &(-(cu * ra_rb * cw) * m));
                add(ta.n, 0, &(-(cw * ra_rb.transpose() * cu) * m));
            }
        }
    }
}
