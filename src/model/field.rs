//! Vector fields acting on every moving particle, depending on position and optionally time.
//!
//! Wind and vortex are velocity fields `w(x, t)` that drag particles along with coefficient `kd`
//! (N s/m); the attractor is a force field with a potential (Witkin 2001, "Particle System Dynamics",
//! force fields).
//!
//! ```text
//! wind:      w(t) = w0 (1 + gust sin(2 pi freq t))              f = kd (w - v)
//!            dfdx = 0,  dfdv = -kd I
//! vortex:    r = x - c,  r_perp = r - (a.r) a,  rho2 = |r_perp|^2 + core^2
//!            w(x) = s (a x r) / rho2                            f = kd (w - v)
//!            dw/dx = s [ S / rho2 - 2 (S r) r_perp^T / rho2^2 ],  S = [a]_x (in 2D, S = R90)
//!            dfdx = kd dw/dx (not symmetric),  dfdv = -kd I
//!            far from the axis the circulation is 2 pi s (m^2/s); the core radius keeps it finite
//! attractor: r = x - c,  rho2 = |r|^2 + eps^2
//!            f = -m s r / rho2^(3/2),   E = -m s / rho2^(1/2)   (s in m^3/s^2; s < 0 repels)
//!            dfdx = -m s [ I / rho2^(3/2) - 3 r r^T / rho2^(5/2) ]
//! ```
//! With `--stiffness projected`, `-dfdx` is replaced by the PSD projection of its symmetric part.

use super::{project_psd, Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness};
use crate::state::ParticleCoords;

/// The shape of a field.
#[derive(Clone, Debug)]
pub enum FieldKind {
    /// uniform wind of velocity `velocity` (m/s), optionally gusting
    Wind {
        /// mean wind velocity (m/s)
        velocity: [f64; 3],
        /// relative gust amplitude
        gust: f64,
        /// gust frequency (Hz)
        frequency: f64,
    },
    /// swirl around an axis through `centre`
    Vortex {
        /// a point on the axis (m)
        centre: [f64; 3],
        /// unit axis (ignored in 2D, where the axis is out of the plane)
        axis: [f64; 3],
        /// strength `s` (m^2/s)
        strength: f64,
        /// core radius (m), > 0
        core: f64,
    },
    /// point attractor (strength > 0) or repeller (strength < 0)
    Attractor {
        /// the point (m)
        centre: [f64; 3],
        /// `s` (m^3/s^2)
        strength: f64,
        /// softening length (m), > 0
        eps: f64,
    },
}

/// A field acting on the moving particles.
pub struct Field {
    dim: usize,
    coords: ParticleCoords,
    kind: FieldKind,
    /// drag coefficient towards the field velocity (wind, vortex), N s/m
    kd: f64,
    moving: Vec<(usize, f64)>,
    name: String,
    /// the active flags of a scene with emitters
    activity: Option<std::sync::Arc<crate::particles::Activity>>,
}

impl Field {
    /// A field of `kind` on the moving particles of masses `m`.
    pub fn new(dim: usize, kind: FieldKind, kd: f64, m: &[f64], fixed: &[bool]) -> Self {
        let name = match kind {
            FieldKind::Wind { .. } => "wind",
            FieldKind::Vortex { .. } => "vortex",
            FieldKind::Attractor { .. } => "attractor",
        };
        Field {
            dim,
            coords: ParticleCoords::new(dim),
            kind,
            kd,
            moving: (0..m.len()).filter(|&p| !fixed[p]).map(|p| (p, m[p])).collect(),
            name: name.to_string(),
            activity: None,
        }
    }

    /// `S r` for the vortex (3D: a x r; 2D: R90 r) and the matrix `S`.
    fn skew(&self, axis: &[f64; 3], r: &[f64; 3]) -> ([f64; 3], [f64; 9]) {
        if self.dim == 2 {
            ([-r[1], r[0], 0.0], [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        } else {
            let a = axis;
            (
                [
                    a[1] * r[2] - a[2] * r[1],
                    a[2] * r[0] - a[0] * r[2],
                    a[0] * r[1] - a[1] * r[0],
                ],
                [0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0],
            )
        }
    }

    fn rel(&self, x: &[f64], p: usize, c: &[f64; 3]) -> [f64; 3] {
        let mut r = [0.0; 3];
        for k in 0..self.dim {
            r[k] = x[self.coords.x_dof(p, k)] - c[k];
        }
        r
    }

    fn vortex_parts(&self, axis: &[f64; 3], core: f64, r: &[f64; 3]) -> ([f64; 3], [f64; 3], f64, [f64; 9]) {
        let (sr, s) = self.skew(axis, r);
        let mut rp = *r;
        if self.dim == 3 {
            let ar = axis[0] * r[0] + axis[1] * r[1] + axis[2] * r[2];
            for k in 0..3 {
                rp[k] -= ar * axis[k];
            }
        }
        let rho2 = rp.iter().map(|a| a * a).sum::<f64>() + core * core;
        (sr, rp, rho2, s)
    }
}

/// The wind's gust factor at time `t`: `1 + gust sin(2 pi frequency t)`.
fn gust_factor(gust: f64, frequency: f64, t: f64) -> f64 {
    1.0 + gust * (2.0 * std::f64::consts::PI * frequency * t).sin()
}

impl Force for Field {
    fn name(&self) -> &str {
        &self.name
    }
    /// One element per moving particle. Wind and vortex depend on the velocity, the attractor does
    /// not. The vortex's `w(x)` is not a gradient field: not variational, and its exact `dfdx` is
    /// not symmetric (its projection is).
    fn declared(&self) -> ForceDecl {
        let vortex = matches!(self.kind, FieldKind::Vortex { .. });
        ForceDecl {
            elements: self.moving.len(),
            variational: !vortex,
            velocity_dependent: !matches!(self.kind, FieldKind::Attractor { .. }),
            symmetric_exact: !vortex,
            symmetric_projected: true,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn add_force(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        let d = self.dim;
        match &self.kind {
            FieldKind::Wind {
                velocity,
                gust,
                frequency,
            } => {
                let s = gust_factor(*gust, *frequency, t);
                for &(p, _) in &self.moving {
                    for k in 0..d {
                        let i = self.coords.v_dof(p, k);
                        f[i] += self.kd * (velocity[k] * s - v[i]);
                    }
                }
            }
            FieldKind::Vortex {
                centre,
                axis,
                strength,
                core,
            } => {
                for &(p, _) in &self.moving {
                    let r = self.rel(x, p, centre);
                    let (sr, _, rho2, _) = self.vortex_parts(axis, *core, &r);
                    for k in 0..d {
                        let i = self.coords.v_dof(p, k);
                        f[i] += self.kd * (strength * sr[k] / rho2 - v[i]);
                    }
                }
            }
            FieldKind::Attractor {
                centre,
                strength,
                eps,
            } => {
                for &(p, m) in &self.moving {
                    let r = self.rel(x, p, centre);
                    let rho2 = r.iter().map(|a| a * a).sum::<f64>() + eps * eps;
                    let s = m * strength / (rho2 * rho2.sqrt());
                    for k in 0..d {
                        f[self.coords.v_dof(p, k)] -= s * r[k];
                    }
                }
            }
        }
    }

    fn attach_activity(&mut self, activity: &std::sync::Arc<crate::particles::Activity>) {
        self.activity = Some(activity.clone());
    }

    fn potential(&self, x: &[f64]) -> Option<f64> {
        match &self.kind {
            FieldKind::Attractor {
                centre,
                strength,
                eps,
            } => {
                let mut e = 0.0;
                let on = crate::particles::ActiveView::of(self.activity.as_deref());
                for &(p, m) in self.moving.iter().filter(|(p, _)| on.on(*p)) {
                    let r = self.rel(x, p, centre);
                    let rho2 = r.iter().map(|a| a * a).sum::<f64>() + eps * eps;
                    e -= m * strength / rho2.sqrt();
                }
                Some(e)
            }
            _ => None,
        }
    }

    /// Wind: `Psi = kd/2 |v - w(t)|^2`; the vortex's `w(x)` makes it non-variational (`None`); the
    /// attractor does not depend on velocity (`Some(0)`).
    fn dissipation(&self, t: f64, _x: &[f64], v: &[f64]) -> Option<f64> {
        let d = self.dim;
        match &self.kind {
            FieldKind::Wind {
                velocity,
                gust,
                frequency,
            } => {
                let s = gust_factor(*gust, *frequency, t);
                let mut psi = 0.0;
                let on = crate::particles::ActiveView::of(self.activity.as_deref());
                for &(p, _) in self.moving.iter().filter(|(p, _)| on.on(*p)) {
                    for k in 0..d {
                        psi += 0.5 * self.kd * (v[self.coords.v_dof(p, k)] - velocity[k] * s).powi(2);
                    }
                }
                Some(psi)
            }
            FieldKind::Vortex { .. } => None,
            FieldKind::Attractor { .. } => Some(0.0),
        }
    }

    fn energy_scale(&self, _x: &[f64]) -> f64 {
        let mass: f64 = self.moving.iter().map(|(_, m)| m).sum();
        match &self.kind {
            FieldKind::Wind { velocity, gust, .. } => {
                let w2 = velocity.iter().map(|a| a * a).sum::<f64>() * (1.0 + gust.abs()).powi(2);
                0.5 * mass * w2
            }
            FieldKind::Vortex { strength, core, .. } => 0.5 * mass * (strength / (2.0 * core)).powi(2),
            FieldKind::Attractor { strength, eps, .. } => mass * strength.abs() / eps,
        }
    }
}

impl ForceJacobian for Field {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        let mut dofs = [0usize; 3];
        for (p, _) in &self.moving {
            let d = self.coords.stencil_dofs(core::slice::from_ref(p), &mut dofs);
            block(&dofs[..d]);
        }
    }

    fn add_blocks(&self, _t: f64, x: &[f64], _v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        let d = self.dim;
        let mut dofs = [0usize; 3];
        let mut kv = [0.0; 9];
        for k in 0..d {
            kv[k * d + k] = -self.kd;
        }
        for &(p, m) in &self.moving {
            self.coords.stencil_dofs(&[p], &mut dofs);
            let mut kx = [0.0; 9];
            let dfdv = match self.kind {
                FieldKind::Attractor { .. } => None,
                _ => Some(&kv[..d * d]),
            };
            let dfdx = match &self.kind {
                FieldKind::Wind { .. } => None,
                FieldKind::Vortex {
                    centre,
                    axis,
                    strength,
                    core,
                } => {
                    let r = self.rel(x, p, centre);
                    let (sr, rp, rho2, s) = self.vortex_parts(axis, *core, &r);
                    for i in 0..d {
                        for j in 0..d {
                            kx[i * d + j] = self.kd
                                * strength
                                * (s[i * 3 + j] / rho2 - 2.0 * sr[i] * rp[j] / (rho2 * rho2));
                        }
                    }
                    Some(&mut kx)
                }
                FieldKind::Attractor {
                    centre,
                    strength,
                    eps,
                } => {
                    let r = self.rel(x, p, centre);
                    let rho2 = r.iter().map(|a| a * a).sum::<f64>() + eps * eps;
                    let a = m * strength / (rho2 * rho2.sqrt());
                    for i in 0..d {
                        for j in 0..d {
                            let id = if i == j { 1.0 } else { 0.0 };
                            kx[i * d + j] = -a * (id - 3.0 * r[i] * r[j] / rho2);
                        }
                    }
                    Some(&mut kx)
                }
            };
            let dfdx = dfdx.map(|kx| {
                if mode.is_projected() {
                    // -dfdx -> PSD(sym(-dfdx)) -> dfdx
                    kx[..d * d].iter_mut().for_each(|a| *a = -*a);
                    project_psd(&mut kx[..d * d], d);
                    kx[..d * d].iter_mut().for_each(|a| *a = -*a);
                }
                &kx[..d * d]
            });
            sink.add_block(&dofs[..d], dfdx, dfdv);
        }
    }
}

super::derived_accessors!([] Field);
