//! Containment of the followers, eqs. (23)–(25): Theorem 3's claim that the adaptive protocol
//! (24) brings every follower into the convex hull of its cluster's leaders, and eq. (63)'s
//! prediction of where in the hull each follower settles, x_F → −L_ff⁻¹ L_fl x_L.

mod chatter;
mod common;
mod linear_blocks;

use chatter::reversals;
use common::{DT, SplitMix, euler_step};
use corral_agent::discrete::{Discretization, StepBound};
use corral_agent::formation::FormationShape;
use corral_agent::gains::Gains;
use corral_agent::laws::{AdaptiveCoupling, ErrorRow, containment_control, containment_error};
use linear_blocks::linear_blocks;
use nalgebra::{DMatrix, Vector2};

/// Who follower i senses: `leaders[i]` and `followers[i]` (ascending indices).
struct FollowerGraph {
    leaders: Vec<Vec<usize>>,
    followers: Vec<Vec<usize>>,
}

impl FollowerGraph {
    /// `count` followers of the cluster whose leaders are `leaders` (indices), followers numbered
    /// from `first`. Follower m senses a random leader or an earlier follower of the cluster, so
    /// every follower has a path from a leader (Assumption 5), plus random extra leaders and
    /// followers of the same cluster (Assumption 4: never another cluster's).
    fn add_cluster(&mut self, rng: &mut SplitMix, leaders: &[usize], count: usize) {
        let first = self.leaders.len();
        let pick = |rng: &mut SplitMix, n: usize| (rng.next_u64() % n as u64) as usize;
        for m in 0..count {
            let (mut hl, mut hf) = (vec![], vec![]);
            if m == 0 || rng.uniform(0.0, 1.0) < 0.5 {
                hl.push(leaders[pick(rng, leaders.len())]);
            } else {
                hf.push(first + pick(rng, m));
            }
            hl.extend(leaders.iter().filter(|_| rng.uniform(0.0, 1.0) < 0.25));
            hf.extend(
                (first..first + count).filter(|&j| j != first + m && rng.uniform(0.0, 1.0) < 0.3),
            );
            for list in [&mut hl, &mut hf] {
                list.sort_unstable();
                list.dedup();
            }
            self.leaders.push(hl);
            self.followers.push(hf);
        }
    }

    /// ς_i of eq. (23) for every follower.
    fn errors(&self, x_f: &[Vector2<f64>], x_l: &[Vector2<f64>]) -> Vec<ErrorRow> {
        (0..x_f.len())
            .map(|i| {
                let sensed = self.leaders[i].iter().map(|&j| x_l[j]);
                containment_error(
                    x_f[i],
                    sensed.chain(self.followers[i].iter().map(|&j| x_f[j])),
                )
            })
            .collect()
    }

    /// L_ff and L_fl, read off `containment_error`: ς = L_ff x_F + L_fl x_L, one unit input at a
    /// time.
    fn laplacian_blocks(&self, leaders: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        linear_blocks(self.leaders.len(), leaders, |x_f, x_l| {
            self.errors(x_f, x_l).iter().map(|r| r.error).collect()
        })
    }
}

/// The maximum-row-sum norm ‖A‖_∞.
fn inf_norm(a: &DMatrix<f64>) -> f64 {
    a.row_iter().map(|r| r.abs().sum()).fold(0.0, f64::max)
}

/// How far `p` lies outside the convex polygon `ccw` (vertices counter-clockwise): the largest
/// signed distance to an edge's line, ≤ 0 inside.
fn outside_distance(p: Vector2<f64>, ccw: &[Vector2<f64>]) -> f64 {
    (0..ccw.len())
        .map(|i| {
            let (a, b) = (ccw[i], ccw[(i + 1) % ccw.len()]);
            let edge = (b - a).normalize();
            let outward = Vector2::new(edge.y, -edge.x);
            (p - a).dot(&outward)
        })
        .fold(f64::MIN, f64::max)
}

/// A cluster's leaders on a hexagon of radius 2 around `centre`, counter-clockwise.
fn hexagon(centre: Vector2<f64>) -> Vec<Vector2<f64>> {
    let shape = FormationShape::Polygon {
        radius: 2.0,
        phase: 0.2,
        rotation_rate: 0.0,
        radius_rate: 0.0,
    };
    (0..6)
        .map(|s| centre + shape.slot(s, 6, 0.0).expect("hexagon slot").h)
        .collect()
}

/// `n` followers' random start positions in [−9, 9]².
fn starts(n: usize, seed: u64) -> Vec<Vector2<f64>> {
    let mut rng = SplitMix(seed);
    (0..n).map(|_| rng.point(-9.0, 9.0)).collect()
}

/// Simulates the followers of `graph` under eq. (24) with `gains` for `seconds`, from
/// `starts(.., seed)`, while every leader moves at `leader_velocity` from `leaders`.
/// Returns the followers' and the leaders' final positions, and the followers' input reversals
/// (u_i(t) · u_i(t − dt) < 0) over the last 10 s.
fn run_containment(
    graph: &FollowerGraph,
    leaders: &[Vector2<f64>],
    (leader_velocity, seconds, seed): (Vector2<f64>, f64, u64),
    gains: &Gains,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>, usize) {
    gains.validate().expect("the gains satisfy Theorem 3");
    let n = graph.leaders.len();
    let mut x_f = starts(n, seed);
    let mut x_l = leaders.to_vec();
    let mut c = vec![AdaptiveCoupling::new(gains.initial_coupling); n];
    let steps = (seconds / DT) as usize;
    let (mut last_u, mut reversed) = (vec![Vector2::zeros(); n], 0);
    for step in 0..steps {
        let varsigma = graph.errors(&x_f, &x_l);
        let u: Vec<_> = (0..n)
            .map(|i| containment_control(varsigma[i], c[i].value(), gains, DT).u)
            .collect();
        for (c, e) in c.iter_mut().zip(&varsigma) {
            c.advance(*e, gains, DT);
        }
        let applied = euler_step(&mut x_f, &u);
        if step + (10.0 / DT) as usize >= steps {
            reversed += reversals(&last_u, &applied);
        }
        last_u = applied;
        x_l.iter_mut().for_each(|x| *x += leader_velocity * DT);
    }
    (x_f, x_l, reversed)
}

/// How far from their settling point x_F* of eq. (63) (inside the hull) the followers may end,
/// for leaders moving at `speed`: (‖ς_i‖ bound, distance bound). Through ς = L_ff (x_F − x_F*)
/// a bound b on ‖ς_i‖ keeps them within ‖L_ff⁻¹‖_∞ b of x_F*.
///
/// Literal step: the discontinuous term −η f(ς_i) moves each follower by η dt per step, and one
/// step of all followers changes ς_i by up to ‖L_ff‖_∞ η dt; twice that bounds ‖ς_i‖ once
/// settled (the factor 2 covers the linear part's steps and, with moving leaders, their step).
/// Bounded step: near the settling point the law is linear with the gain γ_i of the step's
/// budget, so following leaders at `speed` takes ‖ς_i‖ ≤ speed / γ_i, plus one step of the
/// leaders felt through ‖L_ff‖_∞ terms.
fn settling_bound(graph: &FollowerGraph, leaders: usize, gains: &Gains, speed: f64) -> (f64, f64) {
    let (l_ff, _) = graph.laplacian_blocks(leaders);
    let inv = l_ff
        .clone()
        .try_inverse()
        .expect("Assumption 5 makes L_ff non-singular");
    let varsigma_tol = match gains.discretization {
        Discretization::Literal => 2.0 * inf_norm(&l_ff) * gains.eta * DT,
        Discretization::Bounded => {
            let smallest = (0..graph.leaders.len())
                .map(|i| graph.leaders[i].len() + graph.followers[i].len())
                .map(|w| StepBound::new(DT, w as f64).budget)
                .fold(f64::INFINITY, f64::min);
            speed / smallest + inf_norm(&l_ff) * speed * DT + 1e-6
        }
    };
    (varsigma_tol, inf_norm(&inv) * varsigma_tol)
}

/// Both discretizations: the literal one, and the bounded default.
fn both() -> [Gains; 2] {
    [
        Gains {
            discretization: Discretization::Literal,
            ..Gains::default()
        },
        Gains::default(),
    ]
}

/// The bounded step settles without reversing its followers' inputs.
fn assert_smooth(gains: &Gains, reversed: usize, what: &str) {
    if gains.discretization == Discretization::Bounded {
        assert_eq!(reversed, 0, "{what}: inputs reversed in the last 10 s");
    }
}

#[test]
fn followers_end_inside_their_clusters_hull() {
    for gains in both() {
        let mut rng = SplitMix(0xc0417a1);
        for (trial, leader_velocity) in [
            Vector2::zeros(),
            Vector2::new(0.2, 0.0),
            Vector2::new(-0.1, 0.15),
        ]
        .into_iter()
        .enumerate()
        {
            // Leaders moving with their target: ‖ẋ_l‖ ≤ σ = 0.2 < μ < η.
            let leaders = hexagon(Vector2::new(1.0, -1.0));
            let mut graph = FollowerGraph {
                leaders: vec![],
                followers: vec![],
            };
            graph.add_cluster(&mut rng, &(0..6).collect::<Vec<_>>(), 5);
            let starts_outside = starts(5, trial as u64)
                .iter()
                .filter(|x| outside_distance(**x, &leaders) > 0.5)
                .count();
            assert!(
                starts_outside >= 2,
                "some followers must start well outside the hull"
            );
            let run = (leader_velocity, 40.0, trial as u64);
            let (x_f, x_l, reversed) = run_containment(&graph, &leaders, run, &gains);
            let what = format!("{:?} trial {trial}", gains.discretization);
            let (_, tol) = settling_bound(&graph, 6, &gains, leader_velocity.norm());
            for (i, x) in x_f.iter().enumerate() {
                let out = outside_distance(*x, &x_l);
                println!("{what}: follower {i} outside by {out:.4} m (tol {tol:.3})");
                assert!(
                    out <= tol,
                    "{what}: follower {i} is {out} m outside the hull"
                );
            }
            assert_smooth(&gains, reversed, &what);
        }
    }
}

#[test]
fn followers_settle_where_eq63_predicts() {
    for gains in both() {
        let mut rng = SplitMix(0x63);
        for trial in 0..4 {
            let leaders = hexagon(Vector2::new(-1.0, 2.0));
            let mut graph = FollowerGraph {
                leaders: vec![],
                followers: vec![],
            };
            graph.add_cluster(&mut rng, &(0..6).collect::<Vec<_>>(), 6);
            let run = (Vector2::zeros(), 40.0, 100 + trial);
            let (x_f, _, reversed) = run_containment(&graph, &leaders, run, &gains);
            let (l_ff, l_fl) = graph.laplacian_blocks(6);
            let inv = l_ff
                .try_inverse()
                .expect("Assumption 5 makes L_ff non-singular");
            // eq. (63) per coordinate: x_F* = −L_ff⁻¹ L_fl x_L.
            let weights = -(inv * l_fl);
            let what = format!("{:?} trial {trial}", gains.discretization);
            let (_, tol) = settling_bound(&graph, 6, &gains, 0.0);
            for (i, x) in x_f.iter().enumerate() {
                let predicted: Vector2<f64> = (0..6).map(|j| leaders[j] * weights[(i, j)]).sum();
                let miss = (x - predicted).norm();
                println!("{what}: follower {i} {miss:.2e} m from eq. (63) (tol {tol:.2e})");
                assert!(
                    miss <= tol,
                    "{what}: follower {i} is {miss} m from {predicted}"
                );
            }
            assert_smooth(&gains, reversed, &what);
        }
    }
}

#[test]
fn followers_of_two_clusters_end_in_their_own_hull() {
    for gains in both() {
        let mut rng = SplitMix(0x2c1);
        let hulls = [
            hexagon(Vector2::new(-4.0, 0.0)),
            hexagon(Vector2::new(4.0, 1.0)),
        ];
        let leaders: Vec<_> = hulls.concat();
        let mut graph = FollowerGraph {
            leaders: vec![],
            followers: vec![],
        };
        graph.add_cluster(&mut rng, &[0, 1, 2, 3, 4, 5], 4);
        graph.add_cluster(&mut rng, &[6, 7, 8, 9, 10, 11], 4);
        let run = (Vector2::zeros(), 40.0, 7);
        let (x_f, _, reversed) = run_containment(&graph, &leaders, run, &gains);
        let (_, tol) = settling_bound(&graph, leaders.len(), &gains, 0.0);
        let what = format!("{:?}", gains.discretization);
        for (i, x) in x_f.iter().enumerate() {
            let (own, other) = if i < 4 {
                (&hulls[0], &hulls[1])
            } else {
                (&hulls[1], &hulls[0])
            };
            let out = outside_distance(*x, own);
            println!("{what}: follower {i}: outside its hull by {out:.4} m (tol {tol:.3})");
            assert!(
                out <= tol,
                "{what}: follower {i} is {out} m outside its own cluster's hull"
            );
            // The two hexagons are 8 m apart: 4 m gap between them.
            assert!(
                outside_distance(*x, other) > 3.0,
                "{what}: follower {i} ended near the other cluster"
            );
        }
        assert_smooth(&gains, reversed, &what);
    }
}
