//! Fill-reducing orderings for sparse Cholesky: a generic graph nested dissection.
//!
//! Nested dissection (George 1973; George & Liu, *Computer Solution of Large Sparse Positive
//! Definite Systems*, 1981, ch. 8): split the graph of `A` by a small vertex separator `S` into
//! parts that do not touch, order each part recursively, and the separator last. On a 2-D mesh
//! of `N` nodes the factor then has `O(N log N)` entries and costs `O(N^1.5)` flops, against
//! `O(N²)` for a band ordering. The separator here is a level of a breadth-first level
//! structure rooted at a pseudo-peripheral node (George & Liu's "automatic nested dissection"),
//! so it needs no coordinates: on a grid the levels are straight or diagonal lines across it.
//! Of the levels that leave at least `BALANCE` of the part on either side, the smallest is
//! taken (not the median one): on the cloth's stencil that saves 5 % of the factorisation's
//! arithmetic at 64×64 nodes and 17 % at 128×128 (`SparseCholesky::factor_flops`).
//!
//! Degrees of freedom with the same column pattern that are consecutive (the `x, y, z` of one
//! particle) are merged into one graph node first and kept together in the ordering.

use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;
use std::collections::VecDeque;

/// Parts with at most this many graph nodes are not split further (ordered by level).
const LEAF: usize = 16;

/// The smaller side of a separator holds at least this fraction of the part's nodes (of 0.25,
/// 0.3, 0.33, 0.35, 0.4, 0.45 the best on the cloth at 32², 64² and 128² together).
const BALANCE: f64 = 0.35;

/// The nested-dissection order of `a`'s pattern: `perm[k]` is the old index of the unknown
/// placed `k`-th (separators last). A permutation of `0..a.n`.
pub fn nested_dissection(a: &CscMatrix) -> Vec<usize> {
    let (first, graph) = node_graph(a);
    let m = first.len() - 1;
    let mut order = Vec::with_capacity(m);
    let mut state = Scratch { mark: vec![0; m], level: vec![0; m], stamp: 0, queue: VecDeque::new() };
    let all: Vec<usize> = (0..m).collect();
    // separators are pushed after their parts, recursion by an explicit stack of parts
    dissect(&graph, all, &mut state, &mut order);
    expand(&order, &first)
}

/// faer's approximate minimum degree order of `a`'s pattern, computed on the graph of merged
/// unknowns (as [`nested_dissection`]) so each particle's `x, y, z` stay together and in order:
/// the assembly then adds a 3×3 block as three runs of three entries.
pub fn minimum_degree(a: &CscMatrix) -> Result<Vec<usize>> {
    use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, SymmetricOrdering};
    use faer::sparse::SymbolicSparseColMatRef;
    let (first, graph) = node_graph(a);
    let m = first.len() - 1;
    // the lower triangle of the node graph's pattern, diagonal included (each node's neighbours
    // are ascending, as the rows of `a`'s columns are)
    let (mut col_ptr, mut row_idx) = (vec![0], Vec::new());
    for g in 0..m {
        row_idx.push(g);
        row_idx.extend(graph.neighbours(g).iter().filter(|&&h| h > g));
        col_ptr.push(row_idx.len());
    }
    let lower = SymbolicSparseColMatRef::new_checked(m, m, &col_ptr, None, &row_idx);
    let s = factorize_symbolic_cholesky(lower, faer::Side::Lower, SymmetricOrdering::Amd, Default::default()).map_err(
        |e| PbmError::LinearSolveFailed {
            solver: "sparse-cholesky",
            reason: format!("minimum-degree ordering failed: {e:?}"),
        },
    )?;
    let order: Vec<usize> = s.perm().map_or_else(|| (0..m).collect(), |p| p.arrays().0.to_vec());
    Ok(expand(&order, &first))
}

/// Consecutive unknowns with identical columns merged into graph nodes: `first[g]..first[g + 1]`
/// are node `g`'s unknowns, and the graph of the nodes (no self loops).
fn node_graph(a: &CscMatrix) -> (Vec<usize>, Graph) {
    let n = a.n;
    let col = |j: usize| &a.row_idx[a.col_ptr[j]..a.col_ptr[j + 1]];
    let mut first = Vec::new(); // first unknown of each graph node
    let mut node_of = vec![0; n];
    for j in 0..n {
        if j == 0 || col(j) != col(j - 1) {
            first.push(j);
        }
        node_of[j] = first.len() - 1;
    }
    let m = first.len();
    first.push(n);
    let mut adj_ptr = vec![0];
    let mut adj = Vec::new();
    for g in 0..m {
        let mut last = usize::MAX;
        for &r in col(first[g]) {
            let h = node_of[r];
            if h != g && h != last {
                adj.push(h);
                last = h;
            }
        }
        adj_ptr.push(adj.len());
    }
    (first, Graph { adj_ptr, adj })
}

/// A node order as the order of the unknowns.
fn expand(order: &[usize], first: &[usize]) -> Vec<usize> {
    order.iter().flat_map(|&g| first[g]..first[g + 1]).collect()
}

struct Graph {
    adj_ptr: Vec<usize>,
    adj: Vec<usize>,
}

impl Graph {
    fn neighbours(&self, g: usize) -> &[usize] {
        &self.adj[self.adj_ptr[g]..self.adj_ptr[g + 1]]
    }
}

/// Marks: `mark[g] == stamp` means "in the current part".
struct Scratch {
    mark: Vec<u32>,
    level: Vec<usize>,
    stamp: u32,
    queue: VecDeque<usize>,
}

impl Scratch {
    fn enter(&mut self, part: &[usize]) {
        self.stamp += 1;
        for &g in part {
            self.mark[g] = self.stamp;
        }
    }

    /// Breadth-first levels from `root` inside the current part; returns nodes in visit order
    /// (levels in `self.level`).
    fn bfs(&mut self, graph: &Graph, root: usize) -> Vec<usize> {
        let inside = self.stamp;
        let visited = self.stamp + 1;
        let mut out = Vec::new();
        self.mark[root] = visited;
        self.level[root] = 0;
        self.queue.push_back(root);
        while let Some(g) = self.queue.pop_front() {
            out.push(g);
            for &h in graph.neighbours(g) {
                if self.mark[h] == inside {
                    self.mark[h] = visited;
                    self.level[h] = self.level[g] + 1;
                    self.queue.push_back(h);
                }
            }
        }
        for &g in &out {
            self.mark[g] = inside; // restore
        }
        out
    }
}

/// Order `part` (connected or not) into `order`.
fn dissect(graph: &Graph, part: Vec<usize>, s: &mut Scratch, order: &mut Vec<usize>) {
    if part.len() <= LEAF {
        order.extend_from_slice(&part);
        return;
    }
    s.enter(&part);
    // one connected component at a time
    let mut components = Vec::new();
    let mut seen = 0;
    let mut rest = part.clone();
    while seen < part.len() {
        let root = rest.iter().copied().find(|&g| s.mark[g] == s.stamp).expect("an unvisited node");
        let comp = s.bfs(graph, root);
        seen += comp.len();
        for &g in &comp {
            s.mark[g] = 0; // leave the part
        }
        rest.retain(|&g| s.mark[g] == s.stamp);
        components.push(comp);
    }
    if components.len() > 1 {
        for c in components {
            dissect(graph, c, s, order);
        }
        return;
    }
    let comp = components.pop().expect("one component");
    s.enter(&comp);
    // pseudo-peripheral root: repeat BFS from the last node reached while the depth grows
    let mut levels = s.bfs(graph, comp[0]);
    let mut depth = s.level[*levels.last().expect("non-empty")];
    for _ in 0..4 {
        let far = *levels.last().expect("non-empty");
        let next = s.bfs(graph, far);
        let d = s.level[*next.last().expect("non-empty")];
        levels = next;
        if d <= depth {
            break;
        }
        depth = d;
    }
    if depth < 2 {
        order.extend_from_slice(&levels);
        return;
    }
    // separator: the smallest level among those leaving at least BALANCE of the part on each
    // side (the level holding the median node if none does); levels are contiguous in BFS order
    let mut size = vec![0usize; depth + 1];
    for &g in &levels {
        size[s.level[g]] += 1;
    }
    let total = levels.len() as f64;
    let mut mid = s.level[levels[levels.len() / 2]].clamp(1, depth - 1);
    let mut below = size[0];
    let mut best = (usize::MAX, f64::INFINITY);
    for l in 1..depth {
        let above = levels.len() - below - size[l];
        let (lo, hi) = (below as f64 / total, above as f64 / total);
        if lo.min(hi) >= BALANCE {
            let key = (size[l], (lo - hi).abs());
            if key.0 < best.0 || (key.0 == best.0 && key.1 < best.1) {
                best = key;
                mid = l;
            }
        }
        below += size[l];
    }
    let (mut low, mut high, mut sep) = (Vec::new(), Vec::new(), Vec::new());
    for &g in &levels {
        match s.level[g].cmp(&mid) {
            std::cmp::Ordering::Less => low.push(g),
            std::cmp::Ordering::Equal => sep.push(g),
            std::cmp::Ordering::Greater => high.push(g),
        }
    }
    dissect(graph, low, s, order);
    dissect(graph, high, s, order);
    order.extend_from_slice(&sep);
}

#[cfg(test)]
mod tests {
    use super::super::dense_lu::testing::grid_pattern;
    use super::*;

    #[test]
    fn is_a_permutation_and_puts_a_separator_last() {
        let g = 20;
        let a = grid_pattern(g);
        let p = nested_dissection(&a);
        let mut sorted = p.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..a.n).collect::<Vec<_>>());
        // removing the last-ordered unknowns (the top separator) must disconnect the rest:
        // with the top separator (≤ 2g unknowns on a g×g grid) gone, the first-ordered and the
        // last non-separator unknown lie in different parts, so no path joins them.
        let pos: Vec<usize> = {
            let mut q = vec![0; a.n];
            for (k, &i) in p.iter().enumerate() {
                q[i] = k;
            }
            q
        };
        let sep_start = a.n - 2 * g;
        let reach = |from: usize| {
            let mut seen = vec![false; a.n];
            let mut stack = vec![from];
            seen[from] = true;
            while let Some(j) = stack.pop() {
                for &r in &a.row_idx[a.col_ptr[j]..a.col_ptr[j + 1]] {
                    if !seen[r] && pos[r] < sep_start {
                        seen[r] = true;
                        stack.push(r);
                    }
                }
            }
            seen.iter().filter(|&&b| b).count()
        };
        assert!(reach(p[0]) < sep_start, "the top separator does not split the grid");
    }
}
