//! The paper's claims about GRAPE clustering (Section II-C), stated as tests: Algorithm 1 reaches
//! an agreed Nash-stable partition (Definition 1) on any connected graph, Theorem 1's bound
//! brackets the true suboptimality, eq. (3) shares leaders in proportion to importance, and the
//! same code reproduces the original GRAPE demo (Jang et al. 2018, Fig. 7 data in
//! `deploy/data/grape-demo/`) under that demo's logarithmic reward.

use std::path::PathBuf;

use corral_agent::grape::{
    ClusteringProblem, LeaderWeights, Partition, UtilityModel, aggregate_utility,
    brute_force_optimum, is_nash_stable, run_synchronous, suboptimality_bound, suboptimality_loss,
};
use serde_json::Value;

/// Enough rounds for every instance here: each round either some leader moves (finitely many
/// moves under SPAO, Assumption 1) or the winning header spreads one hop.
const MAX_ROUNDS: usize = 1_000_000;

/// A splitmix64 stream, so every instance is a pure function of its seed.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    fn point(&mut self, lo: f64, hi: f64) -> [f64; 2] {
        [self.range(lo, hi), self.range(lo, hi)]
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn line_graph(n: usize) -> Vec<Vec<usize>> {
    (0..n)
        .map(|i| {
            (i.saturating_sub(1)..(i + 2).min(n))
                .filter(|&j| j != i)
                .collect()
        })
        .collect()
}

fn complete_graph(n: usize) -> Vec<Vec<usize>> {
    (0..n)
        .map(|i| (0..n).filter(|&j| j != i).collect())
        .collect()
}

/// The disk graph of `points` with `radius`, then made connected by repeatedly adding the
/// shortest edge from the component of point 0 to a point outside it.
fn connected_geometric_graph(points: &[[f64; 2]], radius: f64) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut adj: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| j != i && dist(points[i], points[j]) <= radius)
                .collect()
        })
        .collect();
    loop {
        let mut reached = vec![false; n];
        let mut stack = vec![0];
        while let Some(i) = stack.pop() {
            if !std::mem::replace(&mut reached[i], true) {
                stack.extend(adj[i].iter().copied().filter(|&j| !reached[j]));
            }
        }
        let shortest = (0..n)
            .filter(|&a| reached[a])
            .flat_map(|a| (0..n).filter(|&b| !reached[b]).map(move |b| (a, b)))
            .min_by(|x, y| {
                dist(points[x.0], points[x.1]).total_cmp(&dist(points[y.0], points[y.1]))
            });
        let Some((a, b)) = shortest else { return adj };
        adj[a].push(b);
        adj[b].push(a);
    }
}

fn eq3_weights(rng: &mut Rng, n: usize, reward: (f64, f64), distance: (f64, f64)) -> UtilityModel {
    let weights = (0..n)
        .map(|_| LeaderWeights {
            reward: rng.range(reward.0, reward.1),
            distance: rng.range(distance.0, distance.1),
        })
        .collect();
    UtilityModel::Eq3 { weights }
}

#[test]
fn grape_reaches_an_agreed_nash_stable_partition_on_random_instances() {
    let shapes = [
        (2, 1),
        (5, 2),
        (12, 3),
        (30, 4),
        (60, 5),
        (120, 3),
        (200, 5),
        (320, 5),
    ];
    let mut instances = 0;
    for (index, &(n, p)) in shapes.iter().cycle().take(56).enumerate() {
        let seed = 1_000 + index as u64;
        let mut rng = Rng(seed);
        let leaders: Vec<[f64; 2]> = (0..n).map(|_| rng.point(0.0, 300.0)).collect();
        let targets: Vec<[f64; 2]> = (0..p).map(|_| rng.point(-100.0, 400.0)).collect();
        let demo_reward = index % 3 == 2;
        let (importance, utility) = if demo_reward {
            let mean = 1000.0 * n as f64 / p as f64;
            (
                (0..p).map(|_| rng.range(mean, 2.0 * mean)).collect(),
                UtilityModel::GrapeLog,
            )
        } else {
            let importance = (0..p).map(|_| rng.range(100.0, 3_000.0)).collect();
            (importance, eq3_weights(&mut rng, n, (0.5, 2.0), (0.5, 2.0)))
        };
        let problem = ClusteringProblem {
            leaders,
            targets,
            importance,
            utility,
        };
        // Half the instances on a disk graph of mean degree about 6, half on a line (diameter n-1).
        let (graph, kind) = if index % 2 == 0 {
            let radius = (6.0 * 300.0 * 300.0 / (std::f64::consts::PI * n as f64)).sqrt();
            (
                connected_geometric_graph(&problem.leaders, radius),
                "geometric",
            )
        } else {
            (line_graph(n), "line")
        };
        let outcome = run_synchronous(&problem, &graph, seed, MAX_ROUNDS).expect("valid instance");
        println!(
            "instance {index}: {n} leaders x {p} targets, {kind} graph, {}: {} rounds, max evolution {}",
            if demo_reward { "demo reward" } else { "eq. 3" },
            outcome.rounds,
            outcome.max_evolution
        );
        assert!(
            outcome.agreed,
            "instance {index}: the leaders did not agree"
        );
        assert!(
            outcome.nash_stable,
            "instance {index}: the agreed partition is not Nash stable"
        );
        assert!(outcome.rounds < MAX_ROUNDS);
        instances += 1;
    }
    assert!(instances >= 50);
}

/// Every partition of `n` leaders over `p` targets (every leader assigned), in odometer order.
fn all_partitions(n: usize, p: usize) -> impl Iterator<Item = Partition> {
    let total = (p as u64).pow(n as u32);
    (0..total).map(move |mut code| {
        let entries: Vec<u16> = (0..n)
            .map(|_| {
                let digit = (code % p as u64) as u16;
                code /= p as u64;
                digit
            })
            .collect();
        Partition::from_slice(&entries, p).expect("digits are below p")
    })
}

#[test]
fn theorem1_bound_brackets_the_true_suboptimality() {
    // Ratios are quotients of sums of the same utility values, so rounding moves them by a few
    // ulps at most; 1e-12 absorbs that and nothing else.
    const SLACK: f64 = 1e-12;
    let (n, p) = (8, 3);
    let mut worst_nash_ratio = f64::INFINITY;
    for instance in 0..24u64 {
        let mut rng = Rng(77 + instance);
        // Positions in [0, 10]^2 (d <= 10 sqrt 2), w_r in [1, 2], w_d in [0.5, 1], and
        // r_k >= 9 d_max: then w_r r_k / |V_k| >= 9/8 d_max > w_d d_ik for every cluster size up
        // to 8, so every utility, hence every J and J*, is positive and the ratios are defined.
        let d_max = 10.0 * std::f64::consts::SQRT_2;
        let leaders = (0..n).map(|_| rng.point(0.0, 10.0)).collect();
        let targets = (0..p).map(|_| rng.point(0.0, 10.0)).collect();
        let importance = (0..p).map(|_| rng.range(9.0, 18.0) * d_max).collect();
        let utility = eq3_weights(&mut rng, n, (1.0, 2.0), (0.5, 1.0));
        let problem = ClusteringProblem {
            leaders,
            targets,
            importance,
            utility,
        };

        let (optimum, j_star) = brute_force_optimum(&problem).expect("3^8 partitions");
        assert!(j_star > 0.0);
        assert_eq!(aggregate_utility(&problem, &optimum), j_star);
        let graph = if instance % 2 == 0 {
            line_graph(n)
        } else {
            complete_graph(n)
        };
        let outcome = run_synchronous(&problem, &graph, instance, MAX_ROUNDS).expect("valid");
        assert!(outcome.agreed && outcome.nash_stable);

        // GRAPE's partition, and every other Nash-stable partition: bound <= J/J* <= 1.
        let mut nash = 0;
        for partition in all_partitions(n, p) {
            let j = aggregate_utility(&problem, &partition);
            assert!(j <= j_star, "J* is not the maximum: {j} > {j_star}");
            if is_nash_stable(&problem, &partition) {
                nash += 1;
                let ratio = j / j_star;
                let bound = suboptimality_bound(&problem, &partition).expect("J > 0");
                assert!(
                    bound <= ratio + SLACK && ratio <= 1.0 + SLACK,
                    "{bound} vs {ratio}"
                );
                worst_nash_ratio = worst_nash_ratio.min(ratio);
            }
        }
        let j_hat = aggregate_utility(&problem, &outcome.partition);
        let bound = suboptimality_bound(&problem, &outcome.partition).expect("J > 0");
        println!(
            "instance {instance}: J^/J* = {:.6}, bound {bound:.6}, {nash} Nash-stable partitions",
            j_hat / j_star
        );
        assert!(nash >= 1);
        assert!(bound <= j_hat / j_star + SLACK && j_hat <= j_star * (1.0 + SLACK));
    }
    println!("lowest J/J* over all Nash-stable partitions: {worst_nash_ratio:.6}");
}

#[test]
fn equal_distances_give_cluster_sizes_proportional_to_importance() {
    // With every d_ik equal (leaders at the centre of a circle of targets) and equal weights,
    // eq. (3) makes leader i in cluster k stay iff r_k / n_k >= r_l / (n_l + 1) for every l.
    // With importances proportional to (1, 2, 3) and 12 leaders, n = (2, 4, 6) gives r_k / n_k
    // = 1/2 for all k against at most 3/7 elsewhere, and it is the only solution: any other
    // split has some n_k > 2 r_k, so r_k / n_k < 1/2, while the cluster l with n_l < 2 r_l
    // offers r_l / (n_l + 1) >= 1/2. The margin (1/2 - 3/7) * 30 is far above the rounding in
    // the computed distances, which are equal only to within a few ulps.
    for (ratios, n, expected) in [
        (vec![1.0, 2.0, 3.0], 12, vec![2, 4, 6]),
        (vec![2.0, 3.0, 5.0], 20, vec![4, 6, 10]),
    ] {
        let p = ratios.len();
        let targets = (0..p)
            .map(|k| {
                let angle = std::f64::consts::TAU * k as f64 / p as f64;
                [10.0 * angle.cos(), 10.0 * angle.sin()]
            })
            .collect();
        let problem = ClusteringProblem {
            leaders: vec![[0.0, 0.0]; n],
            targets,
            importance: ratios.iter().map(|r| 30.0 * r).collect(),
            utility: UtilityModel::eq3_uniform(n, LeaderWeights::UNIT),
        };
        for (graph, seed) in [(complete_graph(n), 5), (line_graph(n), 6)] {
            let outcome = run_synchronous(&problem, &graph, seed, MAX_ROUNDS).expect("valid");
            assert!(outcome.agreed && outcome.nash_stable);
            assert_eq!(outcome.partition.sizes(p), expected);
        }
    }
}

/// One deployment of the GRAPE demo (Fig. 7): the problem under the demo's reward, the demo's
/// final partition, its communication graph, and the whole file for the reported numbers.
struct Demo {
    problem: ClusteringProblem,
    partition: Partition,
    graph: Vec<Vec<usize>>,
    json: Value,
}

fn number(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

fn pair(v: &Value) -> [f64; 2] {
    [number(&v[0]), number(&v[1])]
}

fn load_demo(name: &str) -> Demo {
    let path: PathBuf = [
        env!("CARGO_MANIFEST_DIR"),
        "..",
        "deploy",
        "data",
        "grape-demo",
        name,
    ]
    .iter()
    .collect();
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: Value = serde_json::from_str(&text).expect("the demo file is JSON");
    let leaders: Vec<[f64; 2]> = json["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .map(pair)
        .collect();
    let tasks = json["tasks"].as_array().expect("tasks");
    let problem = ClusteringProblem {
        targets: tasks.iter().map(|t| pair(&t["pos"])).collect(),
        importance: tasks.iter().map(|t| number(&t["demand"])).collect(),
        leaders,
        utility: UtilityModel::GrapeLog,
    };
    problem.validate().expect("a valid problem");
    let entries: Vec<u16> = json["result"]["partition"]
        .as_array()
        .expect("partition")
        .iter()
        .map(|e| match e.as_i64().expect("an index") {
            -1 => Partition::VOID,
            k => u16::try_from(k).expect("a task index"),
        })
        .collect();
    let partition = Partition::from_slice(&entries, problem.n_targets()).expect("tasks in range");
    let mut graph = vec![Vec::new(); problem.n_leaders()];
    for edge in json["adjacency"]["edges"].as_array().expect("edges") {
        let (a, b) = (
            edge[0].as_u64().expect("id") as usize,
            edge[1].as_u64().expect("id") as usize,
        );
        graph[a].push(b);
        graph[b].push(a);
    }
    Demo {
        problem,
        partition,
        graph,
        json,
    }
}

fn assert_relative(ours: f64, theirs: f64, what: &str) {
    // The demo's numbers are sums of the same ~10^3-sized terms in another order (MATLAB), so
    // they agree to ~1e-13 relative; 1e-9 leaves room for that and catches any formula change.
    assert!(
        (ours - theirs).abs() <= 1e-9 * theirs.abs(),
        "{what}: ours {ours}, demo {theirs}"
    );
}

#[test]
fn the_demo_partitions_are_nash_stable_and_their_bounds_are_reproduced() {
    for name in ["circle.json", "skewed.json", "square.json"] {
        let demo = load_demo(name);
        let result = &demo.json["result"];
        let (problem, partition) = (&demo.problem, &demo.partition);
        assert!(
            is_nash_stable(problem, partition),
            "{name}: the demo's partition is not stable"
        );
        let sizes: Vec<usize> = result["coalition_sizes"]
            .as_array()
            .expect("sizes")
            .iter()
            .map(|s| s.as_u64().expect("a size") as usize)
            .collect();
        assert_eq!(partition.sizes(problem.n_targets()), sizes);
        let j = aggregate_utility(problem, partition);
        assert_relative(j, number(&result["global_utility"]), "J");
        assert_relative(
            suboptimality_loss(problem, partition),
            number(&result["loss_theorem3"]),
            "loss",
        );
        let bound = suboptimality_bound(problem, partition).expect("J > 0");
        assert_relative(
            bound,
            number(&result["min_guaranteed_suboptimality_bound"]),
            "bound",
        );
        println!("{name}: demo partition J = {j:.6}, bound {bound:.6}");
    }
}

#[test]
fn grape_on_the_demo_circle_reaches_an_agreed_nash_stable_partition() {
    let demo = load_demo("circle.json");
    let problem = &demo.problem;
    let outcome = run_synchronous(problem, &demo.graph, 2018, MAX_ROUNDS).expect("valid run");
    assert!(outcome.agreed, "the leaders did not agree");
    assert!(
        outcome.nash_stable,
        "the agreed partition is not Nash stable"
    );
    let j = aggregate_utility(problem, &outcome.partition);
    let bound = suboptimality_bound(problem, &outcome.partition).expect("J > 0");
    println!(
        "circle, ours: {} rounds, max evolution {}, sizes {:?}, J = {j:.3}, bound {bound:.6}",
        outcome.rounds,
        outcome.max_evolution,
        outcome.partition.sizes(problem.n_targets())
    );
    println!(
        "circle, demo: {} rounds, max evolution {}, sizes {}, J = {:.3}, bound {:.6}",
        demo.json["result"]["rounds"],
        demo.json["result"]["max_evolution_number"],
        demo.json["result"]["coalition_sizes"],
        number(&demo.json["result"]["global_utility"]),
        number(&demo.json["result"]["min_guaranteed_suboptimality_bound"])
    );
    assert!(bound > 0.0 && bound <= 1.0);
}
