//! Soft terms stepped as constraint rows with compliance: the compliant (mixed) formulation
//! (Servin, Lacoursière & Melin 2006, "Interactive simulation of elastic deformable materials";
//! Tournier, Nesme, Gilles & Faure 2015, "Stable constrained dynamics").
//!
//! A soft element `E = ks/2 |C|^2` with damping along its rows has the force
//! `f = -J^T (ks C + kd J v)`. In an implicit step `M (v - vb) = g f(xb (+) g v, v) + ...`, write
//! its impulse over the step as an unknown of its own, `mu = -g (ks C(x) + kd J v)` (N s for a
//! spring; the force is `J^T mu / g`), so that the step solves
//!
//! ```text
//! M (v - vb) - g f_primal(x, v) - J^T mu = 0,        ks C(x) + kd J v + mu / g = 0,
//! ```
//! with `x = xb (+) g v` the point where the forces are evaluated (the step's end for backward
//! Euler and BDF2, the midpoint for the midpoint rule). Newton linearizes the row equation with
//! `C(x + g dv) ~ C + g J dv` and `J (v + dv)` (the derivative of `J` along `v` is left out, as
//! the primal damping leaves out its non-symmetric part):
//!
//! ```text
//! ks C + ks g J dv + kd J v + kd J dv + mu_new / g = 0
//!   <=>   J dv + e mu_new = -(ks C + kd J v) / (ks g + kd),     e = 1 / (g (ks g + kd))
//! ```
//! This is a row of the bordered system of [`crate::linalg::kkt`] with compliance `e` on its
//! diagonal; eliminating `mu_new` gives back exactly the primal Newton matrix
//! `A + g^2 ks J^T J + g kd J^T J` (plus the geometric part `-g sum mu_r H_r`, which the KKT solve
//! adds to `A`), so at moderate `ks` both formulations take the same Newton steps to the same
//! solution. At `ks = inf`, `e = 0` and the target is `-C / g`: the hard row (for backward Euler
//! and BDF2 exactly the distance constraint's row; for the midpoint rule `C` is imposed at the
//! midpoint, the limit of the midpoint rule's spring, where the hard rows impose it at the end).
//! The row residual Newton measures is `(ks C + kd J v + mu / g) / (ks g + kd)` (m/s for a length:
//! `C / g` at `ks = inf`, the hard row's `C / gc`).
//!
//! Damping: along the rows, as in both papers (Tournier et al.'s `kd` term in the compliance).
//! An element that damps other rates than its rows' (`Condition::damping_rows`: a spring with
//! isotropic damping) is not stepped compliant: `auto` keeps it primal, and a scene asking for it
//! is refused.
//!
//! This module holds the rows' bookkeeping: which elements of which terms ([`CompliantSet`]),
//! their values `C`, `J v` and `J` at a point, `J^T mu`, and their place in the KKT matrix.

use super::{RowValues, JAC_STRIDE};
use crate::linalg::BorderRows;
use crate::model::{Condition, Force, MAX_K};
use crate::state::ParticleCoords;

/// One compliant element: its term and index there, its first row and its stiffness.
#[derive(Clone, Copy, Debug)]
struct Item {
    term: usize,
    element: usize,
    first: usize,
    rows: usize,
    ks: f64,
    kd: f64,
}

/// The elements of a system stepped as compliant rows (from `crate::system::System::compliant_mask`).
#[derive(Clone, Debug, Default)]
pub struct CompliantSet {
    items: Vec<Item>,
    n_rows: usize,
    dim: usize,
}

impl CompliantSet {
    /// The elements `mask` marks (one list per term of `forces`, the system's terms), in `dim`
    /// dimensions.
    pub fn new(forces: &[Box<dyn Force>], dim: usize, mask: &[Vec<bool>]) -> Self {
        let mut items = Vec::new();
        let mut n = 0;
        for (t, m) in mask.iter().enumerate() {
            let Some(rows) = forces[t].compliant() else {
                continue;
            };
            for (e, _) in m.iter().enumerate().filter(|(_, &c)| c) {
                let (cond, ks, kd, _) = rows.element(e);
                items.push(Item {
                    term: t,
                    element: e,
                    first: n,
                    rows: cond.rows(),
                    ks,
                    kd,
                });
                n += cond.rows();
            }
        }
        CompliantSet {
            items,
            n_rows: n,
            dim,
        }
    }
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.items.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }

    fn cond<'a>(&self, forces: &'a [Box<dyn Force>], it: &Item) -> &'a dyn Condition {
        forces[it.term]
            .compliant()
            .expect("a compliant term")
            .element(it.element)
            .0
    }

    /// `(ks, kd)` of every row, in row order, through `f(row, ks, kd)`.
    pub fn for_rows(&self, mut f: impl FnMut(usize, f64, f64)) {
        for it in &self.items {
            for r in 0..it.rows {
                f(it.first + r, it.ks, it.kd);
            }
        }
    }

    /// Adds the rows to `border` as rows `row0 + ..`, their Jacobian blocks at
    /// `jac[(item0 + i) * JAC_STRIDE ..]` (element `i`), and their stencils as blocks.
    pub fn push_border(&self, forces: &[Box<dyn Force>], border: &mut BorderRows, row0: usize, item0: usize) {
        for (i, it) in self.items.iter().enumerate() {
            let cond = self.cond(forces, it);
            let base = (item0 + i) * JAC_STRIDE;
            super::rows::push_element(border, self.dim, cond.particles(), it.rows, row0 + it.first, base);
        }
    }

    /// `C`, `Cdot = J v` and `J` at `(x, v)` into `out`: rows `row0 + ..`, blocks from item
    /// `item0`.
    pub fn eval(
        &self,
        forces: &[Box<dyn Force>],
        x: &[f64],
        v: &[f64],
        row0: usize,
        item0: usize,
        out: &mut RowValues,
    ) {
        let pc = ParticleCoords::new(self.dim);
        let (mut xl, mut vl) = ([0.0; MAX_K], [0.0; MAX_K]);
        for (i, it) in self.items.iter().enumerate() {
            let cond = self.cond(forces, it);
            let k = pc.gather_x(cond.particles(), x, &mut xl);
            pc.gather_v(cond.particles(), v, &mut vl);
            let o = row0 + it.first;
            let base = (item0 + i) * JAC_STRIDE;
            let jac = &mut out.jac[base..base + it.rows * k];
            cond.eval(&xl[..k], &mut out.c[o..o + it.rows], jac);
            for r in 0..it.rows {
                out.cdot[o + r] = (0..k).map(|a| jac[r * k + a] * vl[a]).sum();
            }
        }
    }

    /// `out += J^T mu` (rows `row0 + ..`, blocks from item `item0`).
    pub fn add_jt(
        &self,
        forces: &[Box<dyn Force>],
        vals: &RowValues,
        mu: &[f64],
        row0: usize,
        item0: usize,
        out: &mut [f64],
    ) {
        let pc = ParticleCoords::new(self.dim);
        let mut dofs = [0usize; MAX_K];
        for (i, it) in self.items.iter().enumerate() {
            let k = pc.stencil_dofs(self.cond(forces, it).particles(), &mut dofs);
            let jac = &vals.jac[(item0 + i) * JAC_STRIDE..];
            let o = row0 + it.first;
            for (a, &g) in dofs[..k].iter().enumerate() {
                let mut s = 0.0;
                for r in 0..it.rows {
                    s += jac[r * k + a] * mu[o + r];
                }
                out[g] += s;
            }
        }
    }

    /// Calls `f(condition, rows from, k)` for every element, in order (the rows' second
    /// derivatives are the caller's).
    pub fn for_elements<'a>(
        &self,
        forces: &'a [Box<dyn Force>],
        mut f: impl FnMut(&'a dyn Condition, usize),
    ) {
        for it in &self.items {
            f(self.cond(forces, it), it.first);
        }
    }
}

/// The compliant row `ks C + kd Cdot + mu / g = 0` (`C` at the point `xc = xb (+) gc v` where the
/// step imposes its rows, `Cdot = J v`) with its scale `ks gc + kd`: `(residual, target,
/// compliance)`, the residual `(ks C + kd Cdot + mu/g) / (ks gc + kd)` (m/s for a length), the
/// Newton target `-(ks C + kd Cdot) / (ks gc + kd)` of `J dv + e mu_new` and the compliance
/// `e = 1 / (g (ks gc + kd))`; at `ks = inf`, `(C / gc, -C / gc, 0)`: the hard row.
#[inline]
pub fn row_terms(ks: f64, kd: f64, c: f64, cdot: f64, mu: f64, g: f64, gc: f64) -> (f64, f64, f64) {
    if ks.is_infinite() {
        return (c / gc, -c / gc, 0.0);
    }
    let scale = ks * gc + kd;
    let force = ks * c + kd * cdot;
    ((force + mu / g) / scale, -force / scale, 1.0 / (g * scale))
}

/// `out = scale sum_r mu_r H_r` (`k x k`, `H_r` the rows' second derivatives at `xl`), projected
/// to PSD when `projected`: with `scale = -g`, the geometric stiffness of the rows' force
/// `J^T mu` in the KKT matrix's primal block (`d(J(xb (+) g v)^T mu)/dv = g sum_r mu_r H_r`,
/// entering `dR/dv` with a minus sign).
pub fn row_block(cond: &dyn Condition, xl: &[f64], mu: &[f64], scale: f64, projected: bool, out: &mut [f64]) {
    let k = xl.len();
    out.iter_mut().for_each(|o| *o = 0.0);
    let mut hess = [0.0; MAX_K * MAX_K];
    for (r, &m) in mu.iter().enumerate() {
        if m == 0.0 {
            continue;
        }
        cond.hessian(xl, r, &mut hess[..k * k]);
        for (o, h) in out.iter_mut().zip(&hess[..k * k]) {
            *o += scale * m * h;
        }
    }
    if projected {
        crate::model::project_psd(out, k);
    }
}
