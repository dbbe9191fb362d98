//! The simple collision response of the course: for each penetrating row, reflect the normal
//! velocity with restitution and leave the tangential velocity unchanged,
//!
//! ```text
//! vn = J_n v < 0:   v += -(1 + e) vn W J_n^T / (J_n W J_n^T)      (vn -> -e vn)
//! ```
//! and repair the position, either by pushing the particle back to the surface along the normal
//! (`penetration = "push"`), or by going back along the step to the impact time `s h`
//! (`phi(x0 + s (x1 - x0)) = 0`, found by bisection), reflecting there, and finishing the step with
//! the reflected velocity (`penetration = "interpolate"`). The same impact test as the QP's keeps a
//! resting particle from bouncing (a row that is not an impact gets `e = 0`). Rows are treated one
//! at a time (no coupling between simultaneous contacts) and there is no friction.

use super::{ContactRow, ContactSet, Penetration, Source};
use crate::state::{Layout, Mass, ParticleCoords};

/// The most stencil coordinates of a row (two particles in 3D).
const K: usize = 6;

/// The simple response with its scratch.
#[derive(Default)]
pub struct SimpleResponse {
    rows: Vec<ContactRow>,
    body_rows: Vec<super::BodyRow>,
}

impl SimpleResponse {
    /// Resolves the contacts of `set` after the step from `(x0, v0)` that produced `(x, v)` over
    /// `h`; returns the number of active rows.
    #[allow(clippy::too_many_arguments)]
    pub fn resolve(
        &mut self,
        set: &ContactSet,
        layout: &Layout,
        mass: &Mass,
        x0: &[f64],
        v0: &[f64],
        x: &mut [f64],
        v: &mut [f64],
        h: f64,
    ) -> usize {
        let coords = layout.particle_coords();
        let inv_m = &mass.inv_m;
        set.active(layout, x, 0.0, &mut self.rows);
        for i in 0..self.rows.len() {
            let src = self.rows[i].source;
            let row = set.row(coords, src, x);
            if row.phi >= 0.0 {
                continue;
            }
            if set.settings.penetration == Penetration::Interpolate
                && interpolate(set, coords, inv_m, &row, x0, v0, x, v, h)
            {
                continue;
            }
            row.push(inv_m, x);
            let row = set.row(coords, src, x);
            reflect(&row, inv_m, v0, v);
        }
        let mut n = self.rows.len();
        if set.has_body_contacts() {
            n += super::body_simple::resolve(set, layout, mass, v0, x, v, &mut self.body_rows);
        }
        n
    }
}

/// Goes back along the step to the impact time `s h` of the penetrating `row`
/// (`phi(x0 + s (x - x0)) = 0` over the row's particles, by bisection), reflects there and
/// finishes the step with the reflected velocity. Returns false (nothing done) when the row
/// already penetrated at the step's start.
#[allow(clippy::too_many_arguments)]
fn interpolate(
    set: &ContactSet,
    coords: ParticleCoords,
    inv_m: &[f64],
    row: &ContactRow,
    x0: &[f64],
    v0: &[f64],
    x: &mut [f64],
    v: &mut [f64],
    h: f64,
) -> bool {
    let src: Source = row.source;
    let parts = &row.parts[..row.np];
    let (mut a, mut b, mut xs) = ([0.0; K], [0.0; K], [0.0; K]);
    let k = coords.gather_x(parts, x0, &mut a);
    coords.gather_x(parts, x, &mut b);
    // the row's stencil at s along the step
    let at = |s: f64, xs: &mut [f64; K]| {
        for j in 0..k {
            xs[j] = a[j] + s * (b[j] - a[j]);
        }
        set.row_at(coords, src, &xs[..k]).phi
    };
    if at(0.0, &mut xs) < 0.0 {
        return false;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if at(mid, &mut xs) >= 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    at(lo, &mut xs);
    let hit = set.row_at(coords, src, &xs[..k]);
    reflect(&hit, inv_m, v0, v);
    // finish the step from the impact point with the reflected velocity
    let d = coords.dim();
    for (i, &p) in parts.iter().enumerate() {
        for c in 0..d {
            x[coords.x_dof(p, c)] = xs[i * d + c] + (1.0 - lo) * h * v[coords.v_dof(p, c)];
        }
    }
    let after = set.row(coords, src, x);
    if after.phi < 0.0 {
        after.push(inv_m, x);
    }
    true
}

/// Reflects the normal velocity of `row` with restitution (`e = 0` when the row is not an
/// impact), leaving the tangential velocity as it is.
fn reflect(row: &ContactRow, inv_m: &[f64], v0: &[f64], v: &mut [f64]) {
    let (vn, vn0) = (row.jn(v), row.jn(v0));
    if vn >= 0.0 {
        return;
    }
    let impact = -vn0 > (vn - vn0).abs();
    let e = if impact { row.e } else { 0.0 };
    let k = row.jwj(inv_m);
    if k > 0.0 {
        row.add_wjt_v(inv_m, -(1.0 + e) * vn / k, v);
    }
}
