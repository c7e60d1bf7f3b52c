//! Compressed-column storage of a fixed triplet pattern.
//!
//! A QP of fixed structure is described once by coordinate triplets; every
//! later solve only writes new values. [`CscPattern`] keeps the column
//! pointers and row indices, and the CSC slot of every triplet, so values
//! produced in triplet order go straight into the CSC value array.

use crate::error::{FimError, Result};

/// CSC pattern of an `m x n` matrix built from triplets, with the slot of
/// every triplet in the CSC value array.
#[derive(Debug, Clone, PartialEq)]
pub struct CscPattern {
    /// Rows.
    pub m: usize,
    /// Columns.
    pub n: usize,
    /// Column pointers (`n + 1` entries).
    pub colptr: Vec<usize>,
    /// Row index of every stored entry (sorted within each column).
    pub rowval: Vec<usize>,
    /// `slot[t]`: position of triplet `t` in the CSC value array.
    pub slot: Vec<usize>,
}

impl CscPattern {
    /// The pattern of the triplets `(rows[t], cols[t])`.
    ///
    /// # Errors
    /// Mismatched lengths, indices out of range, or duplicate triplets.
    pub fn from_triplets(m: usize, n: usize, rows: &[usize], cols: &[usize]) -> Result<Self> {
        if rows.len() != cols.len() {
            return Err(FimError::shape(
                "triplet columns",
                format!("length {}", rows.len()),
                format!("length {}", cols.len()),
            ));
        }
        if let Some(t) = (0..rows.len()).find(|&t| rows[t] >= m || cols[t] >= n) {
            return Err(FimError::value(
                "triplet",
                format!("an index inside {m}x{n}"),
                format!("({}, {})", rows[t], cols[t]),
            ));
        }
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_unstable_by_key(|&t| (cols[t], rows[t]));
        let mut colptr = vec![0; n + 1];
        let mut rowval = Vec::with_capacity(rows.len());
        let mut slot = vec![0; rows.len()];
        for (pos, &t) in order.iter().enumerate() {
            if pos > 0 {
                let prev = order[pos - 1];
                if rows[prev] == rows[t] && cols[prev] == cols[t] {
                    return Err(FimError::value(
                        "triplet pattern",
                        "no duplicate entries",
                        format!("({}, {}) twice", rows[t], cols[t]),
                    ));
                }
            }
            colptr[cols[t] + 1] += 1;
            rowval.push(rows[t]);
            slot[t] = pos;
        }
        for j in 0..n {
            colptr[j + 1] += colptr[j];
        }
        Ok(Self {
            m,
            n,
            colptr,
            rowval,
            slot,
        })
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.slot.len()
    }

    /// A writer that stores values given in triplet order into `values`.
    pub fn scatter<'a>(&'a self, values: &'a mut [f64]) -> Scatter<'a> {
        debug_assert_eq!(values.len(), self.nnz());
        Scatter {
            slot: &self.slot,
            values,
            next: 0,
        }
    }
}

/// Writes values in triplet order into their CSC slots.
pub struct Scatter<'a> {
    slot: &'a [usize],
    values: &'a mut [f64],
    next: usize,
}

impl Scatter<'_> {
    /// Store the value of the next triplet.
    #[inline]
    pub fn push(&mut self, v: f64) {
        self.values[self.slot[self.next]] = v;
        self.next += 1;
    }

    /// Number of values written so far.
    pub fn written(&self) -> usize {
        self.next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triplets_map_to_sorted_columns() {
        // [[1, 0, 4], [0, 3, 0], [2, 0, 5]] given out of order
        let rows = [2, 0, 1, 2, 0];
        let cols = [0, 2, 1, 2, 0];
        let vals = [2.0, 4.0, 3.0, 5.0, 1.0];
        let p = CscPattern::from_triplets(3, 3, &rows, &cols).unwrap();
        assert_eq!(p.colptr, vec![0, 2, 3, 5]);
        assert_eq!(p.rowval, vec![0, 2, 1, 0, 2]);
        let mut nz = vec![0.0; p.nnz()];
        let mut w = p.scatter(&mut nz);
        vals.iter().for_each(|&v| w.push(v));
        assert_eq!(w.written(), 5);
        assert_eq!(nz, vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn empty_columns_and_permutation_is_a_bijection() {
        let rows = [1, 0, 3];
        let cols = [3, 3, 1];
        let p = CscPattern::from_triplets(4, 5, &rows, &cols).unwrap();
        assert_eq!(p.colptr, vec![0, 0, 1, 1, 3, 3]);
        assert_eq!(p.rowval, vec![3, 0, 1]);
        let mut s = p.slot.clone();
        s.sort_unstable();
        assert_eq!(s, vec![0, 1, 2]);
    }

    #[test]
    fn duplicates_and_out_of_range_are_rejected() {
        assert!(CscPattern::from_triplets(2, 2, &[0, 0], &[1, 1]).is_err());
        assert!(CscPattern::from_triplets(2, 2, &[2], &[0]).is_err());
        assert!(CscPattern::from_triplets(2, 2, &[0], &[0, 1]).is_err());
    }
}
