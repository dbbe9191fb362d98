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
//! response to a constant extra acceleration, per unit of the end velocity's), so that sticking
//! and sliding are exact for every integrator that is exact for constant acceleration
//! (docs/constraints.md).
//!
//! The hard constraints (unless kept by penalty) enter as equality rows: the QP holds them from
//! its construction ([`ContactQp::new`]) and evaluates them at each step's positions.
//!
//! An infeasible or failed QP is returned as a [`ContactError`], which a run records as its
//! divergence. The QP is built each step (clarabel allocates): contact steps are not
//! allocation-free, unlike the rest of the step loop.

use super::{ContactError, ContactRow, ContactSet, Source};
use crate::constraint::{ConstraintSet, Method, JAC_STRIDE};
use crate::model::Condition;
use crate::state::{Layout, Mass, ParticleCoords};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolution, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// What one resolution did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ContactStats {
    /// QP solves
    pub solves: usize,
    /// interior-point iterations
    pub iterations: usize,
    /// rows that were impacts (a velocity jump the step's forces do not explain)
    pub impacts: usize,
}

/// The contact QP with its scratch.
pub struct ContactQp {
    /// the hard constraints, kept as equality rows (`None` without, or under penalty)
    eq: Option<ConstraintSet>,
    rows: Vec<ContactRow>,
    target: Vec<f64>,
    lambda: Vec<f64>,
    var_of: Vec<usize>,
    dofs: Vec<usize>,
    /// the QP over rows of bodies, when the system has body contacts (`body_qp.rs`)
    body: super::body_qp::BodyQp,
}

const NONE: usize = usize::MAX;

/// The constraint matrix `A` of the QP as triplets, row by row, with its right-hand side `b` and
/// cones (the particle QP's and the body QP's, `super::body_qp`).
#[derive(Default)]
pub(super) struct Rows {
    pub(super) i: Vec<usize>,
    pub(super) j: Vec<usize>,
    pub(super) v: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
}

impl Rows {
    /// `A[m, j] = v` in the row being written (`m`, the rows finished so far).
    #[inline]
    pub(super) fn entry(&mut self, j: usize, v: f64) {
        self.i.push(self.b.len());
        self.j.push(j);
        self.v.push(v);
    }
    /// Finishes the row with `b[m] = b`.
    #[inline]
    fn end(&mut self, b: f64) {
        self.b.push(b);
    }

    /// Solves `min 1/2 u^T P u + q^T u` subject to these rows over `n` unknowns with clarabel
    /// (tolerances 1e-12, at most 200 iterations), counting the solve and its iterations in
    /// `stats`; a status other than solved is an error naming `n_contacts` rows.
    pub(super) fn solve(
        self,
        n: usize,
        p_mat: &CscMatrix<f64>,
        q: &[f64],
        n_contacts: usize,
        stats: &mut ContactStats,
    ) -> Result<DefaultSolution<f64>, ContactError> {
        let a_mat = CscMatrix::new_from_triplets(self.b.len(), n, self.i, self.j, self.v);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .max_iter(200)
            .build()
            .map_err(|e| ContactError::Settings(format!("{e:?}")))?;
        let mut solver = DefaultSolver::new(p_mat, q, &a_mat, &self.b, &self.cones, settings)
            .map_err(|e| ContactError::SetUp(e.to_string()))?;
        solver.solve();
        stats.solves += 1;
        stats.iterations += solver.solution.iterations as usize;
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution),
            status => Err(ContactError::Unsolved {
                status,
                rows: n_contacts,
            }),
        }
    }
}

impl ContactQp {
    /// The QP of a system whose hard constraints are `constraints`: unless they are kept by
    /// penalty, their rows `J_eq v = J_eq v*` join every contact QP.
    pub fn new(constraints: &ConstraintSet) -> Self {
        let eq = !constraints.is_empty() && constraints.settings.method != Method::Penalty;
        ContactQp {
            eq: eq.then(|| constraints.clone()),
            rows: Vec::new(),
            target: Vec::new(),
            lambda: Vec::new(),
            var_of: Vec::new(),
            dofs: Vec::new(),
            body: Default::default(),
        }
    }

    /// Resolves the contacts of `set` after the step from `(x0, v0)` that produced `(x, v)`;
    /// `w` is the integrator's position weight (the friction impulse's velocity change `dv`
    /// moves the particles by `w h dv`).
    #[allow(clippy::too_many_arguments)]
    pub fn resolve(
        &mut self,
        set: &ContactSet,
        layout: &Layout,
        mass: &Mass,
        v0: &[f64],
        x: &mut [f64],
        v: &mut [f64],
        h: f64,
        w: f64,
    ) -> Result<ContactStats, ContactError> {
        if set.has_body_contacts() || set.has_hinge_limits() {
            let eq = self.eq.as_ref();
            return self.body.resolve(set, layout, mass, eq, v0, x, v, (h, w));
        }
        let coords = layout.particle_coords();
        let mut stats = ContactStats::default();
        set.active(layout, x, set.settings.margin, &mut self.rows);
        if self.rows.is_empty() {
            return Ok(stats);
        }
        set.push_out(layout, mass, &self.rows, x, 100);
        for r in self.rows.iter_mut() {
            *r = set.row(coords, r.source, x);
        }
        stats.impacts = self.targets(v0, v, h);
        self.unknowns(layout);
        let friction = self.rows.iter().any(ContactRow::has_friction);
        self.lambda.clear();
        self.lambda.resize(self.rows.len(), 0.0);
        let mut sol = self.solve_once(coords, mass, x, v, false, &mut stats)?;
        if friction {
            for _ in 0..8 {
                let prev = self.lambda.clone();
                sol = self.solve_once(coords, mass, x, v, true, &mut stats)?;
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
            self.move_by_friction(coords, &sol, x, v, w * h);
            set.push_out(layout, mass, &self.rows, x, 100);
        }
        for (i, &g) in self.dofs.iter().enumerate() {
            v[g] = sol[i];
        }
        Ok(stats)
    }

    /// The normal rows' targets from the velocities at the step's start (`v0`) and end (`v`);
    /// returns the number of impacts.
    fn targets(&mut self, v0: &[f64], v: &[f64], h: f64) -> usize {
        self.target.clear();
        let mut impacts = 0;
        for r in &self.rows {
            let (vn1, vn0) = (r.jn(v), r.jn(v0));
            let impact = vn1 < 0.0 && -vn0 > (vn1 - vn0).abs();
            // a penetration the push-out left (rows that contradict each other) asks for a
            // separating velocity, impact or not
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

    /// The unknowns: the velocities of the free particles in contact (of every free particle
    /// when the hard constraints join the QP).
    fn unknowns(&mut self, layout: &Layout) {
        let coords = layout.particle_coords();
        let n_part = super::row::n_particles(layout);
        self.var_of.clear();
        self.var_of.resize(n_part, NONE);
        self.dofs.clear();
        let add = |p: usize, var_of: &mut Vec<usize>, dofs: &mut Vec<usize>| {
            if var_of[p] == NONE && !layout.is_fixed(p) {
                var_of[p] = dofs.len();
                for k in 0..coords.dim() {
                    dofs.push(coords.v_dof(p, k));
                }
            }
        };
        if self.eq.is_some() {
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
    }

    /// The friction impulse acted during the step: moves the particles it stopped or slowed by
    /// what the integrator would have moved them under it, `wh = w h` times their tangential
    /// velocity change (the solution `sol` less `v`), so that a sticking particle does not creep
    /// and a sliding one slides as far as a constant friction force makes it (normal components
    /// are left to the push-out, which keeps impacts exact).
    fn move_by_friction(&self, coords: ParticleCoords, sol: &[f64], x: &mut [f64], v: &[f64], wh: f64) {
        let d = coords.dim();
        for r in self.rows.iter().filter(|r| r.has_friction()) {
            let p = r.parts[0];
            let k = self.var_of[p];
            let mut dv = [0.0; 3];
            for a in 0..d {
                dv[a] = sol[k + a] - v[coords.v_dof(p, a)];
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
                x[coords.x_dof(p, a)] += wh * dv[a];
            }
        }
    }

    /// One QP solve (with friction cones weighted by `lambda` when `friction`); returns the
    /// unknowns' velocities and sets `lambda` to the normal rows' duals.
    fn solve_once(
        &mut self,
        coords: ParticleCoords,
        mass: &Mass,
        x: &[f64],
        v: &[f64],
        friction: bool,
        stats: &mut ContactStats,
    ) -> Result<Vec<f64>, ContactError> {
        let fr: Vec<usize> = if friction {
            (0..self.rows.len())
                .filter(|&i| self.rows[i].has_friction())
                .collect()
        } else {
            Vec::new()
        };
        let nv = self.dofs.len();
        let n = nv + fr.len();
        let (p_mat, q) = self.objective(mass, v, &fr, n);
        let mut a = Rows::default();
        if let Some(cs) = &self.eq {
            self.equality_rows(cs, coords, x, v, &mut a);
        }
        let first_normal = a.b.len();
        self.normal_rows(coords, v, &mut a);
        self.friction_rows(coords, &fr, nv, &mut a);
        let s = a.solve(n, &p_mat, &q, self.rows.len(), stats)?;
        for i in 0..self.rows.len() {
            self.lambda[i] = s.z[first_normal + i];
        }
        if s.x.iter().any(|a| !a.is_finite()) {
            return Err(ContactError::NonFinite);
        }
        Ok(s.x[..nv].to_vec())
    }

    /// The objective `1/2 v^T M v - (M v*)^T v + sum mu lambda s` over `n` unknowns (the
    /// velocities, then one tangential speed `s` per friction row `fr`).
    fn objective(&self, mass: &Mass, v: &[f64], fr: &[usize], n: usize) -> (CscMatrix<f64>, Vec<f64>) {
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        let mut q = vec![0.0; n];
        for (i, &g) in self.dofs.iter().enumerate() {
            pi.push(i);
            pj.push(i);
            pv.push(mass.m[g]);
            q[i] = -mass.m[g] * v[g];
        }
        let nv = self.dofs.len();
        for (k, &i) in fr.iter().enumerate() {
            q[nv + k] = self.rows[i].mu * self.lambda[i].max(0.0);
        }
        (CscMatrix::new_from_triplets(n, n, pi, pj, pv), q)
    }

    /// The hard constraints' rows `J_eq v = J_eq v*` at `x` (a zero cone).
    fn equality_rows(&self, cs: &ConstraintSet, coords: ParticleCoords, x: &[f64], v: &[f64], a: &mut Rows) {
        let d = coords.dim();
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
                    for c in 0..d {
                        a.entry(self.var_of[p] + c, jac[r * k + lp * d + c]);
                    }
                }
                a.end(jv[cs.offset(e) + r]);
            }
        }
        // body rows (joints) are not QP rows yet: only the particle constraints' rows
        let n_items: usize = cs.items.iter().map(|it| it.rows()).sum();
        if n_items > 0 {
            a.cones.push(SupportedConeT::ZeroConeT(n_items));
        }
    }

    /// The normal rows `J_n v >= target` over the unknowns (a nonnegative cone). A particle that
    /// is not one (fixed, or a prescribed handle) moves at its own velocity: `J_n,known v_known`
    /// moves to the right-hand side.
    fn normal_rows(&self, coords: ParticleCoords, v: &[f64], a: &mut Rows) {
        let d = coords.dim();
        for (i, r) in self.rows.iter().enumerate() {
            let mut known = 0.0;
            for j in 0..r.np {
                let p = r.parts[j];
                for c in 0..d {
                    if self.var_of[p] == NONE {
                        known += r.jac[j * d + c] * v[coords.v_dof(p, c)];
                    } else {
                        a.entry(self.var_of[p] + c, -r.jac[j * d + c]);
                    }
                }
            }
            a.end(known - self.target[i]);
        }
        a.cones.push(SupportedConeT::NonnegativeConeT(self.rows.len()));
    }

    /// The friction rows `(s_k, T v)` in a second-order cone each, `s_k` the unknown `nv + k`.
    fn friction_rows(&self, coords: ParticleCoords, fr: &[usize], nv: usize, a: &mut Rows) {
        let d = coords.dim();
        for (k, &i) in fr.iter().enumerate() {
            let r = &self.rows[i];
            let p = r.parts[0];
            // s = b - A x = (s_k, T v)
            a.entry(nv + k, -1.0);
            a.end(0.0);
            for t in 0..d - 1 {
                for c in 0..d {
                    a.entry(self.var_of[p] + c, -r.tangents[t][c]);
                }
                a.end(0.0);
            }
            a.cones.push(SupportedConeT::SecondOrderConeT(d));
        }
    }
}
