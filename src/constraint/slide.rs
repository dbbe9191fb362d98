//! Sliding joints: a particle kept on a fixed line or plane.
//!
//! With a point `p` of the line or plane and orthonormal normals `n_1 .. n_m` (the directions the
//! particle may not move in):
//!
//! ```text
//! C_i = n_i . (x - p)     (m rows, m)
//! J_i = n_i^T,   H_i = 0,   Jdot v = 0
//! ```
//! A plane has one normal (given); a line of direction `u` has `dim - 1` normals, built orthonormal to
//! `u` (in 2D the line is a "plane" of the plane, with one normal).

use crate::model::condition::Condition;

/// A particle on a line or plane.
#[derive(Clone, Debug)]
pub struct Slide {
    part: [usize; 1],
    dim: usize,
    point: [f64; 3],
    normals: [[f64; 3]; 2],
    n_rows: usize,
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

impl Slide {
    /// Particle `a` on the plane through `point` with (non-zero) `normal`.
    pub fn plane(dim: usize, a: usize, point: &[f64], normal: [f64; 3]) -> Self {
        let mut p = [0.0; 3];
        p[..dim].copy_from_slice(&point[..dim]);
        Slide {
            part: [a],
            dim,
            point: p,
            normals: [unit(normal), [0.0; 3]],
            n_rows: 1,
        }
    }
    /// Particle `a` on the line through `point` with (non-zero) `direction`.
    pub fn line(dim: usize, a: usize, point: &[f64], direction: [f64; 3]) -> Self {
        let mut p = [0.0; 3];
        p[..dim].copy_from_slice(&point[..dim]);
        let u = unit(direction);
        if dim == 2 {
            return Slide {
                part: [a],
                dim,
                point: p,
                normals: [[-u[1], u[0], 0.0], [0.0; 3]],
                n_rows: 1,
            };
        }
        // a helper axis away from u, then Gram-Schmidt
        let e = if u[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let dot = e[0] * u[0] + e[1] * u[1] + e[2] * u[2];
        let n1 = unit([e[0] - dot * u[0], e[1] - dot * u[1], e[2] - dot * u[2]]);
        let n2 = [
            u[1] * n1[2] - u[2] * n1[1],
            u[2] * n1[0] - u[0] * n1[2],
            u[0] * n1[1] - u[1] * n1[0],
        ];
        Slide {
            part: [a],
            dim,
            point: p,
            normals: [n1, n2],
            n_rows: 2,
        }
    }
}

impl Condition for Slide {
    fn rows(&self) -> usize {
        self.n_rows
    }
    fn particles(&self) -> &[usize] {
        &self.part
    }
    fn eval(&self, xl: &[f64], c: &mut [f64], jac: &mut [f64]) {
        let d = self.dim;
        for r in 0..self.n_rows {
            let n = &self.normals[r];
            let mut s = 0.0;
            for k in 0..d {
                s += n[k] * (xl[k] - self.point[k]);
                jac[r * d + k] = n[k];
            }
            c[r] = s;
        }
    }
    fn hessian(&self, _xl: &[f64], _row: usize, out: &mut [f64]) {
        let d = self.dim;
        out[..d * d].iter_mut().for_each(|o| *o = 0.0);
    }
}
