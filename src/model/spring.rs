//! Damped springs: between two particles, or from a particle to a fixed anchor point.
//!
//! With `d = x_a - x_b` (or `x_a - anchor`), `l = |d|`, `u = d / l`, rest length `L`,
//! `v_rel = v_a - v_b` (or `v_a`) and `ldot = u . v_rel`:
//!
//! ```text
//! elastic part, E = ks/2 (l - L)^2:
//! L > 0:  C = l - L                     (one row)
//!         jac = [ u^T, -u^T ]
//!         d2C/dx_a2 = (I - u u^T) / l   (blocks [[H, -H], [-H, H]])
//! L = 0:  C = d                         (dim rows, a zero-length spring, Witkin 2001)
//!         jac = [ I, -I ],  E = ks/2 |d|^2,  elastic K = ks I  (smooth even when the points coincide)
//!
//! damping "along" (the default; Witkin 2001, for every L including 0):
//!         f_a = -ks (l - L) u - kd ldot u,   f_b = -f_a,   dfdv = -kd [[u u^T, -u u^T], ...]
//!         stiffness block  K = ks u u^T + (T / l) (I - u u^T),  dfdx = -[[K, -K], [-K, K]],
//!                          with the tension T = ks (l - L) + kd ldot
//!                          (for L = 0: K = ks I + (kd ldot / l) (I - u u^T))
//! damping "isotropic" (a separate option):
//!         f_a = -ks (l - L) u - kd v_rel,    dfdv = -kd [[I, -I], [-I, I]]
//!         K as above with T = ks (l - L)     (the damping has no position derivative)
//! projected:  K = ks u u^T + max(0, T / l) (I - u u^T)   (Baraff & Witkin 1998 clamp; the PSD
//!             projection of K, for L = 0 too)
//! Gauss-Newton (`Stiffness::GaussNewton`, L > 0):  K = ks u u^T   (the transverse term left out;
//!             Newton's recovery iteration after a watchdog step, see `integrate::newton`, where
//!             the tension `T` of the overshooting iterate is orders above the solution's; for
//!             L = 0 the projected block)
//! ```
//! `T / l` without damping is `ks (1 - L/l)`: `K` is then the exact Hessian of the energy. With
//! damping along the spring, the term `(kd ldot / l) (I - u u^T)` is the symmetric part of the
//! damping's position derivative, kept as for every condition (see soft.rs, which also names the
//! non-symmetric part left out). The transverse term `(1 - L/l)` is negative for a compressed
//! spring: that is the indefinite part that the projection clamps.
//!
//! Coincident points (`l = 0`): the direction is undefined and `u` is taken as zero. For `L > 0`
//! that means no force (every value stays finite). For `L = 0` the elastic force `-ks d` is zero
//! there anyway and `K = ks I`; with damping along the spring the damping force is zero at `l = 0`
//! exactly. No value at `l = 0` can make that damping continuous: it is bounded
//! (`|f| <= kd |v_rel|`) but its limit depends on the direction of approach (`-kd e (e . v_rel)` along
//! `d = l e`; `-kd v_rel` along the trajectory `d = t v_rel`), so the choice only matters on a set of
//! measure zero, a step that lands exactly on the anchor. Zero is the one choice that depends on the
//! positions alone (a condition's Jacobian cannot see the velocities), keeps `f = -dPsi/dv` with
//! `Psi = kd/2 ldot^2`, and dissipates. Near `l = 0` the transverse term `kd ldot / l` grows like
//! `1/l`, as the derivative does; where it would overflow it is dropped, as at `l = 0`.
//!
//! Source: Witkin, "Physically Based Modeling: Particle System Dynamics" (SIGGRAPH 2001 course), damped
//! springs; Baraff & Witkin, "Large Steps in Cloth Simulation" (SIGGRAPH 1998), section 5.

use super::condition::{Condition, NormTerm};
use super::Stiffness;

/// What a spring's damper acts on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Damping {
    /// the rate of change of the length `ldot = u . v_rel` (Witkin 2001), for every rest length
    #[default]
    Along,
    /// the whole relative velocity `v_rel`, for every rest length
    Isotropic,
}

impl Damping {
    /// The scene file's names, in declaration order.
    pub const NAMES: [&'static str; 2] = ["along", "isotropic"];

    /// The scene file's name.
    pub fn name(self) -> &'static str {
        match self {
            Damping::Along => "along",
            Damping::Isotropic => "isotropic",
        }
    }

    /// The mode named `name`, if any.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "along" => Some(Damping::Along),
            "isotropic" => Some(Damping::Isotropic),
            _ => None,
        }
    }
}

/// A spring condition between particles `a` and `b`, or from `a` to `anchor`.
#[derive(Clone, Debug)]
pub struct Spring {
    parts: [usize; 2],
    n_parts: usize,
    dim: usize,
    anchor: [f64; 3],
    /// rest length `L` (m), `>= 0`
    pub rest: f64,
    /// what the damper acts on (the element's `kd`)
    pub damping: Damping,
}

impl Spring {
    /// A spring between particles `a` and `b`, damped along its length.
    pub fn between(dim: usize, a: usize, b: usize, rest: f64) -> Self {
        Spring {
            parts: [a, b],
            n_parts: 2,
            dim,
            anchor: [0.0; 3],
            rest,
            damping: Damping::Along,
        }
    }
    /// A spring from particle `a` to a fixed point, damped along its length.
    pub fn anchored(dim: usize, a: usize, anchor: &[f64], rest: f64) -> Self {
        let mut p = [0.0; 3];
        p[..dim].copy_from_slice(&anchor[..dim]);
        Spring {
            parts: [a, a],
            n_parts: 1,
            dim,
            anchor: p,
            rest,
            damping: Damping::Along,
        }
    }
    /// The same spring with the damping `mode`.
    pub fn with_damping(mut self, mode: Damping) -> Self {
        self.damping = mode;
        self
    }

    /// `d = x_a - x_b` (or `x_a - anchor`) from the local coordinates.
    #[inline]
    fn d(&self, xl: &[f64]) -> [f64; 3] {
        let mut d = [0.0; 3];
        for k in 0..self.dim {
            let other = if self.n_parts == 2 {
                xl[self.dim + k]
            } else {
                self.anchor[k]
            };
            d[k] = xl[k] - other;
        }
        d
    }

    /// Writes the `dim x dim` block `B` into the stencil matrix as `[[B, -B], [-B, B]]` (or `B` alone
    /// for an anchored spring).
    #[inline]
    fn write_blocks(&self, blk: &[f64; 9], out: &mut [f64]) {
        let d = self.dim;
        let k = d * self.n_parts;
        for i in 0..d {
            for j in 0..d {
                let b = blk[i * 3 + j];
                out[i * k + j] = b;
                if self.n_parts == 2 {
                    out[i * k + d + j] = -b;
                    out[(d + i) * k + j] = -b;
                    out[(d + i) * k + d + j] = b;
                }
            }
        }
    }

    /// The rod geometry at the stencil positions `xl`: the length `l = |d|` and the direction
    /// `u = d / l` (zero at coincident points, `l = 0`). The distance limits of
    /// [`crate::contact`] measure their gaps with it.
    pub fn length_and_dir(&self, xl: &[f64]) -> (f64, [f64; 3]) {
        length_and_dir_of(self.d(xl))
    }
}

/// `(|d|, d / |d|)`, with the direction zero at `d = 0`.
#[inline]
fn length_and_dir_of(d: [f64; 3]) -> (f64, [f64; 3]) {
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if l > 0.0 {
        (l, [d[0] / l, d[1] / l, d[2] / l])
    } else {
        (0.0, [0.0; 3])
    }
}

impl Condition for Spring {
    /// `ks/2 (|d| - L)^2` (and `ks/2 |d|^2` for `L = 0`), `d = x_a - x_b` or `x_a - anchor`:
    /// one term with weights `(1, -1)` (or `1` and the offset `-anchor`), radius `L`.
    fn norm_terms(&self, out: &mut [NormTerm; 2]) -> usize {
        let mut t = NormTerm {
            rest: self.rest,
            scale: 1.0,
            ..NormTerm::default()
        };
        t.weights[0] = 1.0;
        if self.n_parts == 2 {
            t.weights[1] = -1.0;
        } else {
            for k in 0..self.dim {
                t.offset[k] = -self.anchor[k];
            }
        }
        out[0] = t;
        1
    }
    fn rows(&self) -> usize {
        if self.rest > 0.0 {
            1
        } else {
            self.dim
        }
    }
    fn particles(&self) -> &[usize] {
        &self.parts[..self.n_parts]
    }

    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let dim = self.dim;
        let k = dim * self.n_parts;
        if self.rest > 0.0 {
            let (l, u) = self.length_and_dir(xl);
            c[0] = l - self.rest;
            for a in 0..dim {
                jac[a] = u[a];
                if self.n_parts == 2 {
                    jac[dim + a] = -u[a];
                }
            }
        } else {
            let d = self.d(xl);
            jac[..dim * k].iter_mut().for_each(|j| *j = 0.0);
            for r in 0..dim {
                c[r] = d[r];
                jac[r * k + r] = 1.0;
                if self.n_parts == 2 {
                    jac[r * k + dim + r] = -1.0;
                }
            }
        }
    }

    fn hessian(&self, xl: &[f64], row: usize, out: &mut [f64]) {
        let _ = row;
        let k = self.dim * self.n_parts;
        out[..k * k].iter_mut().for_each(|o| *o = 0.0);
        if self.rest > 0.0 {
            let (l, u) = self.length_and_dir(xl);
            if l == 0.0 {
                return;
            }
            let mut blk = [0.0; 9];
            for i in 0..self.dim {
                for j in 0..self.dim {
                    let id = if i == j { 1.0 } else { 0.0 };
                    blk[i * 3 + j] = (id - u[i] * u[j]) / l;
                }
            }
            self.write_blocks(&blk, out);
        }
    }

    fn pair_stiffness(
        &self,
        xl: &[f64],
        s: &[f64],
        sd: &[f64],
        ks: f64,
        mode: Stiffness,
        out: &mut [f64; 9],
    ) -> bool {
        self.stiffness_block(xl, s, sd, ks, mode, out);
        true
    }

    /// `f_a = -ks (l - L) u - kd ldot u` (along) or `-ks (l - L) u - kd v_rel` (isotropic), with
    /// `-ks d` for the elastic part of a zero-length spring: the module's force, in closed form.
    fn pair_force(&self, xl: &[f64], vl: &[f64], ks: f64, kd: f64, out: &mut [f64; 3]) -> bool {
        let dim = self.dim;
        let d = self.d(xl);
        let (l, u) = length_and_dir_of(d);
        let mut vrel = [0.0; 3];
        if kd != 0.0 {
            for (a, r) in vrel.iter_mut().enumerate().take(dim) {
                *r = if self.n_parts == 2 {
                    vl[a] - vl[dim + a]
                } else {
                    vl[a]
                };
            }
        }
        // f_a = -(elastic + along) u - iso: the terms of the damping mode, the others zero
        let (along, iso) = match self.damping {
            Damping::Along => (kd * (u[0] * vrel[0] + u[1] * vrel[1] + u[2] * vrel[2]), 0.0),
            Damping::Isotropic => (0.0, kd),
        };
        let (tension, spring_d) = if self.rest > 0.0 {
            (ks * (l - self.rest), 0.0)
        } else {
            (0.0, ks)
        };
        for a in 0..3 {
            out[a] = -(tension + along) * u[a] - spring_d * d[a] - iso * vrel[a];
        }
        true
    }

    /// Own damping rows where the damping is not along the rows `C`: `[u^T, -u^T]` for a
    /// zero-length spring damped along itself (`u = 0` at `l = 0`), `[I, -I]` for a spring of
    /// positive rest length damped isotropically.
    fn damping_rows(&self, xl: &[f64], out: &mut [f64]) -> Option<usize> {
        let dim = self.dim;
        let k = dim * self.n_parts;
        let other = if self.n_parts == 2 { -1.0 } else { 0.0 };
        match (self.damping, self.rest > 0.0) {
            (Damping::Along, true) | (Damping::Isotropic, false) => None,
            (Damping::Along, false) => {
                let (_, u) = self.length_and_dir(xl);
                for a in 0..dim {
                    out[a] = u[a];
                    if self.n_parts == 2 {
                        out[dim + a] = -u[a];
                    }
                }
                Some(1)
            }
            (Damping::Isotropic, true) => {
                out[..dim * k].iter_mut().for_each(|o| *o = 0.0);
                for r in 0..dim {
                    out[r * k + r] = 1.0;
                    if self.n_parts == 2 {
                        out[r * k + dim + r] = other;
                    }
                }
                Some(dim)
            }
        }
    }
}

impl Spring {
    /// The block `K = ks u u^T + (T / l) (I - u u^T)` (clamped `max(0, T / l)` when projected,
    /// left out (`ks u u^T`) in [`Stiffness::GaussNewton`])
    /// with the tension `T = s[0]` for a positive rest length; `ks I + (sd[0] / l) (I - u u^T)`
    /// for a zero rest length (`sd[0] = kd ldot` when damped along the spring, else nothing:
    /// `ks I`), clamped to `ks I + max(-ks, sd[0] / l) (I - u u^T)`, the same clamp of `T / l`.
    fn stiffness_block(
        &self,
        xl: &[f64],
        s: &[f64],
        sd: &[f64],
        ks: f64,
        mode: Stiffness,
        blk: &mut [f64; 9],
    ) {
        *blk = [0.0; 9];
        let (l, u) = self.length_and_dir(xl);
        // the transverse term over the length; dropped at l = 0 and where it overflows
        let over_l = |t: f64| {
            let r = if l > 0.0 { t / l } else { 0.0 };
            if r.is_finite() {
                r
            } else {
                0.0
            }
        };
        if self.rest > 0.0 {
            // transverse stiffness: the tension over the length, clamped at zero when projected,
            // left out for Gauss-Newton
            // (s = ks (l - L), plus kd ldot when damped along; without damping ks (1 - L/l))
            let t = over_l(s[0]);
            let tr = match mode {
                Stiffness::Exact => t,
                Stiffness::Projected => t.max(0.0),
                Stiffness::GaussNewton => 0.0,
            };
            for i in 0..self.dim {
                for j in 0..self.dim {
                    let id = if i == j { 1.0 } else { 0.0 };
                    blk[i * 3 + j] = ks * u[i] * u[j] + tr * (id - u[i] * u[j]);
                }
            }
        } else {
            for i in 0..self.dim {
                blk[i * 3 + i] = ks;
            }
            let g = sd.first().map_or(0.0, |&t| over_l(t));
            let g = if mode.is_projected() { g.max(-ks) } else { g };
            if g != 0.0 {
                for i in 0..self.dim {
                    for j in 0..self.dim {
                        let id = if i == j { 1.0 } else { 0.0 };
                        blk[i * 3 + j] += g * (id - u[i] * u[j]);
                    }
                }
            }
        }
    }
}
