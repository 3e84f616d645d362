//! Collision and obstacle avoidance, eqs. (27)–(30): robots that all cross the middle of the
//! arena at the actuator limit, past two obstacles, never touch each other or the obstacles, and
//! still get where they are going.

mod common;

use broker_free_net::geometry::{Obstacle, ObstacleShape};
use common::{ACTUATOR_LIMIT, DT, SplitMix, euler_step};
use corral_agent::avoidance::{AvoidanceParams, obstacle_repulsion, robot_repulsion};
use corral_agent::laws::saturate;
use nalgebra::Vector2;

/// Body diameter of a robot (m): two centres closer than this would be a collision.
const DIAMETER: f64 = 0.1;

#[test]
fn crossing_robots_keep_their_distance() {
    let p = AvoidanceParams::default();
    p.validate().expect("default avoidance parameters");
    let obstacles = [
        Obstacle::new(ObstacleShape::Circle {
            center: [0.4, 0.5],
            radius: 0.6,
        })
        .expect("disc"),
        Obstacle::new(ObstacleShape::Box {
            center: [-0.7, -0.8],
            half_extents: [0.5, 0.3],
        })
        .expect("box"),
    ];
    // 24 robots on a circle of radius 5 m, each bound for the antipodal point: every path goes
    // through the crowded middle, where the obstacles are. Starts are jittered by up to 0.2 m
    // (deterministically): real robots never start in exact head-on symmetry, and a potential
    // field alone cannot be relied on to break it.
    let n = 24;
    let mut rng = SplitMix(0xa701d);
    let mut x: Vec<_> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            Vector2::new(a.cos(), a.sin()) * 5.0 + rng.point(-0.2, 0.2)
        })
        .collect();
    let goals: Vec<_> = x.iter().map(|x| -x).collect();
    let mut closest_pair = f64::MAX;
    let mut closest_obstacle = f64::MAX;
    for _ in 0..(60.0 / DT) as usize {
        // Go to goal at up to the actuator limit, then add the repulsion (eqs. 27, 28) and let
        // the world saturate the sum: the repulsion wins whenever it exceeds the limit.
        let u: Vec<_> = (0..n)
            .map(|i| {
                let drive = saturate(goals[i] - x[i], ACTUATOR_LIMIT);
                let others = (0..n).filter(|&j| j != i).map(|j| x[j]);
                drive + robot_repulsion(x[i], others, &p) + obstacle_repulsion(x[i], &obstacles, &p)
            })
            .collect();
        euler_step(&mut x, &u);
        for i in 0..n {
            for j in i + 1..n {
                closest_pair = closest_pair.min((x[i] - x[j]).norm());
            }
            for o in &obstacles {
                closest_obstacle = closest_obstacle.min(o.signed_distance([x[i].x, x[i].y]));
            }
        }
    }
    let arrived = (0..n).filter(|&i| (x[i] - goals[i]).norm() < 0.1).count();
    println!(
        "closest pair {closest_pair:.3} m, closest to an obstacle {closest_obstacle:.3} m, {arrived}/{n} arrived"
    );
    assert!(
        closest_pair > DIAMETER,
        "two robots came {closest_pair} m close"
    );
    // A robot's centre must stay a body radius away from every obstacle.
    assert!(
        closest_obstacle > DIAMETER / 2.0,
        "a robot came {closest_obstacle} m close to an obstacle"
    );
    // Avoidance must not be bought by freezing: at least 90% reach their goal within 10 cm (the
    // robots bound for goals next to each other may still be settling against each other's
    // repulsion, which holds them 0.18 m apart).
    assert!(
        arrived * 10 >= n * 9,
        "only {arrived} of {n} robots reached their goals"
    );
}
