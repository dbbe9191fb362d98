//! The position push-out of body contacts with the hard constraints held: one Hildreth
//! projection over the contact rows (inequalities) and the constraints' rows (equalities: joints
//! on bodies, and the particles' constraints).
//!
//! The plain push-out (`ContactSet::body_push_out`) moves each body along `W J_n^T`; a body on a
//! joint then leaves its partner behind and the joint opens, which is why, with joints, the body
//! QP used to skip it and a resting jointed body sank by `g h^2` a step. Here the nearest
//! positions in the metric `M` that satisfy both,
//! ```text
//! min_delta  1/2 |delta|_M^2   s.t.   phi_i(x0 (+) delta) >= 0 (contacts),   C_j(x0 (+) delta) = 0 (rows)
//! ```
//! are found by Hildreth's row-action method (Gauss-Seidel on the dual): each row's accumulated
//! multiplier `lambda_i` (clamped at 0 for contacts, free for equalities) is corrected by
//! `-g_i / (a_i W a_i^T)`, `g_i` the row's value at the current positions, and `delta += W a_i^T s`,
//! with the directions `a_i` from one linearization at `x0` (a chord iteration: `J_n` of the
//! contacts, the constraints' `J`) and the pushes summed in the tangent space of `x0` (no
//! commutators of turns). The constraints' values are evaluated once per sweep and predicted within
//! it by `C + J (delta - delta_sweep)`. It stops when a sweep changes no row value by more than
//! `1e-15` and leaves the constraints within `1e-13`, or after `sweeps` sweeps. Hildreth's
//! method converges to the projection for linear rows (Hildreth 1957; Censor & Zenios, *Parallel
//! Optimization*, 1997, section 6.5); the rows here are the linearized ones re-evaluated, so it
//! converges for pushes small against the rows' curvature (a step's penetration).

use super::body::{place, BodyRow, BodySource};
use super::ContactSet;
use crate::constraint::{ConstraintSet, RowValues, JAC_STRIDE};
use crate::model::MAX_K;
use crate::state::{Layout, Mass};

/// The hard constraints' rows linearized at the push's start.
struct EqRows {
    /// per row: (element, row, the element's first row in `C`)
    rows: Vec<(usize, usize, usize)>,
    /// the elements' dofs and their counts
    dofs: Vec<([usize; MAX_K], usize)>,
    /// `J` at the start
    start: RowValues,
    /// `a W a^T` per row
    k: Vec<f64>,
    /// the layout bodies the rows move
    bodies: Vec<usize>,
}

impl EqRows {
    fn new(cs: &ConstraintSet, inv_m: &[f64], x0: &[f64]) -> EqRows {
        let mut start = cs.values();
        cs.eval(x0, None, &mut start);
        let (mut rows, mut dofs, mut k, mut bodies) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for e in 0..cs.n_elements() {
            let mut d = [0usize; MAX_K];
            let n = cs.element_dofs(e, &mut d);
            let jac = &start.jac[e * JAC_STRIDE..];
            for r in 0..cs.element_rows(e) {
                rows.push((e, r, cs.offset(e)));
                k.push((0..n).map(|i| jac[r * n + i].powi(2) * inv_m[d[i]]).sum());
            }
            dofs.push((d, n));
            let mut blocks = [(0, 0, 0); MAX_K];
            let nb = cs.element_blocks(e, &mut blocks);
            for &(b, _, _) in &blocks[..nb] {
                if !bodies.contains(&b) {
                    bodies.push(b);
                }
            }
        }
        EqRows {
            rows,
            dofs,
            start,
            k,
            bodies,
        }
    }

    /// One Gauss-Seidel pass over the rows from their values `now` (at `delta_now`); returns the
    /// largest change of a row value and the largest predicted `|C|` before the pass.
    fn sweep(&self, inv_m: &[f64], now: &RowValues, delta_now: &[f64], delta: &mut [f64]) -> (f64, f64) {
        let (mut moved, mut worst) = (0.0f64, 0.0f64);
        for (i, &(e, r, o)) in self.rows.iter().enumerate() {
            let (d, n) = &self.dofs[e];
            let jac = &self.start.jac[e * JAC_STRIDE + r * n..];
            let pred: f64 = now.c[o + r]
                + (0..*n)
                    .map(|j| jac[j] * (delta[d[j]] - delta_now[d[j]]))
                    .sum::<f64>();
            worst = worst.max(pred.abs());
            if self.k[i] <= 0.0 {
                continue;
            }
            let s = -pred / self.k[i];
            for j in 0..*n {
                delta[d[j]] += inv_m[d[j]] * jac[j] * s;
            }
            moved = moved.max(pred.abs());
        }
        (moved, worst)
    }
}

impl ContactSet {
    /// Pushes the positions out of the contact rows' gaps while holding the rows of `cs` (see the
    /// module's doc); at most `sweeps` sweeps. Returns `(the deepest penetration left, the largest
    /// |C| left)`.
    #[allow(clippy::too_many_arguments)]
    pub fn body_push_out_held(
        &self,
        layout: &Layout,
        mass: &Mass,
        rows: &[BodyRow],
        cs: &ConstraintSet,
        x: &mut [f64],
        v: &[f64],
        sweeps: usize,
    ) -> (f64, f64) {
        let inv_m = &mass.inv_m;
        let x0 = x.to_vec();
        let eq = EqRows::new(cs, inv_m, &x0);
        let mut now = cs.values();
        let mut delta = vec![0.0; layout.nv()];
        let mut delta_now = vec![0.0; layout.nv()];
        let mut pushed = vec![0.0; rows.len()];
        for _ in 0..sweeps {
            let mut moved = 0.0f64;
            for (r, acc) in rows.iter().zip(pushed.iter_mut()) {
                if matches!(r.source, BodySource::HingeLimit(..)) {
                    continue;
                }
                let phi = self.body_row(layout, r.source, x, v).phi;
                let k = r.jwj(inv_m);
                if k <= 0.0 || (phi >= 0.0 && *acc == 0.0) {
                    continue;
                }
                let next = (*acc - phi / k).max(0.0);
                let s = next - *acc;
                *acc = next;
                moved = moved.max((s * k).abs());
                r.add_wjt_v(inv_m, s, &mut delta);
                r.place(layout, &x0, &delta, x);
            }
            cs.eval(x, None, &mut now);
            delta_now.copy_from_slice(&delta);
            let (m, worst) = eq.sweep(inv_m, &now, &delta_now, &mut delta);
            for &b in &eq.bodies {
                place(layout, b, &x0, &delta, x);
            }
            if moved.max(m) <= 1e-15 || (moved <= 1e-15 && worst <= 1e-13) {
                break;
            }
        }
        let pen = rows
            .iter()
            .filter(|r| !matches!(r.source, BodySource::HingeLimit(..)))
            .map(|r| self.body_row(layout, r.source, x, v).phi)
            .fold(0.0, |m: f64, p| m.max(-p));
        cs.eval(x, None, &mut now);
        (pen, now.c.iter().fold(0.0, |m: f64, c| m.max(c.abs())))
    }
}
