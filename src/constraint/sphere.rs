//! Bead on a wire: a particle on a sphere (3D) or a circle (2D) around a fixed centre, and on a
//! circle in 3D (the sphere cut by the plane through the centre normal to an axis).
//!
//! With `r = x - centre` and radius `R`:
//!
//! ```text
//! sphere / 2D circle:   C = (r . r - R^2) / 2         (one row, m^2)
//!                       J = r^T,   H = I,   Jdot v = v . v
//! 3D circle, axis n:    C = ( (r . r - R^2) / 2,  n . r )   (two rows, m^2 and m)
//!                       J = [ r^T ; n^T ],   H_0 = I, H_1 = 0,   Jdot v = (v . v, 0)
//! ```
//! The quadratic form (rather than `|r| - R`) is Witkin's: smooth everywhere, with a constant Hessian.
//! Near the wire `C ~ R (|r| - R)`, so the distance from the wire is `|C| / R`.
//!
//! Source: Witkin, "Physically Based Modeling: Constrained Dynamics" (SIGGRAPH 2001), section 5.

use crate::model::condition::Condition;

/// A bead on a sphere or circle.
#[derive(Clone, Debug)]
pub struct Sphere {
    part: [usize; 1],
    dim: usize,
    centre: [f64; 3],
    /// radius (m), > 0
    pub radius: f64,
    /// unit axis of a 3D circle; `None` for a sphere (or a 2D circle)
    pub axis: Option<[f64; 3]>,
}

impl Sphere {
    /// Particle `a` on the sphere (2D: circle) of `radius` around `centre`.
    #[allow(clippy::self_named_constructors)]
    pub fn sphere(dim: usize, a: usize, centre: &[f64], radius: f64) -> Self {
        let mut c = [0.0; 3];
        c[..dim].copy_from_slice(&centre[..dim]);
        Sphere {
            part: [a],
            dim,
            centre: c,
            radius,
            axis: None,
        }
    }
    /// Particle `a` on the circle of `radius` around `centre`, in the plane normal to the unit
    /// `axis` (3D; in 2D pass `None`).
    pub fn circle(dim: usize, a: usize, centre: &[f64], radius: f64, axis: Option<[f64; 3]>) -> Self {
        let mut s = Sphere::sphere(dim, a, centre, radius);
        s.axis = if dim == 3 { axis } else { None };
        s
    }
}

impl Condition for Sphere {
    fn rows(&self) -> usize {
        if self.axis.is_some() {
            2
        } else {
            1
        }
    }
    fn particles(&self) -> &[usize] {
        &self.part
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        let mut rr = 0.0;
        for k in 0..d {
            let r = xl[k] - self.centre[k];
            rr += r * r;
            jac[k] = r;
        }
        c[0] = 0.5 * (rr - self.radius * self.radius);
        if let Some(n) = &self.axis {
            let mut s = 0.0;
            for k in 0..d {
                s += n[k] * (xl[k] - self.centre[k]);
                jac[d + k] = n[k];
            }
            c[1] = s;
        }
    }
    fn hessian(&self, _xl: &[f64], row: usize, out: &mut [f64]) {
        let d = self.dim;
        out[..d * d].iter_mut().for_each(|o| *o = 0.0);
        if row == 0 {
            for k in 0..d {
                out[k * d + k] = 1.0;
            }
        }
    }
}
