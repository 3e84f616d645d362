//! A leaders' graph that flaps: the run starts on a random connected graph and every
//! `period_s` switches to a fresh one (a period at least the run's length keeps the first for
//! the whole run), all drawn from the run's seed, so that every robot and the world derive the
//! same graphs. With `until_s` the flapping stops there: the graph in force then stays. A graph
//! is a random spanning tree (each leader joined to a random earlier one, in a random order)
//! plus every other pair with probability `edge_probability`, so each is connected on its own.

use serde::{Deserialize, Serialize};

use crate::graph::{GraphSpec, Switch};
use crate::seeded::{Purpose, unit};

/// `[net.flapping]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flapping {
    /// How long each graph is in force (s); at least one tick.
    pub period_s: f64,
    /// Probability of each pair of leaders beyond the spanning tree being joined, in [0, 1].
    pub edge_probability: f64,
    /// When the switching stops (s): no switch at or after it, the graph in force then stays
    /// to the end of the run. Left out, it flaps to the end.
    #[serde(default)]
    pub until_s: Option<f64>,
}

impl Flapping {
    /// Why the settings cannot be used with ticks of `dt` s, if they cannot: a message naming
    /// the field under `net.flapping`.
    pub fn check(&self, dt: f64) -> Result<(), String> {
        if !(self.period_s.is_finite() && self.period_s >= dt) {
            return Err(format!(
                "net.flapping.period_s: expected at least one tick (world.dt = {dt} s), got {}",
                self.period_s
            ));
        }
        if let Some(until) = self.until_s.filter(|u| !(u.is_finite() && *u >= 0.0)) {
            return Err(format!(
                "net.flapping.until_s: expected a finite time >= 0 (s), got {until}"
            ));
        }
        if !(0.0..=1.0).contains(&self.edge_probability) {
            return Err(format!(
                "net.flapping.edge_probability: expected a probability in [0, 1], got {}",
                self.edge_probability
            ));
        }
        Ok(())
    }

    /// The graphs of a run of `duration_s` over `n` leaders with `seed`: the one it starts on,
    /// and a switch to a fresh one every period from t = `period_s` on, before `until_s`.
    pub fn graphs(&self, n: usize, duration_s: f64, seed: u64) -> (GraphSpec, Vec<Switch>) {
        let end = self.until_s.map_or(duration_s, |u| u.min(duration_s));
        let periods = (end / self.period_s).ceil() as u64;
        let switches = (1..periods)
            .map(|k| Switch {
                t: k as f64 * self.period_s,
                graph: self.graph(n, seed, k),
            })
            .collect();
        (self.graph(n, seed, 0), switches)
    }

    /// The random connected graph of period `k`.
    fn graph(&self, n: usize, seed: u64, k: u64) -> GraphSpec {
        let draw = |a: u64, b: u64| unit(&[seed, Purpose::Flapping as u64, k, a, b]);
        // A random order of the leaders (Fisher–Yates), then a tree along it.
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = (draw(0, i as u64) * (i + 1) as f64) as usize;
            order.swap(i, j.min(i));
        }
        let mut edges = Vec::new();
        for i in 1..n {
            let parent = (draw(1, i as u64) * i as f64) as usize;
            edges.push([order[parent.min(i - 1)], order[i]]);
        }
        for a in 0..n {
            for b in a + 1..n {
                let in_tree = edges
                    .iter()
                    .any(|e| (e[0] == a && e[1] == b) || (e[0] == b && e[1] == a));
                if !in_tree && draw(2 + a as u64, b as u64) < self.edge_probability {
                    edges.push([a, b]);
                }
            }
        }
        GraphSpec::Edges { edges }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::first_unreachable;

    #[test]
    fn every_graph_is_connected_and_the_seed_decides_them() {
        let f = Flapping {
            period_s: 0.5,
            edge_probability: 0.1,
            until_s: None,
        };
        let (first, switches) = f.graphs(10, 5.0, 3);
        assert_eq!(switches.len(), 9, "one switch per period after the first");
        assert!((switches[2].t - 1.5).abs() < 1e-12);
        for graph in std::iter::once(&first).chain(switches.iter().map(|s| &s.graph)) {
            let GraphSpec::Edges { edges } = graph else {
                panic!("an edge list");
            };
            let mut adjacency = vec![Vec::new(); 10];
            for &[a, b] in edges {
                adjacency[a].push(b);
                adjacency[b].push(a);
            }
            assert_eq!(first_unreachable(&adjacency), None, "connected");
        }
        assert_eq!(f.graphs(10, 5.0, 3), (first.clone(), switches.clone()));
        assert_ne!(f.graphs(10, 5.0, 4).1, switches);
        assert_ne!(first, switches[0].graph);
        assert_ne!(switches[0].graph, switches[1].graph);
        // A period as long as the run keeps its first graph throughout.
        let (once, none) = Flapping {
            period_s: 5.0,
            ..f.clone()
        }
        .graphs(10, 5.0, 3);
        assert!(none.is_empty());
        assert_eq!(once, first);
        // Flapping until 2.2 s: the switches at 0.5 to 2 s, the same as without the end.
        let (start, until) = Flapping {
            until_s: Some(2.2),
            ..f.clone()
        }
        .graphs(10, 5.0, 3);
        assert_eq!((start, &until[..]), (first, &switches[..4]));
    }

    #[test]
    fn a_period_below_a_tick_and_a_probability_above_one_are_named() {
        let f = |period_s, edge_probability| Flapping {
            period_s,
            edge_probability,
            until_s: None,
        };
        assert!(f(0.001, 0.1).check(0.01).unwrap_err().contains("period_s"));
        assert!(
            f(1.0, 1.5)
                .check(0.01)
                .unwrap_err()
                .contains("edge_probability")
        );
        assert!(f(1.0, f64::NAN).check(0.01).is_err());
        assert!(f(0.01, 0.0).check(0.01).is_ok());
        let stopping = |until_s| Flapping {
            until_s: Some(until_s),
            ..f(1.0, 0.1)
        };
        assert!(stopping(-1.0).check(0.01).unwrap_err().contains("until_s"));
        assert!(stopping(f64::INFINITY).check(0.01).is_err());
        assert!(stopping(3.0).check(0.01).is_ok());
    }
}
