//! The communication graph among n nodes and its switching schedule.
//!
//! Nodes are `0..n`; the caller maps robot ids to node indices. A message travels only along an
//! edge of the graph in force. The kinds are those of the paper's simulation study (Fig. 9:
//! k-edge-connected Harary graphs from a line up to the complete graph) plus a ring, a disk graph
//! of radius r recomputed from the current positions, and an explicit edge list. Errors name fields
//! by their path in the scenario's `[net]` section: `net.graph` for the initial graph and
//! `net.schedule[i]` for the i-th switch.

use serde::{Deserialize, Serialize};

/// An undirected communication graph as written in a scenario, e.g.
/// `graph = { kind = "harary", k = 3 }`.
///
/// Variants without parameters are written with braces (`GraphSpec::Ring {}`) so that a stray
/// field such as `{ kind = "ring", k = 4 }` is rejected rather than ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum GraphSpec {
    /// Every node hears every other node (the default).
    Complete {},
    /// Node i hears i - 1 and i + 1 (mod n).
    Ring {},
    /// The Harary graph H_{k,n}: the fewest edges (ceil(k n / 2)) with edge connectivity k
    /// (Fig. 9 of the paper). Nodes sit on a circle; for even k each is joined to the k/2 nearest
    /// on each side; for odd k and even n the diameters i ↔ i + n/2 are added; for odd k and odd n
    /// the chords i ↔ i + (n+1)/2 for i in 0..=(n-1)/2. For k = 1 that construction is not
    /// connected, so H_{1,n} is the line 0 - 1 - … - (n-1) (n - 1 edges, the paper's "line
    /// following" topology).
    Harary {
        /// Edge connectivity k, with 1 <= k < n.
        k: usize,
    },
    /// Two nodes hear each other while they are at most `radius` apart.
    Disk {
        /// Range (m), finite and > 0.
        radius: f64,
    },
    /// An explicit list of undirected edges; duplicates are merged.
    Edges {
        /// Pairs of distinct node indices < n.
        edges: Vec<[usize; 2]>,
    },
}

/// Why a graph or a schedule cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GraphError {
    /// A field is outside its allowed values.
    #[error("{field} must be {expected}, got {got}")]
    Invalid {
        /// Path of the offending field, e.g. `net.schedule[1].graph.k`.
        field: String,
        /// The allowed values, in words.
        expected: String,
        /// The value found.
        got: String,
    },
}

/// Builds a [`GraphError::Invalid`].
pub(crate) fn invalid(field: String, expected: String, got: impl ToString) -> GraphError {
    GraphError::Invalid {
        field,
        expected,
        got: got.to_string(),
    }
}

impl Default for GraphSpec {
    fn default() -> Self {
        GraphSpec::Complete {}
    }
}

impl GraphSpec {
    /// Checks the graph for `n` nodes: k in 1..n, radius finite and > 0, edge endpoints < n and
    /// distinct. Errors name fields under `net.graph`.
    pub fn validate(&self, n: usize) -> Result<(), GraphError> {
        self.validate_at(n, "net.graph")
    }

    /// [`GraphSpec::validate`] with errors named under `path`.
    fn validate_at(&self, n: usize, path: &str) -> Result<(), GraphError> {
        match self {
            GraphSpec::Complete {} | GraphSpec::Ring {} => Ok(()),
            GraphSpec::Harary { k } if !(1..n).contains(k) => Err(invalid(
                format!("{path}.k"),
                format!("an integer with 1 <= k < n = {n}"),
                k,
            )),
            GraphSpec::Harary { .. } => Ok(()),
            GraphSpec::Disk { radius } if !(radius.is_finite() && *radius > 0.0) => Err(invalid(
                format!("{path}.radius"),
                "finite and > 0 (m)".to_owned(),
                radius,
            )),
            GraphSpec::Disk { .. } => Ok(()),
            GraphSpec::Edges { edges } => {
                for (i, &[a, b]) in edges.iter().enumerate() {
                    let expected = if a >= n || b >= n {
                        format!("a pair of node indices < n = {n}")
                    } else if a == b {
                        "a pair of distinct nodes (no self loop)".to_owned()
                    } else {
                        continue;
                    };
                    return Err(invalid(
                        format!("{path}.edges[{i}]"),
                        expected,
                        format!("[{a}, {b}]"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Validates the graph for `n` nodes and builds the form that answers [`Graph::connects`].
    pub fn compile(&self, n: usize) -> Result<Graph, GraphError> {
        self.compile_at(n, "net.graph")
    }

    /// [`GraphSpec::compile`] with errors named under `path`.
    fn compile_at(&self, n: usize, path: &str) -> Result<Graph, GraphError> {
        self.validate_at(n, path)?;
        let topology = match self {
            GraphSpec::Complete {} => Topology::Fixed(Fixed::Complete),
            GraphSpec::Ring {} => Topology::Fixed(Fixed::Ring),
            GraphSpec::Harary { k } => Topology::Fixed(Fixed::Harary { k: *k }),
            GraphSpec::Disk { radius } => Topology::Disk { radius: *radius },
            GraphSpec::Edges { edges } => {
                let mut adjacency = vec![Vec::new(); n];
                for &[a, b] in edges {
                    adjacency[a].push(b);
                    adjacency[b].push(a);
                }
                for neighbours in &mut adjacency {
                    neighbours.sort_unstable();
                    neighbours.dedup();
                }
                Topology::Fixed(Fixed::Edges { adjacency })
            }
        };
        Ok(Graph { n, topology })
    }
}

/// A validated graph on `n` nodes, ready to answer whether two nodes hear each other.
#[derive(Clone, Debug, PartialEq)]
pub struct Graph {
    /// Number of nodes.
    n: usize,
    /// Which pairs are joined.
    topology: Topology,
}

/// The compiled edge rule of a [`Graph`].
#[derive(Clone, Debug, PartialEq)]
enum Topology {
    /// Edges that do not depend on positions.
    Fixed(Fixed),
    /// Edges between nodes at most `radius` (m) apart.
    Disk {
        /// Range (m).
        radius: f64,
    },
}

/// Edge rules that depend only on node indices.
#[derive(Clone, Debug, PartialEq)]
enum Fixed {
    /// All pairs.
    Complete,
    /// Neighbours on a circle.
    Ring,
    /// H_{k,n}, see [`GraphSpec::Harary`].
    Harary {
        /// Edge connectivity.
        k: usize,
    },
    /// Explicit edges: each node's neighbours, sorted.
    Edges {
        /// Sorted neighbour list of every node.
        adjacency: Vec<Vec<usize>>,
    },
}

impl Fixed {
    /// Whether distinct nodes `a, b < n` are joined; O(1) except for an edge list (binary search).
    fn connects(&self, n: usize, a: usize, b: usize) -> bool {
        let gap = a.abs_diff(b);
        match self {
            Fixed::Complete => true,
            Fixed::Ring => gap.min(n - gap) == 1,
            Fixed::Harary { k } => harary_edge(*k, n, a.min(b), a.max(b)),
            Fixed::Edges { adjacency } => adjacency[a].binary_search(&b).is_ok(),
        }
    }

    /// Sorted neighbours of node `i < n`.
    fn neighbours(&self, n: usize, i: usize) -> Vec<usize> {
        match self {
            Fixed::Edges { adjacency } => adjacency[i].clone(),
            _ => (0..n)
                .filter(|&j| j != i && self.connects(n, i, j))
                .collect(),
        }
    }
}

/// Whether nodes `lo < hi < n` are joined in the Harary graph H_{k,n} (see [`GraphSpec::Harary`]).
fn harary_edge(k: usize, n: usize, lo: usize, hi: usize) -> bool {
    let gap = hi - lo;
    if k == 1 {
        return gap == 1;
    }
    if gap.min(n - gap) <= k / 2 {
        return true;
    }
    match (k % 2, n % 2) {
        (0, _) => false,
        (_, 0) => gap == n / 2,
        // Chords i ↔ i + (n+1)/2 for i < (n-1)/2, and the wrapped one (n-1)/2 ↔ 0.
        _ => gap == n.div_ceil(2) || (lo == 0 && hi == (n - 1) / 2),
    }
}

impl Graph {
    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.n
    }

    /// Whether nodes `a` and `b` hear each other, given their positions (m; used by the disk graph
    /// only). A node never hears itself, and an index >= n hears nobody.
    pub fn connects(&self, a: usize, b: usize, pos_a: [f64; 2], pos_b: [f64; 2]) -> bool {
        if a == b || a >= self.n || b >= self.n {
            return false;
        }
        match &self.topology {
            Topology::Fixed(fixed) => fixed.connects(self.n, a, b),
            Topology::Disk { radius } => {
                let (dx, dy) = (pos_a[0] - pos_b[0], pos_a[1] - pos_b[1]);
                dx * dx + dy * dy <= radius * radius
            }
        }
    }

    /// Whether every pair of nodes is joined.
    pub fn is_complete(&self) -> bool {
        matches!(self.topology, Topology::Fixed(Fixed::Complete))
    }

    /// Sorted neighbours of node `i` if they do not depend on positions; `None` for a disk graph.
    /// An index >= n has no neighbours.
    pub fn neighbours_static(&self, i: usize) -> Option<Vec<usize>> {
        match &self.topology {
            Topology::Disk { .. } => None,
            Topology::Fixed(_) if i >= self.n => Some(Vec::new()),
            Topology::Fixed(fixed) => Some(fixed.neighbours(self.n, i)),
        }
    }
}

/// A switch of the communication graph at simulated time `t`, as written in `[[net.schedule]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Switch {
    /// Simulated time (s) from which `graph` is in force; finite and >= 0.
    pub t: f64,
    /// The graph from then on.
    pub graph: GraphSpec,
}

/// The initial graph and its switches, e.g.
///
/// ```toml
/// graph = { kind = "harary", k = 3 }
/// [[schedule]]
/// t = 10.0
/// graph = { kind = "ring" }
/// ```
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphSchedule {
    /// The graph in force from tick 0 until the first switch (default complete).
    pub graph: GraphSpec,
    /// Switches, listed in increasing time.
    pub schedule: Vec<Switch>,
}

/// The tick at which a switch at time `t_s` takes effect with ticks of `dt_s`: the first tick
/// whose time is >= t, i.e. ceil(t / dt), with a tolerance of 1e-9 ticks so that a time such as
/// 0.3 s at dt = 0.1 s (0.3 / 0.1 = 2.9999999999999996) lands on tick 3 and not on tick 4.
pub(crate) fn effect_tick(t_s: f64, dt_s: f64) -> u64 {
    // t >= 0 and dt > 0 are checked; the cast saturates for absurdly late switches.
    (t_s / dt_s - 1e-9).ceil().max(0.0) as u64
}

impl GraphSchedule {
    /// Validates the schedule for `n` nodes and ticks of `dt_s` seconds and compiles every graph.
    /// Switch times must be finite, >= 0 and listed in increasing order with at least one tick
    /// between consecutive switches (otherwise the earlier one would never be in force). A switch
    /// at time t takes effect at tick ceil(t / dt - 1e-9).
    pub fn compile(&self, n: usize, dt_s: f64) -> Result<CompiledSchedule, GraphError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(invalid(
                "dt_s".to_owned(),
                "finite and > 0 (s)".to_owned(),
                dt_s,
            ));
        }
        let initial = self.graph.compile_at(n, "net.graph")?;
        let mut switches: Vec<(u64, Graph)> = Vec::with_capacity(self.schedule.len());
        for (i, switch) in self.schedule.iter().enumerate() {
            let path = format!("net.schedule[{i}]");
            if !(switch.t.is_finite() && switch.t >= 0.0) {
                return Err(invalid(
                    format!("{path}.t"),
                    "finite and >= 0 (s)".to_owned(),
                    switch.t,
                ));
            }
            let tick = effect_tick(switch.t, dt_s);
            if let Some(&(previous_tick, _)) = switches.last()
                && tick <= previous_tick
            {
                return Err(invalid(
                    format!("{path}.t"),
                    format!(
                        "at least one tick (dt = {dt_s} s) after net.schedule[{}].t = {}",
                        i - 1,
                        self.schedule[i - 1].t
                    ),
                    switch.t,
                ));
            }
            let graph = switch.graph.compile_at(n, &format!("{path}.graph"))?;
            switches.push((tick, graph));
        }
        Ok(CompiledSchedule { initial, switches })
    }
}

/// A validated schedule: which graph is in force at each tick.
#[derive(Clone, Debug, PartialEq)]
pub struct CompiledSchedule {
    /// The graph before the first switch.
    initial: Graph,
    /// (tick from which it is in force, graph), in increasing tick.
    switches: Vec<(u64, Graph)>,
}

impl CompiledSchedule {
    /// The graph in force at `tick`: that of the last switch taking effect at or before it.
    pub fn graph_at(&self, tick: u64) -> &Graph {
        match self.index_at(tick) {
            0 => &self.initial,
            i => &self.switches[i - 1].1,
        }
    }

    /// The position in [`CompiledSchedule::graphs`] of the graph in force at `tick`.
    pub fn index_at(&self, tick: u64) -> usize {
        self.switches.partition_point(|&(from, _)| from <= tick)
    }

    /// Whether leaders `a` and `b` have been joined by every graph in force from `from_tick` to
    /// `to_tick` (a_ab of eq. 15 held all along): a state `b` sent at `from_tick` still counts
    /// for `a` at `to_tick` only then. Disk graphs are judged at the positions given.
    pub fn linked_throughout(
        &self,
        (a, b): (usize, usize),
        (from_tick, to_tick): (u64, u64),
        (pos_a, pos_b): ([f64; 2], [f64; 2]),
    ) -> bool {
        let (first, last) = (self.index_at(from_tick), self.index_at(to_tick));
        self.graphs()
            .skip(first)
            .take(last.saturating_sub(first) + 1)
            .all(|g| g.connects(a, b, pos_a, pos_b))
    }

    /// Every graph of the schedule in the order they come into force, the initial one first.
    pub fn graphs(&self) -> impl Iterator<Item = &Graph> {
        std::iter::once(&self.initial).chain(self.switches.iter().map(|(_, g)| g))
    }

    /// A node that no path over the union of the schedule's graphs joins to node 0, if the
    /// graphs do not depend on positions. GRAPE agrees on one partition only over a connected
    /// leaders' graph (Sec. III of the paper; under switching, jointly connected), and of the
    /// fixed graphs only an edge list can be disconnected: `None` when some graph is complete,
    /// a ring or a Harary graph, or a disk graph (whose edges depend on positions), or when
    /// the edge lists together connect every node.
    pub fn unreachable_node(&self) -> Option<usize> {
        let n = self.initial.n;
        let mut union = vec![Vec::new(); n];
        for graph in std::iter::once(&self.initial).chain(self.switches.iter().map(|(_, g)| g)) {
            let Topology::Fixed(Fixed::Edges { adjacency }) = &graph.topology else {
                return None;
            };
            for (node, neighbours) in union.iter_mut().zip(adjacency) {
                node.extend_from_slice(neighbours);
            }
        }
        first_unreachable(&union)
    }

    /// Every node `i` can ever hear under this schedule: the union over all its graphs of i's
    /// neighbours, sorted. `None` if any graph is a disk graph; then anyone in range may be heard.
    pub fn may_hear(&self, i: usize) -> Option<Vec<usize>> {
        let mut union = Vec::new();
        for graph in std::iter::once(&self.initial).chain(self.switches.iter().map(|(_, g)| g)) {
            union.extend(graph.neighbours_static(i)?);
        }
        union.sort_unstable();
        union.dedup();
        Some(union)
    }
}

/// The lowest node that no path of `adjacency` (each node's neighbours, every one of them
/// `< adjacency.len()`: an undirected graph) joins to node 0; `None` when the graph is
/// connected or empty.
pub fn first_unreachable(adjacency: &[Vec<usize>]) -> Option<usize> {
    let mut reached = vec![false; adjacency.len()];
    let mut frontier = Vec::new();
    if let Some(first) = reached.first_mut() {
        *first = true;
        frontier.push(0);
    }
    while let Some(node) = frontier.pop() {
        for &next in &adjacency[node] {
            if !std::mem::replace(&mut reached[next], true) {
                frontier.push(next);
            }
        }
    }
    reached.iter().position(|&r| !r)
}
