//! The constraint-space matrix `K = J W J^T` (W = M^-1) and its sparse Cholesky.
//!
//! Rows `i` and `j` couple when their conditions share a moving particle, so the pattern of `K` is
//! known from the stencils alone: it is built once per scene ([`crate::linalg::pattern`]), lower
//! triangle only (what the Cholesky reads), with a slot for every (row pair, particle) product. Each solve refills the
//! values in place and factorizes with faer's low-level sparse `L L^T` on the symbolic analysis
//! made once (AMD ordering): no allocation per step.
//!
//! A tiny regularization `eps = 1e-12 * max diag(K)` is added to the diagonal: redundant
//! constraints (a pin and a rod to the same point) make `K` singular; with it the solve returns
//! the minimum-norm multipliers instead of failing, while changing `C` by a relative 1e-12.
//! A non-positive pivot or a non-finite solution is still reported (a typed error).
//!
//! The same rows enter the KKT matrix of a constrained implicit step as plain data
//! ([`border_rows`]: each Jacobian entry's row, velocity coordinate and place in
//! [`RowValues::jac`]), with their weights `J_r W J_r^T` ([`row_weights`]).

use super::{ConstraintSet, RowValues, JAC_STRIDE};
use crate::linalg::envelope::Envelope;
use crate::linalg::pattern::PatternBuilder;
use crate::linalg::{BorderEntry, BorderRows, LinalgError};
use crate::model::soft::Condition;
use crate::state::ParticleCoords;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::SparseColMat;
use faer::{ColMut, Conj, Par, Side};

/// One product `J[ra, p] W_p J[rb, p]^T` that adds to `K[slot]`.
#[derive(Clone, Copy, Debug)]
struct RowPairProduct {
    slot: u32,
    /// offsets of the two rows' entries for particle p in `RowValues::jac`
    ja: u32,
    jb: u32,
    /// first velocity coordinate of p
    dof: u32,
    /// p's velocity coordinates (dim for a particle, 6 or 3 for a rigid body)
    len: u32,
}

/// `K = J W J^T + eps I` with a fixed pattern and its factorization.
pub struct RowSolver {
    k: SparseColMat<usize, f64>,
    pairs: Vec<RowPairProduct>,
    diag: Vec<u32>,
    backend: Backend,
}

/// How `K` is factored: faer's sparse `L L^T` (AMD ordering), or, when `K`'s envelope in the
/// rows' own order is no larger than twice faer's factor (small systems, and chains of joints,
/// whose `K` is block tridiagonal in joint order), the envelope Cholesky
/// ([`crate::linalg::envelope`]), which skips the permutations and the supernodal bookkeeping.
/// One per solver, never in a collection: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Backend {
    Faer {
        symbolic: SymbolicCholesky<usize>,
        l_values: Vec<f64>,
        mem: MemBuffer,
    },
    Envelope {
        env: Envelope,
        /// the place in the envelope of each stored value of `k`
        slot: Vec<u32>,
    },
}

/// Failures of the constraint solve.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum RowError {
    /// the factorization of `J W J^T` failed
    #[error(
        "constraint matrix J W J^T could not be factorized ({0}): conflicting or degenerate constraints"
    )]
    Factorization(String),
    /// the solution is not finite
    #[error("constraint multipliers are not finite")]
    NonFinite,
    /// the set-up failed
    #[error("constraint set-up failed: {0}")]
    Build(String),
}

/// The rows of `set` as the plain data of the KKT matrix ([`crate::linalg::kkt`]): every entry of
/// every row's Jacobian block, with its velocity coordinate and its place in [`RowValues::jac`],
/// and each element's stencil as a block (for the rows' second derivatives).
pub fn border_rows(set: &ConstraintSet) -> BorderRows {
    let mut border = BorderRows::default();
    for (e, it) in set.items.iter().enumerate() {
        push_element(
            &mut border,
            set.dim,
            it.particles(),
            it.rows(),
            set.offset(e),
            e * JAC_STRIDE,
        );
    }
    for j in 0..set.bodies.len() {
        let e = set.items.len() + j;
        let mut dofs = [0usize; crate::model::MAX_K];
        let k = set.element_dofs(e, &mut dofs);
        push_dofs(
            &mut border,
            &dofs[..k],
            set.element_rows(e),
            set.offset(e),
            e * JAC_STRIDE,
        );
    }
    border.m = set.n_rows();
    border
}

/// Adds one element's rows on the stencil coordinates `dofs` (its Jacobian block at
/// `jac[base..]`, `rows x k` row-major) and its stencil block to `border`.
pub fn push_dofs(border: &mut BorderRows, dofs: &[usize], rows: usize, first: usize, base: usize) {
    let k = dofs.len();
    for r in 0..rows {
        for (col, &coord) in dofs.iter().enumerate() {
            border.entries.push(BorderEntry {
                row: first + r,
                coord,
                value: base + r * k + col,
            });
        }
    }
    border.push_block(dofs);
}

/// Adds one element's rows (`rows` of them from row `first`, on the stencil `particles`, its
/// Jacobian block at `jac[base..]`, `rows x k` row-major) and its stencil block to `border`
/// (`border.m` is the caller's to set).
pub fn push_element(
    border: &mut BorderRows,
    dim: usize,
    particles: &[usize],
    rows: usize,
    first: usize,
    base: usize,
) {
    let pc = ParticleCoords::new(dim);
    let k = particles.len() * dim;
    for r in 0..rows {
        let mut col = 0;
        for &p in particles {
            for coord in pc.v(p) {
                border.entries.push(BorderEntry {
                    row: first + r,
                    coord,
                    value: base + r * k + col,
                });
                col += 1;
            }
        }
    }
    let mut dofs = [0usize; crate::model::MAX_K];
    let k = pc.stencil_dofs(particles, &mut dofs);
    border.push_block(&dofs[..k]);
}

/// `w_r = J_r W J_r^T` for every row of `rows`, with the Jacobian values `jac` (a
/// [`RowValues::jac`]) and the inverse masses `inv_m` of the velocity coordinates.
pub fn row_weights(rows: &BorderRows, jac: &[f64], inv_m: &[f64], w: &mut [f64]) {
    w.iter_mut().for_each(|w| *w = 0.0);
    for e in &rows.entries {
        w[e.row] += jac[e.value].powi(2) * inv_m[e.coord];
    }
}

/// Per body: its (first velocity coordinate, count) and the (row, Jacobian offset) of its rows.
type Touch = Vec<((usize, usize), Vec<(usize, usize)>)>;

/// For each moving body (particle or rigid) of `set`: its (first velocity coordinate, count) and
/// the (global row, offset of the row's block for that body in [`RowValues::jac`]) of every row
/// it is in. A body moves when its velocity coordinates have a nonzero inverse mass.
fn rows_of_bodies(set: &ConstraintSet, inv_m: &[f64]) -> Touch {
    let mut blocks = [(0usize, 0usize, 0usize); crate::model::MAX_K];
    let mut n_bodies = 0;
    for e in 0..set.n_elements() {
        let nb = set.element_blocks(e, &mut blocks);
        n_bodies = blocks[..nb].iter().fold(n_bodies, |m, b| m.max(b.0 + 1));
    }
    let mut touch: Touch = vec![((0, 0), Vec::new()); n_bodies];
    for e in 0..set.n_elements() {
        let nb = set.element_blocks(e, &mut blocks);
        let k: usize = blocks[..nb].iter().map(|b| b.2).sum();
        let mut col = 0;
        for &(b, start, len) in &blocks[..nb] {
            if (start..start + len).any(|i| inv_m[i] != 0.0) {
                touch[b].0 = (start, len);
                for r in 0..set.element_rows(e) {
                    touch[b].1.push((set.offset(e) + r, e * JAC_STRIDE + r * k + col));
                }
            }
            col += len;
        }
    }
    touch
}

impl RowSolver {
    /// Builds the pattern for `set` with inverse masses `inv_m` (zero on fixed coordinates).
    pub fn new(set: &ConstraintSet, inv_m: &[f64]) -> Result<Self, RowError> {
        let n = set.n_rows();
        let build = |e: LinalgError| match e {
            LinalgError::Build(s) => RowError::Build(s),
            e => RowError::Build(e.to_string()),
        };
        // the lower triangle: the diagonal first, then every (row pair, particle) product
        let mut pattern = PatternBuilder::new(n, n).map_err(build)?;
        for i in 0..n as u32 {
            pattern.push(i, i);
        }
        let mut raw_pairs = Vec::new();
        for ((start, len), list) in rows_of_bodies(set, inv_m) {
            for &(ra, ja) in &list {
                for &(rb, jb) in &list {
                    if ra >= rb {
                        pattern.push(ra as u32, rb as u32);
                        raw_pairs.push((ja, jb, start, len));
                    }
                }
            }
        }
        let (k, mut diag) = pattern.build().map_err(build)?.into_matrix();
        let pair_slots = diag.split_off(n);
        let pairs = raw_pairs
            .iter()
            .zip(pair_slots)
            .map(|(&(ja, jb, dof, len), slot)| RowPairProduct {
                slot,
                ja: ja as u32,
                jb: jb as u32,
                dof: dof as u32,
                len: len as u32,
            })
            .collect();
        let backend = Backend::new(&k)?;
        Ok(RowSolver {
            k,
            pairs,
            diag,
            backend,
        })
    }

    /// Whether `K` is factored by the envelope Cholesky (otherwise faer's sparse one).
    pub fn uses_envelope(&self) -> bool {
        matches!(self.backend, Backend::Envelope { .. })
    }

    /// Refills `K` from the Jacobians in `vals` and factorizes it.
    pub fn factor(&mut self, vals: &RowValues, inv_m: &[f64]) -> Result<(), RowError> {
        let kv = self.k.val_mut();
        kv.iter_mut().for_each(|a| *a = 0.0);
        for p in &self.pairs {
            let (ja, jb, dof, len) = (p.ja as usize, p.jb as usize, p.dof as usize, p.len as usize);
            let (a, b, w) = (
                &vals.jac[ja..ja + len],
                &vals.jac[jb..jb + len],
                &inv_m[dof..dof + len],
            );
            // the same sum, in the same order, as a loop over the coordinates
            let mut s = 0.0;
            for ((a, b), w) in a.iter().zip(b).zip(w) {
                s += a * w * b;
            }
            kv[p.slot as usize] += s;
        }
        let max_diag = self.diag.iter().fold(0.0f64, |m, &s| m.max(kv[s as usize]));
        let eps = if max_diag > 0.0 { 1e-12 * max_diag } else { 1e-12 };
        for &s in &self.diag {
            kv[s as usize] += eps;
        }
        self.backend.factor(&self.k)
    }

    /// Solves `K z = rhs` in place with the last factorization.
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), RowError> {
        if rhs.is_empty() {
            return Ok(());
        }
        match &mut self.backend {
            Backend::Faer {
                symbolic,
                l_values,
                mem,
            } => LltRef::<usize, f64>::new(symbolic, l_values).solve_in_place_with_conj(
                Conj::No,
                ColMut::from_slice_mut(rhs).as_mat_mut(),
                Par::Seq,
                MemStack::new(mem),
            ),
            Backend::Envelope { env, .. } => env.solve(rhs),
        }
        if rhs.iter().all(|z| z.is_finite()) {
            Ok(())
        } else {
            Err(RowError::NonFinite)
        }
    }
}

impl Backend {
    /// The cheaper of the two for the lower-triangle pattern of `k`.
    fn new(k: &SparseColMat<usize, f64>) -> Result<Self, RowError> {
        let symbolic = factorize_symbolic_cholesky(
            k.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            crate::linalg::cholesky_params(),
        )
        .map_err(|e| RowError::Build(format!("{e:?}")))?;
        let n = k.nrows();
        let (cp, ri) = (k.symbolic().col_ptr(), k.symbolic().row_idx());
        let mut first: Vec<usize> = (0..n).collect();
        for c in 0..n {
            for &r in &ri[cp[c]..cp[c + 1]] {
                first[r] = first[r].min(c);
            }
        }
        let env = Envelope::new(first);
        if env.len() <= 2 * symbolic.len_val() && env.len() < u32::MAX as usize {
            let mut slot = vec![0u32; ri.len()];
            for c in 0..n {
                for p in cp[c]..cp[c + 1] {
                    slot[p] = env.index(ri[p], c) as u32;
                }
            }
            return Ok(Backend::Envelope { env, slot });
        }
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, par),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|e| RowError::Build(format!("{e:?}")))?;
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Backend::Faer {
            symbolic,
            l_values,
            mem,
        })
    }

    /// Factors the values of `k` (lower triangle).
    fn factor(&mut self, k: &SparseColMat<usize, f64>) -> Result<(), RowError> {
        match self {
            Backend::Faer {
                symbolic,
                l_values,
                mem,
            } => symbolic
                .factorize_numeric_llt::<f64>(
                    l_values,
                    k.as_ref(),
                    Side::Lower,
                    LltRegularization::default(),
                    Par::Seq,
                    MemStack::new(mem),
                    Default::default(),
                )
                .map(|_| ())
                .map_err(|e| RowError::Factorization(format!("{e:?}"))),
            Backend::Envelope { env, slot } => {
                let vals = env.values_mut();
                vals.iter_mut().for_each(|v| *v = 0.0);
                for (&s, &a) in slot.iter().zip(k.val()) {
                    vals[s as usize] += a;
                }
                env.factor()
                    .map_err(|e| RowError::Factorization(format!("non-positive pivot {}", e.0)))
            }
        }
    }
}

/// Acceleration-level multipliers (Witkin 2001): with the unconstrained force `f`,
///
/// ```text
/// J W J^T lambda = -Jdot v - J W f - ks C - kd Cdot,     a = W (f + J^T lambda)
/// ```
/// so that `Cddot = -ks C - kd Cdot` (Baumgarte 1972; `ks = kd = 0` keeps `Cddot = 0` only).
pub struct Multipliers {
    /// the rows at the current state
    pub vals: RowValues,
    solver: RowSolver,
    /// the last multipliers (N for a rod)
    pub lambda: Vec<f64>,
    wf: Vec<f64>,
    jwf: Vec<f64>,
    /// the last constraint force `J^T lambda` (full length)
    pub fc: Vec<f64>,
}

impl Multipliers {
    /// For `set` with inverse masses `inv_m`.
    pub fn new(set: &ConstraintSet, inv_m: &[f64]) -> Result<Self, RowError> {
        let n = set.n_rows();
        Ok(Multipliers {
            vals: set.values(),
            solver: RowSolver::new(set, inv_m)?,
            lambda: vec![0.0; n],
            wf: vec![0.0; inv_m.len()],
            jwf: vec![0.0; n],
            fc: vec![0.0; inv_m.len()],
        })
    }

    /// Adds the constraint force to `f` (the unconstrained force at `(x, v)`), with Baumgarte
    /// feedback `ks` (1/s^2) and `kd` (1/s).
    #[allow(clippy::too_many_arguments)]
    pub fn add_force(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &[f64],
        v: &[f64],
        f: &mut [f64],
        ks: f64,
        kd: f64,
    ) -> Result<(), RowError> {
        set.eval(x, Some(v), &mut self.vals);
        for i in 0..f.len() {
            self.wf[i] = inv_m[i] * f[i];
        }
        set.mul_j(&self.vals, &self.wf, &mut self.jwf);
        for r in 0..self.lambda.len() {
            self.lambda[r] =
                -self.vals.jdot_v[r] - self.jwf[r] - ks * self.vals.c[r] - kd * self.vals.cdot[r];
        }
        self.solver.factor(&self.vals, inv_m)?;
        self.solver.solve(&mut self.lambda)?;
        self.fc.iter_mut().for_each(|c| *c = 0.0);
        set.add_jt(&self.vals, &self.lambda, &mut self.fc);
        for i in 0..f.len() {
            if inv_m[i] != 0.0 {
                f[i] += self.fc[i];
            }
        }
        Ok(())
    }

    /// Projects `v` onto `J(x) v = 0` in the mass metric: `v -= W J^T (J W J^T)^-1 J v`.
    pub fn project_velocity(
        &mut self,
        set: &ConstraintSet,
        inv_m: &[f64],
        x: &[f64],
        v: &mut [f64],
    ) -> Result<(), RowError> {
        set.eval(x, None, &mut self.vals);
        set.mul_j(&self.vals, v, &mut self.lambda);
        self.lambda.iter_mut().for_each(|l| *l = -*l);
        self.solver.factor(&self.vals, inv_m)?;
        self.solver.solve(&mut self.lambda)?;
        self.fc.iter_mut().for_each(|c| *c = 0.0);
        set.add_jt(&self.vals, &self.lambda, &mut self.fc);
        for i in 0..v.len() {
            v[i] += inv_m[i] * self.fc[i];
        }
        Ok(())
    }

    /// The sparse `J W J^T` solve (SHAKE's Newton steps share it: [`super::projection`]).
    pub fn solver_mut(&mut self) -> &mut RowSolver {
        &mut self.solver
    }

    /// The norm of the last constraint force `|J^T lambda|` (N).
    pub fn force_norm(&self) -> f64 {
        self.fc.iter().map(|c| c * c).sum::<f64>().sqrt()
    }
}
