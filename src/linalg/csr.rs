//! The local rows of a matrix in compressed sparse row form, built from (row, column, value) entries
//! with duplicates summed: the one place where entries are sorted and merged, for the hypre
//! assembly and the direct solve alike.

/// Rows `lo..lo + n_rows` of a matrix with global column indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Csr {
    /// Global index of the first row.
    pub lo: u64,
    /// `row_ptr[i]..row_ptr[i + 1]` are the entries of local row `i`.
    pub row_ptr: Vec<usize>,
    /// Global column of each entry, increasing within a row.
    pub cols: Vec<u64>,
    pub vals: Vec<f64>,
}

impl Csr {
    /// Sorts the entries by (row, column) and sums duplicates. Every row must lie in
    /// `lo..lo + n_rows` (checked by the caller).
    pub fn from_entries(lo: u64, n_rows: usize, mut entries: Vec<(u64, u64, f64)>) -> Self {
        entries.sort_unstable_by_key(|&(r, c, _)| (r, c));
        let mut row_ptr = vec![0usize; n_rows + 1];
        let mut cols = Vec::with_capacity(entries.len());
        let mut vals: Vec<f64> = Vec::with_capacity(entries.len());
        let mut last: Option<(u64, u64)> = None;
        for (r, c, v) in entries {
            if last == Some((r, c)) {
                *vals.last_mut().expect("a previous entry") += v;
            } else {
                cols.push(c);
                vals.push(v);
                row_ptr[(r - lo) as usize + 1] += 1;
                last = Some((r, c));
            }
        }
        for i in 0..n_rows {
            row_ptr[i + 1] += row_ptr[i];
        }
        Self { lo, row_ptr, cols, vals }
    }

    pub fn n_rows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    pub fn nnz(&self) -> usize {
        self.vals.len()
    }

    /// Columns and values of local row `i`.
    pub fn row(&self, i: usize) -> (&[u64], &[f64]) {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        (&self.cols[r.clone()], &self.vals[r])
    }

    /// Global index of the first row whose diagonal entry is missing or zero.
    pub fn first_zero_diagonal(&self) -> Option<u64> {
        (0..self.n_rows()).find_map(|i| {
            let g = self.lo + i as u64;
            let (c, v) = self.row(i);
            let d = c.binary_search(&g).ok().map(|k| v[k]);
            (d.unwrap_or(0.0) == 0.0).then_some(g)
        })
    }

    /// `y = A x` for a matrix that holds all its rows and columns (one rank).
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let (c, v) = self.row(i);
            *yi = c.iter().zip(v).map(|(&j, &a)| a * x[j as usize]).sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicates_are_summed_and_rows_sorted() {
        let a = Csr::from_entries(10, 3, vec![(12, 1, 1.0), (10, 5, 2.0), (10, 0, 3.0), (10, 5, 0.5), (12, 12, 4.0)]);
        assert_eq!(a.row_ptr, vec![0, 2, 2, 4]);
        assert_eq!(a.cols, vec![0, 5, 1, 12]);
        assert_eq!(a.vals, vec![3.0, 2.5, 1.0, 4.0]);
        // Row 10 has no diagonal entry, row 11 no entry at all.
        assert_eq!(a.first_zero_diagonal(), Some(10));
        let b = Csr::from_entries(0, 2, vec![(0, 0, 2.0), (1, 1, 1.0), (1, 1, -1.0)]);
        // Row 1's diagonal sums to zero.
        assert_eq!(b.first_zero_diagonal(), Some(1));
    }
}
