//! SHAKE by Newton steps on the coupled rows: the position projection of [`super::projection`]
//! solved for all multipliers at once instead of one row at a time.
//!
//! SHAKE looks for multipliers `mu` with `C(x~ + W J0^T mu) = 0`, `J0 = J(x0)` the normals at the
//! step's start. Gauss-Seidel over the rows converges linearly at a rate that tends to 1 on long
//! chains (the rows of a chain of `n` bodies are coupled through every body: the rate is about
//! `1 - c / n^2`), so a 20-capsule chain on ball joints does not reach `1e-10` m in 500 sweeps.
//! Here every row moves together: with the constraint-space matrix at the start
//! `A = J0 W J0^T` (factored once per step, sparse: [`super::rows::RowSolver`]),
//!
//! ```text
//! A dmu = -C(x),    x <- x (+) W J0^T dmu    (and v += (W J0^T dmu) / h)
//! ```
//! repeated until `max |C| <= tol`. This is Newton's method on `C(x~ + W J0^T mu) = 0` with its
//! Jacobian `J(x) W J0^T` frozen at `J0 W J0^T` (the chord method): the error falls each step by
//! the factor `|(J(x) - J0) W J0^T A^-1|`, the rows' turn over the step (about `h |v| / l` for a
//! lever `l`: 1e-2 for the chain at 1e-3 s), so `C` goes from the step's `O(h^2)` to round-off in
//! 3 to 5 steps whatever the chain's length. Each step costs one evaluation of the rows, one sparse
//! triangular solve and one `J0^T` product; the factorization is made once per step.
//! The fixed point is the one SHAKE's sweeps converge to (the same equations, the same
//! directions `W J0^T`), so results agree to the tolerance.
//!
//! When the error stops falling (a step that does not halve it, from the third on), the caller
//! goes on with the Gauss-Seidel sweeps from where this left `x`.
//! Source: Ryckaert, Ciccotti & Berendsen 1977 (SHAKE); the matrix form is the "M-SHAKE" of
//! Kraeutler, van Gunsteren & Huenenberger 2001 (J. Comput. Chem. 22, 501).

use super::rows::{RowError, RowSolver};
use super::{ConstraintSet, RowValues};
use crate::state::Layout;

/// Most chord steps before handing back to the sweeps.
pub const MAX_STEPS: usize = 50;

/// How the Newton steps ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Finish {
    /// `max |C| <= tol` after this many steps
    Converged(usize),
    /// the error stopped falling after this many steps (with this `max |C|`)
    Stalled(usize, f64),
}

/// What the Newton steps start from.
#[derive(Clone, Copy)]
pub struct Start<'a> {
    /// the bodies (the steps move them through [`Layout::advance`])
    pub layout: &'a Layout,
    /// inverse masses of the velocity coordinates
    pub inv_m: &'a [f64],
    /// the rows at the step's start (`J0`)
    pub rows: &'a RowValues,
    /// the solver holds `J0 W J0^T` factored already
    pub factored: bool,
}

fn start_of<'a>(layout: &'a Layout, inv_m: &'a [f64], rows: &'a RowValues) -> Start<'a> {
    Start {
        layout,
        inv_m,
        rows,
        factored: true,
    }
}

/// The chord-Newton SHAKE with its scratch (sized once).
pub struct ShakeNewton {
    c: Vec<f64>,
    dmu: Vec<f64>,
    dx: Vec<f64>,
    /// steps of the last solve
    pub last_steps: usize,
}

impl ShakeNewton {
    /// For `set` with inverse masses `inv_m`.
    pub fn new(set: &ConstraintSet, inv_m: &[f64]) -> Self {
        ShakeNewton {
            c: vec![0.0; set.n_rows()],
            dmu: vec![0.0; set.n_rows()],
            dx: vec![0.0; inv_m.len()],
            last_steps: 0,
        }
    }

    /// Projects `x` onto `max |C| <= tol` along `W J0^T` (`start.rows` holds `J0`); when `v` is
    /// given as `(v, h)`, adds the correction over `h` to it. `solver` is the sparse
    /// `J W J^T` solve of the set; unless `start.factored` (it holds `J0 W J0^T` already: the last
    /// velocity projection's, at the same positions), it is factored here.
    pub fn solve(
        &mut self,
        set: &ConstraintSet,
        start: Start,
        solver: &mut RowSolver,
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
    ) -> Result<Finish, RowError> {
        let Start {
            layout,
            inv_m,
            rows: start,
            factored,
        } = start;
        let tol = set.settings.tol;
        if !factored {
            solver.factor(start, inv_m)?;
        }
        let mut prev = f64::INFINITY;
        for step in 0..=MAX_STEPS {
            set.eval_c(x, &mut self.c);
            let worst = self.c.iter().fold(0.0f64, |m, c| m.max(c.abs()));
            if !worst.is_finite() {
                return Err(RowError::NonFinite);
            }
            self.last_steps = step;
            if worst <= tol {
                return Ok(Finish::Converged(step));
            }
            if step == MAX_STEPS || (step >= 2 && worst > 0.5 * prev) {
                return Ok(Finish::Stalled(step, worst));
            }
            prev = worst;
            self.step(set, &start_of(layout, inv_m, start), solver, x, v)?;
        }
        unreachable!("the last step returns")
    }

    /// One chord step from the residual in `self.c`.
    fn step(
        &mut self,
        set: &ConstraintSet,
        st: &Start,
        solver: &mut RowSolver,
        x: &mut [f64],
        v: &mut Option<(&mut [f64], f64)>,
    ) -> Result<(), RowError> {
        let (layout, inv_m, start) = (st.layout, st.inv_m, st.rows);
        for (d, c) in self.dmu.iter_mut().zip(&self.c) {
            *d = -c;
        }
        solver.solve(&mut self.dmu)?;
        self.dx.iter_mut().for_each(|d| *d = 0.0);
        set.add_jt(start, &self.dmu, &mut self.dx);
        for (d, w) in self.dx.iter_mut().zip(inv_m) {
            *d *= w;
        }
        layout.advance(x, &self.dx, 1.0);
        if let Some((v, h)) = v.as_mut() {
            for (vi, d) in v.iter_mut().zip(&self.dx) {
                *vi += d / *h;
            }
        }
        Ok(())
    }
}
