//! Optimal assignment (Hungarian method with potentials, `O(n² m)` for `n` rows ≤ `m` columns)
//! and Murty's k-best assignments. Forbidden pairs cost [`FORBIDDEN`].

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Cost of a forbidden pair; solutions costing this much or more are infeasible.
pub const FORBIDDEN: f64 = 1e30;

/// The minimum-cost assignment of every row to a distinct column of `cost` (`n × m`,
/// row-major, `n ≤ m`): `(column per row, total cost)`, or `None` if infeasible.
pub fn hungarian(cost: &[f64], n: usize, m: usize) -> Option<(Vec<usize>, f64)> {
    assert!(n <= m && cost.len() == n * m);
    if n == 0 {
        return Some((Vec::new(), 0.0));
    }
    // 1-based potentials u (rows), v (columns); p[col] = row matched to col; way for paths.
    let inf = f64::INFINITY;
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    let mut minv = vec![inf; m + 1];
    let mut used = vec![false; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        minv.iter_mut().for_each(|x| *x = inf);
        used.iter_mut().for_each(|x| *x = false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = cost[(i0 - 1) * m + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col_of = vec![0usize; n];
    for j in 1..=m {
        if p[j] != 0 {
            col_of[p[j] - 1] = j - 1;
        }
    }
    let total: f64 = col_of
        .iter()
        .enumerate()
        .map(|(i, &j)| cost[i * m + j])
        .sum();
    (total < FORBIDDEN * 0.5).then_some((col_of, total))
}

struct Node {
    cost: f64,
    assignment: Vec<usize>,
    /// The constrained cost matrix of this subproblem.
    matrix: Vec<f64>,
    /// Rows fixed by the partition (their assignment is forced).
    fixed: usize,
}

impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.cost == o.cost
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on cost.
        o.cost.total_cmp(&self.cost)
    }
}

/// Murty's algorithm: up to `k` assignments in increasing cost.
pub fn murty(cost: &[f64], n: usize, m: usize, k: usize) -> Vec<(Vec<usize>, f64)> {
    let mut out = Vec::new();
    let Some((a, c)) = hungarian(cost, n, m) else {
        return out;
    };
    let mut heap = BinaryHeap::new();
    heap.push(Node {
        cost: c,
        assignment: a,
        matrix: cost.to_vec(),
        fixed: 0,
    });
    while let Some(node) = heap.pop() {
        out.push((node.assignment.clone(), node.cost));
        if out.len() >= k {
            break;
        }
        // Partition: for rows fixed..n, subproblem i forces rows fixed..i as in the solution and
        // forbids row i's column.
        let mut mat = node.matrix.clone();
        for i in node.fixed..n {
            let mut sub = mat.clone();
            sub[i * m + node.assignment[i]] = FORBIDDEN;
            if let Some((a, c)) = hungarian(&sub, n, m) {
                heap.push(Node {
                    cost: c,
                    assignment: a,
                    matrix: sub,
                    fixed: i,
                });
            }
            // Force row i to its column in the next subproblems.
            let j = node.assignment[i];
            for jj in 0..m {
                if jj != j {
                    mat[i * m + jj] = FORBIDDEN;
                }
            }
            for ii in 0..n {
                if ii != i {
                    mat[ii * m + j] = FORBIDDEN;
                }
            }
        }
    }
    out
}
