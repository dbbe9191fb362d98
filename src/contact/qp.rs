//! Contact as a QP over velocities, solved by clarabel (interior point).
//!
//! After a step has produced `(x1, v*)`, the rows with `phi(x1) < margin` are active. Positions
//! that penetrate are first pushed out along `W J_n^T` (post-stabilization, Cline & Pai 2003), so
//! that no recorded state penetrates; then the velocity is the solution of
//!
//! ```text
//! min_v  1/2 |v - v*|_M^2  +  sum_i mu_i lambda_i s_i
//! s.t.   J_n,i v >= target_i                        (normal rows, NonnegativeConeT)
//!        (s_i, T_i v) in SOC(dim)                  (friction rows: s_i >= |T_i v|, SecondOrderConeT)
//!        J_eq v = J_eq v*                          (the hard constraints' rows, ZeroConeT)
//! target_i = max(-e_i J_n,i v*, -phi_i / h)   when the row is an impact (Newton's law of
//!                                               restitution)
//!          = -phi_i / h        otherwise (resting or sliding: close at most the gap; a penetration
//!                              the push-out could not remove asks for a separating velocity)
//! ```
//! The unknowns are the velocities of the moving particles; a row's fixed or prescribed particle
//! (a limit to a moving handle) enters with its own velocity, `J_n,known v_known` on the right.
//! A row is an impact when its normal velocity at the step's start exceeds what the step's own
//! acceleration explains, `-vn0 > |vn* - vn0|` (a particle resting under gravity gains
//! `vn* - vn0 = -g h` each step and is not bounced, so resting contact rests).
//!
//! Friction: the normal impulses `lambda_i` (the duals of the normal rows, N s) weight the cost of
//! the tangential speed `s_i >= |T_i v|`, whose minimisation is Coulomb's maximal dissipation with
//! the impulse bound `|lambda_t| <= mu lambda_n`. `lambda` is first taken from the frictionless
//! QP, and the QP is re-solved with the new `lambda` until it settles (staggered projections,
//! Kaufman, Sueda, James & Pai 2008). Unlike the one-shot cone complementarity relaxation
//! (Anitescu 2006: `J_n v - target >= mu |T v|`), a sliding particle does not lift off.
//!
//! The friction impulse acts during the step: the particles it slows are moved by `w h` times
//! their tangential velocity change, `w` the integrator's position weight (the end position's
//! response to a constant extra acceleration, per unit of the end velocity's:
//! [`crate::integrate::constrained::position_weight`]), so that sticking and sliding are exact
//! for every integrator that is exact for constant acceleration (docs/constraints.md).
//!
//! An infeasible or failed QP is returned as [`ContactError::Qp`], which a run records as its
//! divergence. The QP is built each step (clarabel allocates): contact steps are not
//! allocation-free, unlike the rest of the step loop.

use super::{ContactError, ContactSet, Row, Source};
use crate::constraint::{Method, JAC_STRIDE};
use crate::model::soft::Condition;
use crate::system::System;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// What one resolution did.
#[derive(Clone, Copy, Debug, Default)]
pub struct QpStats {
    /// active rows
    pub rows: usize,
    /// QP solves
    pub solves: usize,
    /// interior-point iterations
    pub iterations: usize,
    /// sum of the normal impulses (N s)
    pub impulse: f64,
    /// rows that were impacts (a velocity jump the step's forces do not explain)
    pub impacts: usize,
}

/// The contact QP with its scratch.
#[derive(Default)]
pub struct ContactQp {
    rows: Vec<Row>,
    target: Vec<f64>,
    lambda: Vec<f64>,
    var_of: Vec<usize>,
    dofs: Vec<usize>,
}

const NONE: usize = usize::MAX;

impl ContactQp {
    /// Resolves the contacts of the step from `(x0, v0)` that produced `(x, v)`; `w` is the
    /// integrator's position weight (the friction impulse's velocity change `dv` moves the
    /// particles by `w h dv`).
    pub fn resolve(
        &mut self,
        sys: &System,
        v0: &[f64],
        x: &mut [f64],
        v: &mut [f64],
        h: f64,
        w: f64,
    ) -> Result<QpStats, ContactError> {
        let set = &sys.contacts;
        let inv_m = &sys.mass.inv_m;
        let d = set.dim;
        set.active(x, inv_m, set.settings.margin, &mut self.rows);
        let mut stats = QpStats {
            rows: self.rows.len(),
            ..Default::default()
        };
        if self.rows.is_empty() {
            return Ok(stats);
        }
        set.push_out(&self.rows, inv_m, x, 100);
        for r in self.rows.iter_mut() {
            *r = set.row(r.source, x);
        }
        self.target.clear();
        for r in &self.rows {
            let (vn1, vn0) = (set.jn(r, v), set.jn(r, v0));
            let impact = vn1 < 0.0 && -vn0 > (vn1 - vn0).abs();
            // a penetration the push-out left (rows that contradict each other) asks for a
            // separating velocity, impact or not
            let recover = -r.phi / h;
            stats.impacts += impact as usize;
            self.target.push(if impact {
                (-r.e * vn1).max(recover)
            } else {
                recover
            });
        }
        // the unknowns: velocities of the particles in contact (all moving ones with hard constraints)
        let n_part = inv_m.len() / d;
        self.var_of.clear();
        self.var_of.resize(n_part, NONE);
        self.dofs.clear();
        let eq = !sys.constraints.is_empty() && sys.constraints.settings.method != Method::Penalty;
        let add = |p: usize, var_of: &mut Vec<usize>, dofs: &mut Vec<usize>| {
            if var_of[p] == NONE && inv_m[p * d] != 0.0 {
                var_of[p] = dofs.len();
                for k in 0..d {
                    dofs.push(p * d + k);
                }
            }
        };
        if eq {
            for p in 0..n_part {
                add(p, &mut self.var_of, &mut self.dofs);
            }
        } else {
            for r in &self.rows {
                for &p in &r.parts[..r.np] {
                    add(p, &mut self.var_of, &mut self.dofs);
                }
            }
        }
        let friction = self
            .rows
            .iter()
            .any(|r| r.mu > 0.0 && matches!(r.source, Source::Obstacle(..)));
        self.lambda.clear();
        self.lambda.resize(self.rows.len(), 0.0);
        let mut sol = self.solve_once(sys, x, v, false, eq, &mut stats)?;
        if friction {
            for _ in 0..8 {
                let prev = self.lambda.clone();
                sol = self.solve_once(sys, x, v, true, eq, &mut stats)?;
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
        }
        // the friction impulse acted during the step: move the particles it stopped or slowed by
        // what the integrator would have moved them under it, w h times their tangential velocity
        // change, so that a sticking particle does not creep and a sliding one slides as far as a
        // constant friction force makes it (normal components are left to the push-out, which
        // keeps impacts exact)
        if friction {
            for r in self
                .rows
                .iter()
                .filter(|r| r.mu > 0.0 && matches!(r.source, Source::Obstacle(..)))
            {
                let p = r.parts[0];
                let k = self.var_of[p];
                let mut dv = [0.0; 3];
                for a in 0..d {
                    dv[a] = sol[k + a] - v[p * d + a];
                }
                for other in self
                    .rows
                    .iter()
                    .filter(|o| matches!(o.source, Source::Obstacle(_, q) if q == p))
                {
                    let dn: f64 = (0..d).map(|a| other.jac[a] * dv[a]).sum();
                    for a in 0..d {
                        dv[a] -= dn * other.jac[a];
                    }
                }
                for a in 0..d {
                    x[p * d + a] += w * h * dv[a];
                }
            }
            set.push_out(&self.rows, inv_m, x, 100);
        }
        for (i, &g) in self.dofs.iter().enumerate() {
            v[g] = sol[i];
        }
        stats.impulse = self.lambda.iter().sum();
        Ok(stats)
    }

    fn solve_once(
        &mut self,
        sys: &System,
        x: &[f64],
        v: &[f64],
        friction: bool,
        eq: bool,
        stats: &mut QpStats,
    ) -> Result<Vec<f64>, ContactError> {
        let set: &ContactSet = &sys.contacts;
        let d = set.dim;
        let nv = self.dofs.len();
        let fr: Vec<usize> = if friction {
            (0..self.rows.len())
                .filter(|&i| self.rows[i].mu > 0.0 && matches!(self.rows[i].source, Source::Obstacle(..)))
                .collect()
        } else {
            Vec::new()
        };
        let n = nv + fr.len();
        // objective: 1/2 v^T M v - (M v*)^T v + sum mu lambda s
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        let mut q = vec![0.0; n];
        for (i, &g) in self.dofs.iter().enumerate() {
            pi.push(i);
            pj.push(i);
            pv.push(sys.mass.m[g]);
            q[i] = -sys.mass.m[g] * v[g];
        }
        for (k, &i) in fr.iter().enumerate() {
            q[nv + k] = self.rows[i].mu * self.lambda[i].max(0.0);
        }
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut b = Vec::new();
        let mut cones = Vec::new();
        let mut m = 0;
        // equality rows: J_eq v = J_eq v*
        if eq {
            let cs = &sys.constraints;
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
                        if self.var_of[p] == NONE {
                            continue;
                        }
                        for a in 0..d {
                            ai.push(m);
                            aj.push(self.var_of[p] + a);
                            av.push(jac[r * k + lp * d + a]);
                        }
                    }
                    b.push(jv[cs.offset(e) + r]);
                    m += 1;
                }
            }
            cones.push(SupportedConeT::ZeroConeT(n_eq));
        }
        let first_normal = m;
        for (i, r) in self.rows.iter().enumerate() {
            // J_n v >= target over the unknowns; a particle that is not one (fixed, or a prescribed
            // handle) moves at its own velocity: J_n,known v_known moves to the right-hand side
            let mut known = 0.0;
            for j in 0..r.np {
                let p = r.parts[j];
                for a in 0..d {
                    if self.var_of[p] == NONE {
                        known += r.jac[j * d + a] * v[p * d + a];
                    } else {
                        ai.push(m);
                        aj.push(self.var_of[p] + a);
                        av.push(-r.jac[j * d + a]);
                    }
                }
            }
            b.push(known - self.target[i]);
            m += 1;
        }
        cones.push(SupportedConeT::NonnegativeConeT(self.rows.len()));
        for (k, &i) in fr.iter().enumerate() {
            let r = &self.rows[i];
            let p = r.parts[0];
            // s = b - A x = (s_k, T v)
            ai.push(m);
            aj.push(nv + k);
            av.push(-1.0);
            b.push(0.0);
            for t in 0..d - 1 {
                for a in 0..d {
                    ai.push(m + 1 + t);
                    aj.push(self.var_of[p] + a);
                    av.push(-r.tangents[t][a]);
                }
                b.push(0.0);
            }
            m += d;
            cones.push(SupportedConeT::SecondOrderConeT(d));
        }
        let p_mat = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
        let a_mat = CscMatrix::new_from_triplets(m, n, ai, aj, av);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .max_iter(200)
            .build()
            .map_err(|e| ContactError::Qp(format!("settings: {e:?}")))?;
        let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings)
            .map_err(|e| ContactError::Qp(format!("set-up: {e}")))?;
        solver.solve();
        let s = &solver.solution;
        stats.solves += 1;
        stats.iterations += s.iterations as usize;
        match s.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            other => {
                return Err(ContactError::Qp(format!(
                    "{other:?} with {} active contact rows",
                    self.rows.len()
                )))
            }
        }
        for i in 0..self.rows.len() {
            self.lambda[i] = s.z[first_normal + i];
        }
        if s.x.iter().any(|a| !a.is_finite()) {
            return Err(ContactError::Qp("non-finite solution".into()));
        }
        Ok(s.x[..nv].to_vec())
    }
}
