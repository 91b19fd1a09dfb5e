//! A numbering of a graph's nodes that keeps its edges short: reverse Cuthill–McKee.
//!
//! The explicit sweep (`integrate::sweep`) keeps each particle's force in a ring of slots
//! as long as the largest distance between a spring's endpoint numbers, and reads each
//! spring's far end from memory: a scene whose springs join distant numbers (a mesh in its
//! mesher's order, a shuffled grid) steps several times slower than the same scene numbered
//! along its springs. Cuthill–McKee numbers the nodes in breadth-first order from a node at
//! the graph's edge, each node's neighbours by increasing degree (Cuthill and McKee 1969);
//! reversing it gives the same bandwidth with less fill in a Cholesky factor (George and Liu,
//! *Computer Solution of Large Sparse Positive Definite Systems*, 1981, ch. 4). The start of
//! each connected part is a pseudo-peripheral node, found by the George–Liu iteration.

/// Node numbers in the order that keeps `edges` short: `order[new] = old`. `n` nodes,
/// each edge a pair of node numbers below `n` (self-loops and repeats are allowed and change
/// nothing but degrees). Deterministic: the same graph gives the same order.
pub(crate) fn reverse_cuthill_mckee(
    n: usize,
    edges: impl Iterator<Item = (usize, usize)> + Clone,
) -> Vec<usize> {
    let graph = Adjacency::new(n, edges);
    let mut numbered = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut levels = Levels::new(n);
    for seed in 0..n {
        if numbered[seed] {
            continue;
        }
        let start = pseudo_peripheral(&graph, seed, &mut levels);
        // Cuthill–McKee: breadth first from `start`, each node's new neighbours taken in
        // the adjacency's order (increasing degree, then number).
        let first = order.len();
        numbered[start] = true;
        order.push(start);
        let mut head = first;
        while head < order.len() {
            let node = order[head];
            head += 1;
            for &next in graph.neighbours(node) {
                if !numbered[next] {
                    numbered[next] = true;
                    order.push(next);
                }
            }
        }
    }
    order.reverse();
    order
}

/// The graph as compressed rows, each node's neighbours sorted by (degree, number).
struct Adjacency {
    start: Vec<usize>,
    neighbours: Vec<usize>,
}

impl Adjacency {
    fn new(n: usize, edges: impl Iterator<Item = (usize, usize)> + Clone) -> Self {
        let mut degree = vec![0usize; n];
        for (a, b) in edges.clone() {
            if a != b {
                degree[a] += 1;
                degree[b] += 1;
            }
        }
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        for d in &degree {
            start.push(start.last().copied().unwrap_or(0) + d);
        }
        let mut fill = start[..n].to_vec();
        let mut neighbours = vec![0; start[n]];
        for (a, b) in edges {
            if a != b {
                neighbours[fill[a]] = b;
                fill[a] += 1;
                neighbours[fill[b]] = a;
                fill[b] += 1;
            }
        }
        for node in 0..n {
            neighbours[start[node]..start[node + 1]].sort_unstable_by_key(|&m| (degree[m], m));
        }
        Adjacency { start, neighbours }
    }

    fn neighbours(&self, node: usize) -> &[usize] {
        &self.neighbours[self.start[node]..self.start[node + 1]]
    }

    fn degree(&self, node: usize) -> usize {
        self.start[node + 1] - self.start[node]
    }
}

/// A breadth-first search's level of each node it reached, reused between searches.
struct Levels {
    /// The search that last reached each node (`stamp`), and its level there.
    seen: Vec<(u32, u32)>,
    stamp: u32,
    queue: Vec<usize>,
}

impl Levels {
    fn new(n: usize) -> Self {
        Levels {
            seen: vec![(0, 0); n],
            stamp: 0,
            queue: Vec::with_capacity(n),
        }
    }

    /// Searches from `root`; returns its eccentricity (the last level) and the node of the
    /// last level with the least degree (of those, the lowest number).
    fn search(&mut self, graph: &Adjacency, root: usize) -> (u32, usize) {
        self.stamp += 1;
        let stamp = self.stamp;
        self.queue.clear();
        self.queue.push(root);
        self.seen[root] = (stamp, 0);
        let mut head = 0;
        while head < self.queue.len() {
            let node = self.queue[head];
            head += 1;
            let level = self.seen[node].1;
            for &next in graph.neighbours(node) {
                if self.seen[next].0 != stamp {
                    self.seen[next] = (stamp, level + 1);
                    self.queue.push(next);
                }
            }
        }
        let last = self.queue.last().map_or(0, |&node| self.seen[node].1);
        let candidate = self
            .queue
            .iter()
            .rev()
            .take_while(|&&node| self.seen[node].1 == last)
            .min_by_key(|&&node| (graph.degree(node), node))
            .copied()
            .unwrap_or(root);
        (last, candidate)
    }
}

/// A node of `seed`'s connected part at (nearly) the largest distance from another: the
/// George–Liu iteration, which moves to a least-degree node of the last level while that
/// deepens the search.
fn pseudo_peripheral(graph: &Adjacency, seed: usize, levels: &mut Levels) -> usize {
    let (mut depth, mut candidate) = levels.search(graph, seed);
    let mut root = seed;
    while candidate != root {
        let (d, c) = levels.search(graph, candidate);
        if d <= depth {
            break;
        }
        (root, depth, candidate) = (candidate, d, c);
    }
    root
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest `|new(a) - new(b)|` over the edges.
    fn bandwidth(order: &[usize], edges: &[(usize, usize)]) -> usize {
        let mut new = vec![0; order.len()];
        for (k, &old) in order.iter().enumerate() {
            new[old] = k;
        }
        edges
            .iter()
            .map(|&(a, b)| new[a].abs_diff(new[b]))
            .max()
            .unwrap_or(0)
    }

    /// A path numbered at random comes back as a path: bandwidth 1.
    #[test]
    fn a_scrambled_path_is_numbered_along_itself() {
        let n = 50;
        let label: Vec<usize> = (0..n).map(|i| (i * 17 + 5) % n).collect(); // 17 is prime to 50
        let edges: Vec<(usize, usize)> = (1..n).map(|i| (label[i - 1], label[i])).collect();
        let order = reverse_cuthill_mckee(n, edges.iter().copied());
        assert_eq!(bandwidth(&order, &edges), 1);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "a permutation");
    }

    /// A scrambled 4-neighbour grid of side `m` gets back a bandwidth below `2 m`: the
    /// breadth-first levels from a corner are its anti-diagonals, at most `m` nodes wide,
    /// and an edge joins two neighbouring levels (the row order's bandwidth is `m`).
    #[test]
    fn a_scrambled_grid_gets_its_diagonal_bandwidth() {
        let m = 30;
        let n = m * m;
        let label: Vec<usize> = (0..n).map(|i| (i * 601 + 11) % n).collect(); // 601 is prime to 900
        let mut edges = Vec::new();
        for i in 0..m {
            for j in 0..m {
                if j + 1 < m {
                    edges.push((label[i * m + j], label[i * m + j + 1]));
                }
                if i + 1 < m {
                    edges.push((label[i * m + j], label[(i + 1) * m + j]));
                }
            }
        }
        assert!(bandwidth(&(0..n).collect::<Vec<_>>(), &edges) > n / 2);
        let order = reverse_cuthill_mckee(n, edges.iter().copied());
        let b = bandwidth(&order, &edges);
        assert!(b < 2 * m, "bandwidth {b}");
        assert_eq!(order, reverse_cuthill_mckee(n, edges.iter().copied()));
    }

    /// Separate parts and isolated nodes are all numbered, each part contiguously.
    #[test]
    fn every_part_and_isolated_node_is_numbered() {
        // Two paths (0-3-6, 1-4) and the isolated nodes 2 and 5.
        let edges = [(0, 3), (3, 6), (1, 4)];
        let order = reverse_cuthill_mckee(7, edges.iter().copied());
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..7).collect::<Vec<_>>());
        assert_eq!(bandwidth(&order, &edges), 1);
    }
}
