//! Two-domain sparse Cholesky: the factorization split over two threads by one vertex separator
//! (substructuring, or one level of parallel nested dissection).
//!
//! The free coordinates are split into two domains `1`, `2` and a separator `S` with no matrix
//! entry between the domains ([`super::ordering::two_domains`], on the node graph):
//!
//! ```text
//!     [ A11   0   A1S ]
//! A = [  0   A22  A2S ]        S = ASS - AS1 A11^-1 A1S - AS2 A22^-1 A2S   (the Schur complement)
//!     [ AS1  AS2  ASS ]
//! ```
//!
//! Each domain `i` factors its bordered matrix `Bi = [Aii AiS; ASi ASS]` (a principal submatrix of
//! `A`, so symmetric positive definite when `A` is) with faer's supernodal Cholesky, sequentially,
//! the two domains at the same time on two threads (`rayon::join`). The interior is ordered by
//! minimum degree (with its separator halo) and the separator comes last, so the factor is
//!
//! ```text
//! Bi = [Lii 0; LSi LSSi] [Lii 0; LSi LSSi]^T,   LSSi LSSi^T = ASS - ASi Aii^-1 AiS =: Ti.
//! ```
//!
//! The Schur complement is then `S = T1 + T2 - ASS`, a dense `s x s` matrix factored by dense
//! Cholesky. A solve `A z = b` is
//!
//! 1. forward, in each domain (in parallel): `wi = Lii^-1 bi`, and `gi = LSi wi`;
//! 2. `zS = S^-1 (bS - g1 - g2)` (dense);
//! 3. backward, in each domain (in parallel): `zi = Lii^-T (wi - LSi^T zS)`.
//!
//! Compared with one sequential factorization, the separator's dense block is factored three times
//! (once in each `Bi`, once as `S`) and `Ti = LSSi LSSi^T` costs two more dense products: about
//! `s^3` extra flops, small when the separator is small (`s = 6 N` coordinates for an `N x N`
//! cloth with bend springs against `3 N^2` unknowns). Everything is allocated when the solver is
//! built: factoring and solving allocate nothing.

use super::ordering;
use super::{ImplicitMatrix, LinalgError, NONE};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch, LltRegularization};
use faer::linalg::matmul::triangular::{matmul as triangular_matmul, BlockStructure};
use faer::sparse::linalg::cholesky::supernodal::{SupernodalLltRef, SymbolicSupernodalCholesky};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Accum, ColMut, Conj, Mat, MatRef, Par, Side};

/// Systems with fewer free coordinates are not split (one thread is faster there).
pub const MIN_UNKNOWNS: usize = 1500;
/// Separators larger than this fraction of the unknowns are not worth splitting over.
pub const MAX_SEPARATOR_FRACTION: f64 = 0.1;
/// Separators larger than this many coordinates are not split over (the dense `S` would dominate).
pub const MAX_SEPARATOR: usize = 6000;

/// One domain: its bordered matrix `[Aii AiS; ASi ASS]` and its factor.
struct Domain {
    /// free coordinates of the interior, in elimination order (local `0..ni`)
    interior: Vec<usize>,
    /// `Bi` in local numbering (interior, then separator), both triangles
    b: SparseColMat<usize, f64>,
    /// `b.val()[k] = A.val()[map[k]]`
    map: Vec<usize>,
    sym: SymbolicCholesky<usize>,
    l: Vec<f64>,
    mem: MemBuffer,
    /// the trailing block `LSSi` of the factor (dense, lower)
    lss: Mat<f64>,
    /// `Ti = LSSi LSSi^T` (lower triangle)
    t: Mat<f64>,
    /// the local vector (interior, then separator)
    x: Vec<f64>,
    /// one supernode's column of the vector
    y: Vec<f64>,
}

/// The two-domain solver (see the module documentation).
pub struct SplitSolver {
    domains: [Domain; 2],
    /// free coordinates of the separator (local `0..s`)
    separator: Vec<usize>,
    /// lower entries of `ASS`: (row, column, index in `A.val()`)
    ass: Vec<(u32, u32, usize)>,
    /// the Schur complement `S`, then its dense Cholesky factor (lower)
    s_mat: Mat<f64>,
    s_mem: MemBuffer,
    zs: Vec<f64>,
}

impl SplitSolver {
    /// The split of `m`'s pattern, or `None` when `m` is small, not symmetric, or has no small
    /// balanced separator.
    pub fn try_new(m: &ImplicitMatrix) -> Result<Option<Self>, LinalgError> {
        let n = m.n();
        if !m.symmetric || n < MIN_UNKNOWNS {
            return Ok(None);
        }
        let (_, start, g) = ordering::node_graph(m);
        let side = ordering::two_domains(&g);
        let nodes_of = |s: u8| -> Vec<u32> { (0..g.n() as u32).filter(|&u| side[u as usize] == s).collect() };
        let parts = [nodes_of(0), nodes_of(1)];
        let sep_nodes = nodes_of(2);
        let expand = |nodes: &[u32]| -> Vec<usize> {
            nodes
                .iter()
                .flat_map(|&u| start[u as usize]..start[u as usize + 1])
                .collect()
        };
        let separator = expand(&sep_nodes);
        let s = separator.len();
        if parts.iter().any(|p| p.is_empty())
            || s > MAX_SEPARATOR
            || s as f64 > MAX_SEPARATOR_FRACTION * n as f64
        {
            return Ok(None);
        }
        // each interior in the order of one minimum-degree ordering of the whole node graph: better
        // than minimum degree on each domain alone, which eliminates the nodes next to the
        // separator first (halo or contracted-separator variants were measured worse too)
        let global = ordering::amd_order(&g);
        let build = |s: u8| -> Result<Domain, LinalgError> {
            let order: Vec<u32> = global
                .iter()
                .copied()
                .filter(|&u| side[u as usize] == s)
                .collect();
            let interior = expand(&order);
            Domain::new(m, interior, &separator)
        };
        let d0 = build(0)?;
        let d1 = build(1)?;
        // lower entries of ASS
        let mut sloc = vec![NONE; n];
        for (k, &c) in separator.iter().enumerate() {
            sloc[c] = k as u32;
        }
        let sym = m.a.symbolic();
        let mut ass = Vec::new();
        for (j, &c) in separator.iter().enumerate() {
            for k in sym.col_range(c) {
                let i = sloc[sym.row_idx()[k]];
                if i != NONE && i as usize >= j {
                    ass.push((i, j as u32, k));
                }
            }
        }
        let s_mem = MemBuffer::try_new(cholesky_in_place_scratch::<f64>(s, Par::Seq, Default::default()))
            .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        Ok(Some(SplitSolver {
            domains: [d0, d1],
            separator,
            ass,
            s_mat: Mat::zeros(s, s),
            s_mem,
            zs: vec![0.0; s],
        }))
    }

    /// Number of stored values of the two factors and of the dense Schur factor.
    pub fn nnz_l(&self) -> usize {
        let s = self.separator.len();
        self.domains.iter().map(|d| d.l.len()).sum::<usize>() + s * (s + 1) / 2
    }

    /// Sizes: the two interiors and the separator (free coordinates).
    pub fn sizes(&self) -> [usize; 3] {
        [
            self.domains[0].interior.len(),
            self.domains[1].interior.len(),
            self.separator.len(),
        ]
    }

    /// Numeric factorization of the current values of `m` (same pattern as at construction).
    pub fn factor(&mut self, m: &ImplicitMatrix) -> Result<(), LinalgError> {
        let a = m.a.val();
        let [d0, d1] = &mut self.domains;
        let (r0, r1) = rayon::join(|| d0.factor(a), || d1.factor(a));
        r0?;
        r1?;
        let s = self.separator.len();
        let (t0, t1) = (self.domains[0].t.as_ref(), self.domains[1].t.as_ref());
        for j in 0..s {
            for i in j..s {
                self.s_mat[(i, j)] = t0[(i, j)] + t1[(i, j)];
            }
        }
        for &(i, j, k) in &self.ass {
            self.s_mat[(i as usize, j as usize)] -= a[k];
        }
        cholesky_in_place(
            self.s_mat.as_mut(),
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut self.s_mem),
            Default::default(),
        )
        .map_err(|e| LinalgError::Factorization(format!("Schur complement: {e:?}")))?;
        Ok(())
    }

    /// Solves `A z = rhs` in place with the last factorization.
    pub fn solve(&mut self, rhs: &mut [f64]) {
        let [d0, d1] = &mut self.domains;
        let b: &[f64] = rhs;
        rayon::join(|| d0.forward(b), || d1.forward(b));
        for (k, &c) in self.separator.iter().enumerate() {
            let (n0, n1) = (d0.interior.len(), d1.interior.len());
            self.zs[k] = rhs[c] + d0.x[n0 + k] + d1.x[n1 + k];
        }
        faer::linalg::cholesky::llt::solve::solve_in_place_with_conj(
            self.s_mat.as_ref(),
            Conj::No,
            ColMut::from_slice_mut(&mut self.zs).as_mat_mut(),
            Par::Seq,
            MemStack::new(&mut []),
        );
        let zs = &self.zs;
        rayon::join(|| d0.backward(zs), || d1.backward(zs));
        for d in [&*d0, &*d1] {
            for (&c, &v) in d.interior.iter().zip(&d.x) {
                rhs[c] = v;
            }
        }
        for (&c, &v) in self.separator.iter().zip(zs) {
            rhs[c] = v;
        }
    }
}

impl Domain {
    fn new(m: &ImplicitMatrix, interior: Vec<usize>, separator: &[usize]) -> Result<Self, LinalgError> {
        let n = m.n();
        let ni = interior.len();
        let s = separator.len();
        let nl = ni + s;
        let mut loc = vec![NONE; n];
        for (k, &c) in interior.iter().chain(separator).enumerate() {
            loc[c] = k as u32;
        }
        let sym = m.a.symbolic();
        let mut col_ptr = Vec::with_capacity(nl + 1);
        let mut row_idx = Vec::new();
        let mut map = Vec::new();
        let mut entries: Vec<(u32, usize)> = Vec::new();
        col_ptr.push(0usize);
        for &c in interior.iter().chain(separator) {
            entries.clear();
            for k in sym.col_range(c) {
                let r = loc[sym.row_idx()[k]];
                if r != NONE {
                    entries.push((r, k));
                }
            }
            entries.sort_unstable();
            row_idx.extend(entries.iter().map(|e| e.0 as usize));
            map.extend(entries.iter().map(|e| e.1));
            col_ptr.push(row_idx.len());
        }
        let vals = vec![0.0; row_idx.len()];
        let pattern = SymbolicSparseColMat::new_checked(nl, nl, col_ptr, None, row_idx);
        let b = SparseColMat::new(pattern, vals);
        let sym = factorize_symbolic_cholesky(
            b.symbolic(),
            Side::Lower,
            SymmetricOrdering::Identity,
            super::cholesky_params(),
        )
        .map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let SymbolicCholeskyRaw::Supernodal(sn) = sym.raw() else {
            return Err(LinalgError::Build(
                "two-domain solver: no supernodal factor".into(),
            ));
        };
        let max_rows = (0..sn.n_supernodes())
            .map(|k| {
                let node = sn.supernode(k);
                node.pattern().len() + (sn.supernode_end()[k] - node.start())
            })
            .max()
            .unwrap_or(0);
        let req = StackReq::any_of(&[sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())]);
        let mem = MemBuffer::try_new(req).map_err(|e| LinalgError::Build(format!("{e:?}")))?;
        let l = vec![0.0; sym.len_val()];
        Ok(Domain {
            interior,
            b,
            map,
            sym,
            l,
            mem,
            lss: Mat::zeros(s, s),
            t: Mat::zeros(s, s),
            x: vec![0.0; nl],
            y: vec![0.0; max_rows],
        })
    }

    fn supernodal(sym: &SymbolicCholesky<usize>) -> &SymbolicSupernodalCholesky<usize> {
        match sym.raw() {
            SymbolicCholeskyRaw::Supernodal(sn) => sn,
            SymbolicCholeskyRaw::Simplicial(_) => unreachable!("built supernodal"),
        }
    }

    /// Refills `Bi` from `A`'s values, factors it and forms `Ti = LSSi LSSi^T`.
    fn factor(&mut self, a: &[f64]) -> Result<(), LinalgError> {
        for (v, &k) in self.b.val_mut().iter_mut().zip(&self.map) {
            *v = a[k];
        }
        self.sym
            .factorize_numeric_llt::<f64>(
                &mut self.l,
                self.b.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map_err(|e| LinalgError::Factorization(format!("domain Cholesky: {e:?}")))?;
        let ni = self.interior.len();
        let sn = Self::supernodal(&self.sym);
        let llt = SupernodalLltRef::new(sn, &self.l);
        for k in 0..sn.n_supernodes() {
            let node = llt.supernode(k);
            let (start, lv) = (node.start(), node.val());
            let ncols = lv.ncols();
            if start + ncols <= ni {
                continue;
            }
            for c in ni.saturating_sub(start)..ncols {
                let j = start + c - ni;
                let col = lv.col(c).try_as_col_major().expect("column major").as_slice();
                for (r, &v) in col.iter().enumerate().skip(c) {
                    let row = if r < ncols {
                        start + r
                    } else {
                        node.pattern()[r - ncols]
                    };
                    self.lss[(row - ni, j)] = v;
                }
            }
        }
        triangular_matmul(
            self.t.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Replace,
            self.lss.as_ref(),
            BlockStructure::TriangularLower,
            self.lss.transpose(),
            BlockStructure::TriangularUpper,
            1.0,
            Par::Seq,
        );
        Ok(())
    }

    /// `x = [Lii^-1 bi; -LSi Lii^-1 bi]` (the interior forward substitution; the separator part
    /// accumulates `-gi`).
    fn forward(&mut self, b: &[f64]) {
        let ni = self.interior.len();
        for (x, &c) in self.x.iter_mut().zip(&self.interior) {
            *x = b[c];
        }
        self.x[ni..].iter_mut().for_each(|x| *x = 0.0);
        let sn = Self::supernodal(&self.sym);
        let llt = SupernodalLltRef::new(sn, &self.l);
        for k in 0..sn.n_supernodes() {
            let Some((start, lv, pattern, kk)) = interior_supernode(llt, k, ni) else {
                break;
            };
            let (ncols, nrows) = (lv.ncols(), lv.nrows());
            let y = &mut self.y[..nrows];
            y[..kk].copy_from_slice(&self.x[start..start + kk]);
            y[kk..].iter_mut().for_each(|v| *v = 0.0);
            for c in 0..kk {
                let col = lv.col(c).try_as_col_major().expect("column major").as_slice();
                let yc = y[c] / col[c];
                y[c] = yc;
                for (yr, &l) in y[c + 1..].iter_mut().zip(&col[c + 1..]) {
                    *yr -= l * yc;
                }
            }
            self.x[start..start + kk].copy_from_slice(&y[..kk]);
            for r in kk..nrows {
                let row = if r < ncols { start + r } else { pattern[r - ncols] };
                self.x[row] += y[r];
            }
        }
    }

    /// With the separator part of `x` set to `zs`: `x_interior = Lii^-T (wi - LSi^T zS)`.
    fn backward(&mut self, zs: &[f64]) {
        let ni = self.interior.len();
        self.x[ni..].copy_from_slice(zs);
        let sn = Self::supernodal(&self.sym);
        let llt = SupernodalLltRef::new(sn, &self.l);
        for k in (0..sn.n_supernodes()).rev() {
            let Some((start, lv, pattern, kk)) = interior_supernode(llt, k, ni) else {
                continue;
            };
            let (ncols, nrows) = (lv.ncols(), lv.nrows());
            let y = &mut self.y[..nrows];
            for r in kk..nrows {
                let row = if r < ncols { start + r } else { pattern[r - ncols] };
                y[r] = self.x[row];
            }
            for c in (0..kk).rev() {
                let col = lv.col(c).try_as_col_major().expect("column major").as_slice();
                let dot: f64 = y[c + 1..].iter().zip(&col[c + 1..]).map(|(a, b)| a * b).sum();
                y[c] = (self.x[start + c] - dot) / col[c];
            }
            self.x[start..start + kk].copy_from_slice(&y[..kk]);
        }
    }
}

/// Supernode `k` of a domain's factor when it has interior columns (its first column is below the
/// interior size `ni`; the supernodes are in column order): its first column, its values (the
/// diagonal block's rows, then the rows of `pattern`) and the number of its interior columns.
fn interior_supernode(
    llt: SupernodalLltRef<'_, usize, f64>,
    k: usize,
    ni: usize,
) -> Option<(usize, MatRef<'_, f64>, &[usize], usize)> {
    let node = llt.supernode(k);
    let start = node.start();
    if start >= ni {
        return None;
    }
    let lv = node.val();
    Some((start, lv, node.pattern(), (start + lv.ncols()).min(ni) - start))
}
