//! The gap between a particle and an obstacle, as a one-row [`Condition`] `phi(x) >= 0`.
//!
//! With the particle's position `x`:
//!
//! ```text
//! plane  n . x >= offset (unit n):   phi = n . x - offset,   J = n^T,     H = 0
//! outside a sphere (c, R):           phi = |r| - R,          J = u^T,     H = (I - u u^T) / |r|
//! inside a sphere (c, R):            phi = R - |r|,          J = -u^T,    H = -(I - u u^T) / |r|
//!                                    r = x - c,  u = r / |r|
//! ```
//! At the centre of a sphere (`r = 0`) the direction is undefined: the gap then pushes along the
//! first axis, `u = e_1` (a contact row needs a direction to push in), and `H` is taken as zero.
//! A sphere's gap is a distance (`|r| - R`), not the bead constraint's quadratic form
//! (`crate::constraint::sphere`), so that `phi` is in metres like every gap and the margin.

use super::Shape;
use crate::model::Condition;

/// The gap of particle `p` to one obstacle shape.
#[derive(Clone, Copy, Debug)]
pub struct ObstacleGap<'a> {
    shape: &'a Shape,
    part: [usize; 1],
    dim: usize,
}

impl<'a> ObstacleGap<'a> {
    /// The gap of particle `p` to `shape` in `dim` dimensions.
    #[inline]
    pub fn new(dim: usize, shape: &'a Shape, p: usize) -> Self {
        ObstacleGap {
            shape,
            part: [p],
            dim,
        }
    }

    /// `r = x - c`, its length and its direction (`e_1` at the centre).
    #[inline]
    fn radial(&self, xl: &[f64], centre: &[f64; 3]) -> (f64, [f64; 3]) {
        let mut r = [0.0; 3];
        for k in 0..self.dim {
            r[k] = xl[k] - centre[k];
        }
        let l = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        // at the centre the direction is undefined: take the first axis
        let u = if l > 0.0 {
            [r[0] / l, r[1] / l, r[2] / l]
        } else {
            [1.0, 0.0, 0.0]
        };
        (l, u)
    }
}

impl Condition for ObstacleGap<'_> {
    fn rows(&self) -> usize {
        1
    }
    fn particles(&self) -> &[usize] {
        &self.part
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        match self.shape {
            Shape::Plane { normal, offset } => {
                c[0] = (0..d).map(|k| normal[k] * xl[k]).sum::<f64>() - offset;
                jac[..d].copy_from_slice(&normal[..d]);
            }
            Shape::Sphere {
                centre,
                radius,
                inside,
            } => {
                let (l, u) = self.radial(xl, centre);
                if *inside {
                    c[0] = radius - l;
                    for k in 0..d {
                        jac[k] = -u[k];
                    }
                } else {
                    c[0] = l - radius;
                    jac[..d].copy_from_slice(&u[..d]);
                }
            }
        }
    }
    fn hessian(&self, xl: &[f64], _row: usize, out: &mut [f64]) {
        let d = self.dim;
        out[..d * d].iter_mut().for_each(|o| *o = 0.0);
        if let Shape::Sphere { centre, inside, .. } = self.shape {
            let (l, u) = self.radial(xl, centre);
            if l == 0.0 {
                return;
            }
            let s = if *inside { -1.0 } else { 1.0 };
            for i in 0..d {
                for j in 0..d {
                    let id = if i == j { 1.0 } else { 0.0 };
                    out[i * d + j] = s * (id - u[i] * u[j]) / l;
                }
            }
        }
    }
}
