//! Sparse linear algebra for implicit steps: matrices, patterns and solvers, knowing nothing of
//! the mechanics (a leaf of the crate: it imports no other module of it).
//!
//! Files:
//! - `mod.rs` (this file): [`ImplicitMatrix`], `A = M - a dfdv - b dfdx` over the free
//!   coordinates (fixed ones removed) in faer's CSC format, built from any [`BlockStructure`]
//!   (the system's stencils and masses; `crate::system::System` is one) and refilled each step in
//!   place through precomputed slots by [`ImplicitMatrix::assemble`], without allocation; the
//!   [`JacobianSink`] the force terms write their blocks into; [`LinearSolver`] with its
//!   [`SolverSettings`] and [`SolveCounts`]; the errors [`LinalgError`]. Both triangles of `A` are
//!   stored (the Cholesky factorization reads the lower one; CG and residual checks need the
//!   whole matrix).
//! - [`pattern`]: the one builder from entry lists to a CSC pattern with value slots, used by the
//!   implicit matrix, the KKT matrix and the constraint rows' `J W J^T`.
//! - [`cg`]: the one preconditioned conjugate gradient ([`cg::Pcg`], operator and preconditioner
//!   as parameters) and the Jacobi-preconditioned solver on `A` ([`cg::CgSolver`]).
//! - [`direct`]: the sparse Cholesky with its symbolic factorization reused ([`DirectSolver`];
//!   LDL^T and LU fallbacks; factorization reuse through the PCG preconditioned by a stale factor).
//! - [`split`]: the two-domain Cholesky split over two threads by a separator (`parallel`).
//! - [`ordering`]: fill-reducing orderings (AMD, nested dissection).
//! - [`kkt`]: [`KktMatrix`], `A` bordered by the constraint rows (given as plain data,
//!   [`kkt::BorderRows`]), and its quasi-definite LDL^T.
//! - [`lu`]: the sparse LU fallback shared by the direct and KKT solvers.

pub mod cg;
pub mod constant;
pub mod direct;
pub mod envelope;
pub mod kkt;
pub mod lu;
pub mod ordering;
pub mod pattern;
pub mod split;

use faer::sparse::SparseColMat;
use pattern::PatternBuilder;

pub use direct::{DirectSolver, Factorization};
pub use kkt::{BorderEntry, BorderRows, KktMatrix};
pub use ordering::Ordering;

/// The largest block a [`JacobianSink`] receives through its default
/// [`JacobianSink::add_pair_block`] (`k = dofs.len() <= MAX_BLOCK`: 4 particles in 3D).
pub const MAX_BLOCK: usize = 12;

/// Receives local Jacobian blocks in the order in which they were declared
/// ([`BlockStructure::declare_blocks`]; a force term's `jacobian_pattern`).
///
/// A block covers `dofs` (velocity coordinates, `k = dofs.len()`); `dfdx` and `dfdv` are `k x k`,
/// row-major: entry `i*k + j` is `d f[dofs[i]] / d q[dofs[j]]`. `None` means zero.
pub trait JacobianSink {
    /// Adds one block.
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>);

    /// Adds one two-particle block of the pair form `[[B, -B], [-B, B]]` (springs): `dofs` are the
    /// `2 d` coordinates of the two particles, `bx` and `bv` the `d x d` blocks `B` of `dfdx` and
    /// `dfdv` (row-major with stride 3). The same as [`Self::add_block`] with the expanded blocks
    /// (this default; `dofs.len() <= MAX_BLOCK`); a sink may use the form to do a quarter of the
    /// work.
    fn add_pair_block(&mut self, dofs: &[usize], bx: &[f64; 9], bv: Option<&[f64; 9]>) {
        let k = dofs.len();
        let d = k / 2;
        let mut x = [0.0; MAX_BLOCK * MAX_BLOCK];
        let mut v = [0.0; MAX_BLOCK * MAX_BLOCK];
        for i in 0..d {
            for j in 0..d {
                for (sign, r, c) in [
                    (1.0, i, j),
                    (-1.0, i, d + j),
                    (-1.0, d + i, j),
                    (1.0, d + i, d + j),
                ] {
                    x[r * k + c] = sign * bx[i * 3 + j];
                    if let Some(bv) = bv {
                        v[r * k + c] = sign * bv[i * 3 + j];
                    }
                }
            }
        }
        self.add_block(dofs, Some(&x[..k * k]), bv.map(|_| &v[..k * k]));
    }
}

/// What [`ImplicitMatrix`] needs of a mechanical system: the structure of `M - a dfdv - b dfdx`
/// (the number of coordinates, which of them are free, the stencils of the Jacobian blocks and
/// whether they are symmetric) and its values (the diagonal mass, the blocks at a state).
/// `crate::system::System` implements it; `Mode` is how its blocks are formed (the stiffness
/// mode, projected or exact).
pub trait BlockStructure {
    /// How the blocks are formed (`crate::model::Stiffness` for a system).
    type Mode: Copy;
    /// Number of coordinates (velocity coordinates): the size of the full matrix.
    fn n_coords(&self) -> usize;
    /// Whether coordinate `i` is free (kept in the matrix; fixed ones are removed).
    fn is_free(&self, i: usize) -> bool;
    /// The diagonal mass of every coordinate (`n_coords` long).
    fn mass_diag(&self) -> &[f64];
    /// Declares the stencil of every block, once, in the order [`Self::add_blocks`] fills them.
    fn declare_blocks(&self, block: &mut dyn FnMut(&[usize]));
    /// Whether every block is symmetric in `mode`.
    fn blocks_symmetric(&self, mode: Self::Mode) -> bool;
    /// Adds every block at `(t, x, v)` to `sink`, in declared order.
    fn add_blocks(&self, t: f64, x: &[f64], v: &[f64], mode: Self::Mode, sink: &mut dyn JacobianSink);
}

pub(crate) const NONE: u32 = u32::MAX;

/// Symbolic Cholesky parameters for every sparse factorization here: always supernodal. faer's
/// automatic choice (a flop-ratio threshold) picks its simplicial factorization for small systems,
/// which measured 1.6x to 4x slower than the supernodal one on the P1 cloth from 186 to 762
/// unknowns (N = 8 to 16: 0.27 against 0.10-0.16 ms, 0.77-1.15 against 0.34-0.54 ms, 2.0-3.1
/// against 0.72 ms) and the same from N = 20 on, where it picks supernodal itself
/// (docs/performance.md).
pub(crate) fn cholesky_params() -> faer::sparse::linalg::cholesky::CholeskySymbolicParams<'static> {
    faer::sparse::linalg::cholesky::CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: faer::sparse::linalg::SupernodalThreshold::FORCE_SUPERNODAL,
        ..Default::default()
    }
}

/// Errors of the linear solvers: typed, so that a run can record them.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum LinalgError {
    /// Cholesky met a non-positive pivot and LDL^T and LU could not save the solve
    #[error("factorization failed: {0}")]
    Factorization(String),
    /// the solution's residual is too large (an ill-conditioned or singular matrix)
    #[error("linear solve inaccurate: relative residual {0:.3e}")]
    Inaccurate(f64),
    /// CG did not reach its tolerance
    #[error("CG did not converge in {iterations} iterations (relative residual {residual:.3e})")]
    CgNotConverged {
        /// iterations made
        iterations: usize,
        /// relative residual reached
        residual: f64,
    },
    /// CG needs a symmetric positive definite matrix
    #[error("CG needs a symmetric matrix (a term has non-symmetric Jacobians; use --solver direct or --stiffness projected)")]
    NotSymmetric,
    /// the matrix was too large to build
    #[error("sparse matrix construction failed: {0}")]
    Build(String),
}

/// `A = M - cv dfdv - cx dfdx` on the free coordinates, with a fixed pattern.
pub struct ImplicitMatrix {
    /// the matrix (both triangles)
    pub a: SparseColMat<usize, f64>,
    /// free index of each velocity coordinate, `u32::MAX` when fixed
    pub free_of: Vec<u32>,
    /// velocity coordinate of each free index
    pub dof_of: Vec<usize>,
    diag_slots: Vec<u32>,
    block_slots: Vec<u32>,
    /// whether every block is symmetric (set from the system and stiffness mode)
    pub symmetric: bool,
    /// slot ranges of `block_slots` (in declared order) whose blocks assembly leaves out
    muted: Vec<(usize, usize)>,
}

impl ImplicitMatrix {
    /// Builds the pattern of `M - a dfdv - b dfdx` for `sys` (the blocks of `mode`).
    pub fn new<S: BlockStructure + ?Sized>(sys: &S, mode: S::Mode) -> Result<Self, LinalgError> {
        let nv = sys.n_coords();
        let mut free_of = vec![NONE; nv];
        let mut dof_of = Vec::new();
        for i in 0..nv {
            if sys.is_free(i) {
                free_of[i] = dof_of.len() as u32;
                dof_of.push(i);
            }
        }
        let n = dof_of.len();
        // every (row, col) entry: the diagonal first, then the blocks in declared order
        let mut pattern = PatternBuilder::new(n, n)?;
        for i in 0..n as u32 {
            pattern.push(i, i);
        }
        sys.declare_blocks(&mut |dofs: &[usize]| {
            for &gi in dofs {
                for &gj in dofs {
                    pattern.push(free_of[gi], free_of[gj]);
                }
            }
        });
        let (a, mut diag_slots) = pattern.build()?.into_matrix();
        let block_slots = diag_slots.split_off(n);
        Ok(ImplicitMatrix {
            a,
            free_of,
            dof_of,
            diag_slots,
            block_slots,
            symmetric: sys.blocks_symmetric(mode),
            muted: Vec::new(),
        })
    }

    /// Leaves the blocks in the slot ranges `ranges` (sorted, disjoint; counted in declared
    /// order, `k^2` slots a block) out of every assembly: their terms are solved otherwise (the
    /// soft elements stepped as compliant rows). Their entries stay in the pattern.
    pub fn mute(&mut self, ranges: &[(usize, usize)]) {
        self.muted = ranges.to_vec();
    }

    /// Number of free coordinates (the size of `A`).
    pub fn n(&self) -> usize {
        self.dof_of.len()
    }
    /// Number of stored nonzeros (both triangles).
    pub fn nnz(&self) -> usize {
        self.a.compute_nnz()
    }

    /// Refills `A = M - cv dfdv - cx dfdx` at `(t, x, v)` in place. When `product` is
    /// `Some((w, y))`, also accumulates `y += dfdx w` (full-length vectors), in the same pass.
    #[allow(clippy::too_many_arguments)]
    pub fn assemble<S: BlockStructure + ?Sized>(
        &mut self,
        sys: &S,
        t: f64,
        x: &[f64],
        v: &[f64],
        mode: S::Mode,
        cv: f64,
        cx: f64,
        product: Option<(&[f64], &mut [f64])>,
    ) {
        let vals = self.a.val_mut();
        vals.iter_mut().for_each(|a| *a = 0.0);
        let mass = sys.mass_diag();
        for (i, &s) in self.diag_slots.iter().enumerate() {
            vals[s as usize] = mass[self.dof_of[i]];
        }
        let mut sink = AssemblySink {
            slots: &self.block_slots,
            cursor: 0,
            muted: &self.muted,
            next: 0,
            vals,
            cv: -cv,
            cx: -cx,
            product,
        };
        sys.add_blocks(t, x, v, mode, &mut sink);
        debug_assert_eq!(sink.cursor, self.block_slots.len(), "pattern and fill disagree");
    }

    /// Writes the parts of `A` at `(t, x, v)` on its pattern, in one pass over the blocks: the
    /// mass `M` into `mass`, `dfdv` into `dfdv` and `dfdx` into `dfdx` (each `nnz` long, indexed
    /// like the value array of `A`), so that a caller can form `M - cv dfdv - cx dfdx` for several
    /// `(cv, cx)` without evaluating the blocks again. `A` itself is left unchanged; muted blocks
    /// are left out as in [`Self::assemble`].
    #[allow(clippy::too_many_arguments)]
    pub fn assemble_parts<S: BlockStructure + ?Sized>(
        &self,
        sys: &S,
        t: f64,
        x: &[f64],
        v: &[f64],
        mode: S::Mode,
        mass: &mut [f64],
        dfdv: &mut [f64],
        dfdx: &mut [f64],
    ) {
        mass.iter_mut().for_each(|a| *a = 0.0);
        let m = sys.mass_diag();
        for (i, &s) in self.diag_slots.iter().enumerate() {
            mass[s as usize] = m[self.dof_of[i]];
        }
        dfdx.iter_mut().for_each(|a| *a = 0.0);
        dfdv.iter_mut().for_each(|a| *a = 0.0);
        let mut sink = PartsSink {
            slots: &self.block_slots,
            cursor: 0,
            muted: &self.muted,
            dfdv,
            dfdx,
        };
        sys.add_blocks(t, x, v, mode, &mut sink);
    }

    /// The diagonal entry `A_ii` (free index `i`).
    pub fn diag(&self, i: usize) -> f64 {
        self.a.val()[self.diag_slots[i] as usize]
    }

    /// `y = A w` on free vectors.
    pub fn mul(&self, w: &[f64], y: &mut [f64]) {
        mul_csc(&self.a, w, y);
    }

    /// Copies the free coordinates of a full vector into `out`.
    pub fn gather(&self, full: &[f64], out: &mut [f64]) {
        for (o, &d) in out.iter_mut().zip(&self.dof_of) {
            *o = full[d];
        }
    }
    /// Writes a free vector into the free coordinates of `full` (fixed ones set to zero).
    pub fn scatter(&self, free: &[f64], full: &mut [f64]) {
        full.iter_mut().for_each(|f| *f = 0.0);
        for (&s, &d) in free.iter().zip(&self.dof_of) {
            full[d] = s;
        }
    }
}

/// `y = A w` for a CSC matrix with both triangles stored.
pub fn mul_csc(a: &SparseColMat<usize, f64>, w: &[f64], y: &mut [f64]) {
    y.iter_mut().for_each(|e| *e = 0.0);
    let (sym, vals) = a.parts();
    let col_ptr = sym.col_ptr();
    let row_idx = sym.row_idx();
    for j in 0..sym.ncols() {
        let wj = w[j];
        if wj == 0.0 {
            continue;
        }
        for k in col_ptr[j]..col_ptr[j + 1] {
            y[row_idx[k]] += vals[k] * wj;
        }
    }
}

struct AssemblySink<'a> {
    slots: &'a [u32],
    cursor: usize,
    /// the muted slot ranges and the first of them not yet passed
    muted: &'a [(usize, usize)],
    next: usize,
    vals: &'a mut [f64],
    cv: f64,
    cx: f64,
    product: Option<(&'a [f64], &'a mut [f64])>,
}

impl AssemblySink<'_> {
    /// Whether the block at the cursor is muted (then the cursor passes its `len` slots).
    #[inline]
    fn muted(&mut self, len: usize) -> bool {
        let c = self.cursor;
        while self.next < self.muted.len() && self.muted[self.next].1 <= c {
            self.next += 1;
        }
        let muted = self.next < self.muted.len() && self.muted[self.next].0 <= c;
        if muted {
            self.cursor += len;
        }
        muted
    }
}

impl JacobianSink for AssemblySink<'_> {
    #[inline]
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
        let k = dofs.len();
        if self.muted(k * k) {
            return;
        }
        let slots = &self.slots[self.cursor..self.cursor + k * k];
        self.cursor += k * k;
        match (dfdx, dfdv) {
            (Some(x), Some(v)) => {
                for e in 0..k * k {
                    let s = slots[e];
                    if s != NONE {
                        self.vals[s as usize] += self.cx * x[e] + self.cv * v[e];
                    }
                }
            }
            (Some(x), None) => {
                for e in 0..k * k {
                    let s = slots[e];
                    if s != NONE {
                        self.vals[s as usize] += self.cx * x[e];
                    }
                }
            }
            (None, Some(v)) => {
                for e in 0..k * k {
                    let s = slots[e];
                    if s != NONE {
                        self.vals[s as usize] += self.cv * v[e];
                    }
                }
            }
            (None, None) => {}
        }
        if let (Some(x), Some((w, y))) = (dfdx, self.product.as_mut()) {
            for i in 0..k {
                let mut s = 0.0;
                for j in 0..k {
                    s += x[i * k + j] * w[dofs[j]];
                }
                y[dofs[i]] += s;
            }
        }
    }

    /// The pair form `[[B, -B], [-B, B]]`: the same `4 d^2` slots, from `d^2` values; the product
    /// `y_a += Bx (w_a - w_b)`, `y_b -= Bx (w_a - w_b)`.
    #[inline]
    fn add_pair_block(&mut self, dofs: &[usize], bx: &[f64; 9], bv: Option<&[f64; 9]>) {
        let k = dofs.len();
        if self.muted(k * k) {
            return;
        }
        let d = k / 2;
        let slots = &self.slots[self.cursor..self.cursor + k * k];
        self.cursor += k * k;
        for i in 0..d {
            for j in 0..d {
                let b = self.cx * bx[i * 3 + j] + bv.map_or(0.0, |bv| self.cv * bv[i * 3 + j]);
                for (sign, r, c) in [
                    (1.0, i, j),
                    (-1.0, i, d + j),
                    (-1.0, d + i, j),
                    (1.0, d + i, d + j),
                ] {
                    let s = slots[r * k + c];
                    if s != NONE {
                        self.vals[s as usize] += sign * b;
                    }
                }
            }
        }
        if let Some((w, y)) = self.product.as_mut() {
            for i in 0..d {
                let mut s = 0.0;
                for j in 0..d {
                    s += bx[i * 3 + j] * (w[dofs[j]] - w[dofs[d + j]]);
                }
                y[dofs[i]] += s;
                y[dofs[d + i]] -= s;
            }
        }
    }
}

/// The sink of [`ImplicitMatrix::assemble_parts`]: `dfdv` and `dfdx` into two value arrays.
struct PartsSink<'a> {
    slots: &'a [u32],
    cursor: usize,
    muted: &'a [(usize, usize)],
    dfdv: &'a mut [f64],
    dfdx: &'a mut [f64],
}

impl JacobianSink for PartsSink<'_> {
    fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
        let k = dofs.len();
        let c = self.cursor;
        self.cursor += k * k;
        if self.muted.iter().any(|&(a, b)| a <= c && c < b) {
            return;
        }
        for (e, &s) in self.slots[c..c + k * k].iter().enumerate() {
            if s == NONE {
                continue;
            }
            if let Some(x) = dfdx {
                self.dfdx[s as usize] += x[e];
            }
            if let Some(v) = dfdv {
                self.dfdv[s as usize] += v[e];
            }
        }
    }
}

/// Which linear solver implicit integrators use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SolverKind {
    /// sparse Cholesky (LDL^T, then LU, when it fails)
    #[default]
    Direct,
    /// Jacobi-preconditioned conjugate gradient
    Cg,
}

impl SolverKind {
    /// Every solver, in the order the command line lists them.
    pub const ALL: [SolverKind; 2] = [SolverKind::Direct, SolverKind::Cg];
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Direct => "direct",
            SolverKind::Cg => "cg",
        }
    }
}

/// Settings of the linear solver.
#[derive(Clone, Copy, Debug)]
pub struct SolverSettings {
    /// direct or CG
    pub kind: SolverKind,
    /// split the direct solver's Cholesky over two threads ([`split`]) when the system splits
    pub parallel: bool,
    /// CG relative residual tolerance
    pub cg_tol: f64,
    /// CG iteration limit
    pub cg_max_iter: usize,
    /// fill-reducing ordering of the sparse Cholesky ([`ordering`])
    pub ordering: Ordering,
    /// direct solver: factorize every `refactor_every` steps (1: every step); in between, solve with
    /// CG on the current matrix preconditioned by the last factorization, to `cg_tol`
    pub refactor_every: usize,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            kind: SolverKind::Direct,
            parallel: false,
            cg_tol: 1e-10,
            cg_max_iter: 2000,
            ordering: Ordering::default(),
            refactor_every: 1,
        }
    }
}

/// Counts the linear solvers report.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveCounts {
    /// numeric factorizations
    pub factorizations: usize,
    /// solves
    pub solves: usize,
    /// CG iterations
    pub cg_iterations: usize,
    /// the largest pivot-ratio condition estimate of the fresh factorizations (0: none measured;
    /// see [`direct::pivot_ratio`])
    pub condition_estimate: f64,
}

impl SolveCounts {
    /// Keeps the largest of the condition estimates seen (`None`: not measured).
    #[inline]
    pub fn note_condition(&mut self, estimate: Option<f64>) {
        if let Some(c) = estimate {
            self.condition_estimate = self.condition_estimate.max(c);
        }
    }
}

/// A linear solver bound to one [`ImplicitMatrix`] pattern.
pub enum LinearSolver {
    /// sparse direct
    Direct(Box<DirectSolver>),
    /// conjugate gradient
    Cg(cg::CgSolver),
}

impl LinearSolver {
    /// Prepares the solver for the pattern of `m` (symbolic analysis happens here, once).
    pub fn new(m: &ImplicitMatrix, settings: SolverSettings) -> Result<Self, LinalgError> {
        match settings.kind {
            SolverKind::Direct => Ok(LinearSolver::Direct(Box::new(DirectSolver::with_settings(
                m, &settings,
            )?))),
            SolverKind::Cg => {
                if !m.symmetric {
                    return Err(LinalgError::NotSymmetric);
                }
                Ok(LinearSolver::Cg(cg::CgSolver::new(
                    m.n(),
                    settings.cg_tol,
                    settings.cg_max_iter,
                )))
            }
        }
    }

    /// Factorizes (direct) or prepares the preconditioner (CG) for the current values of `m`.
    pub fn factor(&mut self, m: &ImplicitMatrix, counts: &mut SolveCounts) -> Result<(), LinalgError> {
        match self {
            LinearSolver::Direct(d) => {
                let r = d.factor(m);
                // with `refactor_every > 1` only the fresh factorizations count
                counts.factorizations += usize::from(!d.reuse.stale);
                if r.is_ok() && !d.reuse.stale {
                    counts.note_condition(d.pivot_ratio());
                }
                r
            }
            LinearSolver::Cg(c) => {
                c.prepare(m);
                Ok(())
            }
        }
    }

    /// Solves `A z = rhs` in place (free vectors); `rhs` becomes `z`.
    pub fn solve(
        &mut self,
        m: &ImplicitMatrix,
        rhs: &mut [f64],
        counts: &mut SolveCounts,
    ) -> Result<(), LinalgError> {
        counts.solves += 1;
        match self {
            LinearSolver::Direct(d) => {
                let r = d.solve(m, rhs);
                counts.cg_iterations += d.reuse.last_iterations;
                counts.factorizations += usize::from(d.reuse.last_refactored);
                r
            }
            LinearSolver::Cg(c) => {
                let it = c.solve(m, rhs)?;
                counts.cg_iterations += it;
                Ok(())
            }
        }
    }
}
