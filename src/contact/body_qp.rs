//! The contact QP of `qp.rs` over rows of bodies ([`BodyRow`]): the same problem, with the
//! velocity coordinates of rigid bodies among the unknowns,
//!
//! ```text
//! min_v  1/2 |v - v*|_M^2 + sum_i mu_i lambda_i s_i       M = diag(m, m, m, J1, J2, J3, ...)
//! s.t.   J_n,i v >= target_i          (s_i, J_t,i v) in SOC(dim)       J_eq v = J_eq v*
//! ```
//! with `J_n = n^T (G_A - G_B)` and `J_t = t^T (G_A - G_B)` ([`crate::contact::body`]), the same
//! targets (Newton's restitution on impacts, `-phi/h` otherwise), the same staggered friction
//! iterations and the same push-out, now along `W J_n^T` on the layout's tangent map. The
//! particles' rows join as rows of the same form, so particles, bodies and particle-body pairs
//! meet in one QP. It runs when the system has body contacts (`ContactSet::has_body_contacts`);
//! without them `qp.rs` runs alone, as before.
//!
//! For one frictionless contact the solution is the impulse `W J_n^T lambda`,
//! `lambda = (target - J_n v*) / (J_n W J_n^T)`: for a particle on a body, the course's
//! `I = -(1+e) (v_p - v_s).n / (1/m_p + 1/m_s + (r_s x n).J^-1 (r_s x n))`.
//!
//! The friction impulse acted during the step: each body is moved by `w h W J_t^T z_t`, `z_t` the
//! friction cones' duals (the tangential impulses), which is `qp.rs`'s tangential velocity change
//! of a particle. The QP is built each step (clarabel allocates).

use super::body::BodyRow;
use super::qp::Rows;
use super::{ContactError, ContactRow, ContactSet, ContactStats};
use crate::constraint::{ConstraintSet, RowValues, JAC_STRIDE};
use crate::model::Condition;
use crate::model::MAX_K;
use crate::state::{Layout, Mass};
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

const NONE: usize = usize::MAX;

/// The body QP's scratch.
#[derive(Default)]
pub struct BodyQp {
    prows: Vec<ContactRow>,
    rows: Vec<BodyRow>,
    target: Vec<f64>,
    lambda: Vec<f64>,
    var_of: Vec<usize>,
    dofs: Vec<usize>,
    fresh: Vec<BodyRow>,
}

/// One solve's result: the unknowns' velocities and the friction cones' tangential duals.
struct Solved {
    v: Vec<f64>,
    zt: Vec<[f64; 2]>,
}

impl BodyQp {
    /// Resolves the contacts of `set` (particles and bodies) after the step from `v0` that
    /// produced `(x, v)`; `eq` are the hard constraints kept as equality rows, `w` the
    /// integrator's position weight.
    #[allow(clippy::too_many_arguments)]
    pub fn resolve(
        &mut self,
        set: &ContactSet,
        layout: &Layout,
        mass: &Mass,
        eq: Option<&ConstraintSet>,
        v0: &[f64],
        x: &mut [f64],
        v: &mut [f64],
        (h, w): (f64, f64),
    ) -> Result<ContactStats, ContactError> {
        let mut stats = ContactStats::default();
        let margin = set.settings.margin;
        set.active(layout, x, margin, &mut self.prows);
        set.body_active(layout, &self.prows, x, v, margin, &mut self.rows);
        // with hard constraints, the push-out holds their rows (`body_joint_push.rs`)
        let held = eq.filter(|cs| !cs.is_empty());
        let push = |x: &mut [f64], rows: &[BodyRow]| match held {
            Some(cs) => {
                set.body_push_out_held(layout, mass, rows, cs, x, v, 100);
            }
            None => {
                set.body_push_out(layout, mass, rows, x, v, 100);
            }
        };
        if !self.rows.is_empty() {
            push(x, &self.rows);
            if self.join_pushed_in(set, layout, x, v, margin) {
                push(x, &self.rows);
            }
            for i in 0..self.rows.len() {
                self.rows[i] = set.body_row(layout, self.rows[i].source, x, v);
            }
        }
        set.hinge_limit_active(layout, x, v, h, &mut self.rows);
        if self.rows.is_empty() {
            return Ok(stats);
        }
        stats.impacts = self.targets(v0, v, h);
        self.unknowns(layout, mass, eq);
        let friction = self.rows.iter().any(|r| r.nt > 0);
        self.lambda.clear();
        self.lambda.resize(self.rows.len(), 0.0);
        let mut sol = self.solve_once(layout, mass, eq, x, v, false, &mut stats)?;
        if friction {
            for _ in 0..8 {
                let prev = self.lambda.clone();
                sol = self.solve_once(layout, mass, eq, x, v, true, &mut stats)?;
                let change = prev
                    .iter()
                    .zip(&self.lambda)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let scale = self.lambda.iter().fold(0.0f64, |m, l| m.max(l.abs()));
                if change <= 1e-9 * scale.max(1e-300) {
                    break;
                }
            }
            // with hard constraints, no friction position move: the joints' impulses that balance
            // the friction's are not in it (it made two jointed boxes at rest creep 6.5e-8 m in
            // 5 s); friction acts on velocities there
            if held.is_none() {
                self.move_by_friction(layout, mass, &sol, x, w * h);
                push(x, &self.rows);
            }
        }
        for (i, &g) in self.dofs.iter().enumerate() {
            v[g] = sol.v[i];
        }
        Ok(stats)
    }

    /// Adds the body rows the push-out moved into penetration (a box pushed up at two corners
    /// tilts onto the others; a box pushed out of the one above it into the plane): without
    /// them, a stack rocked from one pair of corners to the other, 1e-4 m deep, each step.
    /// Returns whether any were added.
    fn join_pushed_in(
        &mut self,
        set: &ContactSet,
        layout: &Layout,
        x: &[f64],
        v: &[f64],
        margin: f64,
    ) -> bool {
        set.body_active(layout, &[], x, v, margin.min(0.0), &mut self.fresh);
        let before = self.rows.len();
        for r in self.fresh.drain(..) {
            if !self.rows[..before].iter().any(|o| o.source == r.source) {
                self.rows.push(r);
            }
        }
        self.rows.len() > before
    }

    /// The targets, as `qp.rs`'s; returns the number of impacts.
    fn targets(&mut self, v0: &[f64], v: &[f64], h: f64) -> usize {
        self.target.clear();
        let mut impacts = 0;
        for r in &self.rows {
            let (vn1, vn0) = (r.jn_dot(v), r.jn_dot(v0));
            let impact = vn1 < 0.0 && -vn0 > (vn1 - vn0).abs();
            let recover = -r.phi / h;
            impacts += impact as usize;
            self.target.push(if impact {
                (-r.e * vn1).max(recover)
            } else {
                recover
            });
        }
        impacts
    }

    /// The unknowns: the free coordinates of the rows' bodies (and of every free particle, and
    /// every body of a joint, when the hard constraints join).
    fn unknowns(&mut self, layout: &Layout, mass: &Mass, eq: Option<&ConstraintSet>) {
        self.var_of.clear();
        self.var_of.resize(layout.nv(), NONE);
        self.dofs.clear();
        let add = |b: usize, var_of: &mut Vec<usize>, dofs: &mut Vec<usize>| {
            if layout.is_fixed(b) {
                return;
            }
            for g in layout.dofs(b) {
                if var_of[g] == NONE && mass.inv_m[g] > 0.0 {
                    var_of[g] = dofs.len();
                    dofs.push(g);
                }
            }
        };
        if let Some(cs) = eq {
            for p in 0..super::row::n_particles(layout) {
                add(p, &mut self.var_of, &mut self.dofs);
            }
            let joint_ends = cs.bodies.iter().flat_map(|r| r.ends());
            for b in joint_ends.filter_map(|e| crate::rigid::joint::end_body(&e)) {
                add(b, &mut self.var_of, &mut self.dofs);
            }
        }
        for r in &self.rows {
            for &b in &r.bodies[..r.nb] {
                add(b, &mut self.var_of, &mut self.dofs);
            }
        }
    }

    /// Moves each body by `wh W J_t^T z_t` (the friction impulse's velocity change, during the
    /// step).
    fn move_by_friction(&self, layout: &Layout, mass: &Mass, sol: &Solved, x: &mut [f64], wh: f64) {
        // summed in the tangent space first, then each body moved once (no commutators)
        let mut delta = vec![0.0; layout.nv()];
        for (r, z) in self.rows.iter().filter(|r| r.nt > 0).zip(&sol.zt) {
            for i in 0..r.n {
                let g = r.dofs[i];
                let jt_z: f64 = (0..r.nt).map(|t| r.jt[t][i] * z[t]).sum();
                delta[g] += wh * mass.inv_m[g] * jt_z;
            }
        }
        let x0 = x.to_vec();
        for r in self.rows.iter().filter(|r| r.nt > 0) {
            r.place(layout, &x0, &delta, x);
        }
    }

    /// One solve (with friction cones weighted by `lambda` when `friction`).
    #[allow(clippy::too_many_arguments)]
    fn solve_once(
        &mut self,
        layout: &Layout,
        mass: &Mass,
        eq: Option<&ConstraintSet>,
        x: &[f64],
        v: &[f64],
        friction: bool,
        stats: &mut ContactStats,
    ) -> Result<Solved, ContactError> {
        let fr: Vec<usize> = if friction {
            (0..self.rows.len()).filter(|&i| self.rows[i].nt > 0).collect()
        } else {
            Vec::new()
        };
        let nv = self.dofs.len();
        let n = nv + fr.len();
        let (p_mat, q) = self.objective(mass, v, &fr, n);
        let mut a = Rows::default();
        if let Some(cs) = eq {
            self.equality_rows(cs, layout, x, v, &mut a);
        }
        let first_normal = a.b.len();
        self.normal_rows(v, &mut a);
        let first_friction = a.b.len();
        self.friction_rows(&fr, nv, v, &mut a);
        let s = a.solve(n, &p_mat, &q, self.rows.len(), stats)?;
        if s.x.iter().chain(&s.z).any(|a| !a.is_finite()) {
            return Err(ContactError::NonFinite);
        }
        for i in 0..self.rows.len() {
            self.lambda[i] = s.z[first_normal + i];
        }
        let mut zt = Vec::with_capacity(fr.len());
        let mut o = first_friction;
        for &i in &fr {
            let nt = self.rows[i].nt;
            let mut z = [0.0; 2];
            z[..nt].copy_from_slice(&s.z[o + 1..o + 1 + nt]);
            zt.push(z);
            o += 1 + nt;
        }
        Ok(Solved {
            v: s.x[..nv].to_vec(),
            zt,
        })
    }

    /// `1/2 v^T M v - (M v*)^T v + sum mu lambda s`.
    fn objective(&self, mass: &Mass, v: &[f64], fr: &[usize], n: usize) -> (CscMatrix<f64>, Vec<f64>) {
        let nv = self.dofs.len();
        let idx: Vec<usize> = (0..nv).collect();
        let pv: Vec<f64> = self.dofs.iter().map(|&g| mass.m[g]).collect();
        let mut q = vec![0.0; n];
        for (i, &g) in self.dofs.iter().enumerate() {
            q[i] = -mass.m[g] * v[g];
        }
        for (k, &i) in fr.iter().enumerate() {
            q[nv + k] = self.rows[i].mu * self.lambda[i].max(0.0);
        }
        (CscMatrix::new_from_triplets(n, n, idx.clone(), idx, pv), q)
    }

    /// The hard constraints' rows `J_eq v = J_eq v*` (particles; a zero cone).
    fn equality_rows(&self, cs: &ConstraintSet, layout: &Layout, x: &[f64], v: &[f64], a: &mut Rows) {
        let coords = layout.particle_coords();
        let d = coords.dim();
        let first = a.b.len();
        let mut vals = cs.values();
        cs.eval(x, None, &mut vals);
        let n_eq = cs.n_rows();
        let mut jv = vec![0.0; n_eq];
        cs.mul_j(&vals, v, &mut jv);
        for (e, it) in cs.items.iter().enumerate() {
            let k = it.particles().len() * d;
            let jac = &vals.jac[e * JAC_STRIDE..];
            for r in 0..it.rows() {
                for (lp, &p) in it.particles().iter().enumerate() {
                    for c in 0..d {
                        let var = self.var_of[coords.v_dof(p, c)];
                        if var != NONE {
                            a.entry(var, jac[r * k + lp * d + c]);
                        }
                    }
                }
                a.b.push(jv[cs.offset(e) + r]);
            }
        }
        let particle_rows = a.b.len() - first;
        let n_rows = particle_rows + self.joint_rows(cs, &vals, v, a);
        if n_rows > 0 {
            a.cones.push(SupportedConeT::ZeroConeT(n_rows));
        }
    }

    /// The body rows (joints) `J v = J v*` over the unknowns (known coordinates cancel on both
    /// sides); rows with no unknown are left out. Returns the rows written.
    fn joint_rows(&self, cs: &ConstraintSet, vals: &RowValues, v: &[f64], a: &mut Rows) -> usize {
        let mut dofs = [0usize; MAX_K];
        let mut written = 0;
        for j in 0..cs.bodies.len() {
            let e = cs.items.len() + j;
            let k = cs.element_dofs(e, &mut dofs);
            let jac = &vals.jac[e * JAC_STRIDE..];
            for r in 0..cs.element_rows(e) {
                let mut b = 0.0;
                let mut any = false;
                for (i, &g) in dofs[..k].iter().enumerate() {
                    let var = self.var_of[g];
                    if var != NONE {
                        a.entry(var, jac[r * k + i]);
                        b += jac[r * k + i] * v[g];
                        any = true;
                    }
                }
                if any {
                    a.b.push(b);
                    written += 1;
                }
            }
        }
        written
    }

    /// `J_n v >= target`; known coordinates (fixed, prescribed) move to the right-hand side.
    fn normal_rows(&self, v: &[f64], a: &mut Rows) {
        for (i, r) in self.rows.iter().enumerate() {
            let mut known = 0.0;
            for j in 0..r.n {
                let g = r.dofs[j];
                match self.var_of[g] {
                    NONE => known += r.jn[j] * v[g],
                    var => a.entry(var, -r.jn[j]),
                }
            }
            a.b.push(known - self.target[i]);
        }
        a.cones.push(SupportedConeT::NonnegativeConeT(self.rows.len()));
    }

    /// `(s_k, J_t v)` in a second-order cone per friction row (known coordinates' tangential
    /// velocity on the right).
    fn friction_rows(&self, fr: &[usize], nv: usize, v: &[f64], a: &mut Rows) {
        for (k, &i) in fr.iter().enumerate() {
            let r = &self.rows[i];
            a.entry(nv + k, -1.0);
            a.b.push(0.0);
            for t in 0..r.nt {
                let mut known = 0.0;
                for j in 0..r.n {
                    let g = r.dofs[j];
                    match self.var_of[g] {
                        NONE => known += r.jt[t][j] * v[g],
                        var => a.entry(var, -r.jt[t][j]),
                    }
                }
                a.b.push(known);
            }
            a.cones.push(SupportedConeT::SecondOrderConeT(1 + r.nt));
        }
    }
}
