//! The one builder from a list of matrix entries to a sparse pattern with value slots.
//!
//! Every matrix here has a pattern fixed once per scene and values refilled in place each step:
//! the implicit matrix `A` ([`super::ImplicitMatrix`], from the force stencils), the KKT matrix
//! ([`super::KktMatrix`], `A` bordered by the constraint rows) and the constraint-space matrix
//! `J W J^T` (`crate::constraint::rows`). Each lists its entries `(row, col)` in the order in which
//! it will later add values, possibly repeated and possibly outside the matrix (`NONE`: a fixed
//! coordinate); [`PatternBuilder::build`] sorts and deduplicates them into faer's CSC format
//! (sorted row indices in each column) and returns, for every listed entry, its slot: the position
//! of its value in the matrix's value array (`NONE` for an entry outside). A refill is then
//! `vals[slot] += value`, with no search and no allocation.

use super::{LinalgError, NONE};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};

/// Collects the entries `(row, col)` of an `n x n` matrix, in the order of their slots.
pub struct PatternBuilder {
    n: usize,
    entries: Vec<(u32, u32)>,
}

/// A built pattern: the CSC structure and the slot of every entry pushed, in push order.
pub struct Pattern {
    /// the sorted, deduplicated CSC structure
    pub symbolic: SymbolicSparseColMat<usize>,
    /// the slot (index into the value array) of each pushed entry; `NONE` for an entry outside
    pub slots: Vec<u32>,
}

impl PatternBuilder {
    /// A builder of an `n x n` pattern with room for `capacity` entries; refuses sizes whose
    /// indices do not fit 32 bits.
    pub fn new(n: usize, capacity: usize) -> Result<Self, LinalgError> {
        if n >= NONE as usize {
            return Err(LinalgError::Build(format!(
                "{n} unknowns do not fit 32-bit indices"
            )));
        }
        Ok(PatternBuilder {
            n,
            entries: Vec::with_capacity(capacity),
        })
    }

    /// Lists the entry `(row, col)`; either index `NONE` lists an entry outside the matrix.
    #[inline]
    pub fn push(&mut self, row: u32, col: u32) {
        debug_assert!((row == NONE || (row as usize) < self.n) && (col == NONE || (col as usize) < self.n));
        self.entries.push((row, col));
    }

    /// Number of entries listed so far (the index the next one's slot will have).
    pub fn len(&self) -> usize {
        self.entries.len()
    }
    /// True when no entry is listed.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Sorts the entries by (column, row), drops duplicates and those outside, and finds the slot
    /// of every listed entry. Fails when the pattern has too many nonzeros for 32-bit slots.
    pub fn build(self) -> Result<Pattern, LinalgError> {
        let n = self.n;
        let mut sorted: Vec<(u32, u32)> = self
            .entries
            .iter()
            .copied()
            .filter(|&(i, j)| i != NONE && j != NONE)
            .collect();
        sorted.sort_unstable_by_key(|&(i, j)| ((j as u64) << 32) | i as u64);
        sorted.dedup();
        let nnz = sorted.len();
        if nnz >= NONE as usize {
            return Err(LinalgError::Build(format!(
                "{nnz} nonzeros do not fit 32-bit slots"
            )));
        }
        let mut col_ptr = vec![0usize; n + 1];
        let mut row_idx = Vec::with_capacity(nnz);
        for &(i, j) in &sorted {
            col_ptr[j as usize + 1] += 1;
            row_idx.push(i as usize);
        }
        drop(sorted);
        for j in 0..n {
            col_ptr[j + 1] += col_ptr[j];
        }
        let slot = |(i, j): (u32, u32)| -> u32 {
            if i == NONE || j == NONE {
                return NONE;
            }
            let (s, e) = (col_ptr[j as usize], col_ptr[j as usize + 1]);
            let k = row_idx[s..e]
                .binary_search(&(i as usize))
                .expect("entry in pattern");
            (s + k) as u32
        };
        let slots = self.entries.iter().map(|&e| slot(e)).collect();
        let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        Ok(Pattern { symbolic, slots })
    }
}

impl Pattern {
    /// The matrix of this pattern with zero values, and the slots.
    pub fn into_matrix(self) -> (SparseColMat<usize, f64>, Vec<u32>) {
        let nnz = self.symbolic.row_idx().len();
        (SparseColMat::new(self.symbolic, vec![0.0; nnz]), self.slots)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_point_at_their_entries_and_duplicates_share_one() {
        let mut b = PatternBuilder::new(3, 8).unwrap();
        for (i, j) in [(2, 0), (0, 0), (NONE, 1), (1, 2), (2, 0), (1, 1), (0, NONE)] {
            b.push(i, j);
        }
        let (a, slots) = b.build().unwrap().into_matrix();
        let (sym, _) = a.parts();
        assert_eq!(sym.col_ptr(), &[0, 2, 3, 4]);
        assert_eq!(sym.row_idx(), &[0, 2, 1, 1]);
        assert_eq!(slots, vec![1, 0, NONE, 3, 1, 2, NONE]);
    }

    #[test]
    fn refuses_sizes_beyond_32_bit_indices() {
        assert!(matches!(
            PatternBuilder::new(u32::MAX as usize, 0),
            Err(LinalgError::Build(_))
        ));
    }
}
