//! Cluster formation tracking of the leaders, eqs. (15)–(19): Lemma 2 on the graphs the error
//! (15) induces, and Theorem 2's claim that the adaptive protocol (18) drives every leader to its
//! slot around a static or moving target, with an adaptive gain that only grows.

mod common;
mod linear_blocks;

use common::{DT, SplitMix, euler_step};
use corral_agent::formation::{FormationShape, slot_index};
use corral_agent::gains::Gains;
use corral_agent::laws::{AdaptiveCoupling, formation_error, formation_tracking_control};
use corral_agent::target_motion::{TargetBehaviour, TargetMotion};
use linear_blocks::linear_blocks;
use nalgebra::{DMatrix, Vector2};

/// Who leader i hears: the leaders of its cluster in `hears[i]` (ascending) and, if
/// `hears_target[i]`, its cluster's target `target_of[i]`.
struct LeaderGraph {
    hears: Vec<Vec<usize>>,
    hears_target: Vec<bool>,
    target_of: Vec<usize>,
}

impl LeaderGraph {
    /// One cluster of `n` leaders with target 0: all hear each other and the target.
    fn complete(n: usize) -> Self {
        LeaderGraph {
            hears: (0..n)
                .map(|i| (0..n).filter(|&j| j != i).collect())
                .collect(),
            hears_target: vec![true; n],
            target_of: vec![0; n],
        }
    }

    /// One cluster of `n` leaders with target 0 on a line 0 – 1 – … – n−1 (both ways), where only
    /// leader 0 hears the target: the sparsest graph Assumption 3 allows.
    fn line(n: usize) -> Self {
        LeaderGraph {
            hears: (0..n)
                .map(|i| (0..n).filter(|&j| j.abs_diff(i) == 1).collect())
                .collect(),
            hears_target: (0..n).map(|i| i == 0).collect(),
            target_of: vec![0; n],
        }
    }

    /// `sizes[k]` leaders for each target k, numbered cluster by cluster. Each cluster is a
    /// random directed graph with a spanning tree rooted at the target (Assumption 3): leader m
    /// hears an earlier leader of its cluster, the first hears the target, and random extra
    /// hearing edges (leader–leader and leader–target) are added.
    fn random_clusters(rng: &mut SplitMix, sizes: &[usize]) -> Self {
        let mut g = LeaderGraph {
            hears: vec![],
            hears_target: vec![],
            target_of: vec![],
        };
        for (k, &n) in sizes.iter().enumerate() {
            let first = g.hears.len();
            for m in 0..n {
                let mut hears = vec![];
                if m > 0 {
                    hears.push(first + (rng.next_u64() % m as u64) as usize);
                }
                for j in first..first + n {
                    if j != first + m && rng.uniform(0.0, 1.0) < 0.3 {
                        hears.push(j);
                    }
                }
                hears.sort_unstable();
                hears.dedup();
                g.hears.push(hears);
                g.hears_target.push(m == 0 || rng.uniform(0.0, 1.0) < 0.3);
                g.target_of.push(k);
            }
        }
        g
    }

    /// L_ll and L_lt of the graph, read off `formation_error` itself: ξ (x components) is linear
    /// in (z_L, x_T), ξ = L_ll z_L + L_lt x_T, so unit inputs give the columns one at a time.
    fn laplacian_blocks(&self, targets: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        linear_blocks(self.hears.len(), targets, |z_l, x_t| self.errors(z_l, x_t))
    }

    /// ξ_i of eq. (15) for every leader, from z_j = x_j − h_j and the targets' positions.
    fn errors(&self, z: &[Vector2<f64>], targets: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
        (0..z.len())
            .map(|i| {
                let target = self.hears_target[i].then(|| targets[self.target_of[i]]);
                formation_error(z[i], self.hears[i].iter().map(|&j| z[j]), target)
            })
            .collect()
    }
}

/// The maximum-row-sum norm ‖A‖_∞.
fn inf_norm(a: &DMatrix<f64>) -> f64 {
    a.row_iter().map(|r| r.abs().sum()).fold(0.0, f64::max)
}

#[test]
fn lemma2_cluster_graph_gives_minus_block_ones() {
    let mut rng = SplitMix(0x1e44a2);
    for _ in 0..25 {
        let sizes: Vec<usize> = (0..3).map(|_| 1 + (rng.next_u64() % 5) as usize).collect();
        let g = LeaderGraph::random_clusters(&mut rng, &sizes);
        let (m, p) = (g.hears.len(), sizes.len());
        let (l_ll, l_lt) = g.laplacian_blocks(p);
        let ones = DMatrix::from_fn(m, p, |i, k| if g.target_of[i] == k { 1.0 } else { 0.0 });
        let inv = l_ll
            .clone()
            .try_inverse()
            .expect("Assumption 3 makes L_ll non-singular");
        // L_ll has small integer entries and at most 15 rows; its LU inverse is exact to a few
        // ulps times its condition number (< 1e3 here), far below 1e-9.
        let product = &inv * &l_lt;
        assert!(
            (product + &ones).amax() < 1e-9,
            "sizes {sizes:?}\nL_ll = {l_ll}L_lt = {l_lt}"
        );
    }
}

/// Outcome of one simulated run of the CFT protocol.
struct Run {
    /// max_i ‖ξ_i(t)‖ at every step.
    xi: Vec<f64>,
    /// max_i ‖x_i − (x_k + h_i)‖ at every step: the distance of the worst leader to its slot.
    slot_error: Vec<f64>,
    /// c_i(t) of every leader at every step.
    coupling: Vec<Vec<f64>>,
}

/// Simulates one cluster under eq. (18) with the default gains for `seconds`, leaders starting
/// at random in [−5, 5]², the target starting at (1, −2) and moving by `target`. Slots come from
/// `slot_index` over member ids that are not simply 0..n.
fn run_cft(
    graph: &LeaderGraph,
    shape: &FormationShape,
    target: TargetBehaviour,
    seconds: f64,
) -> Run {
    let gains = Gains::default();
    gains.validate().expect("default gains satisfy Theorem 2");
    let n = graph.hears.len();
    let ids: Vec<u32> = (0..n as u32).map(|i| 10 + 3 * i).collect();
    let slots: Vec<usize> = ids
        .iter()
        .map(|&id| slot_index(id, &ids).expect("member"))
        .collect();
    let mut rng = SplitMix(0xcf7 + n as u64);
    let mut x: Vec<Vector2<f64>> = (0..n).map(|_| rng.point(-5.0, 5.0)).collect();
    let mut x_t = Vector2::new(1.0, -2.0);
    let mut motion = TargetMotion::new(target);
    let mut c = vec![AdaptiveCoupling::new(gains.initial_coupling); n];
    let mut run = Run {
        xi: vec![],
        slot_error: vec![],
        coupling: vec![],
    };
    let worst = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0, f64::max);
    for step in 0..(seconds / DT) as usize {
        let t = step as f64 * DT;
        let slot: Vec<_> = slots
            .iter()
            .map(|&s| shape.slot(s, n, t).expect("valid slot"))
            .collect();
        let z: Vec<_> = (0..n).map(|i| x[i] - slot[i].h).collect();
        let xi = graph.errors(&z, &[x_t]);
        run.xi.push(worst(&mut xi.iter().map(|e| e.norm())));
        run.slot_error
            .push(worst(&mut z.iter().map(|z| (z - x_t).norm())));
        run.coupling
            .push(c.iter().map(AdaptiveCoupling::value).collect());
        let u: Vec<_> = (0..n)
            .map(|i| formation_tracking_control(xi[i], c[i].value(), &gains, slot[i].dh))
            .collect();
        for (c, xi) in c.iter_mut().zip(&xi) {
            c.advance(*xi, gains.q, DT);
        }
        euler_step(&mut x, &u);
        x_t += motion.velocity(x_t, DT) * DT;
    }
    run
}

/// Checks that a run of `graph` settled: over the last 10 s every ‖ξ_i‖ and every leader's
/// distance to its slot x_k + h_i stay within what forward Euler allows.
///
/// Tolerances. In continuous time Theorem 2 gives ξ → 0. Under forward Euler the discontinuous
/// term −μ f(ξ_i) makes each leader chatter by μ dt per step about its slot, and one step of all
/// leaders changes ξ_i by up to ‖L_ll‖_∞ μ dt; with a moving target the chatter is biased against
/// the motion. So ‖ξ_i‖ is held to b = 2 ‖L_ll‖_∞ μ dt (the factor 2 covers the linear part's
/// and the target's own steps). Lemma 2 turns that into positions: x_i − h_i − x_k =
/// (L_ll⁻¹ ξ)_i, hence a slot error of at most ‖L_ll⁻¹‖_∞ b. For the complete graph that is 6.6 cm;
/// for the line, whose far end sees the target only through five other leaders, ‖L_ll⁻¹‖_∞ = 21
/// and the bound is 0.5 m (measured: 7 cm with the target moving, 2 mm static). The start is at
/// least 100 times worse than b, so a run that does not converge cannot pass.
fn assert_settled(graph: &LeaderGraph, run: &Run, what: &str) {
    let (l_ll, _) = graph.laplacian_blocks(1);
    let inv = l_ll
        .clone()
        .try_inverse()
        .expect("Assumption 3 makes L_ll non-singular");
    let mu_dt = Gains::default().mu * DT;
    let xi_tol = 2.0 * inf_norm(&l_ll) * mu_dt;
    let slot_tol = inf_norm(&inv) * xi_tol;
    let from = run.xi.len() - (10.0 / DT) as usize;
    let xi = run.xi[from..].iter().fold(0.0, |a: f64, &b| a.max(b));
    let slot = run.slot_error[from..]
        .iter()
        .fold(0.0, |a: f64, &b| a.max(b));
    println!(
        "{what}: max ‖ξ_i‖ {:.2} -> {xi:.4} (tol {xi_tol:.3}), slot error {:.2} -> {slot:.4} m (tol {slot_tol:.3})",
        run.xi[0], run.slot_error[0]
    );
    assert!(
        run.xi[0] > 100.0 * xi_tol,
        "{what}: the run must start far from the formation"
    );
    assert!(
        xi < xi_tol,
        "{what}: max ‖ξ_i‖ {xi} over the last 10 s, tolerance {xi_tol}"
    );
    assert!(
        slot < slot_tol,
        "{what}: slot error {slot} m over the last 10 s, tolerance {slot_tol}"
    );
}

fn hexagon() -> FormationShape {
    FormationShape::Polygon {
        radius: 1.5,
        phase: 0.0,
        rotation_rate: 0.0,
        radius_rate: 0.0,
    }
}

/// The two graphs of Assumption 3 the convergence tests use: every leader hears every other and
/// the target; and a line where only one end hears the target.
fn graphs() -> [(&'static str, LeaderGraph); 2] {
    [
        ("complete", LeaderGraph::complete(6)),
        ("line", LeaderGraph::line(6)),
    ]
}

#[test]
fn leaders_converge_to_the_polygon_around_a_static_target() {
    for (name, graph) in graphs() {
        let run = run_cft(&graph, &hexagon(), TargetBehaviour::Static {}, 40.0);
        assert_settled(&graph, &run, name);
    }
}

#[test]
fn leaders_converge_to_the_polygon_around_a_moving_target() {
    // The target circles at σ, the bound μ > σ is built for; the hexagon also turns, so ḣ_i of
    // eq. (18) is exercised.
    let gains = Gains::default();
    let speed = gains.target_speed_bound;
    let circle = TargetBehaviour::Circle {
        center: [1.0, 0.0],
        radius: 2.0,
        speed,
    };
    circle
        .validate(gains.target_speed_bound)
        .expect("‖u_T‖ ≤ σ");
    let turning = FormationShape::Polygon {
        radius: 1.5,
        phase: 0.3,
        rotation_rate: 0.1,
        radius_rate: 0.0,
    };
    for (name, graph) in graphs() {
        let run = run_cft(&graph, &turning, circle.clone(), 40.0);
        assert_settled(&graph, &run, name);
    }
}

#[test]
fn coupling_gain_never_decreases() {
    let run = run_cft(
        &LeaderGraph::line(6),
        &hexagon(),
        TargetBehaviour::Static {},
        20.0,
    );
    for w in run.coupling.windows(2) {
        assert!(
            w[0].iter().zip(&w[1]).all(|(a, b)| b >= a),
            "{:?} -> {:?}",
            w[0],
            w[1]
        );
    }
    let (first, last) = (
        &run.coupling[0],
        run.coupling.last().expect("a run has steps"),
    );
    assert!(
        first.iter().zip(last).all(|(a, b)| b > a),
        "ξ ≠ 0 at the start, so every c_i grows"
    );
    println!("c_i(0) = {first:?}, c_i(20 s) = {last:?}");
}
