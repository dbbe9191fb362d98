//! The bordered (KKT) matrix of a constrained implicit step and its sparse factorization.
//!
//! ```text
//! K = [ A   J^T  ]      A = M - cv dfdv - cx dfdx on the n free coordinates,
//!     [ J  -eps I]      J the m constraint rows' Jacobian on those coordinates
//! ```
//! The pattern is built once ([`super::pattern`]) from the force stencils (the pattern of
//! [`ImplicitMatrix`]) and the constraint rows, given as plain data ([`BorderRows`]: each row's
//! velocity coordinates and where their values are; this module knows no constraint set); both
//! triangles are stored (LDL^T reads the lower one, the residual check and the LU fallback need
//! the whole). Each Newton iteration refills the values in place through precomputed slots: `A`'s
//! values are copied, `J`'s entries written from the Jacobian values the caller passes, and the
//! diagonal of the lower-right block set to `-eps`.
//!
//! With `A` positive definite (the PSD-projected stiffness) and `eps > 0`, `K` is symmetric
//! quasi-definite, so `L D L^T` exists without pivoting for every symmetric ordering
//! (Vanderbei 1995) and the symbolic analysis can be done once. The ordering is fixed as AMD on
//! `A`'s pattern for the primal block, followed by the constraint rows (ordered by their first
//! coordinate in that ordering). With the primal block first, the factorization is exactly the
//! Cholesky factorization of `A` followed by the Cholesky factorization of the positive definite
//! Schur complement `J A^-1 J^T + eps I` (negated): two backward-stable Cholesky factorizations,
//! with no pivot of size `eps` ever dividing the primal rows (which is what makes a general
//! ordering of a quasi-definite matrix with a tiny `eps` lose accuracy; Gill, Saunders & Shinnerl
//! 1996). The compliance only has to keep redundant constraint rows (a singular `J A^-1 J^T`)
//! factorizable: `eps = 1e-10 max_r J_r W J_r^T`. It perturbs the Newton matrix, not the
//! equations, so a converged Newton step satisfies `C = 0` to its tolerance regardless.
//!
//! The numeric factorization is LDL^T with faer's sign-checked dynamic regularization (the primal
//! pivots must be positive, the dual ones negative), into preallocated storage; every solve's
//! residual is checked, and when it is too large (an indefinite `A`, with `--stiffness exact`) the
//! solve is redone with a sparse LU (which allocates: a fallback path). No allocation otherwise.

use super::lu::LuFallback;
use super::pattern::PatternBuilder;
use super::{mul_csc, ImplicitMatrix, LinalgError, NONE};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LdltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::SparseColMat;
use faer::{ColMut, Conj, Par, Side};

/// One nonzero of the constraint Jacobian `J`: its row, its velocity coordinate (full numbering;
/// a fixed coordinate is dropped), and where its value is in the value array of every
/// [`KktMatrix::fill`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BorderEntry {
    /// constraint row (0 .. m)
    pub row: usize,
    /// velocity coordinate
    pub coord: usize,
    /// index of its value in the array given to [`KktMatrix::fill`]
    pub value: usize,
}

/// The constraint rows that border `A`, as plain data: `m` rows, the nonzeros of `J` (within a
/// row, in the order in which its weight `J_r W J_r^T` is summed), and the stencils of the rows'
/// second-derivative blocks (the geometric stiffness `-g sum_r mu_r H_r` that
/// [`KktMatrix::fill`] adds to the primal block): block `b` covers the velocity coordinates
/// `block_coords[block_ptr[b]..block_ptr[b + 1]]` (`k` of them), and its `k x k` values
/// (row-major) follow those of the blocks before it in the array given to the fill.
#[derive(Clone, Debug, Default)]
pub struct BorderRows {
    /// number of rows
    pub m: usize,
    /// the nonzeros
    pub entries: Vec<BorderEntry>,
    /// the coordinates of every block, one block after the other
    pub block_coords: Vec<usize>,
    /// where each block's coordinates start in `block_coords` (one more entry than blocks; empty
    /// when there are none)
    pub block_ptr: Vec<usize>,
}

impl BorderRows {
    /// Adds a block over `coords` (velocity coordinates).
    pub fn push_block(&mut self, coords: &[usize]) {
        if self.block_ptr.is_empty() {
            self.block_ptr.push(0);
        }
        self.block_coords.extend_from_slice(coords);
        self.block_ptr.push(self.block_coords.len());
    }
    /// Number of values of all blocks (`sum k^2`).
    pub fn block_values(&self) -> usize {
        self.block_ptr.windows(2).map(|w| (w[1] - w[0]).pow(2)).sum()
    }
}

/// One constraint Jacobian entry: its two slots (lower and upper triangle) and where its value is.
#[derive(Clone, Copy, Debug)]
struct JEntry {
    lower: u32,
    upper: u32,
    jac: u32,
    /// velocity coordinate (for the inverse mass of the compliance scale)
    dof: u32,
    row: u32,
}

/// The KKT matrix with a fixed pattern and its factorization.
pub struct KktMatrix {
    /// the matrix (both triangles), size `n + m`
    pub k: SparseColMat<usize, f64>,
    n: usize,
    m: usize,
    a_slots: Vec<u32>,
    j_entries: Vec<JEntry>,
    row_diag: Vec<u32>,
    /// (slot, index of the value) of every free entry of the rows' blocks
    h_entries: Vec<(u32, u32)>,
    /// rows whose coordinates are all fixed (no free coordinate): kept out of the solve
    pub inert: Vec<bool>,
    row_w: Vec<f64>,
    row_eps: Vec<f64>,
    signs: Vec<i8>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    lu: LuFallback,
    use_lu: bool,
    b: Vec<f64>,
    r: Vec<f64>,
    /// the compliance of the last fill (1/kg for a rod)
    pub eps: f64,
    /// relative residual above which the LDL^T solve is redone with LU
    pub residual_tol: f64,
    /// LU fallbacks taken so far
    pub lu_fallbacks: usize,
}

/// The pattern of `K` with its slots: what [`KktMatrix::new`] builds before the ordering.
struct Bordered {
    k: SparseColMat<usize, f64>,
    a_slots: Vec<u32>,
    j_entries: Vec<JEntry>,
    row_diag: Vec<u32>,
    h_entries: Vec<(u32, u32)>,
    inert: Vec<bool>,
    /// (free index, row) of every entry of `J` kept
    j_free: Vec<(usize, usize)>,
}

impl Bordered {
    /// The entries of `K`: `A`'s, then `J`'s (lower, upper) and the rows' diagonal.
    fn new(a: &ImplicitMatrix, rows: &BorderRows) -> Result<Self, LinalgError> {
        let (n, m) = (a.n(), rows.m);
        let (a_sym, _) = a.a.parts();
        let a_nnz = a_sym.row_idx().len();
        let h_nnz = rows.block_values();
        let mut pattern = PatternBuilder::new(n + m, a_nnz + 2 * rows.entries.len() + m + h_nnz)?;
        for j in 0..n {
            for p in a_sym.col_ptr()[j]..a_sym.col_ptr()[j + 1] {
                pattern.push(a_sym.row_idx()[p] as u32, j as u32);
            }
        }
        let mut kept = Vec::with_capacity(rows.entries.len());
        let mut inert = vec![true; m];
        for e in &rows.entries {
            let free = a.free_of[e.coord];
            if free == NONE {
                continue;
            }
            inert[e.row] = false;
            kept.push((free as usize, *e));
            pattern.push((n + e.row) as u32, free);
            pattern.push(free, (n + e.row) as u32);
        }
        for r in 0..m {
            pattern.push((n + r) as u32, (n + r) as u32);
        }
        // the blocks' entries (an entry on a fixed coordinate is pushed outside the matrix)
        let mut h_values = Vec::with_capacity(h_nnz);
        let mut value = 0u32;
        for b in rows.block_ptr.windows(2) {
            let coords = &rows.block_coords[b[0]..b[1]];
            for &ci in coords {
                for &cj in coords {
                    let (fi, fj) = (a.free_of[ci], a.free_of[cj]);
                    pattern.push(fi, fj);
                    h_values.push((fi != NONE && fj != NONE, value));
                    value += 1;
                }
            }
        }
        let (k, slots) = pattern.build()?.into_matrix();
        let h0 = a_nnz + 2 * kept.len() + m;
        let h_entries = h_values
            .iter()
            .zip(&slots[h0..])
            .filter(|((free, _), _)| *free)
            .map(|(&(_, v), &s)| (s, v))
            .collect();
        let j_entries = kept
            .iter()
            .enumerate()
            .map(|(q, &(_, e))| JEntry {
                lower: slots[a_nnz + 2 * q],
                upper: slots[a_nnz + 2 * q + 1],
                jac: e.value as u32,
                dof: e.coord as u32,
                row: e.row as u32,
            })
            .collect();
        Ok(Bordered {
            k,
            a_slots: slots[..a_nnz].to_vec(),
            j_entries,
            row_diag: slots[a_nnz + 2 * kept.len()..h0].to_vec(),
            h_entries,
            inert,
            j_free: kept.iter().map(|&(free, e)| (free, e.row)).collect(),
        })
    }

    /// The ordering of `K`: AMD on `A`, then the constraint rows by their first primal position;
    /// `(forward, inverse)` permutation arrays.
    fn ordering(&self, a: &ImplicitMatrix, m: usize) -> Result<(Vec<usize>, Vec<usize>), LinalgError> {
        let n = a.n();
        let a_order = factorize_symbolic_cholesky(
            a.a.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let mut fwd: Vec<usize> = match a_order.perm() {
            Some(p) => p.arrays().0.to_vec(),
            None => (0..n).collect(),
        };
        let mut pos_a = vec![0usize; n];
        for (i, &o) in fwd.iter().enumerate() {
            pos_a[o] = i;
        }
        let mut first = vec![usize::MAX; m];
        for &(free, row) in &self.j_free {
            first[row] = first[row].min(pos_a[free]);
        }
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by_key(|&r| (first[r], r));
        fwd.extend(order.iter().map(|&r| n + r));
        let mut inv = vec![0usize; n + m];
        for (i, &o) in fwd.iter().enumerate() {
            inv[o] = i;
        }
        Ok((fwd, inv))
    }
}

impl KktMatrix {
    /// Builds the pattern of `K` from `a`'s pattern and the constraint rows `rows`, its ordering
    /// and its symbolic factorization.
    pub fn new(a: &ImplicitMatrix, rows: &BorderRows) -> Result<Self, LinalgError> {
        let (n, m) = (a.n(), rows.m);
        let size = n + m;
        let bordered = Bordered::new(a, rows)?;
        let (fwd, inv) = bordered.ordering(a, m)?;
        let perm = PermRef::<usize>::new_checked(&fwd, &inv, size);
        let symbolic = factorize_symbolic_cholesky(
            bordered.k.symbolic(),
            Side::Lower,
            SymmetricOrdering::Custom(perm),
            super::cholesky_params(),
        )
        .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, par),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let mut signs = vec![1i8; size];
        signs[n..].iter_mut().for_each(|s| *s = -1);
        Ok(KktMatrix {
            k: bordered.k,
            n,
            m,
            a_slots: bordered.a_slots,
            j_entries: bordered.j_entries,
            row_diag: bordered.row_diag,
            h_entries: bordered.h_entries,
            inert: bordered.inert,
            row_w: vec![0.0; m],
            row_eps: vec![0.0; m],
            signs,
            l_values: vec![0.0; symbolic.len_val()],
            symbolic,
            mem,
            lu: LuFallback::default(),
            use_lu: false,
            b: vec![0.0; size],
            r: vec![0.0; size],
            eps: 0.0,
            residual_tol: 1e-8,
            lu_fallbacks: 0,
        })
    }

    /// Size `n + m`.
    pub fn size(&self) -> usize {
        self.n + self.m
    }
    /// Number of free coordinates `n`.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of constraint rows `m`.
    pub fn m(&self) -> usize {
        self.m
    }
    /// Stored nonzeros (both triangles).
    pub fn nnz(&self) -> usize {
        self.k.compute_nnz()
    }
    /// `J_r W J_r^T` of each row at the last fill (1/kg for a rod): the weight of row `r` in the
    /// constraint-space metric.
    pub fn row_weights(&self) -> &[f64] {
        &self.row_w
    }

    /// The regularization of row `r` at the last fill: `eps` for a row without compliance, none
    /// for a compliant one (its compliance already makes the row's pivot negative).
    pub fn row_eps(&self, r: usize) -> f64 {
        self.row_eps[r]
    }

    /// Refills `K` from `a`'s current values and the Jacobian values `jac` (addressed by
    /// [`BorderEntry::value`]); `inv_m` the inverse masses of the velocity coordinates (for the
    /// compliance scale). `blocks` (the values of [`BorderRows`]' blocks, when given) are added to
    /// the primal block; `compliance` (one per row, when given) is added to the regularization
    /// `eps` on the lower-right diagonal: `-(eps + compliance_r)`.
    pub fn fill(
        &mut self,
        a: &ImplicitMatrix,
        jac: &[f64],
        inv_m: &[f64],
        blocks: Option<&[f64]>,
        compliance: Option<&[f64]>,
    ) {
        let kv = self.k.val_mut();
        kv.iter_mut().for_each(|x| *x = 0.0);
        for (&s, &v) in self.a_slots.iter().zip(a.a.val()) {
            kv[s as usize] += v;
        }
        if let Some(h) = blocks {
            for &(s, v) in &self.h_entries {
                kv[s as usize] += h[v as usize];
            }
        }
        self.row_w.iter_mut().for_each(|w| *w = 0.0);
        for e in &self.j_entries {
            let j = jac[e.jac as usize];
            kv[e.lower as usize] += j;
            kv[e.upper as usize] += j;
            self.row_w[e.row as usize] += j * j * inv_m[e.dof as usize];
        }
        let wmax = self.row_w.iter().fold(0.0f64, |m, &w| m.max(w));
        self.eps = if wmax > 0.0 { 1e-10 * wmax } else { 1e-10 };
        for (r, &s) in self.row_diag.iter().enumerate() {
            // an inert row (no free coordinate) is decoupled: -1 on its diagonal, zero right side
            let c = compliance.map_or(0.0, |c| c[r]);
            self.row_eps[r] = if c > 0.0 { 0.0 } else { self.eps };
            kv[s as usize] = if self.inert[r] {
                -1.0
            } else {
                -(self.row_eps[r] + c)
            };
        }
    }

    /// The values of `K` in another scalar type (the complex systems of `radau5`), into `out`
    /// (values on `self.k`'s pattern): `a` on the primal block (values on the pattern of the
    /// [`ImplicitMatrix`] `K` was built from), `jac` on the border (as in [`KktMatrix::fill`]),
    /// and the regularization of the last [`KktMatrix::fill`] on the rows' diagonal.
    pub fn fill_values<T>(&self, a: &[T], jac: &[f64], out: &mut [T])
    where
        T: Copy + From<f64> + core::ops::AddAssign,
    {
        out.iter_mut().for_each(|x| *x = T::from(0.0));
        for (&s, &v) in self.a_slots.iter().zip(a) {
            out[s as usize] += v;
        }
        for e in &self.j_entries {
            let j = T::from(jac[e.jac as usize]);
            out[e.lower as usize] += j;
            out[e.upper as usize] += j;
        }
        for (r, &s) in self.row_diag.iter().enumerate() {
            let d = if self.inert[r] { -1.0 } else { -self.row_eps[r] };
            out[s as usize] = T::from(d);
        }
    }

    /// Numeric factorization of the current values: LDL^T, or LU when LDL^T fails.
    pub fn factor(&mut self) -> Result<(), LinalgError> {
        self.use_lu = false;
        let reg = LdltRegularization {
            dynamic_regularization_signs: Some(&self.signs),
            // a pivot of the wrong sign (or zero) is replaced by a denormal: the solve's residual
            // check then sends it to LU
            dynamic_regularization_delta: f64::MIN_POSITIVE,
            dynamic_regularization_epsilon: 0.0,
        };
        let ok = self
            .symbolic
            .factorize_numeric_ldlt::<f64>(
                &mut self.l_values,
                self.k.as_ref(),
                Side::Lower,
                reg,
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .is_ok();
        if ok && self.l_values.iter().all(|v| v.is_finite()) {
            return Ok(());
        }
        self.factor_lu()
    }

    fn factor_lu(&mut self) -> Result<(), LinalgError> {
        self.lu_fallbacks += 1;
        self.lu.factor(&self.k).map_err(|e| {
            LinalgError::Factorization(format!(
                "the KKT matrix of the constrained step is singular: LDL^T and LU failed ({e}); conflicting or degenerate constraints"
            ))
        })?;
        self.use_lu = true;
        Ok(())
    }

    fn solve_current(&mut self, rhs: &mut [f64]) {
        if self.use_lu {
            self.lu.solve(rhs);
        } else {
            LdltRef::<usize, f64>::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
                Conj::No,
                ColMut::from_slice_mut(rhs).as_mat_mut(),
                Par::Seq,
                MemStack::new(&mut self.mem),
            );
        }
    }

    /// Solves `K z = rhs` in place (`rhs`: the `n` free coordinates, then the `m` rows).
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinalgError> {
        for (r, &inert) in self.inert.iter().enumerate() {
            if inert {
                rhs[self.n + r] = 0.0;
            }
        }
        self.b.copy_from_slice(rhs);
        self.solve_current(rhs);
        let mut rel = self.residual(rhs);
        // `!(rel <= tol)` is also true for a NaN residual
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let inaccurate = |rel: f64, tol: f64| !(rel <= tol);
        if inaccurate(rel, self.residual_tol) && !self.use_lu {
            self.factor_lu()?;
            rhs.copy_from_slice(&self.b);
            self.solve_current(rhs);
            rel = self.residual(rhs);
        }
        if inaccurate(rel, self.residual_tol) {
            return Err(LinalgError::Inaccurate(rel));
        }
        Ok(())
    }

    fn residual(&mut self, z: &[f64]) -> f64 {
        mul_csc(&self.k, z, &mut self.r);
        let mut num = 0.0f64;
        let mut den = 0.0f64;
        for i in 0..z.len() {
            num += (self.r[i] - self.b[i]).powi(2);
            den += self.b[i].powi(2);
        }
        if den == 0.0 {
            return if num == 0.0 { 0.0 } else { f64::INFINITY };
        }
        (num / den).sqrt()
    }
}

/// The condition estimate (`ladder`'s addition, kept at the end of the file).
impl KktMatrix {
    /// The pivot ratio `max |d_i| / min |d_i|` of the last `L D L^T` of `K`
    /// ([`super::direct::pivot_ratio`]); only indicative for this indefinite matrix (its row
    /// pivots are the negative Schur complement `-(eps + J A^-1 J^T)`); None after the LU
    /// fallback.
    pub fn pivot_ratio(&self) -> Option<f64> {
        if self.use_lu {
            return None;
        }
        super::direct::pivot_ratio(&self.symbolic, &self.l_values, false)
    }
}
