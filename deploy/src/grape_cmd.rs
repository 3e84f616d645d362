//! `corral grape INSTANCE.json`: GRAPE clustering alone (Algorithm 1 in synchronous rounds) on
//! an instance in the format of the original GRAPE demo (`deploy/data/grape-demo/*.json`), with
//! the outcome as JSON: the partition Π, rounds, max evolution number, cluster sizes, J (eq. 4),
//! Theorem 1's bound (eq. 6) and Nash stability (Definition 1).

use std::path::{Path, PathBuf};
use std::time::Instant;

use broker_free_net::graph::first_unreachable;
use clap::ValueEnum;
use corral_agent::grape::{
    ClusteringProblem, LeaderWeights, Partition, UtilityModel, aggregate_utility, run_synchronous,
    suboptimality_bound,
};
use serde::Deserialize;

use crate::input_error::InputError;
use serde_json::json;

/// Which utility the leaders maximise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UtilityChoice {
    /// The paper's eq. (3) with w_r = w_d = 1 for every leader; no void option.
    Eq3,
    /// The GRAPE demo's logarithmic reward, with a void task worth 0.
    GrapeLog,
}

impl UtilityChoice {
    /// The name used on the command line and in the output.
    pub fn name(self) -> &'static str {
        match self {
            UtilityChoice::Eq3 => "eq3",
            UtilityChoice::GrapeLog => "grape-log",
        }
    }

    /// The utility model for `n_leaders` leaders.
    fn model(self, n_leaders: usize) -> UtilityModel {
        match self {
            UtilityChoice::Eq3 => UtilityModel::eq3_uniform(n_leaders, LeaderWeights::UNIT),
            UtilityChoice::GrapeLog => UtilityModel::GrapeLog,
        }
    }
}

/// `corral grape`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct GrapeArgs {
    /// Instance file in the GRAPE demo's JSON format (agents, tasks[].pos, tasks[].demand,
    /// adjacency.edges).
    pub instance: PathBuf,
    /// The leaders' utility.
    #[arg(long, value_enum, default_value = "eq3")]
    pub utility: UtilityChoice,
    /// Seed of the random stamps τ.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Most rounds to run (default: 100 per agent, at least 1,000).
    #[arg(long)]
    pub max_rounds: Option<usize>,
}

/// One task of the demo's format: position x_k and demand r_k.
#[derive(Deserialize)]
struct TaskEntry {
    pos: [f64; 2],
    demand: f64,
}

/// The communication graph among the agents: undirected edges.
#[derive(Deserialize)]
struct Adjacency {
    edges: Vec<[usize; 2]>,
}

/// The fields of a demo file that define the problem; the rest of the file is ignored.
#[derive(Deserialize)]
struct InstanceFile {
    #[serde(default)]
    n_agents: Option<usize>,
    #[serde(default)]
    n_tasks: Option<usize>,
    agents: Vec<[f64; 2]>,
    tasks: Vec<TaskEntry>,
    adjacency: Adjacency,
}

/// A checked instance: the leaders' and targets' data and one neighbour list per leader.
struct Instance {
    agents: Vec<[f64; 2]>,
    targets: Vec<[f64; 2]>,
    demands: Vec<f64>,
    neighbours: Vec<Vec<usize>>,
}

impl InstanceFile {
    /// Checks counts, positions, demands and edges, and builds the neighbour lists.
    fn check(self, file: &str) -> Result<Instance, InputError> {
        let invalid = |field: String, message: String| InputError::Invalid {
            file: file.into(),
            field,
            message,
        };
        let n = self.agents.len();
        let m = self.tasks.len();
        for (field, declared, actual) in
            [("n_agents", self.n_agents, n), ("n_tasks", self.n_tasks, m)]
        {
            if let Some(d) = declared.filter(|&d| d != actual) {
                return Err(invalid(
                    field.into(),
                    format!("says {d}, but the list has {actual} entries"),
                ));
            }
        }
        if n == 0 {
            return Err(invalid(
                "agents".into(),
                "expected at least one agent".into(),
            ));
        }
        if m == 0 {
            return Err(invalid("tasks".into(), "expected at least one task".into()));
        }
        if m >= usize::from(Partition::VOID) {
            return Err(invalid(
                "tasks".into(),
                format!("{m} tasks, at most {} fit", Partition::VOID - 1),
            ));
        }
        let finite = |field: String, p: [f64; 2]| {
            if p.iter().all(|v| v.is_finite()) {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format!("expected finite coordinates, got {p:?}"),
                ))
            }
        };
        for (i, &p) in self.agents.iter().enumerate() {
            finite(format!("agents[{i}]"), p)?;
        }
        for (k, t) in self.tasks.iter().enumerate() {
            finite(format!("tasks[{k}].pos"), t.pos)?;
            if !(t.demand.is_finite() && t.demand > 0.0) {
                return Err(invalid(
                    format!("tasks[{k}].demand"),
                    format!("expected a finite number > 0, got {}", t.demand),
                ));
            }
        }
        let mut neighbours = vec![Vec::new(); n];
        for (e, &[a, b]) in self.adjacency.edges.iter().enumerate() {
            let field = || format!("adjacency.edges[{e}]");
            if a >= n || b >= n {
                return Err(invalid(
                    field(),
                    format!("endpoint out of range in [{a}, {b}]: there are {n} agents"),
                ));
            }
            if a == b {
                return Err(invalid(field(), format!("self loop at agent {a}")));
            }
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
        if let Some(agent) = first_unreachable(&neighbours) {
            return Err(invalid(
                "adjacency.edges".into(),
                format!(
                    "expected a connected graph (GRAPE agrees on one partition only then): no \
                     path joins agent {agent} to agent 0"
                ),
            ));
        }
        Ok(Instance {
            agents: self.agents,
            targets: self.tasks.iter().map(|t| t.pos).collect(),
            demands: self.tasks.iter().map(|t| t.demand).collect(),
            neighbours,
        })
    }
}

/// Reads and checks an instance file.
fn load(path: &Path) -> Result<Instance, InputError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|reason| InputError::Read {
        file: file.clone(),
        reason,
    })?;
    let parsed: InstanceFile = serde_json::from_str(&text).map_err(|e| InputError::Parse {
        file: file.clone(),
        message: e.to_string(),
    })?;
    parsed.check(&file)
}

/// The default round limit for `n` agents: 100 per agent, at least 1,000. Each round either
/// moves some leader (finitely many moves, Assumption 1) or spreads the winning header one hop,
/// so a connected instance needs far fewer.
pub(crate) fn default_max_rounds(n: usize) -> usize {
    n.saturating_mul(100).max(1_000)
}

/// Runs `corral grape`: clusters the instance and returns the outcome as JSON (the caller prints
/// it). `partition` holds one task index per agent, −1 for the void task; `agreed` is false if
/// the round limit was hit first.
pub fn run(args: &GrapeArgs) -> anyhow::Result<serde_json::Value> {
    let instance = load(&args.instance)?;
    let n = instance.agents.len();
    let m = instance.targets.len();
    let problem = ClusteringProblem {
        utility: args.utility.model(n),
        leaders: instance.agents,
        targets: instance.targets,
        importance: instance.demands,
    };
    // Both utilities weigh the distance d_ik: finite coordinates far enough apart overflow it.
    let overflowing = (0..n).find_map(|i| {
        (0..m)
            .find(|&k| !problem.distance(i, k).is_finite())
            .map(|k| (i, k))
    });
    if let Some((i, k)) = overflowing {
        return Err(InputError::Invalid {
            file: args.instance.display().to_string(),
            field: format!("agents[{i}]"),
            message: format!("expected coordinates whose distance to tasks[{k}] is finite"),
        }
        .into());
    }
    let max_rounds = args.max_rounds.unwrap_or_else(|| default_max_rounds(n));
    let started = Instant::now();
    let outcome = run_synchronous(&problem, &instance.neighbours, args.seed, max_rounds)?;
    let wall_time_s = started.elapsed().as_secs_f64();
    let partition: Vec<i64> = (0..n)
        .map(|slot| outcome.partition.cluster_of(slot).map_or(-1, |k| k as i64))
        .collect();
    Ok(json!({
        "partition": partition,
        "rounds": outcome.rounds,
        "max_evolution_number": outcome.max_evolution,
        "coalition_sizes": outcome.partition.sizes(m),
        "global_utility": aggregate_utility(&problem, &outcome.partition),
        "suboptimality_bound": suboptimality_bound(&problem, &outcome.partition),
        "nash_stable": outcome.nash_stable,
        "agreed": outcome.agreed,
        "n_agents": n,
        "n_tasks": m,
        "utility": args.utility.name(),
        "seed": args.seed,
        "max_rounds": max_rounds,
        "wall_time_s": wall_time_s,
    }))
}
