//! Charts on the rotation group for the implicit adaptive methods on 3D rigid bodies.
//!
//! A 3D body's orientation `R` lives on `SO(3)`, not in a vector space, so the stages, histories
//! and error estimates of `tr-bdf2`, `esdirk34`, `bdf` and `radau5` are written in the chart at a
//! base orientation `R0`: `R = R0 exp([theta]x)`, `theta` in the body's axes, as
//! [`crate::state::Layout::advance`] turns a body. With the body angular velocity `Omega`, the
//! chart coordinate moves by the right-trivialised inverse derivative of the exponential map
//! (Munthe-Kaas 1998, "Runge-Kutta methods on Lie groups"; Iserles, Munthe-Kaas, Norsett &
//! Zanna 2000, "Lie-group methods", section 2.4), in closed form on `SO(3)`:
//!
//! ```text
//! theta' = dexp^-1_theta(Omega) = Omega + 1/2 theta x Omega + c(|theta|) theta x (theta x Omega),
//! c(a) = 1/a^2 - (1 + cos a) / (2 a sin a) = (1 - (a/2) cot(a/2)) / a^2   (-> 1/12 at a = 0)
//! ```
//! a smooth ODE in a vector space, to which any method keeps its order. Every other coordinate
//! (particles, centres, 2D angles) is a vector already: its chart is the identity and its rate is
//! its velocity, so particles step bit for bit as before.
//!
//! - A singly implicit stage with base tangent sum `w` and diagonal `g` (ESDIRK stage, BDF
//!   corrector) sits at `theta = w + g dexp^-1_theta(V)`: [`Chart::place`] solves it for
//!   `theta` (a quasi-Newton iteration on three unknowns per body) and gives the stage's rate
//!   `K = (theta - w) / g`.
//! - A method's first-order vector `y = (xi, v)` holds, in `xi`, each velocity coordinate's
//!   position: a particle's, a centre's or a 2D angle's coordinate itself, and a 3D rotation's
//!   chart coordinate at the base point ([`to_chart`], [`from_chart`]).

use crate::state::{quaternion, BodyKind, Layout};

/// `(1 - (a/2) cot(a/2)) / a^2` from `a^2` (its series below `a = 0.1`, where the closed form
/// loses digits to cancellation; the first term left out is `a^8 / 47900160`).
fn dexp_inv_coef(a2: f64) -> f64 {
    if a2 < 1e-2 {
        1.0 / 12.0 + a2 * (1.0 / 720.0 + a2 * (1.0 / 30240.0 + a2 / 1209600.0))
    } else {
        let a = a2.sqrt();
        (1.0 - 0.5 * a / (0.5 * a).tan()) / a2
    }
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `dexp^-1_theta(w)` on `SO(3)` in closed form (right trivialisation: `R = R0 exp([theta]x)`,
/// `R^T R' = [w]x`).
pub fn dexp_inv(theta: &[f64; 3], w: &[f64; 3]) -> [f64; 3] {
    let a2 = theta.iter().map(|t| t * t).sum::<f64>();
    let c = dexp_inv_coef(a2);
    let c1 = cross(theta, w);
    let c2 = cross(theta, &c1);
    [
        w[0] + 0.5 * c1[0] + c * c2[0],
        w[1] + 0.5 * c1[1] + c * c2[1],
        w[2] + 0.5 * c1[2] + c * c2[2],
    ]
}

/// The velocity offsets of the 3D bodies' angular velocities (and of their chart coordinates).
pub fn rotations(layout: &Layout) -> Vec<usize> {
    (0..layout.n_bodies())
        .filter(|&b| layout.kind(b) == BodyKind::Rigid)
        .map(|b| layout.v_offset(b) + 3)
        .collect()
}

/// `out = d xi/dt` at the chart coordinates `xi` moving at velocity `v`: `v` itself but on 3D
/// rotations, `dexp^-1_theta(Omega)` there (`rot` from [`rotations`]).
pub fn rate(rot: &[usize], xi: &[f64], v: &[f64], out: &mut [f64]) {
    out.copy_from_slice(v);
    for &o in rot {
        let th = [xi[o], xi[o + 1], xi[o + 2]];
        let w = [v[o], v[o + 1], v[o + 2]];
        out[o..o + 3].copy_from_slice(&dexp_inv(&th, &w));
    }
}

/// The chart coordinates of the point `x` at base `x` itself: each velocity coordinate's
/// position (particles, centres, 2D angles), zero on 3D rotations.
pub fn to_chart(layout: &Layout, x: &[f64], xi: &mut [f64]) {
    for b in 0..layout.n_bodies() {
        let (xo, vo) = (layout.x_offset(b), layout.v_offset(b));
        match layout.kind(b) {
            BodyKind::Rigid => {
                xi[vo..vo + 3].copy_from_slice(&x[xo..xo + 3]);
                xi[vo + 3..vo + 6].iter_mut().for_each(|e| *e = 0.0);
            }
            k => {
                let n = k.nv(layout.dim);
                xi[vo..vo + n].copy_from_slice(&x[xo..xo + n]);
            }
        }
    }
}

/// The point whose chart coordinates at `base` are `xi(k)` (a function of the velocity index, so
/// that callers need no buffer): `x = xi` but on 3D rotations, `q = q_base exp(theta / 2)`.
pub fn from_chart(layout: &Layout, base: &[f64], xi: impl Fn(usize) -> f64, x: &mut [f64]) {
    for b in 0..layout.n_bodies() {
        let (xo, vo) = (layout.x_offset(b), layout.v_offset(b));
        match layout.kind(b) {
            BodyKind::Rigid => {
                for k in 0..3 {
                    x[xo + k] = xi(vo + k);
                }
                let th = nalgebra::Vector3::new(xi(vo + 3), xi(vo + 4), xi(vo + 5));
                let q = quaternion(&base[xo + 3..xo + 7]) * nalgebra::UnitQuaternion::from_scaled_axis(th);
                x[xo + 3..xo + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
            }
            k => {
                for j in 0..k.nv(layout.dim) {
                    x[xo + j] = xi(vo + j);
                }
            }
        }
    }
}

/// The chart coordinates at `base` of the orientation stored at `q` (one body): `log(q_base^-1 q)`.
pub fn log_at(base_q: &[f64], q: &[f64]) -> [f64; 3] {
    let w = (quaternion(base_q).inverse() * quaternion(q)).scaled_axis();
    [w.x, w.y, w.z]
}

/// Iterations of [`Chart::place`]'s solve at most.
const PLACE_ITERS: usize = 40;

/// The chart of a singly implicit stage: base point `x0` and base tangent sum `w` on the 3D
/// rotations (velocity-indexed, `theta = w + g K`); off when the layout has no 3D body.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    rot: Vec<usize>,
    /// x offsets of the rotations' quaternions
    quat: Vec<usize>,
    x0: Vec<f64>,
    w: Vec<f64>,
    on: bool,
}

impl Chart {
    /// The (unset) chart of `layout`.
    pub fn new(layout: &Layout) -> Self {
        let bodies: Vec<usize> = (0..layout.n_bodies())
            .filter(|&b| layout.kind(b) == BodyKind::Rigid)
            .collect();
        Chart {
            rot: bodies.iter().map(|&b| layout.v_offset(b) + 3).collect(),
            quat: bodies.iter().map(|&b| layout.x_offset(b) + 3).collect(),
            x0: vec![0.0; if bodies.is_empty() { 0 } else { layout.nx() }],
            w: vec![0.0; if bodies.is_empty() { 0 } else { layout.nv() }],
            on: false,
        }
    }

    /// Whether the layout has 3D rotations (the chart matters).
    pub fn has_rotations(&self) -> bool {
        !self.rot.is_empty()
    }

    /// Sets the stage's base point `x0` and tangent sum `w` (velocity-indexed; only the 3D
    /// rotations' entries are used).
    pub fn set(&mut self, x0: &[f64], w: &[f64]) {
        if self.has_rotations() {
            self.x0.copy_from_slice(x0);
            self.w.copy_from_slice(w);
            self.on = true;
        }
    }

    /// Back to the plain `xb (+) g v` on every coordinate.
    pub fn clear(&mut self) {
        self.on = false;
    }

    /// The stage position of velocity `v`: `x = xb (+) g v` on every coordinate but the 3D
    /// rotations, which are `R0 exp(theta)` with `theta = w + g dexp^-1_theta(V)` when the chart
    /// is set; `k` gets the stage's rate (`v`, and `(theta - w)/g` on the rotations).
    pub fn place(&self, layout: &Layout, xb: &[f64], g: f64, v: &[f64], x: &mut [f64], k: &mut [f64]) {
        x.copy_from_slice(xb);
        layout.advance(x, v, g);
        k.copy_from_slice(v);
        if !self.on {
            return;
        }
        for (&o, &xq) in self.rot.iter().zip(&self.quat) {
            let w = [self.w[o], self.w[o + 1], self.w[o + 2]];
            let om = [v[o], v[o + 1], v[o + 2]];
            let th = solve_stage(&w, &om, g);
            let q = quaternion(&self.x0[xq..xq + 4])
                * nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(th));
            x[xq..xq + 4].copy_from_slice(&[q.w, q.i, q.j, q.k]);
            for j in 0..3 {
                k[o + j] = (th[j] - w[j]) / g;
            }
        }
    }
}

/// Solves `theta = w + g dexp^-1_theta(om)` by the quasi-Newton iteration with the matrix
/// `I + g/2 [om]x` (the linear part's derivative): `(I + [a]x)^-1 b = (b - a x b + (a.b) a) /
/// (1 + |a|^2)`. It contracts by about `g |om| |theta| / 6` an iteration.
fn solve_stage(w: &[f64; 3], om: &[f64; 3], g: f64) -> [f64; 3] {
    let mut th = [w[0] + g * om[0], w[1] + g * om[1], w[2] + g * om[2]];
    let a = [0.5 * g * om[0], 0.5 * g * om[1], 0.5 * g * om[2]];
    let a2: f64 = a.iter().map(|e| e * e).sum();
    for _ in 0..PLACE_ITERS {
        let d = dexp_inv(&th, om);
        let r = [
            th[0] - w[0] - g * d[0],
            th[1] - w[1] - g * d[1],
            th[2] - w[2] - g * d[2],
        ];
        let axr = cross(&a, &r);
        let ar: f64 = a.iter().zip(&r).map(|(p, q)| p * q).sum();
        let mut size = 0.0f64;
        for j in 0..3 {
            let dj = (r[j] - axr[j] + ar * a[j]) / (1.0 + a2);
            th[j] -= dj;
            size = size.max(dj.abs());
        }
        let scale = 1.0 + th.iter().fold(0.0f64, |m, e| m.max(e.abs()));
        if size.is_nan() || size <= 4.0 * f64::EPSILON * scale {
            break;
        }
    }
    th
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn log(q: UnitQuaternion<f64>) -> [f64; 3] {
        let w = q.scaled_axis();
        [w.x, w.y, w.z]
    }

    /// `dexp^-1_theta(w)` is the rate of `theta(t) = log(exp(theta0) exp(t w))` at `t = 0` (by
    /// central differences), for small and large angles, and tends to `w` at `theta = 0`.
    #[test]
    fn dexp_inv_is_the_rate_of_the_chart_coordinate() {
        let w = [0.3, -1.1, 0.7];
        for th0 in [
            [1e-5, -2e-5, 3e-6],
            [0.2, 0.1, -0.3],
            [1.2, -0.9, 1.4],
            [0.0, 2.9, 0.1],
        ] {
            let r0 = UnitQuaternion::from_scaled_axis(Vector3::from(th0));
            let at = |t: f64| log(r0 * UnitQuaternion::from_scaled_axis(Vector3::from(w) * t));
            let e = 1e-6;
            let (p, m) = (at(e), at(-e));
            let got = dexp_inv(&th0, &w);
            for j in 0..3 {
                let fd = (p[j] - m[j]) / (2.0 * e);
                assert!((got[j] - fd).abs() < 1e-7, "{th0:?}: {got:?} against {fd}");
            }
        }
        assert_eq!(dexp_inv(&[0.0; 3], &w), w);
        // the series and the closed form agree where they meet
        let a2: f64 = 0.99999e-2;
        let closed = (1.0 - 0.5 * a2.sqrt() / (0.5 * a2.sqrt()).tan()) / a2;
        let series = dexp_inv_coef(a2);
        assert!((closed - series).abs() < 1e-13, "{closed} {series}");
    }

    /// The stage's chart coordinate solves `theta = w + g dexp^-1_theta(om)` to round-off.
    #[test]
    fn the_stage_solve_meets_its_equation() {
        let (w, om, g) = ([0.3, -0.2, 0.5], [2.0, 1.0, -3.0], 0.1);
        let th = solve_stage(&w, &om, g);
        let d = dexp_inv(&th, &om);
        for j in 0..3 {
            assert!((th[j] - w[j] - g * d[j]).abs() < 1e-15, "{th:?}");
        }
    }
}
