//! Cluster formation tracking of the leaders, eqs. (15)–(19): Lemma 2 on the graphs the error
//! (15) induces, and Theorem 2's claim that the adaptive protocol (18) drives every leader to its
//! slot around a static or moving target, with an adaptive gain that only grows; stepped at dt
//! both literally and bounded (`corral_agent::discrete`), where only the bounded step settles
//! without chattering and keeps dt g_i w_i ≤ 1/2.

mod chatter;
mod common;
mod linear_blocks;

use chatter::reversals;
use common::{ACTUATOR_LIMIT, DT, SplitMix, euler_step};
use corral_agent::discrete::{Discretization, STEP_SHARE, StepBound};
use corral_agent::formation::{FormationShape, slot_index};
use corral_agent::gains::Gains;
use corral_agent::laws::{AdaptiveCoupling, ErrorRow, formation_error, formation_tracking_control};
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
    /// One cluster of `n` leaders with target 0: all hear each other and the target (the setting
    /// of Figs. 8 and 10 with n = 10).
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
        linear_blocks(self.hears.len(), targets, |z_l, x_t| {
            self.errors(z_l, x_t).iter().map(|r| r.error).collect()
        })
    }

    /// ξ_i of eq. (15) for every leader, from z_j = x_j − h_j and the targets' positions.
    fn errors(&self, z: &[Vector2<f64>], targets: &[Vector2<f64>]) -> Vec<ErrorRow> {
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
    /// max_i dt g_i w_i at every step: the share of one explicit step the law applied.
    step_share: Vec<f64>,
    /// max_i ‖u_i‖ (saturated) at every step.
    speed: Vec<f64>,
    /// Direction reversals (u_i(t) · u_i(t − dt) < 0) of all leaders at every step.
    reversals: Vec<usize>,
}

impl Run {
    /// The largest value of `series` over the last `seconds` of the run.
    fn max_over_last(series: &[f64], seconds: f64) -> f64 {
        let from = series.len() - (seconds / DT) as usize;
        series[from..].iter().fold(0.0, |a: f64, &b| a.max(b))
    }

    /// Reversals per leader and second over the last `seconds`.
    fn reversal_rate(&self, seconds: f64, leaders: usize) -> f64 {
        let from = self.reversals.len() - (seconds / DT) as usize;
        self.reversals[from..].iter().sum::<usize>() as f64 / seconds / leaders as f64
    }
}

/// Simulates one cluster under eq. (18) with `gains` for `seconds`, leaders starting at random
/// in [−half, half]², the target starting at (1, −2) and moving by `target`. Slots come from
/// `slot_index` over member ids that are not simply 0..n.
fn run_cft(
    graph: &LeaderGraph,
    shape: &FormationShape,
    target: TargetBehaviour,
    (gains, half, seconds): (&Gains, f64, f64),
) -> Run {
    gains.validate().expect("the gains satisfy Theorem 2");
    let n = graph.hears.len();
    let ids: Vec<u32> = (0..n as u32).map(|i| 10 + 3 * i).collect();
    let slots: Vec<usize> = ids
        .iter()
        .map(|&id| slot_index(id, &ids).expect("member"))
        .collect();
    let mut rng = SplitMix(0xcf7 + n as u64);
    let mut x: Vec<Vector2<f64>> = (0..n).map(|_| rng.point(-half, half)).collect();
    let mut x_t = Vector2::new(1.0, -2.0);
    let mut motion = TargetMotion::new(target);
    let mut c = vec![AdaptiveCoupling::new(gains.initial_coupling); n];
    let mut run = Run {
        xi: vec![],
        slot_error: vec![],
        coupling: vec![],
        step_share: vec![],
        speed: vec![],
        reversals: vec![],
    };
    let mut last_u = vec![Vector2::zeros(); n];
    let worst = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0, f64::max);
    for step in 0..(seconds / DT) as usize {
        let t = step as f64 * DT;
        let slot: Vec<_> = slots
            .iter()
            .map(|&s| shape.slot(s, n, t).expect("valid slot"))
            .collect();
        let z: Vec<_> = (0..n).map(|i| x[i] - slot[i].h).collect();
        let xi = graph.errors(&z, &[x_t]);
        run.xi.push(worst(&mut xi.iter().map(|e| e.error.norm())));
        run.slot_error
            .push(worst(&mut z.iter().map(|z| (z - x_t).norm())));
        run.coupling
            .push(c.iter().map(AdaptiveCoupling::value).collect());
        let laws: Vec<_> = (0..n)
            .map(|i| formation_tracking_control(xi[i], c[i].value(), gains, slot[i].dh, DT))
            .collect();
        run.step_share
            .push(worst(&mut (0..n).map(|i| DT * laws[i].gain * xi[i].weight)));
        let u: Vec<_> = laws.iter().map(|l| l.u).collect();
        for (c, xi) in c.iter_mut().zip(&xi) {
            c.advance(*xi, gains, DT);
        }
        let applied = euler_step(&mut x, &u);
        run.speed.push(worst(&mut applied.iter().map(|u| u.norm())));
        run.reversals.push(reversals(&last_u, &applied));
        last_u = applied;
        x_t += motion.velocity(x_t, DT) * DT;
    }
    run
}

/// ‖L_ll‖_∞ and ‖L_ll⁻¹‖_∞ of `graph` with one target.
fn norms(graph: &LeaderGraph) -> (f64, f64) {
    let (l_ll, _) = graph.laplacian_blocks(1);
    let inv = l_ll
        .clone()
        .try_inverse()
        .expect("Assumption 3 makes L_ll non-singular");
    (inf_norm(&l_ll), inf_norm(&inv))
}

/// Where ‖ξ_i‖ must end under the literal step: the discontinuous term −μ f(ξ_i) makes each
/// leader chatter by μ dt per step about its slot, and one step of all leaders changes ξ_i by
/// up to ‖L_ll‖_∞ μ dt; with a moving target the chatter is biased against the motion. So
/// ‖ξ_i‖ is held to 2 ‖L_ll‖_∞ μ dt (the factor 2 covers the linear part's and the target's own
/// steps).
fn literal_xi_bound(graph: &LeaderGraph, gains: &Gains) -> f64 {
    2.0 * norms(graph).0 * gains.mu * DT
}

/// Where ‖ξ_i‖ must end under the bounded step (docs/discrete-time.md): near the formation
/// the law is linear with the gain γ_i of the step's budget, so following a target at speed
/// ≤ σ takes ‖ξ_i‖ ≤ σ / γ_i; one step of the target (σ dt, felt through up to ‖L_ll‖_∞
/// terms) is added for the sampling.
fn bounded_xi_bound(graph: &LeaderGraph, speed: f64) -> f64 {
    let smallest = (0..graph.hears.len())
        .map(|i| graph.hears[i].len() + usize::from(graph.hears_target[i]))
        .map(|w| StepBound::new(DT, w as f64).budget)
        .fold(f64::INFINITY, f64::min);
    speed / smallest + norms(graph).0 * speed * DT
}

/// Checks that a run of `graph` settled: over the last 10 s every ‖ξ_i‖ stays below `xi_tol`
/// and, by Lemma 2 (x_i − h_i − x_k = (L_ll⁻¹ ξ)_i), every leader's distance to its slot x_k + h_i
/// below ‖L_ll⁻¹‖_∞ `xi_tol`. The start is at least 100 times worse, so a run that does not
/// converge cannot pass.
fn assert_settled(graph: &LeaderGraph, run: &Run, xi_tol: f64, what: &str) {
    let slot_tol = norms(graph).1 * xi_tol;
    let xi = Run::max_over_last(&run.xi, 10.0);
    let slot = Run::max_over_last(&run.slot_error, 10.0);
    println!(
        "{what}: max ‖ξ_i‖ {:.2} -> {xi:.2e} (tol {xi_tol:.3}), slot error {:.2} -> {slot:.2e} m (tol {slot_tol:.3})",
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

/// Checks the bounded step's promises over a whole run: dt g_i w_i ≤ 1/2 at every step, and
/// once settled (the last 10 s) no direction reversal and an input well below the actuator
/// limit (at most the target's and the formation's own speed, `speed`, plus 10 %).
fn assert_smooth(run: &Run, speed: f64, what: &str) {
    let share = run.step_share.iter().fold(0.0, |a: f64, &b| a.max(b));
    assert!(share <= STEP_SHARE + 1e-9, "{what}: dt g w reached {share}");
    let reversals = run.reversal_rate(10.0, run.coupling[0].len());
    let top = Run::max_over_last(&run.speed, 10.0);
    println!("{what}: dt g w ≤ {share:.3}, {reversals} reversals/s, |u| ≤ {top:.3} m/s");
    assert_eq!(reversals, 0.0, "{what}: the inputs reverse once settled");
    assert!(
        top <= 1.1 * speed + 1e-6,
        "{what}: |u| {top} m/s once settled"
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

fn literal() -> Gains {
    Gains {
        discretization: Discretization::Literal,
        ..Gains::default()
    }
}

#[test]
fn leaders_converge_to_the_polygon_around_a_static_target() {
    let bounded = Gains::default();
    for (name, graph) in graphs() {
        let run = run_cft(
            &graph,
            &hexagon(),
            TargetBehaviour::Static {},
            (&literal(), 5.0, 40.0),
        );
        assert_settled(&graph, &run, literal_xi_bound(&graph, &literal()), name);
        let run = run_cft(
            &graph,
            &hexagon(),
            TargetBehaviour::Static {},
            (&bounded, 5.0, 40.0),
        );
        assert_settled(&graph, &run, bounded_xi_bound(&graph, 0.0) + 1e-6, name);
        assert_smooth(&run, 0.0, name);
    }
}

#[test]
fn leaders_converge_to_the_polygon_around_a_moving_target() {
    // The target circles at σ, the bound μ > σ is built for; the hexagon also turns, so ḣ_i of
    // eq. (18) is exercised.
    let bounded = Gains::default();
    let speed = bounded.target_speed_bound;
    let circle = TargetBehaviour::Circle {
        center: [1.0, 0.0],
        radius: 2.0,
        speed,
    };
    circle.validate(speed).expect("‖u_T‖ ≤ σ");
    let turning = FormationShape::Polygon {
        radius: 1.5,
        phase: 0.3,
        rotation_rate: 0.1,
        radius_rate: 0.0,
    };
    // A slot moves at the target's speed plus the turn's (0.1 rad/s at 1.5 m).
    let slot_speed = speed + 0.1 * 1.5;
    for (name, graph) in graphs() {
        let run = run_cft(&graph, &turning, circle.clone(), (&literal(), 5.0, 40.0));
        assert_settled(&graph, &run, literal_xi_bound(&graph, &literal()), name);
        let run = run_cft(&graph, &turning, circle.clone(), (&bounded, 5.0, 40.0));
        assert_settled(&graph, &run, bounded_xi_bound(&graph, speed), name);
        assert_smooth(&run, slot_speed, name);
    }
}

#[test]
fn literal_step_of_ten_leaders_ends_in_a_limit_cycle_the_bounded_one_does_not() {
    // Figs. 8 and 10: ten leaders of one complete cluster, starting in [−9, 9]². ξ_i sums ten
    // terms, so ċ_i = Q ξ_iᵀξ_i is large during the approach and the literal c_i |k| dt w_i ends
    // far above 2, where forward Euler is unstable and only the actuator limit holds the robots:
    // bang-bang about the slot.
    let graph = LeaderGraph::complete(10);
    let run = run_cft(
        &graph,
        &hexagon(),
        TargetBehaviour::Static {},
        (&literal(), 9.0, 60.0),
    );
    let rate = run.reversal_rate(5.0, 10);
    let top = Run::max_over_last(&run.speed, 5.0);
    let share = Run::max_over_last(&run.step_share, 5.0);
    println!("literal: {rate} reversals/s per leader, |u| up to {top:.3} m/s, dt g w {share:.1}");
    // A limit cycle of period two reverses every step: 1/dt = 100 per second. Half of that
    // leaves room for the ticks in which saturation slips.
    assert!(rate > 0.5 / DT, "literal: {rate} reversals per second");
    assert!(
        top >= ACTUATOR_LIMIT - 1e-9,
        "literal: |u| {top} below the limit"
    );
    assert!(share > 1.0, "literal: dt g w {share}");
    let bounded = Gains::default();
    let run = run_cft(
        &graph,
        &hexagon(),
        TargetBehaviour::Static {},
        (&bounded, 9.0, 60.0),
    );
    assert_settled(
        &graph,
        &run,
        bounded_xi_bound(&graph, 0.0) + 1e-6,
        "bounded",
    );
    assert_smooth(&run, 0.0, "bounded");
}

#[test]
fn coupling_gain_never_decreases_and_bounded_stays_below_its_cap() {
    for gains in [literal(), Gains::default()] {
        let graph = LeaderGraph::line(6);
        let run = run_cft(
            &graph,
            &hexagon(),
            TargetBehaviour::Static {},
            (&gains, 5.0, 20.0),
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
        println!(
            "{:?}: c_i(0) = {first:?}, c_i(20 s) = {last:?}",
            gains.discretization
        );
        if gains.discretization == Discretization::Bounded {
            // The cap is largest for the fewest terms (w = 1): c_i ≤ max(c_i(0), 1/(2 dt |k|)).
            let cap = StepBound::new(DT, 1.0).coupling_cap(-gains.k_gain());
            let top = run
                .coupling
                .iter()
                .flatten()
                .fold(0.0, |a: f64, &b| a.max(b));
            assert!(
                top <= cap.max(gains.initial_coupling),
                "c reached {top}, cap {cap}"
            );
        }
    }
}
