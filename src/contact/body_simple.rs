//! The simple response on body rows: for each penetrating row, push the bodies out along
//! `W J_n^T` and apply the course's collision impulse,
//!
//! ```text
//! vn = J_n v < 0:   v += W J_n^T I,   I = -(1 + e) vn / (J_n W J_n^T)
//! ```
//! For a body on a fixed surface `J_n W J_n^T = 1/m + (r x n).J_world^-1 (r x n)` (the course's
//! formula with `1/m_s = 0`); for a particle on a body it is `1/m_p + 1/m_s + (r_s x n).J^-1
//! (r_s x n)`, and `v += W J_n^T I` is `v_p += I n/m_p`, `v_s -= I n/m_s`,
//! `omega_s -= J^-1 (r_s x I n)` ([`crate::rigid::impulse`], tests/rigid_contact.rs). A row that
//! is not an impact gets `e = 0` (resting contact rests), rows are treated one at a time, there is
//! no friction, and bodies are always pushed back (`penetration = "interpolate"` acts on the
//! particles' own rows only).

use super::body::{BodyRow, BodySource};
use super::ContactSet;
use crate::state::{Layout, Mass};

/// The body rows' simple response after the particles' (`qp`-free); returns the rows acted on.
pub fn resolve(
    set: &ContactSet,
    layout: &Layout,
    mass: &Mass,
    v0: &[f64],
    x: &mut [f64],
    v: &mut [f64],
    rows: &mut Vec<BodyRow>,
) -> usize {
    set.body_active(layout, &[], x, v, 0.0, rows);
    let inv_m = &mass.inv_m;
    for i in 0..rows.len() {
        let src = rows[i].source;
        let row = set.body_row(layout, src, x, v);
        if row.phi >= 0.0 {
            continue;
        }
        row.push(layout, inv_m, x);
        let row = set.body_row(layout, src, x, v);
        reflect(&row, inv_m, v0, v);
    }
    rows.iter()
        .filter(|r| !matches!(r.source, BodySource::Particle(_)))
        .count()
}

/// The course's impulse on one row (`e = 0` when the row is not an impact).
pub fn reflect(row: &BodyRow, inv_m: &[f64], v0: &[f64], v: &mut [f64]) {
    let (vn, vn0) = (row.jn_dot(v), row.jn_dot(v0));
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
