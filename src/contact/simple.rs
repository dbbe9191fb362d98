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

use super::{ContactSet, Penetration, Row};
use crate::system::System;

/// The simple response with its scratch.
#[derive(Default)]
pub struct SimpleResponse {
    rows: Vec<Row>,
}

impl SimpleResponse {
    /// Resolves the step from `(x0, v0)` that produced `(x, v)` over `h`; returns the active rows.
    pub fn resolve(
        &mut self,
        sys: &System,
        x0: &[f64],
        v0: &[f64],
        x: &mut [f64],
        v: &mut [f64],
        h: f64,
    ) -> usize {
        let set: &ContactSet = &sys.contacts;
        let inv_m = &sys.mass.inv_m;
        let d = set.dim;
        set.active(x, inv_m, 0.0, &mut self.rows);
        for i in 0..self.rows.len() {
            let src = self.rows[i].source;
            let row = set.row(src, x);
            if row.phi >= 0.0 {
                continue;
            }
            if set.settings.penetration == Penetration::Interpolate {
                // bisection on s in [0, 1] for phi(x0 + s (x - x0)) = 0 over the row's particles
                let parts: Vec<usize> = row.parts[..row.np].to_vec();
                let mut xs = x.to_vec();
                let at = |s: f64, xs: &mut Vec<f64>| {
                    for &p in &parts {
                        for k in 0..d {
                            let g = p * d + k;
                            xs[g] = x0[g] + s * (x[g] - x0[g]);
                        }
                    }
                    set.row(src, xs).phi
                };
                if at(0.0, &mut xs) >= 0.0 {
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
                    let hit = set.row(src, &xs);
                    reflect(set, &hit, inv_m, v0, v);
                    // finish the step from the impact point with the reflected velocity
                    for &p in &parts {
                        for k in 0..d {
                            let g = p * d + k;
                            x[g] = xs[g] + (1.0 - lo) * h * v[g];
                        }
                    }
                    let after = set.row(src, x);
                    if after.phi < 0.0 {
                        push(set, &after, inv_m, x);
                    }
                    continue;
                }
            }
            push(set, &row, inv_m, x);
            let row = set.row(src, x);
            reflect(set, &row, inv_m, v0, v);
        }
        self.rows.len()
    }
}

fn push(set: &ContactSet, row: &Row, inv_m: &[f64], x: &mut [f64]) {
    let k = set.jwj(row, inv_m);
    if k > 0.0 {
        set.add_wjt(row, inv_m, -row.phi / k, x);
    }
}

fn reflect(set: &ContactSet, row: &Row, inv_m: &[f64], v0: &[f64], v: &mut [f64]) {
    let (vn, vn0) = (set.jn(row, v), set.jn(row, v0));
    if vn >= 0.0 {
        return;
    }
    let impact = -vn0 > (vn - vn0).abs();
    let e = if impact { row.e } else { 0.0 };
    let k = set.jwj(row, inv_m);
    if k > 0.0 {
        set.add_wjt(row, inv_m, -(1.0 + e) * vn / k, v);
    }
}
