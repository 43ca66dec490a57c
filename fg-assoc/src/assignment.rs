//! Optimal assignment (Hungarian method with potentials, `O(n² m)` for `n` rows ≤ `m` columns)
//! and Murty's k-best assignments. Forbidden pairs cost [`FORBIDDEN`].

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::rc::Rc;

/// Cost of a forbidden pair; solutions costing this much or more are infeasible.
pub const FORBIDDEN: f64 = 1e30;

/// The minimum-cost assignment of every row to a distinct column of `cost` (`n × m`,
/// row-major, `n ≤ m`): `(column per row, total cost)`, or `None` if infeasible.
pub fn hungarian(cost: &[f64], n: usize, m: usize) -> Option<(Vec<usize>, f64)> {
    assert!(n <= m && cost.len() == n * m);
    let s = solve_rows(cost, n, m)?;
    let col_of = s.col_of(n);
    let total = total_cost(cost, m, &col_of);
    (total < FORBIDDEN * 0.5).then_some((col_of, total))
}

fn total_cost(cost: &[f64], m: usize, col_of: &[usize]) -> f64 {
    col_of
        .iter()
        .enumerate()
        .map(|(i, &j)| cost[i * m + j])
        .sum()
}

/// A matching with its duals, 1-based (index 0 is the search's virtual column): `p[j]` is
/// the row matched to column `j` (0: free), `u` and `v` the row and column potentials, with
/// reduced costs `c_ij − u_i − v_j ≥ 0` on every allowed pair and 0 on matched ones.
#[derive(Clone)]
struct Duals {
    p: Vec<usize>,
    u: Vec<f64>,
    v: Vec<f64>,
}

impl Duals {
    fn col_of(&self, n: usize) -> Vec<usize> {
        let mut col_of = vec![0usize; n];
        for (j, &r) in self.p.iter().enumerate().skip(1) {
            if r != 0 && r <= n {
                col_of[r - 1] = j - 1;
            }
        }
        col_of
    }
}

/// Rows `1..=n` matched one after the other, each by [`augment`].
fn solve_rows(cost: &[f64], n: usize, m: usize) -> Option<Duals> {
    let mut d = Duals {
        p: vec![0; m + 1],
        u: vec![0.0; n + 1],
        v: vec![0.0; m + 1],
    };
    let mut scratch = Scratch::new(m);
    let allowed = |i: usize, j: usize| Some(cost[i * m + j]).filter(|c| *c < FORBIDDEN * 0.5);
    for i in 1..=n {
        if !augment(&mut d, i, m, &allowed, &[], &mut scratch) {
            return None;
        }
    }
    Some(d)
}

struct Scratch {
    minv: Vec<f64>,
    used: Vec<bool>,
    way: Vec<usize>,
}

impl Scratch {
    fn new(m: usize) -> Self {
        Self {
            minv: vec![f64::INFINITY; m + 1],
            used: vec![false; m + 1],
            way: vec![0; m + 1],
        }
    }
}

/// Matches the free row `i` along a shortest augmenting path of reduced costs (Dijkstra over
/// the columns, `O(m²)`), keeping the duals feasible; columns in `blocked` (1-based) are out
/// of the problem. `cost(r, c)` (0-based) is `None` for a forbidden pair. False if no path.
fn augment(
    d: &mut Duals,
    i: usize,
    m: usize,
    cost: &dyn Fn(usize, usize) -> Option<f64>,
    blocked: &[bool],
    s: &mut Scratch,
) -> bool {
    let inf = f64::INFINITY;
    let is_blocked = |j: usize| blocked.get(j).copied().unwrap_or(false);
    s.minv.iter_mut().for_each(|x| *x = inf);
    s.used.iter_mut().for_each(|x| *x = false);
    d.p[0] = i;
    let mut j0 = 0;
    loop {
        s.used[j0] = true;
        let i0 = d.p[j0];
        let mut delta = inf;
        let mut j1 = 0;
        for j in 1..=m {
            if s.used[j] || is_blocked(j) {
                continue;
            }
            if let Some(c) = cost(i0 - 1, j - 1) {
                let cur = c - d.u[i0] - d.v[j];
                if cur < s.minv[j] {
                    s.minv[j] = cur;
                    s.way[j] = j0;
                }
            }
            if s.minv[j] < delta {
                delta = s.minv[j];
                j1 = j;
            }
        }
        if j1 == 0 {
            return false;
        }
        for j in 0..=m {
            if s.used[j] {
                d.u[d.p[j]] += delta;
                d.v[j] -= delta;
            } else {
                s.minv[j] -= delta;
            }
        }
        j0 = j1;
        if d.p[j0] == 0 {
            break;
        }
    }
    loop {
        let j1 = s.way[j0];
        d.p[j0] = d.p[j1];
        j0 = j1;
        if j0 == 0 {
            return true;
        }
    }
}

/// A subproblem of Murty's partition: rows `< fixed` keep the columns of `duals`' matching,
/// the pairs in `forbid` are excluded. Solved, or pending: then `duals` is its parent's
/// solution, `row` the row to re-match, and `key` a lower bound of its cost.
struct Node {
    key: f64,
    fixed: usize,
    forbid: Vec<(usize, usize)>,
    duals: Rc<Duals>,
    pending: Option<usize>,
}

impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key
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
        // Min-heap on the key.
        o.key.total_cmp(&self.key)
    }
}

/// Murty's algorithm: up to `k` assignments in increasing cost.
///
/// The problem is made square with `m − n` free rows of cost 0 (so every column is matched
/// and a parent's duals stay optimal certificates), but only the `n` real rows are
/// partitioned (assignments that differ only in the free rows are one assignment). A child
/// re-matches one row from its parent's solution and duals by one shortest augmenting path
/// (`O(m²)` rather than a new `O(n² m)` solve, Miller, Stone and Cox 1997), and is solved only
/// when its lower bound (the parent's cost plus the row's cheapest other reduced cost) reaches
/// the top of the queue.
pub fn murty(cost: &[f64], n: usize, m: usize, k: usize) -> Vec<(Vec<usize>, f64)> {
    assert!(n <= m && cost.len() == n * m);
    let mut out = Vec::new();
    let Some(mut root) = solve_rows(cost, n, m) else {
        return out;
    };
    // The free rows n+1..=m take the free columns with potential 0 (every v ≤ 0 and the
    // free columns' v = 0, so u = 0 keeps their reduced costs −v_j ≥ 0).
    root.u.resize(m + 1, 0.0);
    let mut next_free = n + 1;
    for j in 1..=m {
        if root.p[j] == 0 {
            root.p[j] = next_free;
            next_free += 1;
        }
    }
    let square = |i: usize, j: usize| -> Option<f64> {
        if i < n {
            Some(cost[i * m + j]).filter(|c| *c < FORBIDDEN * 0.5)
        } else {
            Some(0.0)
        }
    };
    let mut forbidden = vec![false; n * m];
    let mut blocked = vec![false; m + 1];
    let mut scratch = Scratch::new(m);
    let mut heap = BinaryHeap::new();
    let root_cost = total_cost(cost, m, &root.col_of(n));
    heap.push(Node {
        key: root_cost,
        fixed: 0,
        forbid: Vec::new(),
        duals: Rc::new(root),
        pending: None,
    });
    while let Some(mut node) = heap.pop() {
        if let Some(row) = node.pending.take() {
            // Solve it now: free the row's column, forbid the pair, block the fixed rows'.
            let mut d = (*node.duals).clone();
            let col_of = d.col_of(n);
            d.p[col_of[row] + 1] = 0;
            for &(r, c) in &node.forbid {
                forbidden[r * m + c] = true;
            }
            for &c in &col_of[..node.fixed] {
                blocked[c + 1] = true;
            }
            let allowed = |i: usize, j: usize| {
                if i < n && forbidden[i * m + j] {
                    None
                } else {
                    square(i, j)
                }
            };
            let ok = augment(&mut d, row + 1, m, &allowed, &blocked, &mut scratch);
            for &(r, c) in &node.forbid {
                forbidden[r * m + c] = false;
            }
            blocked.iter_mut().for_each(|b| *b = false);
            if ok {
                node.key = total_cost(cost, m, &d.col_of(n));
                node.duals = Rc::new(d);
                heap.push(node);
            }
            continue;
        }
        let col_of = node.duals.col_of(n);
        out.push((col_of.clone(), node.key));
        if out.len() >= k {
            break;
        }
        push_children(&node, &col_of, m, &square, &mut heap);
    }
    out
}

/// The pending children of a solved node: child `i` keeps rows `fixed..i` and forbids row
/// `i`'s column (with its parent's forbidden pairs).
fn push_children(
    node: &Node,
    col_of: &[usize],
    m: usize,
    square: &dyn Fn(usize, usize) -> Option<f64>,
    heap: &mut BinaryHeap<Node>,
) {
    let d = &node.duals;
    let n = col_of.len();
    let mut taken = vec![false; m];
    for &c in &col_of[..node.fixed] {
        taken[c] = true;
    }
    for i in node.fixed..n {
        let mut forbid = node.forbid.clone();
        forbid.push((i, col_of[i]));
        // A lower bound: the cheapest reduced cost of another allowed column of row i.
        let bound = (0..m)
            .filter(|&j| !taken[j] && !forbid.contains(&(i, j)))
            .filter_map(|j| square(i, j).map(|c| c - d.u[i + 1] - d.v[j + 1]))
            .fold(f64::INFINITY, f64::min);
        if bound.is_finite() {
            heap.push(Node {
                key: node.key + bound.max(0.0),
                fixed: i,
                forbid,
                duals: Rc::clone(d),
                pending: Some(i),
            });
        }
        taken[col_of[i]] = true;
    }
}
