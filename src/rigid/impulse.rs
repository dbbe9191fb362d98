//! The course's collision impulse between a particle and a rigid body (Witkin & Baraff, "Rigid Body
//! Dynamics", colliding contact), on the layout's coordinates.
//!
//! With the contact normal `n` (unit, world, pointing from the body to the particle), the lever
//! `r_s = p - c` from the body's centre to the contact point, the body's contact-point velocity
//! `v_s = v + omega x r_s` and the relative normal velocity `u = (v_p - v_s).n < 0` (approaching):
//! ```text
//! j = -(1 + e) u / (1/m_p + 1/m_s + (r_s x n).J_world^-1 (r_s x n))      J_world = R J R^T
//! v_p += j n / m_p      v_s -= j n / m_s      omega -= J_world^-1 (r_s x j n)
//! ```
//! In 2D the cross product is the scalar `r_s x n` and the term `(r_s x n)^2 / J_s`. In body axes
//! (the state's `Omega`) the last line is `Omega -= J^-1 (R^T r_s x j R^T n)`. The impulse
//! conserves linear momentum and the angular momentum about any point, makes the relative normal
//! velocity `-e u`, and conserves kinetic energy when `e = 1` (tests/rigid_impulse.rs). It is a
//! building block: no contact detection calls it yet (docs/rigid.md).

use crate::state::{quaternion, BodyKind, Layout, Mass};
use nalgebra::Vector3;

/// A particle-body collision at one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collision {
    /// the particle's layout index
    pub particle: usize,
    /// the body's layout index
    pub body: usize,
    /// the contact normal, unit, world frame, from the body towards the particle
    pub normal: [f64; 3],
    /// restitution, in [0, 1]
    pub restitution: f64,
}

/// Applies the impulse of `c` to the velocities `v` at positions `x` (the contact point is the
/// particle's position). Returns the impulse magnitude `j` (zero when the two separate).
pub fn apply(layout: &Layout, mass: &Mass, x: &[f64], v: &mut [f64], c: &Collision) -> f64 {
    let (po, pv) = (layout.positions(c.particle).start, layout.dofs(c.particle).start);
    let (bo, bv) = (layout.positions(c.body).start, layout.dofs(c.body).start);
    let n = Vector3::from(c.normal);
    let planar = layout.kind(c.body) == BodyKind::Rigid2;
    let d = layout.dim;
    let mut r = Vector3::zeros();
    for k in 0..d {
        r[k] = x[po + k] - x[bo + k];
    }
    let (inv_p, inv_s) = (mass.inv_m[pv], mass.inv_m[bv]);
    // the body's rotation: world omega, and J_world^-1 applied to a world vector
    let (omega, rot) = if planar {
        (Vector3::new(0.0, 0.0, v[bv + 2]), None)
    } else {
        let q = quaternion(&x[bo + 3..bo + 7]);
        (q * Vector3::new(v[bv + 3], v[bv + 4], v[bv + 5]), Some(q))
    };
    let inv_j = |a: &Vector3<f64>| -> Vector3<f64> {
        match rot {
            None => Vector3::new(0.0, 0.0, mass.inv_m[bv + 2] * a.z),
            Some(q) => {
                let b = q.inverse() * a;
                q * Vector3::new(
                    mass.inv_m[bv + 3] * b.x,
                    mass.inv_m[bv + 4] * b.y,
                    mass.inv_m[bv + 5] * b.z,
                )
            }
        }
    };
    let mut vp = Vector3::zeros();
    let mut vc = Vector3::zeros();
    for k in 0..d {
        vp[k] = v[pv + k];
        vc[k] = v[bv + k];
    }
    let u = (vp - (vc + omega.cross(&r))).dot(&n);
    if u >= 0.0 {
        return 0.0;
    }
    let rn = r.cross(&n);
    let den = inv_p + inv_s + rn.dot(&inv_j(&rn));
    if den <= 0.0 {
        return 0.0;
    }
    let j = -(1.0 + c.restitution) * u / den;
    let dw = -inv_j(&(rn * j));
    for k in 0..d {
        v[pv + k] += j * n[k] * inv_p;
        v[bv + k] -= j * n[k] * inv_s;
    }
    match rot {
        None => v[bv + 2] += dw.z,
        Some(q) => {
            let b = q.inverse() * dw;
            for k in 0..3 {
                v[bv + 3 + k] += b[k];
            }
        }
    }
    j
}
