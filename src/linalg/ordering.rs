//! Fill-reducing orderings for the sparse Cholesky of [`ImplicitMatrix`].
//!
//! faer orders with AMD by default ([`Ordering::Amd`]). [`Ordering::NestedDissection`] computes a
//! nested dissection here and hands it to faer as `SymmetricOrdering::Custom`:
//!
//! 1. **Compression to nodes.** Consecutive free coordinates whose columns have the same pattern form
//!    one node (for particle systems: the `dim` free coordinates of a particle, `dof / dim`, whose
//!    `dim x dim` blocks are full). The node graph is `dim^2` times smaller than the matrix graph.
//! 2. **Multilevel bisection** of the node graph (as METIS does, in a small form): coarsen by
//!    heavy-edge matching down to ~[`COARSE_NODES`] nodes, bisect the coarsest graph by greedy
//!    graph growing from several seeds (best edge cut kept), then project back level by level with
//!    greedy boundary refinement of the edge cut under a balance bound ([`MAX_IMBALANCE`]).
//! 3. **Vertex separator** from the edge cut: the boundary nodes of the side with the smaller
//!    boundary, then every separator node with no neighbour on one side moved to the other side.
//! 4. **Recursion**: order the first part, then the second, then the separator last; parts of at most
//!    [`LEAF_NODES`] nodes are ordered by faer's AMD on their node graph with its halo (the
//!    separator neighbours kept in the graph, then dropped from the order).
//! 5. **Expansion** to coordinates, each node's coordinates kept together (consecutive, in their
//!    original order), so that the supernodes keep the block structure.
//!
//! Everything is deterministic (a fixed-seed generator for the matching order).

use super::ImplicitMatrix;
use faer::sparse::SymbolicSparseColMatRef;

/// Which fill-reducing ordering the sparse Cholesky uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Ordering {
    /// faer's approximate minimum degree on the coordinate graph
    #[default]
    Amd,
    /// nested dissection of the node graph ([`nested_dissection`])
    NestedDissection,
}

impl Ordering {
    /// The command-line / report name.
    pub fn name(self) -> &'static str {
        match self {
            Ordering::Amd => "amd",
            Ordering::NestedDissection => "nd",
        }
    }
}

/// Parts of at most this many nodes are not dissected further (AMD inside).
pub const LEAF_NODES: usize = 8;
/// Coarsening stops at about this many nodes.
pub const COARSE_NODES: usize = 120;
/// The heavier side of a bisection weighs at most this fraction of the total.
pub const MAX_IMBALANCE: f64 = 0.55;

/// An undirected graph in adjacency (CSR) form with node and edge weights.
#[derive(Clone, Debug)]
pub struct Graph {
    /// `adj[xadj[u]..xadj[u + 1]]` are the neighbours of `u` (no self loops)
    pub xadj: Vec<usize>,
    /// neighbour lists
    pub adj: Vec<u32>,
    /// edge weights, parallel to `adj`
    pub ew: Vec<u32>,
    /// node weights
    pub vw: Vec<u32>,
}

impl Graph {
    /// Number of nodes.
    pub fn n(&self) -> usize {
        self.vw.len()
    }
    fn nbrs(&self, u: usize) -> std::ops::Range<usize> {
        self.xadj[u]..self.xadj[u + 1]
    }
}

/// The node compression of `m`'s pattern: `node_of[i]` for each free coordinate `i`, the first
/// coordinate of each node (`start`, with `start[nodes] = n`), and the node graph (node weight =
/// number of coordinates, edge weight 1).
pub fn node_graph(m: &ImplicitMatrix) -> (Vec<u32>, Vec<usize>, Graph) {
    node_graph_of(m.a.symbolic())
}

/// [`node_graph`] of a symmetric pattern (both triangles stored, sorted columns).
pub fn node_graph_of(sym: SymbolicSparseColMatRef<'_, usize>) -> (Vec<u32>, Vec<usize>, Graph) {
    let n = sym.ncols();
    let cp = sym.col_ptr();
    let ri = sym.row_idx();
    let col = |j: usize| &ri[cp[j]..cp[j + 1]];
    let mut node_of = vec![0u32; n];
    let mut start = Vec::new();
    for j in 0..n {
        if j == 0 || col(j) != col(j - 1) {
            start.push(j);
        }
        node_of[j] = (start.len() - 1) as u32;
    }
    let nn = start.len();
    start.push(n);
    let mut xadj = vec![0usize; nn + 1];
    let mut adj = Vec::new();
    let mut mark = vec![u32::MAX; nn];
    for u in 0..nn {
        mark[u] = u as u32;
        for &i in col(start[u]) {
            let v = node_of[i] as usize;
            if mark[v] != u as u32 {
                mark[v] = u as u32;
                adj.push(v as u32);
            }
        }
        xadj[u + 1] = adj.len();
    }
    let ew = vec![1u32; adj.len()];
    let vw = (0..nn).map(|u| (start[u + 1] - start[u]) as u32).collect();
    (node_of, start, Graph { xadj, adj, ew, vw })
}

/// The nested dissection of `m`'s pattern as a permutation of the free coordinates:
/// `(fwd, inv)` with `fwd[new] = old` and `inv[old] = new` (faer's convention).
pub fn nested_dissection(m: &ImplicitMatrix) -> (Vec<usize>, Vec<usize>) {
    nested_dissection_of(m.a.symbolic())
}

/// [`nested_dissection`] of a symmetric pattern (both triangles stored, sorted columns).
pub fn nested_dissection_of(sym: SymbolicSparseColMatRef<'_, usize>) -> (Vec<usize>, Vec<usize>) {
    let (_, start, g) = node_graph_of(sym);
    let node_order = nested_dissection_nodes(&g);
    let n = sym.ncols();
    let mut fwd = Vec::with_capacity(n);
    for &u in &node_order {
        fwd.extend(start[u as usize]..start[u as usize + 1]);
    }
    let mut inv = vec![0usize; n];
    for (new, &old) in fwd.iter().enumerate() {
        inv[old] = new;
    }
    (fwd, inv)
}

/// Nested dissection order of the nodes of `g` (`order[k]` = the node eliminated `k`-th).
pub fn nested_dissection_nodes(g: &Graph) -> Vec<u32> {
    let mut order = Vec::with_capacity(g.n());
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let all: Vec<u32> = (0..g.n() as u32).collect();
    // explicit stack of (node set, separator to emit after the set's parts); emulates the recursion
    // "order(A); order(B); emit S" without deep call chains
    enum Task {
        Order(Vec<u32>),
        Emit(Vec<u32>),
    }
    let mut stack = vec![Task::Order(all)];
    let mut local = vec![u32::MAX; g.n()];
    while let Some(task) = stack.pop() {
        match task {
            Task::Emit(s) => order.extend(s),
            Task::Order(nodes) => {
                if nodes.is_empty() {
                    continue;
                }
                let sub = subgraph(g, &nodes, &mut local);
                if nodes.len() <= LEAF_NODES {
                    order.extend(halo_amd(g, &nodes, &mut local));
                    continue;
                }
                // split the connected components first: each is ordered on its own
                let comps = components(&sub);
                if comps.len() > 1 {
                    for c in comps.into_iter().rev() {
                        stack.push(Task::Order(c.into_iter().map(|k| nodes[k as usize]).collect()));
                    }
                    continue;
                }
                let side = separator(&sub, &mut rng);
                let pick = |s: u8| -> Vec<u32> {
                    (0..nodes.len())
                        .filter(|&k| side[k] == s)
                        .map(|k| nodes[k])
                        .collect()
                };
                let (a, b, s) = (pick(0), pick(1), pick(2));
                if a.is_empty() || b.is_empty() {
                    // no useful split (e.g. a clique): minimum degree on the whole part
                    order.extend(amd_order(&sub).into_iter().map(|k| nodes[k as usize]));
                    continue;
                }
                stack.push(Task::Emit(s));
                stack.push(Task::Order(b));
                stack.push(Task::Order(a));
            }
        }
    }
    debug_assert_eq!(order.len(), g.n());
    order
}

/// A two-way vertex partition of the whole node graph, for the two-domain solver
/// ([`super::split`]): `side[u]` is 0 or 1 (the two domains) or 2 (the separator); no edge joins
/// side 0 and side 1. Connected components are dealt to the lighter side, heaviest first; when one
/// component outweighs [`MAX_IMBALANCE`] of the total it is bisected by [`separator`] (multilevel
/// edge bisection, then the boundary of one side) and the others fill the lighter side.
pub(crate) fn two_domains(g: &Graph) -> Vec<u8> {
    let n = g.n();
    let mut side = vec![0u8; n];
    let weight = |c: &[u32]| c.iter().map(|&u| g.vw[u as usize] as u64).sum::<u64>();
    let mut comps = components(g);
    comps.sort_by_key(|c| std::cmp::Reverse(weight(c)));
    let total: u64 = weight(&(0..n as u32).collect::<Vec<_>>());
    let mut w = [0u64; 2];
    let mut rest = &comps[..];
    if let Some(big) = comps.first() {
        if (weight(big) as f64) > MAX_IMBALANCE * total as f64 && big.len() > 1 {
            let mut local = vec![u32::MAX; n];
            let sub = subgraph(g, big, &mut local);
            let s = separator(&sub, &mut Rng(0x9E37_79B9_7F4A_7C15));
            for (k, &u) in big.iter().enumerate() {
                side[u as usize] = s[k];
                if s[k] < 2 {
                    w[s[k] as usize] += g.vw[u as usize] as u64;
                }
            }
            rest = &comps[1..];
        }
    }
    for c in rest {
        let t = usize::from(w[1] < w[0]);
        for &u in c {
            side[u as usize] = t as u8;
        }
        w[t] += weight(c);
    }
    balance_separator(g, &mut side);
    side
}

/// Greedy refinement of a vertex separator toward equal side weights (a vertex Fiduccia-Mattheyses
/// pass without hill climbing): a separator node `v` moves to side `t` when its neighbours on the
/// other side, which then enter the separator, weigh less than `v` (the separator shrinks), or as
/// much when the move makes the sides more equal. A one-sided separator (the boundary of one side
/// of an edge cut) leaves that side lighter by the separator's width; these moves shift it over.
fn balance_separator(g: &Graph, side: &mut [u8]) {
    let n = g.n();
    let mut w = [0i64; 2];
    for u in 0..n {
        if side[u] < 2 {
            w[side[u] as usize] += g.vw[u] as i64;
        }
    }
    for _ in 0..8 {
        let mut moved = 0;
        for v in 0..n {
            if side[v] != 2 {
                continue;
            }
            let light = usize::from(w[1] < w[0]);
            for t in [light, 1 - light] {
                let o = (1 - t) as u8;
                let pulled: i64 = g
                    .nbrs(v)
                    .filter(|&e| side[g.adj[e] as usize] == o)
                    .map(|e| g.vw[g.adj[e] as usize] as i64)
                    .sum();
                let wv = g.vw[v] as i64;
                let (mut w2, diff) = (w, (w[0] - w[1]).abs());
                w2[t] += wv;
                w2[1 - t] -= pulled;
                let better = pulled < wv || (pulled == wv && (w2[0] - w2[1]).abs() < diff);
                if !better || w2[1 - t] <= 0 {
                    continue;
                }
                side[v] = t as u8;
                for e in g.nbrs(v) {
                    let u = g.adj[e] as usize;
                    if side[u] == o {
                        side[u] = 2;
                    }
                }
                w = w2;
                moved += 1;
                break;
            }
        }
        if moved == 0 {
            break;
        }
    }
}

/// The subgraph induced by `nodes` (local numbering in the order of `nodes`).
fn subgraph(g: &Graph, nodes: &[u32], local: &mut [u32]) -> Graph {
    for (k, &u) in nodes.iter().enumerate() {
        local[u as usize] = k as u32;
    }
    let mut xadj = Vec::with_capacity(nodes.len() + 1);
    xadj.push(0);
    let mut adj = Vec::new();
    let mut ew = Vec::new();
    for &u in nodes {
        for e in g.nbrs(u as usize) {
            let v = local[g.adj[e] as usize];
            if v != u32::MAX {
                adj.push(v);
                ew.push(g.ew[e]);
            }
        }
        xadj.push(adj.len());
    }
    let vw = nodes.iter().map(|&u| g.vw[u as usize]).collect();
    for &u in nodes {
        local[u as usize] = u32::MAX;
    }
    Graph { xadj, adj, ew, vw }
}

/// The connected components of `g` (node lists).
fn components(g: &Graph) -> Vec<Vec<u32>> {
    let n = g.n();
    let mut seen = vec![false; n];
    let mut comps = Vec::new();
    for s in 0..n {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut c = vec![s as u32];
        let mut head = 0;
        while head < c.len() {
            let u = c[head] as usize;
            head += 1;
            for e in g.nbrs(u) {
                let v = g.adj[e] as usize;
                if !seen[v] {
                    seen[v] = true;
                    c.push(v as u32);
                }
            }
        }
        comps.push(c);
    }
    comps
}

/// The minimum-degree order of the part `nodes` of `g`, computed with its halo: every neighbour
/// outside the part (in a separator, eliminated later) is kept in the graph given to AMD, so that
/// the part's boundary nodes count their separator neighbours in their degree and are not
/// eliminated first; the halo is then dropped from the order (a cheap stand-in for constrained
/// AMD, as in halo-AMD of Scotch).
fn halo_amd(g: &Graph, nodes: &[u32], local: &mut [u32]) -> Vec<u32> {
    let mut all = nodes.to_vec();
    for &u in nodes {
        local[u as usize] = 0;
    }
    for &u in nodes {
        for e in g.nbrs(u as usize) {
            let v = g.adj[e];
            if local[v as usize] == u32::MAX {
                local[v as usize] = 0;
                all.push(v);
            }
        }
    }
    for &u in &all {
        local[u as usize] = u32::MAX;
    }
    let sub = subgraph(g, &all, local);
    let inner = nodes.len() as u32;
    amd_order(&sub)
        .into_iter()
        .filter(|&k| k < inner)
        .map(|k| all[k as usize])
        .collect()
}

/// faer's AMD on a (small) node graph: the elimination order of its nodes.
pub(crate) fn amd_order(g: &Graph) -> Vec<u32> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::sparse::linalg::amd;
    let n = g.n();
    if n <= 2 {
        return (0..n as u32).collect();
    }
    // both triangles plus the diagonal, sorted columns
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(g.adj.len() + n);
    col_ptr.push(0usize);
    for u in 0..n {
        let s = row_idx.len();
        row_idx.push(u);
        row_idx.extend(g.adj[g.nbrs(u)].iter().map(|&v| v as usize));
        row_idx[s..].sort_unstable();
        col_ptr.push(row_idx.len());
    }
    let nnz = row_idx.len();
    let a = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, nnz));
    match amd::order(
        &mut perm,
        &mut perm_inv,
        a,
        Default::default(),
        MemStack::new(&mut mem),
    ) {
        Ok(_) => perm.into_iter().map(|k| k as u32).collect(),
        Err(_) => (0..n as u32).collect(),
    }
}

/// A small deterministic generator (xorshift64*).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// A vertex separator of the connected graph `g`: `side[u]` is 0 or 1 (the two parts) or 2 (the
/// separator); no edge joins side 0 and side 1.
fn separator(g: &Graph, rng: &mut Rng) -> Vec<u8> {
    let part = bisect(g, rng);
    let n = g.n();
    // boundary nodes of each side and their weights
    let mut boundary = [0u64; 2];
    let mut on_boundary = vec![false; n];
    for u in 0..n {
        if g.nbrs(u).any(|e| part[g.adj[e] as usize] != part[u]) {
            on_boundary[u] = true;
            boundary[part[u] as usize] += g.vw[u] as u64;
        }
    }
    let s_side = if boundary[0] <= boundary[1] { 0u8 } else { 1u8 };
    let mut side: Vec<u8> = (0..n)
        .map(|u| {
            if on_boundary[u] && part[u] == s_side {
                2
            } else {
                part[u]
            }
        })
        .collect();
    // a separator node with no neighbour on one side can join that side's opposite (it separates
    // nothing); repeat until stable, lightest side first to help the balance
    loop {
        let mut w = [0u64; 2];
        for u in 0..n {
            if side[u] < 2 {
                w[side[u] as usize] += g.vw[u] as u64;
            }
        }
        let mut moved = false;
        for u in 0..n {
            if side[u] != 2 {
                continue;
            }
            let mut touches = [false; 2];
            for e in g.nbrs(u) {
                let s = side[g.adj[e] as usize];
                if s < 2 {
                    touches[s as usize] = true;
                }
            }
            let target = match touches {
                [false, false] => Some(if w[0] <= w[1] { 0 } else { 1 }),
                [true, false] => Some(0),
                [false, true] => Some(1),
                [true, true] => None,
            };
            if let Some(t) = target {
                side[u] = t as u8;
                w[t] += g.vw[u] as u64;
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
    side
}

/// Multilevel edge bisection of `g`: `part[u]` in {0, 1}.
fn bisect(g: &Graph, rng: &mut Rng) -> Vec<u8> {
    // coarsen
    let mut levels: Vec<(Graph, Vec<u32>)> = Vec::new(); // (finer graph, its map to the coarser)
    let mut cur = g.clone();
    while cur.n() > COARSE_NODES {
        let (coarse, cmap) = coarsen(&cur, rng);
        if coarse.n() as f64 > 0.9 * cur.n() as f64 {
            break;
        }
        levels.push((std::mem::replace(&mut cur, coarse), cmap));
    }
    // initial bisection of the coarsest graph: the best of several greedy growings
    let total: u64 = cur.vw.iter().map(|&w| w as u64).sum();
    let mut best: Option<(u64, Vec<u8>)> = None;
    let tries = 8.min(cur.n());
    for t in 0..tries {
        let seed = if t == 0 {
            pseudo_peripheral(&cur, 0)
        } else {
            rng.below(cur.n())
        };
        let mut part = grow(&cur, seed, total);
        refine(&cur, &mut part, total, 8);
        let cut = edge_cut(&cur, &part);
        if best.as_ref().is_none_or(|(c, _)| cut < *c) {
            best = Some((cut, part));
        }
    }
    let mut part = best.expect("at least one try").1;
    // uncoarsen with refinement
    while let Some((finer, cmap)) = levels.pop() {
        part = cmap.iter().map(|&c| part[c as usize]).collect();
        refine(&finer, &mut part, total, 6);
        cur = finer;
    }
    let _ = cur;
    part
}

/// Heavy-edge matching: the coarse graph and the map of each node to its coarse node.
fn coarsen(g: &Graph, rng: &mut Rng) -> (Graph, Vec<u32>) {
    let n = g.n();
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let mut mate = vec![u32::MAX; n];
    for &u in &order {
        let u = u as usize;
        if mate[u] != u32::MAX {
            continue;
        }
        let mut best = u;
        let mut best_w = 0;
        for e in g.nbrs(u) {
            let v = g.adj[e] as usize;
            if mate[v] == u32::MAX && g.ew[e] > best_w {
                best = v;
                best_w = g.ew[e];
            }
        }
        mate[u] = best as u32;
        mate[best] = u as u32;
    }
    let mut cmap = vec![u32::MAX; n];
    let mut nc = 0u32;
    for u in 0..n {
        if cmap[u] == u32::MAX {
            cmap[u] = nc;
            cmap[mate[u] as usize] = nc;
            nc += 1;
        }
    }
    let nc = nc as usize;
    let mut members = vec![(u32::MAX, u32::MAX); nc];
    for u in 0..n {
        let c = cmap[u] as usize;
        if members[c].0 == u32::MAX {
            members[c].0 = u as u32;
        } else {
            members[c].1 = u as u32;
        }
    }
    let mut xadj = Vec::with_capacity(nc + 1);
    xadj.push(0);
    let mut adj: Vec<u32> = Vec::new();
    let mut ew: Vec<u32> = Vec::new();
    let mut vw = Vec::with_capacity(nc);
    let mut pos = vec![u32::MAX; nc];
    for (c, &(a, b)) in members.iter().enumerate() {
        let s = adj.len();
        let mut w = 0;
        for u in [a, b] {
            if u == u32::MAX {
                continue;
            }
            w += g.vw[u as usize];
            for e in g.nbrs(u as usize) {
                let d = cmap[g.adj[e] as usize] as usize;
                if d == c {
                    continue;
                }
                if pos[d] == u32::MAX || (pos[d] as usize) < s {
                    pos[d] = adj.len() as u32;
                    adj.push(d as u32);
                    ew.push(g.ew[e]);
                } else {
                    ew[pos[d] as usize] += g.ew[e];
                }
            }
        }
        vw.push(w);
        xadj.push(adj.len());
    }
    (Graph { xadj, adj, ew, vw }, cmap)
}

/// The end of a long path from `s`: repeated BFS to the farthest node (a few sweeps).
fn pseudo_peripheral(g: &Graph, s: usize) -> usize {
    let mut u = s;
    let mut ecc = 0;
    for _ in 0..4 {
        let (far, e) = bfs_far(g, u);
        if e <= ecc {
            break;
        }
        ecc = e;
        u = far;
    }
    u
}

fn bfs_far(g: &Graph, s: usize) -> (usize, usize) {
    let n = g.n();
    let mut dist = vec![usize::MAX; n];
    let mut q = vec![s];
    dist[s] = 0;
    let mut head = 0;
    let mut last = s;
    while head < q.len() {
        let u = q[head];
        head += 1;
        last = u;
        for e in g.nbrs(u) {
            let v = g.adj[e] as usize;
            if dist[v] == usize::MAX {
                dist[v] = dist[u] + 1;
                q.push(v);
            }
        }
    }
    (last, dist[last])
}

/// Greedy graph growing from `seed`: side 0 grows by the frontier node with the largest gain (edge
/// weight into side 0 minus edge weight out) until it holds half of the weight.
fn grow(g: &Graph, seed: usize, total: u64) -> Vec<u8> {
    let n = g.n();
    let mut part = vec![1u8; n];
    let mut gain = vec![i64::MIN; n]; // i64::MIN: not on the frontier
    let mut w0 = 0u64;
    let mut frontier: Vec<usize> = Vec::new();
    let add = |u: usize, part: &mut Vec<u8>, gain: &mut Vec<i64>, frontier: &mut Vec<usize>, w0: &mut u64| {
        part[u] = 0;
        *w0 += g.vw[u] as u64;
        for e in g.nbrs(u) {
            let v = g.adj[e] as usize;
            if part[v] == 1 {
                if gain[v] == i64::MIN {
                    gain[v] = g.nbrs(v).map(|f| -(g.ew[f] as i64)).sum();
                    frontier.push(v);
                }
                gain[v] += 2 * g.ew[e] as i64;
            }
        }
    };
    add(seed, &mut part, &mut gain, &mut frontier, &mut w0);
    while 2 * w0 < total {
        // the frontier node of largest gain (frontiers are small on the coarse graphs used here)
        frontier.retain(|&v| part[v] == 1);
        let Some((k, _)) = frontier.iter().enumerate().max_by_key(|(_, &v)| gain[v]) else {
            // disconnected remainder: take any node of side 1
            match (0..n).find(|&v| part[v] == 1) {
                Some(v) => {
                    add(v, &mut part, &mut gain, &mut frontier, &mut w0);
                    continue;
                }
                None => break,
            }
        };
        let v = frontier.swap_remove(k);
        add(v, &mut part, &mut gain, &mut frontier, &mut w0);
    }
    part
}

fn edge_cut(g: &Graph, part: &[u8]) -> u64 {
    let mut cut = 0u64;
    for u in 0..g.n() {
        for e in g.nbrs(u) {
            if part[g.adj[e] as usize] != part[u] {
                cut += g.ew[e] as u64;
            }
        }
    }
    cut / 2
}

/// Greedy boundary refinement of an edge bisection (Kernighan-Lin / Fiduccia-Mattheyses without
/// hill climbing): move boundary nodes with a positive gain, or a zero gain that improves the
/// balance, while the heavier side stays under `MAX_IMBALANCE` of `total`.
fn refine(g: &Graph, part: &mut [u8], total: u64, passes: usize) {
    let n = g.n();
    let max_w = (MAX_IMBALANCE * total as f64) as u64;
    let mut w = [0u64; 2];
    for u in 0..n {
        w[part[u] as usize] += g.vw[u] as u64;
    }
    for _ in 0..passes {
        let mut moved = 0;
        for u in 0..n {
            let p = part[u] as usize;
            let (mut ext, mut int) = (0i64, 0i64);
            for e in g.nbrs(u) {
                if part[g.adj[e] as usize] as usize == p {
                    int += g.ew[e] as i64;
                } else {
                    ext += g.ew[e] as i64;
                }
            }
            if ext == 0 {
                continue;
            }
            let gain = ext - int;
            let q = 1 - p;
            let wu = g.vw[u] as u64;
            let fits = w[q] + wu <= max_w;
            let balances = w[q] + wu < w[p];
            if fits && (gain > 0 || (gain == 0 && balances)) {
                part[u] = q as u8;
                w[p] -= wu;
                w[q] += wu;
                moved += 1;
            }
        }
        if moved == 0 {
            break;
        }
    }
}

/// Whether `(fwd, inv)` is a permutation of `0..n` and its inverse.
pub fn is_permutation(fwd: &[usize], inv: &[usize]) -> bool {
    let n = fwd.len();
    if inv.len() != n {
        return false;
    }
    let mut seen = vec![false; n];
    for (k, &i) in fwd.iter().enumerate() {
        if i >= n || seen[i] || inv[i] != k {
            return false;
        }
        seen[i] = true;
    }
    true
}
