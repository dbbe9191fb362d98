//! The constrained Newton solve ([`Constrained`]) on `(v, mu)` with the KKT rows ([`KktRows`]).

use super::{roundoff_floor, vmax, ExactSwitch, Problem, Strategy, Work};
use crate::constraint::compliant::{row_block, row_terms, CompliantSet};
use crate::constraint::rows::{border_rows, row_weights};
use crate::constraint::{RowValues, JAC_STRIDE};
use crate::integrate::{Options, StepError};
use crate::linalg::{BorderRows, ImplicitMatrix, KktMatrix, SolveCounts};
use crate::model::{Condition, Stiffness, MAX_K};
use crate::system::System;

/// The velocity-level constraint rows of a constrained Newton solve (the KKT system): the hard
/// constraints' rows and the compliant rows of the soft terms stepped in the compliant
/// formulation ([`crate::constraint::compliant`]).
///
/// With hard constraints `C(x) = 0` kept inside the implicit step, the unknowns are the velocity
/// `v` and the constraint impulses `mu` (N s for a rod), the constraint is imposed at the
/// position `xc = xb (+) gc v` the step ends on (`gc = g` for backward Euler and BDF2, `gc = h`
/// for the midpoint rule, whose Newton unknown is the midpoint velocity), and its force acts
/// along the normals at the point `x = xb (+) g v` where the forces are evaluated:
///
/// ```text
/// R(v, mu) = M (v - vb) - g f(x, v) - J(x)^T mu = 0,       C(xc) = 0
/// ```
/// For backward Euler and BDF2 `x = xc`. For the midpoint rule the force along the midpoint
/// normals `J(xm)` keeps the scheme symmetric in time (a constraint force along the end normals
/// `J(x1)` dissipates energy at a rate O(h): it has a component against the motion). A compliant
/// row replaces `C(xc) = 0` by `ks C(xc) + kd J v + mu / g = 0` (`f` then leaves the term out).
/// Each iteration solves, with `R0 = M (v - vb) - g f` (the residual without the rows' force),
/// `R = R0 - J^T mu` (with it), `J` at `x`, `C` at `xc` and `rho` the rows' residuals,
///
/// ```text
/// [ A - g sum_r mu_r H_r   J^T       ] [ dv   ]   [ -R   ]      mu_new = mu + dmu
/// [ J                     -(e + eps)I] [ -dmu ] = [ -rho ]
/// ```
/// with `rho = C/gc`, `e = 0` for a hard row (`C(xc + gc dv) ~ C + gc J dv = 0`: the drift of
/// `C` is corrected) and the compliant rows' residual and compliance `e = 1/(g (ks gc + kd))` of
/// [`row_terms`]: the lower row is `J dv + e mu_new + eps dmu = target` (`target = -C/gc` for a
/// hard row), the increment form of the target equation. Two reasons for the increments:
/// - at the fixed point `dv = 0, dmu = 0` the rows hold exactly: with the target alone the
///   regularization `eps` of [`KktMatrix`] biased the solution to `C = -gc eps mu`, about 1e-13 m
///   on a 1 kg pendulum at h = 0.01, a scaled residual of 1e-11 m/s that a tolerance below it
///   never reached;
/// - the right side is the full residual, which goes to zero: a backward-stable solve's error is
///   about `eps_mach kappa` relative to its solution, and with the total `(dv, mu_new)` as unknown
///   (right side `(-R0, target)`, of the size of the rows' force `J^T mu`, not of the residual)
///   that error stayed at `eps_mach kappa |mu|` however close the iterate was. Measured on the
///   cloth ladder at structural ks = 1e12 (experiments/scenes/cloth-ladder.toml, a taut top
///   edge between two pins whose four rows are redundant to first order, condition estimate
///   `kappa = 2.8e11`, `eps_mach kappa = 6e-5`): updates `|dv|` of 1e-8 .. 1e-7 m/s at every
///   iteration and row residuals in a noise of 5e-12 .. 1.5e-11 m/s (the test asks for 1.3e-12,
///   its round-off floor 1.6e-13), 50 iterations and a failure at step 4. In increments the same
///   step converges in 6 iterations to row residuals of 2e-15 m/s, with the floors unchanged.
///
/// (The target is the linearization of the position-level condition, not `J v = 0`, so that
/// constraint drift does not accumulate; for the midpoint rule `J(xm)` stands in for `J(x1)` in
/// the lower block, which keeps the matrix symmetric and costs a linear rate `~ |v| h / (2 l)` of
/// convergence, the angle between the two normals, since the residuals are exact.)
///
/// The primal block carries the rows' geometric stiffness `-g sum_r mu_r H_r`, the derivative of
/// `-J(x)^T mu` with respect to `v` (`H_r` the rows' second derivatives at `x`, one `k x k` block
/// per element on its stencil; [`row_block`]): PSD-projected per element with the projected
/// stiffness (a rod under tension, `mu < 0`, keeps it; under compression it is clamped), exact
/// with `--stiffness exact`. It is of relative size `g^2 |lambda| / (m l)`, about 10 on the
/// swinging chain of 1 g beads at h = 1/30 s: without it Newton's linear rate exceeded 1 and the
/// rod chain failed at step 7 (backward Euler); with it Newton converges quadratically (3.3
/// iterations a step there). Each iteration line-searches `(v, mu) += alpha (dv, mu_new - mu)` on
/// the merit `sum_i R_i^2 / m_i + sum_r rho_r^2 / (J_r W J_r^T)` (both in kg m^2/s^2), `rho_r` the
/// row's residual (`C / gc` for a hard row, [`row_terms`]' for a compliant one; m/s). It stops when
/// `max |R_i / m_i|` is below `atol + rtol max |v|` and `max |rho_r|` below a hundredth of it (a
/// position error over the step, which accumulates), or their round-off
/// floors: for `R`, the plain floor (`roundoff_floor`) plus the rows' force's
/// `64 eps max_i |(J^T mu)_i| / m_i` (`R = R0 - J^T mu` cancels near the solution); for the rows,
/// `eps (16 (1 + max |xc|) / gc + 64 max_r e_r |mu_r|)` (the evaluation of `C` at positions of size
/// `|xc|`, and the compliant rows' `mu / g` term).
pub struct KktRows {
    /// the bordered matrix and its factorization
    pub kkt: KktMatrix,
    /// the rows as the KKT matrix's plain data
    border: BorderRows,
    /// whether the hard constraints are rows here (the first `mh` rows, `ih` elements)
    hard: bool,
    mh: usize,
    ih: usize,
    /// the soft elements stepped as compliant rows (rows `mh ..`, elements `ih ..`)
    soft: CompliantSet,
    /// `(ks, kd)` of every compliant row (index `r - mh`)
    soft_k: Vec<(f64, f64)>,
    /// the rows at the current iterate and at the line search's trial point
    now: RowPoint,
    trial: RowPoint,
    z: Vec<f64>,
    /// the impulses of the last step (N s); a warm start for the next
    pub mu: Vec<f64>,
    mu_new: Vec<f64>,
    mu_try: Vec<f64>,
    w: Vec<f64>,
    jt: Vec<f64>,
    /// the compliance of every row (zero for the hard ones)
    comp: Vec<f64>,
    /// the values of the rows' geometric stiffness blocks `-g sum_r mu_r H_r`
    hvals: Vec<f64>,
}

/// The constraint rows at one iterate: `J` (and `C`, `Cdot` of the compliant rows) at the force
/// point `x`, the hard rows' `C` at `xc`.
struct RowPoint {
    vals: RowValues,
    cvals: RowValues,
    xc: Vec<f64>,
}

impl RowPoint {
    /// `J` (and the compliant rows' `Cdot = J v`) at `x`, `C` at `xc = xb (+) gc v` (the same
    /// point unless `gc != g`).
    fn eval(&mut self, p: &Problem, rows: &KktRowsShape, x: &[f64], v: &[f64]) {
        let set = &p.sys.constraints;
        let apart = p.gc != p.g;
        if apart {
            self.xc.copy_from_slice(p.xb);
            p.sys.layout.advance(&mut self.xc, v, p.gc);
        } else {
            self.xc.copy_from_slice(x);
        }
        if rows.hard {
            set.eval(x, None, &mut self.vals);
            if apart {
                set.eval(&self.xc, None, &mut self.cvals);
            }
        }
        rows.soft
            .eval(&p.sys.forces, x, v, rows.mh, rows.ih, &mut self.vals);
        if apart {
            rows.soft
                .eval(&p.sys.forces, &self.xc, v, rows.mh, rows.ih, &mut self.cvals);
        }
    }
    /// `C` at `xc`.
    fn c(&self, p: &Problem) -> &[f64] {
        if p.gc != p.g {
            &self.cvals.c
        } else {
            &self.vals.c
        }
    }
}

/// What [`RowPoint::eval`] needs of the rows' layout.
struct KktRowsShape<'a> {
    hard: bool,
    mh: usize,
    ih: usize,
    soft: &'a CompliantSet,
}

impl KktRows {
    /// The rows of `sys`: its hard constraints when `hard`, and the soft elements `mask` marks
    /// as compliant rows.
    pub(super) fn new(
        sys: &System,
        matrix: &ImplicitMatrix,
        hard: bool,
        mask: &[Vec<bool>],
    ) -> Result<Self, StepError> {
        let set = &sys.constraints;
        let soft = CompliantSet::new(&sys.forces, sys.layout.dim, mask);
        let (mh, ih) = if hard {
            (set.n_rows(), set.n_elements())
        } else {
            (0, 0)
        };
        let (m, nx, nv) = (mh + soft.n_rows(), sys.layout.nx(), sys.nv());
        let mut border = if hard {
            border_rows(set)
        } else {
            BorderRows::default()
        };
        soft.push_border(&sys.forces, &mut border, mh, ih);
        border.m = m;
        let mut soft_k = Vec::with_capacity(soft.n_rows());
        soft.for_rows(|_, ks, kd| soft_k.push((ks, kd)));
        let items = ih + soft.len();
        let values = || RowValues {
            c: vec![0.0; m],
            cdot: vec![0.0; m],
            jdot_v: vec![0.0; m],
            jac: vec![0.0; items * JAC_STRIDE],
        };
        let point = || RowPoint {
            vals: values(),
            cvals: values(),
            xc: vec![0.0; nx],
        };
        Ok(KktRows {
            kkt: KktMatrix::new(matrix, &border)?,
            hvals: vec![0.0; border.block_values()],
            border,
            hard,
            mh,
            ih,
            soft,
            soft_k,
            now: point(),
            trial: point(),
            z: vec![0.0; matrix.n() + m],
            mu: vec![0.0; m],
            mu_new: vec![0.0; m],
            mu_try: vec![0.0; m],
            w: vec![0.0; m],
            jt: vec![0.0; nv],
            comp: vec![0.0; m],
        })
    }

    /// Whether some soft term is stepped as compliant rows.
    pub fn has_compliant(&self) -> bool {
        !self.soft.is_empty()
    }

    /// The linearized step's KKT solve (see `Newton::linear_solve`): `rhs` (free coordinates)
    /// becomes `dv`, the row targets are `J dv = -(C0 / h + J v0 + h/2 Jdot v0)` (hard rows only:
    /// the linearized step is primal in every soft term).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn linear_solve(
        &mut self,
        matrix: &ImplicitMatrix,
        sys: &System,
        x0: &[f64],
        v0: &[f64],
        h: f64,
        rhs: &mut [f64],
        counts: &mut SolveCounts,
    ) -> Result<(), StepError> {
        let vals = &mut self.now.vals;
        sys.constraints.eval(x0, Some(v0), vals);
        self.kkt.fill(matrix, &vals.jac, &sys.mass.inv_m, None, None);
        counts.factorizations += 1;
        self.kkt.factor()?;
        counts.note_condition(self.kkt.pivot_ratio());
        let n = matrix.n();
        self.z[..n].copy_from_slice(rhs);
        for r in 0..self.mu.len() {
            self.z[n + r] = -(vals.c[r] / h + vals.cdot[r] + 0.5 * h * vals.jdot_v[r]);
        }
        counts.solves += 1;
        self.kkt.solve(&mut self.z)?;
        rhs.copy_from_slice(&self.z[..n]);
        for r in 0..self.mu.len() {
            self.mu[r] = -self.z[n + r];
        }
        Ok(())
    }

    /// `jt = J^T mu` at the point `pt` (`trial` or current).
    fn add_jt(&mut self, sys: &System, trial: bool) {
        let (pt, mu) = if trial {
            (&self.trial, &self.mu_try)
        } else {
            (&self.now, &self.mu)
        };
        self.jt.iter_mut().for_each(|a| *a = 0.0);
        if self.hard {
            sys.constraints.add_jt(&pt.vals, mu, &mut self.jt);
        }
        self.soft
            .add_jt(&sys.forces, &pt.vals, mu, self.mh, self.ih, &mut self.jt);
    }

    /// Round-off floor of the constraint force in the scaled residual (m/s):
    /// `64 eps max_i |(J^T mu)_i| / m_i` (`J` at the current iterate). Near the solution
    /// `R_i = R0_i - (J^T mu)_i` is the difference of two nearly equal terms, each computed to a
    /// relative `eps`.
    fn force_floor(&mut self, sys: &System) -> f64 {
        self.add_jt(sys, false);
        let inv_m = &sys.mass.inv_m;
        let max = self
            .jt
            .iter()
            .zip(inv_m)
            .fold(0.0f64, |m, (f, im)| m.max((f * im).abs()));
        64.0 * f64::EPSILON * max
    }

    /// Row `r`'s `(residual, target, compliance)` at the point `pt` with impulse `mu`: a hard
    /// row's `(C/gc, -C/gc, 0)`, a compliant row's [`row_terms`] (`C` at `xc`, `J v` at `x`).
    fn row(&self, p: &Problem, pt: &RowPoint, mu: f64, r: usize) -> (f64, f64, f64) {
        let c = pt.c(p)[r];
        if r < self.mh {
            return (c / p.gc, -c / p.gc, 0.0);
        }
        let (ks, kd) = self.soft_k[r - self.mh];
        row_terms(ks, kd, c, pt.vals.cdot[r], mu, p.g, p.gc)
    }

    /// The constrained merit at the current (`trial` false) or trial point: `(merit,
    /// max |R_i / m_i|, max |row residual|, max_r e_r |mu_r|)` with `R = r0 - J^T mu`.
    fn merit(&mut self, p: &Problem, r0: &[f64], trial: bool) -> (f64, f64, f64, f64) {
        self.add_jt(p.sys, trial);
        let inv_m = &p.sys.mass.inv_m;
        let (mut merit, mut sr, mut sc, mut mf) = (0.0, 0.0f64, 0.0f64, 0.0f64);
        for i in 0..r0.len() {
            let im = inv_m[i];
            if im != 0.0 {
                let r = r0[i] - self.jt[i];
                merit += r * r * im;
                sr = sr.max((r * im).abs());
            }
        }
        let (pt, mu) = if trial {
            (&self.trial, &self.mu_try)
        } else {
            (&self.now, &self.mu)
        };
        row_weights(&self.border, &pt.vals.jac, inv_m, &mut self.w);
        for r in 0..self.mu.len() {
            if self.w[r] > 0.0 {
                let (e, _, comp) = self.row(p, pt, mu[r], r);
                merit += e * e / self.w[r];
                sc = sc.max(e.abs());
                mf = mf.max(comp * mu[r].abs());
            }
        }
        (merit, sr, sc, mf)
    }

    /// The rows' geometric stiffness `-g sum_r mu_r H_r` (`H_r` at `x`), one block per element,
    /// into `hvals`; each block projected to PSD when `projected` (kept for a rod under tension,
    /// clamped under compression).
    fn geometric(&mut self, p: &Problem, x: &[f64], projected: bool) {
        let pc = p.sys.constraints.coords();
        let (mu, g) = (&self.mu, p.g);
        let mut off = 0;
        let hv = &mut self.hvals;
        let block = |cond: &dyn Condition, first: usize, off: &mut usize, hv: &mut [f64]| {
            let mut xl = [0.0; MAX_K];
            let k = pc.gather_x(cond.particles(), x, &mut xl);
            let rows = cond.rows();
            let out = &mut hv[*off..*off + k * k];
            *off += k * k;
            row_block(cond, &xl[..k], &mu[first..first + rows], -g, projected, out);
        };
        if self.hard {
            let set = &p.sys.constraints;
            for (e, it) in set.items.iter().enumerate() {
                block(it, set.offset(e), &mut off, hv);
            }
            off = body_blocks(set, x, mu, -g, projected, hv, off);
        }
        let mh = self.mh;
        self.soft
            .for_elements(&p.sys.forces, |cond, first| block(cond, mh + first, &mut off, hv));
    }
}

/// The body rows' geometric stiffness `scale sum_r mu_r K_r` (symmetrized; projected to PSD when
/// `projected`), one `k x k` block per element from `hv[off..]`, in [`border_rows`]' order;
/// returns the offset after them.
fn body_blocks(
    set: &crate::constraint::ConstraintSet,
    x: &[f64],
    mu: &[f64],
    scale: f64,
    projected: bool,
    hv: &mut [f64],
    mut off: usize,
) -> usize {
    let Some(layout) = set.body_layout() else {
        return off;
    };
    let mut raw = [0.0; MAX_K * MAX_K];
    for (j, r) in set.bodies.iter().enumerate() {
        let e = set.items.len() + j;
        let k = set.element_dofs(e, &mut [0; MAX_K]);
        let o = set.offset(e);
        r.geometric(layout, x, &mu[o..o + r.rows()], &mut raw);
        let out = &mut hv[off..off + k * k];
        for i in 0..k {
            for c in 0..k {
                out[i * k + c] = 0.5 * scale * (raw[i * k + c] + raw[c * k + i]);
            }
        }
        if projected {
            project_psd_active(out, k);
        }
        off += k * k;
    }
    off
}

/// [`crate::model::project_psd`] of a `k x k` block on its active coordinates alone (those whose
/// row or column holds a nonzero): a ball joint's block is nonzero only on the two rotation
/// blocks (6 of 12), so the Jacobi sweeps run on 6 x 6. The result is the same, bit for bit:
/// the Jacobi rotations skip zero pivots and leave zero rows and columns zero, and their
/// eigenvalues (0) are dropped by the projection.
fn project_psd_active(out: &mut [f64], k: usize) {
    let mut act = [0usize; MAX_K];
    let mut m = 0;
    for i in 0..k {
        if (0..k).any(|j| out[i * k + j] != 0.0 || out[j * k + i] != 0.0) {
            act[m] = i;
            m += 1;
        }
    }
    if m == k {
        crate::model::project_psd(out, k);
        return;
    }
    let mut sub = [0.0; MAX_K * MAX_K];
    for (a, &i) in act[..m].iter().enumerate() {
        for (b, &j) in act[..m].iter().enumerate() {
            sub[a * m + b] = out[i * k + j];
        }
    }
    if m > 0 {
        crate::model::project_psd(&mut sub[..m * m], m);
    }
    out[..k * k].iter_mut().for_each(|o| *o = 0.0);
    for (a, &i) in act[..m].iter().enumerate() {
        for (b, &j) in act[..m].iter().enumerate() {
            out[i * k + j] = sub[a * m + b];
        }
    }
}

/// The constrained solve on `(v, mu)` with the KKT system (see [`KktRows`]).
pub(super) struct Constrained<'a> {
    rows: &'a mut KktRows,
    gc: f64,
    projected: bool,
    merit: f64,
    sr: f64,
    sc: f64,
    /// `max_r e_r |mu_r|`: the round-off scale of the compliant rows' `mu / g` term
    mf: f64,
    /// the merit terms of the last trial point (for a watchdog step)
    last_try: (f64, f64, f64, f64),
    /// the residual before the last accepted step, and the exact-stiffness switch (as `Plain`'s:
    /// an iteration that reduces the residual by less than 4 makes the next ones exact; an exact
    /// one without descent goes back to projected for the rest of the solve)
    before: f64,
    exact: ExactSwitch,
}

impl<'a> Constrained<'a> {
    /// The solve on `rows`, the forces at `xb (+) g v`, the hard constraints imposed at
    /// `xb (+) gc v`; the rows' geometric stiffness projected to PSD when `stiffness` is projected.
    pub(super) fn new(rows: &'a mut KktRows, gc: f64, stiffness: Stiffness) -> Self {
        Constrained {
            rows,
            gc,
            projected: stiffness == Stiffness::Projected,
            merit: 0.0,
            sr: 0.0,
            sc: 0.0,
            mf: 0.0,
            last_try: (0.0, 0.0, 0.0, 0.0),
            before: f64::INFINITY,
            exact: ExactSwitch::default(),
        }
    }

    /// Round-off floor of the rows' residual at the current iterate: `16 eps (1 + max |xc|) / gc`
    /// (`C` evaluated at positions of size `|xc|`), plus
    /// `64 eps max_r e_r |mu_r|` (the compliant rows' `mu / g` term).
    fn cfloor(&self) -> f64 {
        let x = 1.0 + vmax(&self.rows.now.xc);
        f64::EPSILON * (16.0 * x / self.gc + 64.0 * self.mf)
    }
}

impl Strategy for Constrained<'_> {
    fn mode(&self, opts: &Options) -> Stiffness {
        self.exact.mode(opts)
    }
    fn evaluate(&mut self, p: &Problem, x: &[f64], v: &[f64], r: &[f64], _rm: (f64, f64)) {
        let rows = &mut *self.rows;
        let shape = KktRowsShape {
            hard: rows.hard,
            mh: rows.mh,
            ih: rows.ih,
            soft: &rows.soft,
        };
        rows.now.eval(p, &shape, x, v);
        (self.merit, self.sr, self.sc, self.mf) = self.rows.merit(p, r, false);
    }
    fn merit(&self) -> f64 {
        self.merit
    }
    /// The rows' residual to a hundredth of the tolerance: `C / gc` is a position error over the
    /// step, which accumulates over the run (with quadratic convergence one more iteration costs
    /// little and keeps a rod's length to round-off, as the slower solve without the geometric
    /// stiffness did by overshooting the tolerance).
    fn converged(&self, tolv: f64, floor: f64) -> bool {
        self.sr <= tolv.max(floor) && self.sc <= (0.01 * tolv).max(self.cfloor())
    }
    fn residual(&self) -> f64 {
        self.sr.max(self.sc)
    }
    fn direction(
        &mut self,
        p: &Problem,
        m: &ImplicitMatrix,
        w: &mut Work,
        counts: &mut SolveCounts,
    ) -> Result<f64, StepError> {
        let rows = &mut *self.rows;
        let floor = roundoff_floor(m, &w.x, p.sys, p.g) + rows.force_floor(p.sys);
        self.before = self.sr.max(self.sc);
        rows.geometric(p, &w.x, self.projected && !self.exact.on);
        let n = m.n();
        // the whole system in increments: the right side is the full residual (-R, -rho), with
        // `rows.jt = J^T mu` from `force_floor`
        for (o, &d) in rows.z[..n].iter_mut().zip(&m.dof_of) {
            *o = -(w.r[d] - rows.jt[d]);
        }
        for r in 0..rows.mu.len() {
            let (res, _, comp) = rows.row(p, &rows.now, rows.mu[r], r);
            rows.comp[r] = comp;
            rows.z[n + r] = -res;
        }
        let jac = &rows.now.vals.jac;
        rows.kkt
            .fill(m, jac, &p.sys.mass.inv_m, Some(&rows.hvals), Some(&rows.comp));
        counts.factorizations += 1;
        rows.kkt.factor()?;
        counts.note_condition(rows.kkt.pivot_ratio());
        counts.solves += 1;
        rows.kkt.solve(&mut rows.z)?;
        m.scatter(&rows.z[..n], &mut w.dv);
        for ((new, mu), z) in rows.mu_new.iter_mut().zip(&rows.mu).zip(&rows.z[n..]) {
            *new = mu - z;
        }
        Ok(floor)
    }
    fn try_step(&mut self, p: &Problem, w: &Work, alpha: f64, _rm: (f64, f64)) -> bool {
        let rows = &mut *self.rows;
        for r in 0..rows.mu.len() {
            rows.mu_try[r] = rows.mu[r] + alpha * (rows.mu_new[r] - rows.mu[r]);
        }
        let shape = KktRowsShape {
            hard: rows.hard,
            mh: rows.mh,
            ih: rows.ih,
            soft: &rows.soft,
        };
        rows.trial.eval(p, &shape, &w.x_try, &w.v_try);
        let (m_try, sr_try, sc_try, mf_try) = rows.merit(p, &w.r_try, true);
        self.last_try = (m_try, sr_try, sc_try, mf_try);
        if !(m_try.is_finite() && m_try <= (1.0 - 1e-4 * alpha) * self.merit) {
            return false;
        }
        std::mem::swap(&mut rows.now, &mut rows.trial);
        std::mem::swap(&mut rows.mu, &mut rows.mu_try);
        (self.merit, self.sr, self.sc, self.mf) = (m_try, sr_try, sc_try, mf_try);
        true
    }
    /// With compliant rows: a nearly inextensible row that must leave its straight line (a taut
    /// cloth edge between two pins, rows with no transverse component at rest) couples its
    /// impulse and its transverse velocity bilinearly (`mu J_perp`, `J_perp ~ z / l`), so the
    /// full step's residual `R` misses `dmu dJ`, about half the support, and the merit refuses
    /// every full step while backtracking crawls (`C` shrinks by 12% an iteration at
    /// `alpha = 1/8`): the full step is taken anyway, as `Plain`'s watchdog does.
    fn watchdog(&self) -> bool {
        self.rows.has_compliant()
    }
    fn take(&mut self, _p: &Problem, _w: &Work, _rm: (f64, f64)) {
        let rows = &mut *self.rows;
        // the refused try_step at alpha = 1 left the trial point's rows in `trial`, `mu_try`
        std::mem::swap(&mut rows.now, &mut rows.trial);
        std::mem::swap(&mut rows.mu, &mut rows.mu_try);
        (self.merit, self.sr, self.sc, self.mf) = self.last_try;
    }
    fn retry(&mut self) -> bool {
        self.exact.retry()
    }
    fn small_step_converged(&self, tolv: f64) -> bool {
        self.sc <= (0.01 * tolv).max(self.cfloor())
    }
    fn after_step(&mut self, m: &ImplicitMatrix, _opts: &Options) {
        // only with compliant rows (the soft terms' projected stiffness is what makes Newton slow)
        let eligible = self.projected && self.rows.has_compliant() && m.symmetric;
        self.exact.after_step(eligible, self.sr.max(self.sc), self.before);
    }
}
