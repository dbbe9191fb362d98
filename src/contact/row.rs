//! Contact rows: the gap conditions ([`ObstacleGap`], [`LimitGap`]) evaluated at a state, with
//! their particles, friction tangents and the products the resolutions need.
//!
//! A row holds `phi` and `J_n` from [`Condition::eval`] on the condition's stencil, gathered through
//! [`ParticleCoords`]; `J_n w`, `J_n W J_n^T` and `W J_n^T s` read and write the particles'
//! coordinates through the same [`ParticleCoords`]. The active rows are those with `phi < margin`
//! whose condition moves at least one free particle ([`Layout::is_fixed`]).

use super::limit::LimitGap;
use super::obstacle::ObstacleGap;
use super::ContactSet;
use crate::model::Condition;
use crate::state::{BodyKind, Layout, Mass, ParticleCoords};

/// The most stencil coordinates of a contact row (two particles in 3D).
const ROW_K: usize = 6;

/// Where a contact row comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// obstacle `o` and particle `p`
    Obstacle(usize, usize),
    /// limit `l`: `false` for `min`, `true` for `max`
    Limit(usize, bool),
}

/// One contact row: the gap, its normal Jacobian, and the tangent directions for friction.
#[derive(Clone, Copy, Debug)]
pub struct ContactRow {
    /// where it comes from
    pub source: Source,
    /// particles (the condition's stencil; `parts[1]` repeats `parts[0]` for one particle)
    pub parts: [usize; 2],
    /// number of particles (1 or 2)
    pub np: usize,
    /// `J_n`, `dim` numbers per particle
    pub jac: [f64; ROW_K],
    /// tangent directions (obstacles only), `dim - 1` of them
    pub tangents: [[f64; 3]; 2],
    /// gap (m)
    pub phi: f64,
    /// restitution
    pub e: f64,
    /// friction
    pub mu: f64,
    coords: ParticleCoords,
}

/// Two (2D: one) unit tangents orthogonal to the unit normal `n`.
pub(super) fn tangents_of(n: &[f64; 3], dim: usize) -> [[f64; 3]; 2] {
    if dim == 2 {
        return [[-n[1], n[0], 0.0], [0.0; 3]];
    }
    let e = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let d = e[0] * n[0] + e[1] * n[1] + e[2] * n[2];
    let t = [e[0] - d * n[0], e[1] - d * n[1], e[2] - d * n[2]];
    let l = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
    let t1 = [t[0] / l, t[1] / l, t[2] / l];
    let t2 = [
        n[1] * t1[2] - n[2] * t1[1],
        n[2] * t1[0] - n[0] * t1[2],
        n[0] * t1[1] - n[1] * t1[0],
    ];
    [t1, t2]
}

/// The number of particles of `layout` (they come first).
#[inline]
pub(crate) fn n_particles(layout: &Layout) -> usize {
    (0..layout.n_bodies())
        .take_while(|&b| layout.kind(b) == BodyKind::Particle)
        .count()
}

impl ContactRow {
    /// A row of `source` from `cond`, whose stencil positions `gather` writes (given the
    /// condition's particles).
    #[inline]
    fn of<C: Condition>(
        source: Source,
        cond: &C,
        coords: ParticleCoords,
        gather: impl FnOnce(&[usize], &mut [f64]),
    ) -> Self {
        let parts = cond.particles();
        let mut row = ContactRow {
            source,
            parts: [parts[0]; 2],
            np: parts.len(),
            jac: [0.0; ROW_K],
            tangents: [[0.0; 3]; 2],
            phi: 0.0,
            e: 0.0,
            mu: 0.0,
            coords,
        };
        row.parts[..parts.len()].copy_from_slice(parts);
        let k = parts.len() * coords.dim();
        let mut xl = [0.0; ROW_K];
        gather(parts, &mut xl[..k]);
        let mut c = [0.0];
        cond.eval(&xl[..k], &mut c, &mut row.jac[..k]);
        row.phi = c[0];
        row
    }

    /// Whether the row carries friction (an obstacle with `mu > 0`).
    #[inline]
    pub fn has_friction(&self) -> bool {
        self.mu > 0.0 && matches!(self.source, Source::Obstacle(..))
    }

    /// `J_n w` (`w` shaped like `v`).
    #[inline]
    pub fn jn(&self, w: &[f64]) -> f64 {
        let d = self.coords.dim();
        let mut s = 0.0;
        for i in 0..self.np {
            for k in 0..d {
                s += self.jac[i * d + k] * w[self.coords.v_dof(self.parts[i], k)];
            }
        }
        s
    }

    /// `J_n W J_n^T`.
    #[inline]
    pub fn jwj(&self, inv_m: &[f64]) -> f64 {
        let d = self.coords.dim();
        let mut s = 0.0;
        for i in 0..self.np {
            for k in 0..d {
                s += self.jac[i * d + k].powi(2) * inv_m[self.coords.v_dof(self.parts[i], k)];
            }
        }
        s
    }

    /// `v += W J_n^T s` (a velocity change).
    #[inline]
    pub fn add_wjt_v(&self, inv_m: &[f64], s: f64, v: &mut [f64]) {
        let d = self.coords.dim();
        for i in 0..self.np {
            for k in 0..d {
                let g = self.coords.v_dof(self.parts[i], k);
                v[g] += inv_m[g] * self.jac[i * d + k] * s;
            }
        }
    }

    /// `x += W J_n^T s` (a position change, along the same direction).
    #[inline]
    pub fn add_wjt_x(&self, inv_m: &[f64], s: f64, x: &mut [f64]) {
        let d = self.coords.dim();
        for i in 0..self.np {
            let p = self.parts[i];
            for k in 0..d {
                x[self.coords.x_dof(p, k)] += inv_m[self.coords.v_dof(p, k)] * self.jac[i * d + k] * s;
            }
        }
    }

    /// Moves the positions out of the gap, `x += W J_n^T (-phi / J_n W J_n^T)` (nothing when no
    /// particle of the row can move).
    #[inline]
    pub fn push(&self, inv_m: &[f64], x: &mut [f64]) {
        let k = self.jwj(inv_m);
        if k > 0.0 {
            self.add_wjt_x(inv_m, -self.phi / k, x);
        }
    }
}

impl ContactSet {
    /// The row from `source` at positions `x`.
    pub fn row(&self, coords: ParticleCoords, source: Source, x: &[f64]) -> ContactRow {
        self.row_with(coords, source, |parts, xl| {
            coords.gather_x(parts, x, xl);
        })
    }

    /// The row from `source` at its stencil positions `xl` (the row's particles `parts[..np]` in
    /// order, `dim` coordinates each).
    pub fn row_at(&self, coords: ParticleCoords, source: Source, xl: &[f64]) -> ContactRow {
        self.row_with(coords, source, |_, out| out.copy_from_slice(&xl[..out.len()]))
    }

    /// The row from `source`, its condition's stencil positions written by `gather`.
    #[inline]
    fn row_with(
        &self,
        coords: ParticleCoords,
        source: Source,
        gather: impl FnOnce(&[usize], &mut [f64]),
    ) -> ContactRow {
        let d = coords.dim();
        match source {
            Source::Obstacle(o, p) => {
                let ob = &self.obstacles[o];
                let gap = ObstacleGap::new(d, &ob.shape, p);
                let mut row = ContactRow::of(source, &gap, coords, gather);
                row.e = ob.restitution;
                row.mu = ob.friction;
                let mut n = [0.0; 3];
                n[..d].copy_from_slice(&row.jac[..d]);
                row.tangents = tangents_of(&n, d);
                row
            }
            Source::Limit(l, upper) => {
                let lim = &self.limits[l];
                let mut row = ContactRow::of(source, &LimitGap::new(d, lim, upper), coords, gather);
                row.e = lim.restitution;
                row
            }
        }
    }

    /// Every row whose gap at `x` is below `margin`, for the free particles of `layout`.
    pub fn active(&self, layout: &Layout, x: &[f64], margin: f64, out: &mut Vec<ContactRow>) {
        out.clear();
        let coords = layout.particle_coords();
        let n = n_particles(layout);
        let on = crate::particles::ActiveView::of(self.activity.as_deref());
        for o in 0..self.obstacles.len() {
            for p in 0..n {
                if layout.is_fixed(p) || !on.on(p) {
                    continue;
                }
                let row = self.row(coords, Source::Obstacle(o, p), x);
                if row.phi < margin {
                    out.push(row);
                }
            }
        }
        for (l, lim) in self.limits.iter().enumerate() {
            let moving = lim.parts[..lim.n_parts].iter().any(|&p| !layout.is_fixed(p));
            if !moving {
                continue;
            }
            for upper in [false, true] {
                if (upper && lim.max.is_none()) || (!upper && lim.min.is_none()) {
                    continue;
                }
                let row = self.row(coords, Source::Limit(l, upper), x);
                if row.phi < margin {
                    out.push(row);
                }
            }
        }
    }

    /// The deepest penetration `max(0, -phi)` over all rows at `x` (m).
    pub fn max_penetration(&self, layout: &Layout, x: &[f64], buf: &mut Vec<ContactRow>) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        self.active(layout, x, 0.0, buf);
        let particles = buf.iter().fold(0.0f64, |m, r| m.max(-r.phi));
        particles.max(self.body_max_penetration(layout, x))
    }

    /// Pushes the positions out of every penetrating row (`phi < 0`) along `W J_n^T`, by
    /// Gauss-Seidel sweeps (at most `sweeps`), re-evaluating each row. Returns the remaining
    /// deepest penetration.
    pub fn push_out(
        &self,
        layout: &Layout,
        mass: &Mass,
        rows: &[ContactRow],
        x: &mut [f64],
        sweeps: usize,
    ) -> f64 {
        let coords = layout.particle_coords();
        let mut worst = 0.0f64;
        for _ in 0..sweeps {
            worst = 0.0;
            for r in rows {
                let row = self.row(coords, r.source, x);
                if row.phi >= 0.0 {
                    continue;
                }
                worst = worst.max(-row.phi);
                row.push(&mass.inv_m, x);
            }
            if worst == 0.0 {
                break;
            }
        }
        worst
    }
}
