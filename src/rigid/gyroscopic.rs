//! The gyroscopic torque of 3D bodies in body axes (Euler's equations): the term "gyroscopic".
//!
//! With the angular velocity `Omega` in body axes and the constant principal moments
//! `J = diag(J1, J2, J3)`, Euler's equations `J dOmega/dt = T - Omega x J Omega` put the
//! gyroscopic torque beside the applied ones as a velocity-dependent force:
//! ```text
//! f = -Omega x J Omega        dfdv = -[Omega]x J + [J Omega]x        dfdx = 0
//! ```
//! It does no work (`Omega . f = 0`): it has neither potential nor dissipation, and it is not
//! variational. `implicit` gives implicit integrators its Jacobian `dfdv` (not symmetric), as
//! Box2D v3 and Bullet's implicit gyroscopic option linearize it; `explicit` gives none (the
//! torque is evaluated where the integrator evaluates forces, and Newton sees it as constant).
//! Dropping the term (`off`) is the course's `dw/dt = J^-1 T`, wrong in 3D for an asymmetric body.
//! 2D bodies have none.

use crate::model::{Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness};

/// How the gyroscopic torque enters (scene: `[rigid] gyroscopic`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Gyroscopic {
    /// with its Jacobian `dfdv` for implicit integrators (the default)
    #[default]
    Implicit,
    /// without a Jacobian
    Explicit,
    /// left out
    Off,
}

impl Gyroscopic {
    /// The scene names.
    pub const NAMES: [&'static str; 3] = ["implicit", "explicit", "off"];
    /// From a scene name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "implicit" => Some(Gyroscopic::Implicit),
            "explicit" => Some(Gyroscopic::Explicit),
            "off" => Some(Gyroscopic::Off),
            _ => None,
        }
    }
}

/// The gyroscopic torque on the moving 3D bodies.
pub struct GyroscopicTorque {
    /// (offset of the angular velocity in `v`, principal moments) of each body
    bodies: Vec<(usize, [f64; 3])>,
    implicit: bool,
}

impl GyroscopicTorque {
    /// On the bodies whose angular velocities start at the given offsets of `v`, with their
    /// principal moments; `implicit` gives it a Jacobian.
    pub fn new(bodies: Vec<(usize, [f64; 3])>, implicit: bool) -> Self {
        GyroscopicTorque { bodies, implicit }
    }
    /// `-Omega x J Omega` of one body.
    #[inline]
    pub fn torque(w: &[f64], j: &[f64; 3]) -> [f64; 3] {
        let l = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
        [
            -(w[1] * l[2] - w[2] * l[1]),
            -(w[2] * l[0] - w[0] * l[2]),
            -(w[0] * l[1] - w[1] * l[0]),
        ]
    }
}

crate::model::derived_accessors!([] GyroscopicTorque);

impl Force for GyroscopicTorque {
    fn name(&self) -> &str {
        "gyroscopic"
    }
    /// One element per body; not variational, not symmetric.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.bodies.len(),
            variational: false,
            velocity_dependent: true,
            symmetric_exact: !self.implicit,
            symmetric_projected: !self.implicit,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        if self.implicit {
            Some(self)
        } else {
            None
        }
    }
    fn add_force(&self, _t: f64, _x: &[f64], v: &[f64], f: &mut [f64]) {
        for &(o, j) in &self.bodies {
            let t = Self::torque(&v[o..o + 3], &j);
            for k in 0..3 {
                f[o + k] += t[k];
            }
        }
    }
}

impl ForceJacobian for GyroscopicTorque {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        for &(o, _) in &self.bodies {
            block(&[o, o + 1, o + 2]);
        }
    }
    fn add_blocks(&self, _t: f64, _x: &[f64], v: &[f64], _mode: Stiffness, sink: &mut dyn JacobianSink) {
        for &(o, j) in &self.bodies {
            let w = &v[o..o + 3];
            let l = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
            // -[w]x J + [l]x, with [a]x = [[0, -a3, a2], [a3, 0, -a1], [-a2, a1, 0]]
            let cx = |a: &[f64]| [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]];
            let (wx, lx) = (cx(w), cx(&l));
            let mut b = [0.0; 9];
            for r in 0..3 {
                for c in 0..3 {
                    b[r * 3 + c] = -wx[r][c] * j[c] + lx[r][c];
                }
            }
            sink.add_block(&[o, o + 1, o + 2], None, Some(&b));
        }
    }
}
