//! The body rows as a stiff energy: the term "joint-penalty" (`--constraints penalty` on joints).
//!
//! For every element (`C`, `J`, `K(mu)` from [`super::BodyRow`]) with stiffness `ks` and damping
//! `kd`:
//! ```text
//! U = ks/2 |C|^2      Psi = kd/2 |Cdot|^2      f = -J^T (ks C + kd Cdot)
//! dfdv = -kd J^T J
//! dfdx = -ks (J^T J + K(C)) - kd K(Cdot)       (exact at kd = 0; the damping's
//!                                               -kd J^T dCdot/dq is left out)
//! ```
//! `exact` gives these blocks (not symmetric: the levers); `projected` their symmetric part
//! projected to negative semi-definite ([`crate::model::project_psd`]). Source: Witkin 2001
//! ("penalty methods" as the soft alternative to multipliers).

use super::{BodyRow, RowOut};
use crate::model::{project_psd, Force, ForceDecl, ForceJacobian, JacobianSink, Stiffness, MAX_K, MAX_ROWS};
use crate::state::Layout;

/// The penalty term of the body rows.
pub struct JointPenalty {
    layout: Layout,
    rows: Vec<BodyRow>,
    ks: f64,
    kd: f64,
}

/// One element's values.
struct Local {
    k: usize,
    rows: usize,
    dofs: [usize; MAX_K],
    c: [f64; MAX_ROWS],
    cdot: [f64; MAX_ROWS],
    jac: [f64; MAX_ROWS * MAX_K],
}

impl JointPenalty {
    /// The rows `rows` on `layout` at stiffness `ks` (N/m for a point row) and damping `kd`.
    pub fn new(layout: &Layout, rows: Vec<BodyRow>, ks: f64, kd: f64) -> Self {
        JointPenalty {
            layout: layout.clone(),
            rows,
            ks,
            kd,
        }
    }

    fn local(&self, r: &BodyRow, x: &[f64], v: &[f64]) -> Local {
        let mut l = Local {
            k: 0,
            rows: r.rows(),
            dofs: [0; MAX_K],
            c: [0.0; MAX_ROWS],
            cdot: [0.0; MAX_ROWS],
            jac: [0.0; MAX_ROWS * MAX_K],
        };
        l.k = r.dofs(&self.layout, &mut l.dofs);
        let mut jdot = [0.0; MAX_ROWS];
        r.eval(
            &self.layout,
            x,
            Some(v),
            RowOut {
                c: &mut l.c,
                jac: &mut l.jac,
                rates: Some((&mut l.cdot, &mut jdot)),
            },
        );
        l
    }
}

crate::model::derived_accessors!([] JointPenalty);

impl Force for JointPenalty {
    fn name(&self) -> &str {
        "joint-penalty"
    }
    /// One element per row element; variational; symmetric only projected.
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: self.rows.len(),
            variational: true,
            velocity_dependent: self.kd != 0.0,
            symmetric_exact: false,
            symmetric_projected: true,
        }
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        Some(self)
    }
    fn add_force(&self, _t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        for r in &self.rows {
            let l = self.local(r, x, v);
            for i in 0..l.k {
                let s: f64 = (0..l.rows)
                    .map(|q| l.jac[q * l.k + i] * (self.ks * l.c[q] + self.kd * l.cdot[q]))
                    .sum();
                f[l.dofs[i]] -= s;
            }
        }
    }
    fn potential(&self, x: &[f64]) -> Option<f64> {
        let mut e = 0.0;
        for r in &self.rows {
            let l = self.local(r, x, x);
            e += 0.5 * self.ks * l.c[..l.rows].iter().map(|c| c * c).sum::<f64>();
        }
        Some(e)
    }
    fn dissipation(&self, _t: f64, x: &[f64], v: &[f64]) -> Option<f64> {
        let mut psi = 0.0;
        for r in &self.rows {
            let l = self.local(r, x, v);
            psi += 0.5 * self.kd * l.cdot[..l.rows].iter().map(|c| c * c).sum::<f64>();
        }
        Some(psi)
    }
}

impl ForceJacobian for JointPenalty {
    fn pattern(&self, block: &mut dyn FnMut(&[usize])) {
        for r in &self.rows {
            let mut dofs = [0usize; MAX_K];
            let k = r.dofs(&self.layout, &mut dofs);
            block(&dofs[..k]);
        }
    }
    fn add_blocks(&self, _t: f64, x: &[f64], v: &[f64], mode: Stiffness, sink: &mut dyn JacobianSink) {
        for r in &self.rows {
            let l = self.local(r, x, v);
            let k = l.k;
            let (mut dfdx, mut dfdv) = ([0.0; MAX_K * MAX_K], [0.0; MAX_K * MAX_K]);
            let mut mu = [0.0; MAX_ROWS];
            for q in 0..l.rows {
                mu[q] = self.ks * l.c[q] + self.kd * l.cdot[q];
            }
            r.geometric(&self.layout, x, &mu[..l.rows], &mut dfdx);
            for i in 0..k {
                for j in 0..k {
                    let jj: f64 = (0..l.rows).map(|q| l.jac[q * k + i] * l.jac[q * k + j]).sum();
                    dfdx[i * k + j] = -self.ks * jj - dfdx[i * k + j];
                    dfdv[i * k + j] = -self.kd * jj;
                }
            }
            if mode != Stiffness::Exact {
                let mut a = [0.0; MAX_K * MAX_K];
                for i in 0..k {
                    for j in 0..k {
                        a[i * k + j] = -0.5 * (dfdx[i * k + j] + dfdx[j * k + i]);
                    }
                }
                project_psd(&mut a, k);
                for (o, ai) in dfdx[..k * k].iter_mut().zip(&a[..k * k]) {
                    *o = -ai;
                }
            }
            sink.add_block(&l.dofs[..k], Some(&dfdx[..k * k]), Some(&dfdv[..k * k]));
        }
    }
}
