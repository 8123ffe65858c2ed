//! Optimal rectangular assignment (the Hungarian method) with forbidden pairs.
//!
//! [`HungarianSolver::solve`] takes a row-major `rows × cols` cost matrix in which a non-finite
//! entry marks a forbidden pair (a gated-out track/detection pair) and returns, for each row, the
//! column it is assigned to. It assigns as many allowed pairs as possible and, among those
//! assignments, minimises the total cost: forbidden entries are replaced by a cost larger than
//! any difference the allowed ones can make (`max + k·(max − min) + 1`, `k = min(rows, cols)`),
//! the square-or-wide problem is solved exactly, and pairs that landed on a forbidden entry are
//! dropped. This is what SORT and DeepSORT do with `scipy.optimize.linear_sum_assignment` and a
//! large gate cost.
//!
//! The algorithm is the O(n²·m) shortest-augmenting-path form of the Hungarian method with dual
//! potentials (Kuhn 1955; Munkres 1957; the row-by-row Dijkstra formulation of Jonker & Volgenant
//! 1987), written from the textbook description. We keep our own rather than a crate because
//! `pathfinding::kuhn_munkres` maximises integer-like weights (a float matrix would need negating
//! and wrapping), needs rows ≤ columns, and allocates on every call; this one works on `f64`,
//! either shape, and reuses its buffers, so tracking allocates nothing per frame once warm.
/// Reusable buffers for [`HungarianSolver::solve`].
#[derive(Debug, Default, Clone)]
pub struct HungarianSolver {
    row_potential: Vec<f64>,
    col_potential: Vec<f64>,
    /// `col_owner[j]`: 1-based row assigned to 1-based column `j` (0: none).
    col_owner: Vec<usize>,
    way: Vec<usize>,
    min_slack: Vec<f64>,
    used: Vec<bool>,
    /// Rows and columns with at least one allowed pair, and the allowed pairs per column.
    kept_rows: Vec<usize>,
    kept_cols: Vec<usize>,
    allowed_per_col: Vec<usize>,
    /// The kept sub-matrix, `n × m` with `n ≤ m`, forbidden entries replaced.
    compact: Vec<f64>,
    assignment: Vec<Option<usize>>,
}

impl HungarianSolver {
    /// A solver with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// The column assigned to each row of `costs` (`rows × cols`, row-major), `None` for rows
    /// left unassigned or only assignable to forbidden (non-finite) entries.
    ///
    /// Rows and columns without any allowed pair are set aside first, and when no two allowed
    /// pairs share a row or a column the answer is read off directly; otherwise the rest is solved
    /// exactly.
    ///
    /// # Panics
    /// If `costs.len() != rows * cols` (a programming error, not bad input).
    pub fn solve(&mut self, costs: &[f64], rows: usize, cols: usize) -> &[Option<usize>] {
        assert_eq!(costs.len(), rows * cols, "cost matrix is {} long, not {rows}×{cols}", costs.len());
        self.assignment.clear();
        self.assignment.resize(rows, None);
        self.kept_rows.clear();
        self.kept_cols.clear();
        self.allowed_per_col.clear();
        self.allowed_per_col.resize(cols, 0);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut conflict = false;
        for r in 0..rows {
            let mut allowed_in_row = 0;
            for (c, &v) in costs[r * cols..(r + 1) * cols].iter().enumerate() {
                if v.is_finite() {
                    allowed_in_row += 1;
                    self.allowed_per_col[c] += 1;
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            if allowed_in_row > 0 {
                self.kept_rows.push(r);
            }
            conflict |= allowed_in_row > 1;
        }
        for (c, &n) in self.allowed_per_col.iter().enumerate() {
            if n > 0 {
                self.kept_cols.push(c);
            }
            conflict |= n > 1;
        }
        if self.kept_rows.is_empty() {
            return &self.assignment;
        }
        if !conflict {
            // Every allowed pair is alone in its row and column: take them all.
            for &r in &self.kept_rows {
                self.assignment[r] = costs[r * cols..(r + 1) * cols].iter().position(|v| v.is_finite());
            }
            return &self.assignment;
        }

        let (kept_r, kept_c) = (self.kept_rows.len(), self.kept_cols.len());
        let k = kept_r.min(kept_c) as f64;
        let forbidden = hi + k * (hi - lo) + 1.0;
        // The algorithm needs n ≤ m: solve the transpose when there are more rows than columns.
        let transposed = kept_r > kept_c;
        let (n, m) = if transposed { (kept_c, kept_r) } else { (kept_r, kept_c) };
        let mut compact = std::mem::take(&mut self.compact);
        compact.clear();
        for i in 0..n {
            for j in 0..m {
                let (r, c) = if transposed { (j, i) } else { (i, j) };
                let v = costs[self.kept_rows[r] * cols + self.kept_cols[c]];
                compact.push(if v.is_finite() { v } else { forbidden });
            }
        }
        self.run(&compact, n, m);
        self.compact = compact;
        for j in 1..=m {
            let owner = self.col_owner[j];
            if owner == 0 {
                continue;
            }
            let (r, c) = if transposed { (j - 1, owner - 1) } else { (owner - 1, j - 1) };
            let (row, col) = (self.kept_rows[r], self.kept_cols[c]);
            if costs[row * cols + col].is_finite() {
                self.assignment[row] = Some(col);
            }
        }
        &self.assignment
    }

    /// Shortest augmenting paths, one row at a time, on the row-major `n × m` `cost`, `n ≤ m`.
    fn run(&mut self, cost: &[f64], n: usize, m: usize) {
        self.row_potential.clear();
        self.row_potential.resize(n + 1, 0.0);
        self.col_potential.clear();
        self.col_potential.resize(m + 1, 0.0);
        self.col_owner.clear();
        self.col_owner.resize(m + 1, 0);
        self.way.clear();
        self.way.resize(m + 1, 0);
        for row in 1..=n {
            // Column 0 is a virtual column holding the row being inserted.
            self.col_owner[0] = row;
            let mut col = 0;
            self.min_slack.clear();
            self.min_slack.resize(m + 1, f64::INFINITY);
            self.used.clear();
            self.used.resize(m + 1, false);
            loop {
                self.used[col] = true;
                let i0 = self.col_owner[col];
                let mut delta = f64::INFINITY;
                let mut next = 0;
                for j in 1..=m {
                    if self.used[j] {
                        continue;
                    }
                    let slack = cost[(i0 - 1) * m + j - 1] - self.row_potential[i0] - self.col_potential[j];
                    if slack < self.min_slack[j] {
                        self.min_slack[j] = slack;
                        self.way[j] = col;
                    }
                    if self.min_slack[j] < delta {
                        delta = self.min_slack[j];
                        next = j;
                    }
                }
                for j in 0..=m {
                    if self.used[j] {
                        self.row_potential[self.col_owner[j]] += delta;
                        self.col_potential[j] -= delta;
                    } else {
                        self.min_slack[j] -= delta;
                    }
                }
                col = next;
                if self.col_owner[col] == 0 {
                    break;
                }
            }
            // Flip the augmenting path back to the virtual column.
            while col != 0 {
                let prev = self.way[col];
                self.col_owner[col] = self.col_owner[prev];
                col = prev;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Best (most allowed pairs, then least cost) over every partial injective assignment.
    fn brute_force(costs: &[f64], rows: usize, cols: usize) -> (usize, f64) {
        fn go(
            r: usize,
            rows: usize,
            cols: usize,
            costs: &[f64],
            used: &mut Vec<bool>,
            acc: (usize, f64),
            best: &mut (usize, f64),
        ) {
            if r == rows {
                if acc.0 > best.0 || (acc.0 == best.0 && acc.1 < best.1) {
                    *best = acc;
                }
                return;
            }
            go(r + 1, rows, cols, costs, used, acc, best);
            for c in 0..cols {
                let cost = costs[r * cols + c];
                if !used[c] && cost.is_finite() {
                    used[c] = true;
                    go(r + 1, rows, cols, costs, used, (acc.0 + 1, acc.1 + cost), best);
                    used[c] = false;
                }
            }
        }
        let mut best = (0, f64::INFINITY);
        go(0, rows, cols, costs, &mut vec![false; cols], (0, 0.0), &mut best);
        if best.0 == 0 { (0, 0.0) } else { best }
    }

    fn score(assignment: &[Option<usize>], costs: &[f64], cols: usize) -> (usize, f64) {
        let mut seen = vec![false; cols];
        let mut out = (0, 0.0);
        for (r, c) in assignment.iter().enumerate() {
            if let Some(c) = *c {
                assert!(!seen[c], "column {c} assigned twice");
                seen[c] = true;
                assert!(costs[r * cols + c].is_finite(), "forbidden pair ({r}, {c}) assigned");
                out = (out.0 + 1, out.1 + costs[r * cols + c]);
            }
        }
        out
    }

    #[test]
    fn optimal_on_random_matrices_against_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut solver = HungarianSolver::new();
        for trial in 0..600 {
            let rows = rng.random_range(0..=6);
            let cols = rng.random_range(0..=6);
            let forbidden_share = [0.0, 0.3, 0.7][trial % 3];
            let costs: Vec<f64> = (0..rows * cols)
                .map(|_| {
                    if rng.random_bool(forbidden_share) {
                        f64::INFINITY
                    } else if trial % 5 == 0 {
                        // Many ties.
                        f64::from(rng.random_range(0..3u8))
                    } else {
                        rng.random_range(-5.0..20.0)
                    }
                })
                .collect();
            let got = score(solver.solve(&costs, rows, cols), &costs, cols);
            let want = brute_force(&costs, rows, cols);
            assert_eq!(got.0, want.0, "trial {trial}: {rows}×{cols} pairs {costs:?}");
            assert!(
                (got.1 - want.1).abs() < 1e-9,
                "trial {trial}: cost {} vs {} for {costs:?}",
                got.1,
                want.1
            );
        }
    }

    #[test]
    fn known_3x3() {
        // Classic example: optimum 0→1, 1→0, 2→2 with cost 1 + 2 + 2 = 5.
        let costs = [4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0];
        let mut solver = HungarianSolver::new();
        assert_eq!(solver.solve(&costs, 3, 3), &[Some(1), Some(0), Some(2)]);
    }

    #[test]
    fn all_forbidden_and_empty() {
        let mut solver = HungarianSolver::new();
        assert_eq!(solver.solve(&[f64::NAN; 6], 2, 3), &[None, None]);
        assert_eq!(solver.solve(&[], 0, 4), &[] as &[Option<usize>]);
        assert_eq!(solver.solve(&[], 3, 0), &[None, None, None]);
    }
}
