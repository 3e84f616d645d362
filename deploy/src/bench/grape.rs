//! The `grape` rows: Algorithm 1 alone on generated instances over a connected random
//! geometric graph.

use std::time::Instant;

use anyhow::Context;
use broker_free_net::seeded::{Purpose, unit};
use corral_agent::grape::{ClusteringProblem, LeaderWeights, UtilityModel, run_synchronous};

use super::BenchRow;
use crate::grape_cmd::default_max_rounds;

/// A GRAPE instance after the recipe of the original demo, scaled to `n` leaders and `m`
/// targets: leaders uniform in a square of side 600 m · √(n/320), targets uniform in one of side
/// 1000 m · √(n/320), importances r_k uniform in [r̄, 2r̄] with r̄ = 1000 n/m, eq. (3) with
/// w_r = w_d = 1. Draws are a pure function of (seed, n, m).
fn grape_instance(n: usize, m: usize, seed: u64) -> ClusteringProblem {
    let scale = (n as f64 / 320.0).sqrt();
    let draw = |what: u64, i: usize, axis: u64| {
        unit(&[
            seed,
            Purpose::Placement.key(),
            n as u64,
            m as u64,
            what,
            i as u64,
            axis,
        ])
    };
    let point = |what, i, half: f64| [0, 1].map(|axis| half * (2.0 * draw(what, i, axis) - 1.0));
    let mean = 1000.0 * n as f64 / m as f64;
    ClusteringProblem {
        leaders: (0..n).map(|i| point(0, i, 300.0 * scale)).collect(),
        targets: (0..m).map(|k| point(1, k, 500.0 * scale)).collect(),
        importance: (0..m).map(|k| mean * (1.0 + draw(2, k, 0))).collect(),
        utility: UtilityModel::eq3_uniform(n, LeaderWeights::UNIT),
    }
}

/// The disk graph of `points` with the smallest radius of the sequence r₀ · 1.1^j that makes
/// it connected, r₀ giving a mean degree of ln n (the connectivity threshold of a random
/// geometric graph, ignoring the border). One neighbour list per point.
fn connected_geometric_graph(points: &[[f64; 2]], area: f64) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut radius = (area * (n as f64).ln().max(1.0) / (std::f64::consts::PI * n as f64)).sqrt();
    loop {
        let r2 = radius * radius;
        let graph: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                let p = points[i];
                (0..n)
                    .filter(|&j| {
                        let q = points[j];
                        j != i && (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) <= r2
                    })
                    .collect()
            })
            .collect();
        if is_connected(&graph) {
            return graph;
        }
        radius *= 1.1;
    }
}

/// Whether every node is reachable from node 0.
fn is_connected(graph: &[Vec<usize>]) -> bool {
    let mut reached = vec![false; graph.len()];
    let mut stack = vec![0];
    let mut count = 0;
    while let Some(i) = stack.pop() {
        if i < graph.len() && !std::mem::replace(&mut reached[i], true) {
            count += 1;
            stack.extend(graph[i].iter().copied().filter(|&j| !reached[j]));
        }
    }
    count == graph.len()
}

/// Runs GRAPE on a generated instance of `n` leaders and `m` targets over a connected random
/// geometric graph, and times [`run_synchronous`] alone.
pub fn grape_row(n: usize, m: usize, seed: u64) -> anyhow::Result<BenchRow> {
    let problem = grape_instance(n, m, seed);
    let side = 600.0 * (n as f64 / 320.0).sqrt();
    let graph = connected_geometric_graph(&problem.leaders, side * side);
    let started = Instant::now();
    let outcome = run_synchronous(&problem, &graph, seed, default_max_rounds(n))?;
    let wall_s = started.elapsed().as_secs_f64();
    anyhow::ensure!(
        outcome.agreed,
        "GRAPE on {n} x {m} did not agree in {} rounds",
        outcome.rounds
    );
    let rounds_per_s = outcome.rounds as f64 / wall_s;
    Ok(BenchRow {
        kind: "grape".into(),
        n,
        ticks_per_s: Some(rounds_per_s),
        robot_steps_per_s: Some(n as f64 * rounds_per_s),
        wall_s: Some(wall_s),
        rounds: Some(outcome.rounds),
        leaders: Some(n),
        targets: Some(m),
        ..BenchRow::default()
    })
}

/// The `grape` rows: 320 × 5 (the paper's Fig. 3) and 5,000 × 10, or 1,000 × 10 with `quick`.
/// Rounds grow about linearly with the leaders and each round costs O(n), so 5,000 × 10 takes
/// about two minutes on two shared cores.
pub fn grape_rows(quick: bool) -> anyhow::Result<Vec<BenchRow>> {
    let large = if quick { 1_000 } else { 5_000 };
    [(320, 5), (large, 10)]
        .iter()
        .map(|&(n, m)| grape_row(n, m, 1).with_context(|| format!("GRAPE benchmark, {n} x {m}")))
        .collect()
}
