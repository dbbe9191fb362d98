//! The pose distances of the body-aware error norms (`final-pose`, `max-sampled-pose`,
//! `final-rotation`): how far a run's particles and rigid bodies are from a reference's.
//!
//! - Rotation angle of a 3D body: `theta = |log(q_ref^-1 q)|`, the geodesic distance on SO(3),
//!   computed as `2 atan2(|vec d|, |w d|)` of `d = conj(q_ref) q` (both normalized first). The
//!   absolute value of `w d` makes `q` and `-q` (one rotation) the same: `theta` lies in `[0, pi]`.
//! - 2D body: the angle difference wrapped to `[0, pi]`.
//! - Radius of gyration `r_g = sqrt((J1 + J2 + J3) / (3 m))` from the body's principal moments
//!   (the mass matrix `diag(m, m, m, J1, J2, J3)` of the layout): the mean over axes of `J_n / m`
//!   is `tr J / (3 m)`, so `r_g theta` is the RMS displacement of the body's material points for a
//!   small rotation by `theta` about a random axis (to first order). For a sphere it is the usual
//!   `sqrt(2/5) R`. 2D: `sqrt(J / m)`.
//! - Pose distance: `sqrt( (sum_p |x_p - x_p,ref|^2 + sum_b (|x_c - x_c,ref|^2 + r_g^2 theta_b^2))
//!   / (n_p + n_b) )` over the moving particles p and moving bodies b (each one term; a scene of
//!   particles gives the `final-rms` distance exactly).
//! - Rotation distance: `sqrt(sum_b theta_b^2 / n_b)` over the moving bodies (rad).

use crate::state::{BodyKind, Layout, Mass};
use std::f64::consts::PI;

/// The geodesic angle (rad, in `[0, pi]`) of the rotation `q_ref^-1 q` between two quaternions
/// stored `(w, x, y, z)` (not necessarily unit: both are normalized).
pub fn rotation_angle(q: &[f64], q_ref: &[f64]) -> f64 {
    let nq = (q[..4].iter().map(|a| a * a).sum::<f64>()).sqrt();
    let nr = (q_ref[..4].iter().map(|a| a * a).sum::<f64>()).sqrt();
    let (a, b) = (
        [q[0], q[1], q[2], q[3]],
        [q_ref[0], -q_ref[1], -q_ref[2], -q_ref[3]],
    );
    // d = conj(q_ref) q (Hamilton product b a)
    let w = b[0] * a[0] - b[1] * a[1] - b[2] * a[2] - b[3] * a[3];
    let x = b[0] * a[1] + b[1] * a[0] + b[2] * a[3] - b[3] * a[2];
    let y = b[0] * a[2] - b[1] * a[3] + b[2] * a[0] + b[3] * a[1];
    let z = b[0] * a[3] + b[1] * a[2] - b[2] * a[1] + b[3] * a[0];
    let s = nq * nr;
    let v = (x * x + y * y + z * z).sqrt() / s;
    2.0 * v.atan2((w / s).abs())
}

/// The difference of two planar angles wrapped to `[0, pi]` (rad).
pub fn angle_difference(theta: f64, theta_ref: f64) -> f64 {
    let d = (theta - theta_ref).rem_euclid(2.0 * PI);
    if d > PI {
        2.0 * PI - d
    } else {
        d
    }
}

/// The radius of gyration (m) of rigid body `b` of `lay` from its mass matrix: `sqrt((J1 + J2 +
/// J3) / (3 m))` in 3D, `sqrt(J / m)` in 2D; 0 for a particle.
pub fn gyration_radius(lay: &Layout, mass: &Mass, b: usize) -> f64 {
    let o = lay.dofs(b).start;
    match lay.kind(b) {
        BodyKind::Particle => 0.0,
        BodyKind::Rigid => ((mass.m[o + 3] + mass.m[o + 4] + mass.m[o + 5]) / (3.0 * mass.m[o])).sqrt(),
        BodyKind::Rigid2 => (mass.m[o + 2] / mass.m[o]).sqrt(),
    }
}

/// The sums of one pose comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseSums {
    /// sum over the moving particles and bodies of the squared pose distance (m^2)
    pub pose_sq: f64,
    /// number of moving particles and bodies compared
    pub n: usize,
    /// sum over the moving bodies of `theta^2` (rad^2)
    pub angle_sq: f64,
    /// number of moving rigid bodies compared
    pub n_bodies: usize,
}

impl PoseSums {
    /// The `final-pose` distance (m): 0 when nothing moves.
    pub fn pose(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.pose_sq / self.n as f64).sqrt()
        }
    }
    /// The `final-rotation` distance (rad): None without bodies.
    pub fn rotation(&self) -> Option<f64> {
        (self.n_bodies > 0).then(|| (self.angle_sq / self.n_bodies as f64).sqrt())
    }
}

/// The moving bodies of `lay` paired with themselves: `(b, x offset of b)`.
pub fn same_pairs(lay: &Layout) -> Vec<(usize, usize)> {
    (0..lay.n_bodies())
        .filter(|&b| !lay.is_fixed(b))
        .map(|b| (b, lay.x_offset(b)))
        .collect()
}

/// Compares positions `x` (of layout `lay`, masses `mass`) with the reference's `xr`: each pair
/// `(b, ob)` compares body `b` of the run with the coordinates of the same kind at `xr[ob..]`.
pub fn pose_sums(lay: &Layout, mass: &Mass, x: &[f64], xr: &[f64], pairs: &[(usize, usize)]) -> PoseSums {
    let dim = lay.dim;
    let mut s = PoseSums::default();
    for &(b, ob) in pairs {
        let o = lay.x_offset(b);
        let centre: f64 = (0..dim).map(|k| (x[o + k] - xr[ob + k]).powi(2)).sum();
        let theta = match lay.kind(b) {
            BodyKind::Particle => None,
            BodyKind::Rigid => Some(rotation_angle(&x[o + 3..o + 7], &xr[ob + 3..ob + 7])),
            BodyKind::Rigid2 => Some(angle_difference(x[o + 2], xr[ob + 2])),
        };
        s.pose_sq += centre;
        s.n += 1;
        if let Some(th) = theta {
            let r = gyration_radius(lay, mass, b);
            s.pose_sq += (r * th).powi(2);
            s.angle_sq += th * th;
            s.n_bodies += 1;
        }
    }
    s
}

/// Whether `lay` has a moving rigid body (so that `final-rotation` applies).
pub fn has_moving_rigid(lay: &Layout) -> bool {
    (0..lay.n_bodies()).any(|b| !lay.is_fixed(b) && lay.kind(b) != BodyKind::Particle)
}

/// The kinds of the moving bodies of `lay`, in order (a reference scene's must agree for the pose
/// norms, which pair them).
pub fn moving_kinds(lay: &Layout) -> Vec<BodyKind> {
    (0..lay.n_bodies())
        .filter(|&b| !lay.is_fixed(b))
        .map(|b| lay.kind(b))
        .collect()
}
