//! Communication graphs have the structure they are named for (edge counts, edge connectivity as
//! in Fig. 9 of the paper), disk graphs follow positions, and schedules switch at the stated tick.

use std::collections::VecDeque;

use broker_free_net::graph::{Graph, GraphError, GraphSchedule, GraphSpec, Switch};

const ORIGIN: [f64; 2] = [0.0, 0.0];

fn compile(spec: GraphSpec, n: usize) -> Graph {
    spec.compile(n).expect("valid graph")
}

/// Neighbour lists of a graph whose edges do not depend on positions.
fn adjacency(graph: &Graph) -> Vec<Vec<usize>> {
    (0..graph.node_count())
        .map(|i| graph.neighbours_static(i).expect("static graph"))
        .collect()
}

fn edge_count(adjacency: &[Vec<usize>]) -> usize {
    adjacency.iter().map(Vec::len).sum::<usize>() / 2
}

/// Maximum number of edge-disjoint paths from `s` to `t` (unit-capacity max flow, Edmonds–Karp).
fn max_flow(adjacency: &[Vec<usize>], s: usize, t: usize) -> usize {
    let n = adjacency.len();
    let mut capacity = vec![vec![0i32; n]; n];
    for (u, neighbours) in adjacency.iter().enumerate() {
        for &v in neighbours {
            capacity[u][v] = 1;
        }
    }
    let mut flow = 0;
    loop {
        let mut parent = vec![usize::MAX; n];
        parent[s] = s;
        let mut queue = VecDeque::from([s]);
        while let Some(u) = queue.pop_front() {
            for v in 0..n {
                if capacity[u][v] > 0 && parent[v] == usize::MAX {
                    parent[v] = u;
                    queue.push_back(v);
                }
            }
        }
        if parent[t] == usize::MAX {
            return flow;
        }
        let mut v = t;
        while v != s {
            let u = parent[v];
            capacity[u][v] -= 1;
            capacity[v][u] += 1;
            v = u;
        }
        flow += 1;
    }
}

/// Edge connectivity λ: the minimum over t of the max flow from node 0 to t (every minimum edge
/// cut separates node 0 from some t).
fn edge_connectivity(adjacency: &[Vec<usize>]) -> usize {
    (1..adjacency.len())
        .map(|t| max_flow(adjacency, 0, t))
        .min()
        .unwrap_or(0)
}

/// Neighbour lists are symmetric, free of self loops and agree with `connects`.
fn assert_consistent(graph: &Graph, adjacency: &[Vec<usize>]) {
    let n = graph.node_count();
    for i in 0..n {
        for j in 0..n {
            let listed = adjacency[i].contains(&j);
            assert_eq!(listed, adjacency[j].contains(&i), "asymmetric {i}-{j}");
            assert_eq!(listed, graph.connects(i, j, ORIGIN, ORIGIN), "{i}-{j}");
        }
        assert!(!adjacency[i].contains(&i), "self loop at {i}");
    }
}

#[test]
fn harary_graph_has_the_fewest_edges_for_edge_connectivity_k() {
    for n in 4..=12 {
        for k in 1..n {
            let graph = compile(GraphSpec::Harary { k }, n);
            let adj = adjacency(&graph);
            assert_consistent(&graph, &adj);
            // Minimum degree k forces at least ceil(k n / 2) edges, and connectivity needs at
            // least n - 1; H_{k,n} attains the larger bound.
            let fewest = if k == 1 { n - 1 } else { (k * n).div_ceil(2) };
            assert_eq!(edge_count(&adj), fewest, "edges of H_{{{k},{n}}}");
            assert_eq!(
                edge_connectivity(&adj),
                k,
                "edge connectivity of H_{{{k},{n}}}"
            );
        }
    }
}

#[test]
fn harary_graph_with_k_n_minus_1_is_complete() {
    // Fig. 9: k = n - 1 is the fully connected graph.
    for n in 4..=12 {
        let harary = adjacency(&compile(GraphSpec::Harary { k: n - 1 }, n));
        let complete = adjacency(&compile(GraphSpec::Complete {}, n));
        assert_eq!(harary, complete, "n = {n}");
    }
}

#[test]
fn ring_is_2_edge_connected_with_n_edges() {
    for n in 3..=12 {
        let graph = compile(GraphSpec::Ring {}, n);
        let adj = adjacency(&graph);
        assert_consistent(&graph, &adj);
        assert_eq!(edge_count(&adj), n);
        assert_eq!(edge_connectivity(&adj), 2);
        assert!(adj.iter().all(|neighbours| neighbours.len() == 2));
    }
}

#[test]
fn complete_graph_joins_every_pair() {
    for n in 2..=12 {
        let graph = compile(GraphSpec::Complete {}, n);
        let adj = adjacency(&graph);
        assert_consistent(&graph, &adj);
        assert_eq!(edge_count(&adj), n * (n - 1) / 2);
        assert_eq!(edge_connectivity(&adj), n - 1);
    }
}

#[test]
fn explicit_edges_merge_duplicates_and_give_their_connectivity() {
    // A path 0-1-2-3 listed with a duplicate and a reversed duplicate: 3 edges, λ = 1.
    let edges = vec![[0, 1], [1, 2], [2, 1], [2, 3], [0, 1]];
    let graph = compile(GraphSpec::Edges { edges }, 4);
    let adj = adjacency(&graph);
    assert_consistent(&graph, &adj);
    assert_eq!(adj, vec![vec![1], vec![0, 2], vec![1, 3], vec![2]]);
    assert_eq!(edge_connectivity(&adj), 1);
}

#[test]
fn indices_outside_the_graph_hear_nobody() {
    let graph = compile(GraphSpec::Complete {}, 3);
    assert!(!graph.connects(0, 3, ORIGIN, ORIGIN));
    assert!(!graph.connects(usize::MAX, 1, ORIGIN, ORIGIN));
    assert_eq!(graph.neighbours_static(3), Some(Vec::new()));
}

#[test]
fn disk_graph_recomputes_with_positions() {
    let graph = compile(GraphSpec::Disk { radius: 1.0 }, 3);
    assert_eq!(graph.neighbours_static(0), None);
    assert!(graph.connects(0, 1, [0.0, 0.0], [0.6, 0.79]));
    assert!(graph.connects(1, 0, [0.6, 0.79], [0.0, 0.0]));
    assert!(
        graph.connects(0, 1, [2.0, 2.0], [2.0, 3.0]),
        "exactly at the radius"
    );
    // The same pair moved apart no longer hears each other.
    assert!(!graph.connects(0, 1, [0.0, 0.0], [0.6, 0.81]));
    assert!(!graph.connects(2, 2, ORIGIN, ORIGIN));
}

/// Ring on 6 nodes, a complete graph from t = 0.3 s, then a disk graph from t = 1.0 s.
fn ring_complete_disk() -> GraphSchedule {
    GraphSchedule {
        graph: GraphSpec::Ring {},
        schedule: vec![
            Switch {
                t: 0.3,
                graph: GraphSpec::Complete {},
            },
            Switch {
                t: 1.0,
                graph: GraphSpec::Disk { radius: 1.0 },
            },
        ],
    }
}

#[test]
fn a_switched_schedule_takes_effect_at_its_scheduled_tick() {
    // dt = 0.1 s: 0.3 s is tick 3 (0.3 / 0.1 = 2.9999999999999996 in floating point) and 1.0 s
    // is tick 10.
    let schedule = ring_complete_disk()
        .compile(6, 0.1)
        .expect("valid schedule");
    let far = [10.0, 0.0];
    for tick in 0..3 {
        assert!(
            !schedule.graph_at(tick).connects(0, 3, ORIGIN, ORIGIN),
            "ring at {tick}"
        );
        assert!(
            schedule.graph_at(tick).connects(0, 5, ORIGIN, ORIGIN),
            "ring at {tick}"
        );
    }
    for tick in 3..10 {
        assert!(
            schedule.graph_at(tick).connects(0, 3, ORIGIN, far),
            "complete at {tick}"
        );
    }
    for tick in [10, 11, u64::MAX] {
        let graph = schedule.graph_at(tick);
        assert!(!graph.connects(0, 3, ORIGIN, far), "disk at {tick}");
        assert!(graph.connects(0, 3, ORIGIN, [0.5, 0.0]), "disk at {tick}");
    }

    // A switch between ticks takes effect at the next tick; one at t = 0 replaces the initial
    // graph.
    let between = GraphSchedule {
        graph: GraphSpec::Ring {},
        schedule: vec![
            Switch {
                t: 0.0,
                graph: GraphSpec::Harary { k: 3 },
            },
            Switch {
                t: 0.25,
                graph: GraphSpec::Complete {},
            },
        ],
    };
    let schedule = between.compile(6, 0.1).expect("valid schedule");
    assert!(
        schedule.graph_at(0).connects(0, 3, ORIGIN, ORIGIN),
        "H_3,6 has diameter 0-3"
    );
    assert!(!schedule.graph_at(2).connects(0, 2, ORIGIN, ORIGIN));
    assert!(schedule.graph_at(3).connects(0, 2, ORIGIN, ORIGIN));
}

#[test]
fn a_schedule_of_edge_lists_connects_every_node_only_jointly() {
    let edges = |list: &[[usize; 2]]| GraphSpec::Edges {
        edges: list.to_vec(),
    };
    let schedule = |graph: GraphSpec, later: Vec<GraphSpec>| {
        GraphSchedule {
            graph,
            schedule: (later.into_iter().enumerate())
                .map(|(i, graph)| Switch {
                    t: 1.0 + i as f64,
                    graph,
                })
                .collect(),
        }
        .compile(5, 0.1)
        .expect("valid schedule")
    };
    // 0-1 and 2-3 first, then 1-2 and 3-4: connected only together.
    let jointly = schedule(edges(&[[0, 1], [2, 3]]), vec![edges(&[[1, 2], [3, 4]])]);
    assert_eq!(jointly.unreachable_node(), None);
    // Node 4 is in no edge of either list.
    let apart = schedule(edges(&[[0, 1], [2, 3]]), vec![edges(&[[1, 2]])]);
    assert_eq!(apart.unreachable_node(), Some(4));
    // Edges among 1..5 alone: node 0 hears nobody, so node 1 is the first it cannot reach.
    let no_zero = schedule(edges(&[[1, 2], [2, 3], [3, 4]]), vec![]);
    assert_eq!(no_zero.unreachable_node(), Some(1));
    // A ring, a Harary graph or a complete graph connects everyone; a disk graph may, by
    // positions: neither is an edge list to check.
    for other in [
        GraphSpec::Ring {},
        GraphSpec::Harary { k: 1 },
        GraphSpec::Complete {},
    ] {
        assert_eq!(
            schedule(edges(&[[0, 1]]), vec![other]).unreachable_node(),
            None
        );
    }
    let disk = GraphSpec::Disk { radius: 1.0 };
    assert_eq!(
        schedule(disk, vec![edges(&[[0, 1]])]).unreachable_node(),
        None
    );
}

#[test]
fn may_hear_is_the_union_over_the_schedule() {
    let schedule = GraphSchedule {
        graph: GraphSpec::Ring {},
        schedule: vec![
            Switch {
                t: 1.0,
                graph: GraphSpec::Edges {
                    edges: vec![[0, 2], [3, 4]],
                },
            },
            Switch {
                t: 2.0,
                graph: GraphSpec::Edges {
                    edges: vec![[2, 0], [0, 3]],
                },
            },
        ],
    }
    .compile(6, 0.1)
    .expect("valid schedule");
    assert_eq!(schedule.may_hear(0), Some(vec![1, 2, 3, 5]));
    assert_eq!(schedule.may_hear(4), Some(vec![3, 5]));
    // With a disk graph anywhere in the schedule, anyone in range may be heard.
    let with_disk = ring_complete_disk()
        .compile(6, 0.1)
        .expect("valid schedule");
    assert_eq!(with_disk.may_hear(0), None);
}

fn field_of(error: GraphError) -> String {
    let GraphError::Invalid { field, .. } = error;
    field
}

#[test]
fn validation_errors_name_the_field_and_the_expected_values() {
    assert_eq!(
        GraphSpec::Harary { k: 5 }
            .validate(5)
            .map_err(|e| e.to_string()),
        Err("net.graph.k must be an integer with 1 <= k < n = 5, got 5".to_owned())
    );
    assert!(GraphSpec::Harary { k: 0 }.validate(5).is_err());
    assert!(GraphSpec::Harary { k: 4 }.validate(5).is_ok());
    for radius in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let error = GraphSpec::Disk { radius }
            .validate(3)
            .expect_err("bad radius");
        assert_eq!(field_of(error), "net.graph.radius");
    }
    assert_eq!(
        GraphSpec::Edges {
            edges: vec![[0, 1], [1, 3]]
        }
        .compile(3)
        .map_err(|e| e.to_string()),
        Err("net.graph.edges[1] must be a pair of node indices < n = 3, got [1, 3]".to_owned())
    );
    assert_eq!(
        GraphSpec::Edges {
            edges: vec![[2, 2]]
        }
        .validate(3)
        .map_err(|e| e.to_string()),
        Err(
            "net.graph.edges[0] must be a pair of distinct nodes (no self loop), got [2, 2]"
                .to_owned()
        )
    );
}

#[test]
fn schedule_validation_rejects_bad_times_and_names_the_switch() {
    let switch = |t: f64, graph: GraphSpec| Switch { t, graph };
    let errors = |schedule: Vec<Switch>, dt_s: f64| {
        GraphSchedule {
            graph: GraphSpec::Complete {},
            schedule,
        }
        .compile(4, dt_s)
        .map(|_| ())
        .map_err(field_of)
    };
    assert_eq!(
        errors(vec![switch(-0.1, GraphSpec::Ring {})], 0.1),
        Err("net.schedule[0].t".to_owned())
    );
    assert_eq!(
        errors(vec![switch(f64::NAN, GraphSpec::Ring {})], 0.1),
        Err("net.schedule[0].t".to_owned())
    );
    // Decreasing, equal, and distinct times that fall on the same tick (0.21 s and 0.29 s are both
    // tick 3 at dt = 0.1 s).
    for (t0, t1) in [(1.0, 0.5), (1.0, 1.0), (0.21, 0.29)] {
        assert_eq!(
            errors(
                vec![
                    switch(t0, GraphSpec::Ring {}),
                    switch(t1, GraphSpec::Ring {})
                ],
                0.1
            ),
            Err("net.schedule[1].t".to_owned()),
            "t = {t0}, {t1}"
        );
    }
    assert_eq!(
        errors(
            vec![
                switch(0.2, GraphSpec::Ring {}),
                switch(0.3, GraphSpec::Ring {})
            ],
            0.1
        ),
        Ok(())
    );
    assert_eq!(
        errors(
            vec![
                switch(0.5, GraphSpec::Ring {}),
                switch(1.0, GraphSpec::Harary { k: 4 })
            ],
            0.1
        ),
        Err("net.schedule[1].graph.k".to_owned())
    );
    assert_eq!(errors(Vec::new(), 0.0), Err("dt_s".to_owned()));
    let bad_initial = GraphSchedule {
        graph: GraphSpec::Harary { k: 9 },
        schedule: Vec::new(),
    };
    assert_eq!(
        bad_initial.compile(4, 0.1).map(|_| ()).map_err(field_of),
        Err("net.graph.k".to_owned())
    );
}

#[test]
fn toml_schedules_parse_and_unknown_fields_are_rejected() {
    let parsed: GraphSchedule = toml::from_str(
        "graph = { kind = \"harary\", k = 3 }\n\
         [[schedule]]\n\
         t = 10.0\n\
         graph = { kind = \"edges\", edges = [[0, 1], [1, 2]] }\n\
         [[schedule]]\n\
         t = 20.0\n\
         graph = { kind = \"disk\", radius = 2.5 }",
    )
    .expect("valid schedule");
    assert_eq!(parsed.graph, GraphSpec::Harary { k: 3 });
    assert_eq!(
        parsed.schedule,
        vec![
            Switch {
                t: 10.0,
                graph: GraphSpec::Edges {
                    edges: vec![[0, 1], [1, 2]]
                }
            },
            Switch {
                t: 20.0,
                graph: GraphSpec::Disk { radius: 2.5 }
            },
        ]
    );
    let empty: GraphSchedule = toml::from_str("").expect("defaults");
    assert_eq!(empty, GraphSchedule::default());
    assert_eq!(empty.graph, GraphSpec::Complete {});
    for bad in [
        "graph = { kind = \"harary\", k = 3, extra = 1 }",
        "graph = { kind = \"torus\" }",
        "graph = { kind = \"ring\", k = 2 }",
        "graph = { kind = \"ring\" }\nbogus = 1",
        "[[schedule]]\nt = 1.0\ngraph = { kind = \"ring\" }\nwhen = 2",
    ] {
        assert!(
            toml::from_str::<GraphSchedule>(bad).is_err(),
            "accepted {bad:?}"
        );
    }
}

#[test]
fn a_link_holds_throughout_only_if_every_graph_in_between_has_it() {
    // Complete until tick 10, then a line 0-1-2, then complete again from tick 20.
    let schedule = GraphSchedule {
        graph: GraphSpec::Complete {},
        schedule: vec![
            Switch {
                t: 0.1,
                graph: GraphSpec::Edges {
                    edges: vec![[0, 1], [1, 2]],
                },
            },
            Switch {
                t: 0.2,
                graph: GraphSpec::Complete {},
            },
        ],
    }
    .compile(3, 0.01)
    .expect("valid schedule");
    let at = (ORIGIN, ORIGIN);
    assert!(schedule.linked_throughout((0, 2), (3, 9), at));
    // A state 2 sent under the complete graph no longer counts for 0 once the line is in force,
    assert!(!schedule.linked_throughout((0, 2), (9, 10), at));
    // nor once the complete graph is back: the link was cut in between.
    assert!(!schedule.linked_throughout((0, 2), (5, 25), at));
    assert!(schedule.linked_throughout((0, 2), (20, 25), at));
    assert!(schedule.linked_throughout((0, 1), (5, 25), at));
}
