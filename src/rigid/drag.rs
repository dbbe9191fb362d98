//! Linear and angular viscous drag on rigid bodies: the term "body-drag".
//!
//! ```text
//! f_c = -kd v        T = -kr Omega (body axes)        dfdv = -diag(kd, .., kr, ..)   dfdx = 0
//! Psi = kd/2 |v|^2 + kr/2 |Omega|^2
//! ```

use crate::model::{Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness};

/// Drag on bodies: `(first v coordinate, number of linear coordinates, number of angular ones,
/// kd, kr)` of each.
pub struct BodyDrag {
    bodies: Vec<(usize, usize, usize, f64, f64)>,
    dofs: Vec<usize>,
}

impl BodyDrag {
    /// Drag on the given bodies.
    pub fn new(bodies: Vec<(usize, usize, usize, f64, f64)>) -> Self {
        let dofs = bodies.iter().flat_map(|&(o, l, a, _, _)| o..o + l + a).collect();
        BodyDrag { bodies, dofs }
    }
    fn each(&self, mut g: impl FnMut(usize, f64)) {
        for &(o, l, a, kd, kr) in &self.bodies {
            for k in 0..l + a {
                g(o + k, if k < l { kd } else { kr });
            }
        }
    }
}

impl Force for BodyDrag {
    fn name(&self) -> &str {
        "body-drag"
    }
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.bodies.len(),
            variational: true,
            velocity_dependent: true,
            symmetric_exact: true,
            symmetric_projected: true,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn add_force(&self, _t: f64, _x: &[f64], v: &[f64], f: &mut [f64]) {
        self.each(|i, c| f[i] -= c * v[i]);
    }
    fn dissipation(&self, _t: f64, _x: &[f64], v: &[f64]) -> Option<f64> {
        let mut psi = 0.0;
        self.each(|i, c| psi += 0.5 * c * v[i] * v[i]);
        Some(psi)
    }
}

impl ForceJacobian for BodyDrag {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        for &i in &self.dofs {
            block(&[i]);
        }
    }
    fn add_blocks(&self, _t: f64, _x: &[f64], _v: &[f64], _mode: Stiffness, sink: &mut dyn JacobianSink) {
        self.each(|i, c| sink.add_block(&[i], None, Some(&[-c])));
    }
}
