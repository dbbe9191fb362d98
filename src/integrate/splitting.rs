//! `rigid-splitting`: the symplectic splitting of Dullweber, Leimkuhler & McLachlan (1997,
//! "Symplectic splitting methods for rigid body molecular dynamics", J. Chem. Phys. 107, 5840),
//! beside velocity Verlet for particles.
//!
//! The Hamiltonian `H = T_trans(v) + T_rot(Pi) + U(x, q)`, `Pi = J Omega` the body-frame angular
//! momentum and `T_rot = sum_i Pi_i^2 / (2 J_i)`, is split as a Strang composition:
//! ```text
//! kick(h/2):  v += h/2 M^-1 f(x, v)           (centres: F/m; bodies: Pi += h/2 T_body)
//! drift(h):   particles and centres x += h v;  2D bodies theta += h omega;
//!             3D bodies: the free rotation by R1(h/2) R2(h/2) R3(h) R2(h/2) R1(h/2), where
//!             Ri(s) turns about body axis i by phi = s Pi_i / J_i:
//!                 Pi <- rot_i(-phi) Pi,     q <- q exp(phi e_i / 2)
//! kick(h/2):  at the new positions
//! ```
//! Each `Ri` is the exact flow of `Pi_i^2 / (2 J_i)`, so every stage is a symplectic map, the
//! composition is symmetric (second order), `|Pi|` (so `|L|`) is conserved to round-off by every
//! rotation, and the energy of the free body stays bounded with no drift. The quaternion is
//! renormalised by each turn. The gyroscopic torque, which the free rotation contains, is left out
//! of the kicks (the "gyroscopic" term is subtracted). A system without that term
//! (`[rigid] gyroscopic = "off"`, or one built without it) has no free turn either: its drift is
//! the layout's exponential map at constant `Omega`, velocity Verlet on `dOmega/dt = J^-1 T`. With
//! velocity-dependent forces (damping, drag) the second kick is implicit in the velocity,
//! `v1 = v_half + h/2 M^-1 f(x1, v1)`, solved by [`RigidSplitting::SWEEPS`] fixed-point sweeps from
//! `v_half` (each gains a factor `h/2 |dfdv|/m`, so the step stays of order 2 with damping, as
//! velocity Verlet's implicit half kick; an explicit second kick would be of order 1). Hard
//! constraints are kept by multipliers in the kicks.

use super::dynamics::Dynamics;
use super::{Integrator, IntegratorInfo, IntegratorKind, IntegratorStats, StepError};
use crate::state::{quaternion, BodyKind, State};
use crate::system::System;
use nalgebra::{UnitQuaternion, Vector3};

/// The DLM splitting.
pub const RIGID_SPLITTING: IntegratorInfo = IntegratorInfo {
    name: "rigid-splitting",
    order: 2,
    implicit: false,
    symplectic: true,
    stability: "conditional",
    adaptive: false,
    summary: "Dullweber-Leimkuhler-McLachlan splitting: Verlet kicks, free rigid rotation by exact axis turns; |L| exact, E bounded",
    position_weight: 0.5,
    projection_inside: false,
};

/// The DLM splitting integrator with its scratch.
pub struct RigidSplitting {
    dynamics: Dynamics,
    a: Vec<f64>,
    gyro: Vec<f64>,
    /// the index of the "gyroscopic" term, if any
    gyro_term: Option<usize>,
    /// (x offset, v offset) of each 3D body that moves
    bodies: Vec<(usize, usize)>,
    /// whether a term other than the gyroscopic one depends on the velocity
    damped: bool,
    /// the velocity after the drift (the implicit second kick's start)
    v_half: Vec<f64>,
}

impl RigidSplitting {
    /// For `sys`; with `multipliers` the hard constraints add their force.
    pub fn new(sys: &System, multipliers: bool) -> Result<Self, StepError> {
        let l = &sys.layout;
        let gyro_term = sys.forces.iter().position(|f| f.name() == "gyroscopic");
        // without the gyroscopic term the system's rotation is `dOmega/dt = J^-1 T`: no free turn
        let bodies = (0..l.n_bodies())
            .filter(|&b| gyro_term.is_some() && l.kind(b) == BodyKind::Rigid && !l.is_fixed(b))
            .map(|b| (l.x_offset(b), l.v_offset(b)))
            .collect();
        Ok(RigidSplitting {
            dynamics: Dynamics::new(sys, multipliers)?,
            a: vec![0.0; sys.nv()],
            gyro: vec![0.0; sys.nv()],
            gyro_term,
            bodies,
            damped: sys
                .forces
                .iter()
                .any(|f| f.velocity_dependent() && f.name() != "gyroscopic"),
            v_half: vec![0.0; sys.nv()],
        })
    }

    /// Fixed-point sweeps of the implicit second kick (with velocity-dependent forces).
    pub const SWEEPS: usize = 3;

    /// `v += s M^-1 (f - f_gyroscopic)` at `(t, x, v)`.
    fn kick(&mut self, sys: &System, t: f64, x: &[f64], v: &mut [f64], s: f64) -> Result<(), StepError> {
        self.accelerate(sys, t, x, v)?;
        for (vi, ai) in v.iter_mut().zip(&self.a) {
            *vi += s * ai;
        }
        Ok(())
    }

    /// `v = v_half + s M^-1 (f - f_gyroscopic)(t, x, v)` by fixed-point sweeps from `v = v_half`.
    fn implicit_kick(
        &mut self,
        sys: &System,
        t: f64,
        x: &[f64],
        v: &mut [f64],
        s: f64,
    ) -> Result<(), StepError> {
        self.v_half.copy_from_slice(v);
        for _ in 0..Self::SWEEPS {
            self.accelerate(sys, t, x, v)?;
            for ((vi, ai), vh) in v.iter_mut().zip(&self.a).zip(&self.v_half) {
                *vi = vh + s * ai;
            }
        }
        Ok(())
    }

    /// `a = M^-1 (f - f_gyroscopic)` at `(t, x, v)`.
    fn accelerate(&mut self, sys: &System, t: f64, x: &[f64], v: &[f64]) -> Result<(), StepError> {
        self.dynamics.acceleration(sys, t, x, v, &mut self.a)?;
        if let Some(g) = self.gyro_term {
            self.gyro.iter_mut().for_each(|c| *c = 0.0);
            sys.forces[g].add_force(t, x, v, &mut self.gyro);
            for ((a, g), im) in self.a.iter_mut().zip(&self.gyro).zip(&sys.mass.inv_m) {
                *a -= im * g;
            }
        }
        Ok(())
    }

    /// The free rotation of the 3D body at offsets `(xo, vo)` over `h`.
    fn rotate(sys: &System, x: &mut [f64], v: &mut [f64], (xo, vo): (usize, usize), h: f64) {
        let j = [sys.mass.m[vo + 3], sys.mass.m[vo + 4], sys.mass.m[vo + 5]];
        let mut pi = Vector3::new(j[0] * v[vo + 3], j[1] * v[vo + 4], j[2] * v[vo + 5]);
        let mut q = quaternion(&x[xo + 3..xo + 7]);
        for (axis, s) in [(0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)] {
            let phi = s * h * pi[axis] / j[axis];
            let e = Vector3::ith(axis, 1.0);
            let turn = UnitQuaternion::from_scaled_axis(e * phi);
            pi = turn.inverse() * pi;
            q *= turn;
        }
        x[xo + 3..xo + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        for k in 0..3 {
            v[vo + 3 + k] = pi[k] / j[k];
        }
    }

    /// The drift: every coordinate but the 3D bodies' orientations by `x += h v` (their angular
    /// velocity is zeroed for the layout's advance), then their free rotations.
    fn drift(&mut self, sys: &System, x: &mut [f64], v: &mut [f64], h: f64) {
        // keep each body's angular velocity aside in `gyro` while the layout moves the rest
        for &(_, vo) in &self.bodies {
            for k in 3..6 {
                self.gyro[vo + k] = v[vo + k];
                v[vo + k] = 0.0;
            }
        }
        sys.layout.advance(x, v, h);
        for &b in &self.bodies {
            let vo = b.1;
            v[vo + 3..vo + 6].copy_from_slice(&self.gyro[vo + 3..vo + 6]);
            Self::rotate(sys, x, v, b, h);
        }
    }
}

impl Integrator for RigidSplitting {
    fn kind(&self) -> IntegratorKind {
        IntegratorKind::RigidSplitting
    }
    fn step(&mut self, sys: &System, s: &mut State, h: f64) -> Result<IntegratorStats, StepError> {
        self.kick(sys, s.t, &s.x, &mut s.v, 0.5 * h)?;
        self.drift(sys, &mut s.x, &mut s.v, h);
        let evals = if self.damped {
            self.implicit_kick(sys, s.t + h, &s.x, &mut s.v, 0.5 * h)?;
            1 + Self::SWEEPS
        } else {
            self.kick(sys, s.t + h, &s.x, &mut s.v, 0.5 * h)?;
            2
        };
        s.t += h;
        Ok(IntegratorStats {
            force_evals: evals,
            accepted_steps: 1,
            ..Default::default()
        })
    }
}
