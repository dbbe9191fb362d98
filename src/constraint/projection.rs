//! Projection: SHAKE on positions, then the velocity projection of RATTLE.
//!
//! After an unconstrained position update `x~`, SHAKE (Ryckaert, Ciccotti & Berendsen 1977) finds
//! multipliers `mu` with `C(x~ + W J(x0)^T mu) = 0`, the correction along the constraint normals of
//! the step's start `x0` (which is what makes the constrained Verlet scheme symplectic), by
//! Gauss-Seidel sweeps over the rows, each a scalar Newton step
//!
//! ```text
//! dmu_i = -C_i(x) / (J_i(x) W J_i(x0)^T),     x += W J_i(x0)^T dmu_i
//! ```
//! until `max |C| <= tol` (a recorded failure after `max_iter` sweeps). With body rows (joints)
//! the rows are solved together instead, by chord-Newton steps on `J0 W J0^T`
//! ([`super::shake_newton`]), which also finish particle sweeps that run out of `max_iter`. The velocity takes the same
//! correction divided by the step, `v += dx / h`. RATTLE (Andersen 1983) then projects the
//! velocity onto the tangent space at the new positions, `J(x1) v = 0`, in the mass metric:
//! `v -= W J^T (J W J^T)^-1 J v` (a sparse solve with [`super::rows::RowSolver`]).

use super::rows::{Multipliers, RowError};
use super::shake_newton::{Finish, ShakeNewton, Start};
use super::{ConstraintSet, RowValues, JAC_STRIDE};
use crate::model::soft::Condition;
use crate::model::MAX_K;
use crate::state::Layout;

/// Element `e`'s `C` and `J` at `x` (into `c`, `jac`); returns the stencil's `k`.
fn element_eval(set: &ConstraintSet, e: usize, x: &[f64], c: &mut [f64], jac: &mut [f64]) -> usize {
    let rows = c.len();
    match set.items.get(e) {
        Some(it) => {
            let mut xl = [0.0; MAX_K];
            let k = set.gather(it, x, &mut xl);
            it.eval(&xl[..k], c, &mut jac[..rows * k]);
            k
        }
        None => {
            let j = e - set.items.len();
            let k = set.element_dofs(e, &mut [0; MAX_K]);
            set.eval_body(j, x, None, c, jac, None);
            k
        }
    }
}

/// Failures of the projection.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum ProjectionError {
    /// SHAKE did not reach its tolerance
    #[error(
        "SHAKE did not converge in {iterations} sweeps and {newton} Newton steps (max |C| = {violation:.3e})"
    )]
    NotConverged {
        /// sweeps made
        iterations: usize,
        /// Newton steps on the coupled rows made (`shake_newton.rs`)
        newton: usize,
        /// the remaining violation
        violation: f64,
    },
    /// a row's normal is orthogonal to its correction direction
    #[error("SHAKE: degenerate constraint {0} (its normal is orthogonal to the correction)")]
    Degenerate(usize),
    /// the velocity projection failed
    #[error("{0}")]
    Rows(#[from] RowError),
}

/// SHAKE/RATTLE with its scratch.
pub struct Projector {
    /// velocity projection (shares the sparse `J W J^T` solve)
    pub mult: Multipliers,
    start: RowValues,
    /// per element: every particle it names is fixed (SHAKE skips its degenerate rows)
    all_fixed: Vec<bool>,
    /// the bodies (SHAKE moves a rigid body through [`Layout::advance_body`])
    layout: Layout,
    /// sweeps of the last position projection (Gauss-Seidel sweeps plus Newton steps)
    pub last_sweeps: usize,
    /// SHAKE's Newton steps on the coupled rows (the first pass for body rows; the finish when
    /// the sweeps of particle rows run out)
    newton: ShakeNewton,
    /// Newton steps of the last position projection
    pub last_newton: usize,
    /// the positions of the last velocity projection, whose rows and factored `J W J^T` (in
    /// `mult`) are the next step's `J0` and chord matrix when the step starts there
    x1: Vec<f64>,
    /// `mult` holds the rows and factorization at `x1`
    fresh: bool,
    /// [`Projector::begin`] took `J0` and its factorization from the last velocity projection
    reuse: bool,
}

/// One row's SHAKE step: its current value and Jacobian, the normal at the step's start, and
/// where the stencil's coordinates are.
struct RowStep<'a> {
    c: f64,
    jac: &'a [f64],
    j0: &'a [f64],
    dofs: &'a [usize],
}

impl Projector {
    /// For `set` on the bodies of `layout` with inverse masses `inv_m`.
    pub fn new(set: &ConstraintSet, layout: &Layout, inv_m: &[f64]) -> Result<Self, RowError> {
        let all_fixed = set
            .items
            .iter()
            .map(|it| it.particles().iter().all(|&p| layout.is_fixed(p)))
            .chain(set.bodies.iter().map(|r| r.all_fixed(layout)))
            .collect();
        Ok(Projector {
            mult: Multipliers::new(set, inv_m)?,
            start: set.values(),
            all_fixed,
            layout: layout.clone(),
            last_sweeps: 0,
            newton: ShakeNewton::new(set, inv_m),
            last_newton: 0,
            x1: vec![0.0; layout.nx()],
            fresh: false,
            reuse: false,
        })
    }

    /// Remembers the constraint normals at the step's start `x0`.
    /// When `x0` is where the last velocity projection ended, its rows (the same values: the
    /// same evaluation at the same positions) and its factorization of `J W J^T` are taken.
    pub fn begin(&mut self, set: &ConstraintSet, x0: &[f64]) {
        self.reuse = self.fresh && self.x1[..] == x0[..];
        if self.reuse {
            self.start.c.copy_from_slice(&self.mult.vals.c);
            self.start.jac.copy_from_slice(&self.mult.vals.jac);
        } else {
            set.eval(x0, None, &mut self.start);
        }
        self.fresh = false;
    }

    /// SHAKE: projects `x` onto `C = 0` along `W J(x0)^T` (from [`Projector::begin`]); when `v` is
    /// given as `(v, h)`, adds the correction over `h` to it. Returns the sweeps (Gauss-Seidel
    /// sweeps plus Newton steps).
    ///
    /// With body rows (joints) the first pass is the Newton step on all rows at once
    /// ([`super::shake_newton`]); if it stalls, the Gauss-Seidel sweeps go on from there. With
    /// particle rows alone the sweeps come first, as they always did, and the Newton steps finish
    /// only when `max_iter` sweeps have not reached the tolerance.
    pub fn positions(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &mut [f64],
        mut v: Option<(&mut [f64], f64)>,
    ) -> Result<usize, ProjectionError> {
        self.last_newton = 0;
        if !set.bodies.is_empty() {
            if let Finish::Converged(n) = self.newton_pass(set, inv_m, x, &mut v)? {
                self.last_sweeps = n;
                return Ok(n);
            }
        }
        let newton = self.last_newton;
        match self.sweeps(set, inv_m, x, &mut v) {
            Ok(s) => {
                self.last_sweeps = s + newton;
                Ok(s + newton)
            }
            Err(ProjectionError::NotConverged {
                iterations,
                violation,
                ..
            }) if violation.is_finite() && set.bodies.is_empty() => {
                match self.newton_pass(set, inv_m, x, &mut v)? {
                    Finish::Converged(n) => {
                        self.last_sweeps = iterations + n;
                        Ok(iterations + n)
                    }
                    Finish::Stalled(_, worst) => Err(ProjectionError::NotConverged {
                        iterations,
                        newton: self.last_newton,
                        violation: worst,
                    }),
                }
            }
            Err(e) => Err(e),
        }
    }

    /// The Newton steps of [`super::shake_newton`] from `x`.
    fn newton_pass(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
    ) -> Result<Finish, ProjectionError> {
        let start = Start {
            layout: &self.layout,
            inv_m,
            rows: &self.start,
            factored: self.reuse,
        };
        let f = self.newton.solve(set, start, self.mult.solver_mut(), x, v)?;
        // the solver holds J0 W J0^T now (until the velocity projection refactors it)
        self.reuse = true;
        self.last_newton += self.newton.last_steps;
        Ok(f)
    }

    /// The Gauss-Seidel sweeps until `max |C| <= tol` (or a failure after `max_iter`).
    fn sweeps(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
    ) -> Result<usize, ProjectionError> {
        let max_iter = set.settings.max_iter;
        for sweep in 0..=max_iter {
            let worst = self.sweep(set, inv_m, x, v, sweep < max_iter)?;
            if !worst.is_finite() || (sweep == max_iter && worst > set.settings.tol) {
                return Err(ProjectionError::NotConverged {
                    iterations: sweep,
                    newton: self.last_newton,
                    violation: worst,
                });
            }
            if worst <= set.settings.tol {
                return Ok(sweep);
            }
        }
        unreachable!("the last sweep returns")
    }

    /// One Gauss-Seidel sweep over every row (when `correct`; otherwise only the measurement);
    /// returns `max |C|` at the start of each element's rows.
    fn sweep(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
        correct: bool,
    ) -> Result<f64, ProjectionError> {
        let mut dofs = [0usize; MAX_K];
        let mut c = [0.0; 4];
        let mut jac = [0.0; 4 * MAX_K];
        let mut worst = 0.0f64;
        for e in 0..set.n_elements() {
            let rows = set.element_rows(e);
            let k = element_eval(set, e, x, &mut c[..rows], &mut jac);
            worst = worst.max(c[..rows].iter().fold(0.0f64, |m, a| m.max(a.abs())));
            if !correct {
                continue;
            }
            set.element_dofs(e, &mut dofs);
            let j0 = &self.start.jac[e * JAC_STRIDE..e * JAC_STRIDE + rows * k];
            for r in 0..rows {
                if r > 0 {
                    // re-evaluate after the previous row's correction
                    element_eval(set, e, x, &mut c[..rows], &mut jac);
                }
                let row = RowStep {
                    c: c[r],
                    jac: &jac[r * k..(r + 1) * k],
                    j0: &j0[r * k..(r + 1) * k],
                    dofs: &dofs[..k],
                };
                if e < set.items.len() {
                    self.correct_row(e, &row, inv_m, x, v)?;
                } else {
                    self.correct_body_row(set, e, &row, inv_m, x, v)?;
                }
            }
        }
        Ok(worst)
    }

    /// `dmu = -C / (J W J0^T)`, `x += W J0^T dmu` (and `v += dx / h`) for one row.
    fn correct_row(
        &self,
        e: usize,
        row: &RowStep,
        inv_m: &[f64],
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
    ) -> Result<(), ProjectionError> {
        if row.c == 0.0 {
            return Ok(());
        }
        let mut denom = 0.0;
        for (i, &g) in row.dofs.iter().enumerate() {
            denom += row.jac[i] * inv_m[g] * row.j0[i];
        }
        if denom.abs() <= 1e-300 {
            if self.all_fixed[e] {
                return Ok(());
            }
            return Err(ProjectionError::Degenerate(e));
        }
        let dmu = -row.c / denom;
        for (i, &g) in row.dofs.iter().enumerate() {
            let dx = inv_m[g] * row.j0[i] * dmu;
            x[g] += dx;
            if let Some((v, h)) = v.as_mut() {
                v[g] += dx / *h;
            }
        }
        Ok(())
    }

    /// [`Projector::correct_row`] for a body row: the correction `W J0^T dmu` is a velocity-space
    /// vector, and each body of the stencil moves along it through [`Layout::advance_body`] (the
    /// exponential map for a rigid body's turn).
    fn correct_body_row(
        &self,
        set: &ConstraintSet,
        e: usize,
        row: &RowStep,
        inv_m: &[f64],
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
    ) -> Result<(), ProjectionError> {
        if row.c == 0.0 {
            return Ok(());
        }
        let mut denom = 0.0;
        for (i, &g) in row.dofs.iter().enumerate() {
            denom += row.jac[i] * inv_m[g] * row.j0[i];
        }
        if denom.abs() <= 1e-300 {
            if self.all_fixed[e] {
                return Ok(());
            }
            return Err(ProjectionError::Degenerate(e));
        }
        let dmu = -row.c / denom;
        let mut dx = [0.0; MAX_K];
        for (i, &g) in row.dofs.iter().enumerate() {
            dx[i] = inv_m[g] * row.j0[i] * dmu;
            if let Some((v, h)) = v.as_mut() {
                v[g] += dx[i] / *h;
            }
        }
        let mut blocks = [(0usize, 0usize, 0usize); MAX_K];
        let nb = set.element_blocks(e, &mut blocks);
        let mut col = 0;
        for &(b, _, len) in &blocks[..nb] {
            self.layout.advance_body(b, x, &dx[col..col + len], 1.0);
            col += len;
        }
        Ok(())
    }

    /// RATTLE's velocity step: `J(x) v = 0` in the mass metric.
    pub fn velocities(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &[f64],
        v: &mut [f64],
    ) -> Result<(), ProjectionError> {
        self.fresh = false;
        self.mult.project_velocity(set, inv_m, x, v)?;
        if self.x1.len() == x.len() {
            self.x1.copy_from_slice(x);
            self.fresh = true;
        }
        Ok(())
    }
}
