//! Containment of the followers, eqs. (23)–(25): Theorem 3's claim that the adaptive protocol
//! (24) brings every follower into the convex hull of its cluster's leaders, and eq. (63)'s
//! prediction of where in the hull each follower settles, x_F → −L_ff⁻¹ L_fl x_L.

mod common;
mod linear_blocks;

use common::{DT, SplitMix, euler_step};
use corral_agent::formation::FormationShape;
use corral_agent::gains::Gains;
use corral_agent::laws::{AdaptiveCoupling, containment_control, containment_error};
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
    fn errors(&self, x_f: &[Vector2<f64>], x_l: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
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
            self.errors(x_f, x_l)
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

/// Simulates the followers of `graph` under eq. (24) with the default gains for `seconds`, from
/// `starts(.., seed)`, while every leader moves at `leader_velocity` from `leaders`.
/// Returns the followers' and the leaders' final positions.
fn run_containment(
    graph: &FollowerGraph,
    leaders: &[Vector2<f64>],
    leader_velocity: Vector2<f64>,
    seconds: f64,
    seed: u64,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let gains = Gains::default();
    gains.validate().expect("default gains satisfy Theorem 3");
    let n = graph.leaders.len();
    let mut x_f = starts(n, seed);
    let mut x_l = leaders.to_vec();
    let mut c = vec![AdaptiveCoupling::new(gains.initial_coupling); n];
    for _ in 0..(seconds / DT) as usize {
        let varsigma = graph.errors(&x_f, &x_l);
        let u: Vec<_> = (0..n)
            .map(|i| containment_control(varsigma[i], c[i].value(), &gains))
            .collect();
        for (c, e) in c.iter_mut().zip(&varsigma) {
            c.advance(*e, gains.q, DT);
        }
        euler_step(&mut x_f, &u);
        x_l.iter_mut().for_each(|x| *x += leader_velocity * DT);
    }
    (x_f, x_l)
}

/// Chatter of the followers under forward Euler: the discontinuous term −η f(ς_i) moves each
/// follower by η dt per step, and one step of all followers changes ς_i by up to ‖L_ff‖_∞ η dt;
/// twice that bounds ‖ς_i‖ once settled (the factor 2 covers the linear part's steps and, with
/// moving leaders, their step). Through ς = L_ff (x_F − x_F*) the followers then lie within
/// ‖L_ff⁻¹‖_∞ of that from the point x_F* of eq. (63), which is inside the hull.
fn chatter_bound(graph: &FollowerGraph, leaders: usize) -> (f64, f64) {
    let (l_ff, _) = graph.laplacian_blocks(leaders);
    let inv = l_ff
        .clone()
        .try_inverse()
        .expect("Assumption 5 makes L_ff non-singular");
    let varsigma_tol = 2.0 * inf_norm(&l_ff) * Gains::default().eta * DT;
    (varsigma_tol, inf_norm(&inv) * varsigma_tol)
}

#[test]
fn followers_end_inside_their_clusters_hull() {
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
        let (x_f, x_l) = run_containment(&graph, &leaders, leader_velocity, 40.0, trial as u64);
        let (_, tol) = chatter_bound(&graph, 6);
        for (i, x) in x_f.iter().enumerate() {
            let out = outside_distance(*x, &x_l);
            println!("trial {trial}: follower {i} outside by {out:.4} m (tol {tol:.3})");
            assert!(
                out <= tol,
                "trial {trial}: follower {i} is {out} m outside the hull"
            );
        }
    }
}

#[test]
fn followers_settle_where_eq63_predicts() {
    let mut rng = SplitMix(0x63);
    for trial in 0..4 {
        let leaders = hexagon(Vector2::new(-1.0, 2.0));
        let mut graph = FollowerGraph {
            leaders: vec![],
            followers: vec![],
        };
        graph.add_cluster(&mut rng, &(0..6).collect::<Vec<_>>(), 6);
        let (x_f, _) = run_containment(&graph, &leaders, Vector2::zeros(), 40.0, 100 + trial);
        let (l_ff, l_fl) = graph.laplacian_blocks(6);
        let inv = l_ff
            .try_inverse()
            .expect("Assumption 5 makes L_ff non-singular");
        // eq. (63) per coordinate: x_F* = −L_ff⁻¹ L_fl x_L.
        let weights = -(inv * l_fl);
        let (_, tol) = chatter_bound(&graph, 6);
        for (i, x) in x_f.iter().enumerate() {
            let predicted: Vector2<f64> = (0..6).map(|j| leaders[j] * weights[(i, j)]).sum();
            let miss = (x - predicted).norm();
            println!("trial {trial}: follower {i} {miss:.4} m from eq. (63) (tol {tol:.3})");
            assert!(
                miss <= tol,
                "trial {trial}: follower {i} is {miss} m from {predicted}"
            );
        }
    }
}

#[test]
fn followers_of_two_clusters_end_in_their_own_hull() {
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
    let (x_f, _) = run_containment(&graph, &leaders, Vector2::zeros(), 40.0, 7);
    let (_, tol) = chatter_bound(&graph, leaders.len());
    for (i, x) in x_f.iter().enumerate() {
        let (own, other) = if i < 4 {
            (&hulls[0], &hulls[1])
        } else {
            (&hulls[1], &hulls[0])
        };
        let out = outside_distance(*x, own);
        println!("follower {i}: outside its hull by {out:.4} m (tol {tol:.3})");
        assert!(
            out <= tol,
            "follower {i} is {out} m outside its own cluster's hull"
        );
        // The two hexagons are 8 m apart: 4 m gap between them.
        assert!(
            outside_distance(*x, other) > 3.0,
            "follower {i} ended near the other cluster"
        );
    }
}
