//! Collision and obstacle avoidance by the decentralized artificial potential field (DAPF) of
//! eqs. (27)–(30): repulsion from robots closer than d_c and from obstacles closer than d_o.
//!
//! The paper asks θ_c, θ_o to be chosen so that the repulsion is stronger than the protocol inputs
//! (18) and (24) near contact. The agent therefore adds the repulsion to its protocol input after
//! that input has been limited to the actuator bound σ_max, and saturates the sum again: then any
//! repulsion larger than σ_max wins, whatever ρ_i and c_i have grown to. With the defaults
//! (θ = 0.05 m³/s, d = 0.5 m) the repulsion of one neighbour reaches 1 m/s at 0.18 m and 4 m/s at
//! 0.1 m, so robots driven at 1 m/s straight at each other stop well before their bodies (about
//! 0.1 m across) touch.

use broker_free_net::geometry::{Obstacle, ObstacleShape};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Below this distance (m) two points count as coincident: the direction between them is undefined.
const COINCIDENT: f64 = 1e-9;

/// The DAPF parameters of eqs. (27)–(30), as written in `[agent.avoidance]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AvoidanceParams {
    /// θ_c (m³/s) ≥ 0: strength of the repulsion between robots, eq. (27); 0 disables it.
    pub theta_c: f64,
    /// d_c (m) > 0: the robots' safe distance, eq. (29); closer robots repel each other.
    pub d_c: f64,
    /// θ_o (m³/s) ≥ 0: strength of the repulsion from obstacles, eq. (28); 0 disables it.
    pub theta_o: f64,
    /// d_o (m) > 0: the safe distance to obstacles, eq. (30), measured to the nearest point.
    pub d_o: f64,
}

impl Default for AvoidanceParams {
    fn default() -> Self {
        AvoidanceParams {
            theta_c: 0.05,
            d_c: 0.5,
            theta_o: 0.05,
            d_o: 0.5,
        }
    }
}

/// Why avoidance parameters are rejected; the message names the `agent.avoidance` field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AvoidanceError {
    /// A parameter is NaN or infinite.
    #[error("agent.avoidance.{field} must be a finite number, got {value}")]
    NotFinite {
        /// The field's name inside `agent.avoidance`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A strength is negative.
    #[error("agent.avoidance.{field} must be >= 0 (0 disables this repulsion), got {value}")]
    NegativeStrength {
        /// The field's name inside `agent.avoidance`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A safe distance is zero or negative.
    #[error("agent.avoidance.{field} must be greater than 0, got {value}")]
    NonPositiveDistance {
        /// The field's name inside `agent.avoidance`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
}

impl AvoidanceParams {
    /// Checks the parameters: finite, θ ≥ 0 (0 disables) and d > 0.
    pub fn validate(&self) -> Result<(), AvoidanceError> {
        let all = [
            ("theta_c", self.theta_c),
            ("d_c", self.d_c),
            ("theta_o", self.theta_o),
            ("d_o", self.d_o),
        ];
        if let Some(&(field, value)) = all.iter().find(|(_, v)| !v.is_finite()) {
            return Err(AvoidanceError::NotFinite { field, value });
        }
        for (field, value) in [("theta_c", self.theta_c), ("theta_o", self.theta_o)] {
            if value < 0.0 {
                return Err(AvoidanceError::NegativeStrength { field, value });
            }
        }
        for (field, value) in [("d_c", self.d_c), ("d_o", self.d_o)] {
            if value <= 0.0 {
                return Err(AvoidanceError::NonPositiveDistance { field, value });
            }
        }
        Ok(())
    }
}

/// One term of eqs. (27)/(28): θ (1/r − 1/d) (1/r) along the unit vector `away`, for a source at
/// distance `r` ≤ `d` (zero beyond, eqs. 29/30).
fn repulsion(away: Vector2<f64>, r: f64, theta: f64, d: f64) -> Vector2<f64> {
    if r > d {
        return Vector2::zeros();
    }
    away * (theta * (1.0 / r - 1.0 / d) / r)
}

/// u_c,i of eqs. (27) and (29): Σ_j θ_c (1/‖x_i − x_j‖ − 1/d_c) (x_i − x_j)/‖x_i − x_j‖² over the
/// robots `others` (positions sensed, in peer-id order) within d_c of `own`.
///
/// A robot at the very same position (closer than 1 nm) is skipped: no direction separates two
/// coincident points, and a fixed direction would push both robots the same way rather than apart.
pub fn robot_repulsion(
    own: Vector2<f64>,
    others: impl IntoIterator<Item = Vector2<f64>>,
    p: &AvoidanceParams,
) -> Vector2<f64> {
    others.into_iter().fold(Vector2::zeros(), |acc, other| {
        let d = own - other;
        let r = d.norm();
        if r < COINCIDENT {
            acc
        } else {
            acc + repulsion(d / r, r, p.theta_c, p.d_c)
        }
    })
}

/// u_o,i of eqs. (28) and (30), with ψ_k the point of obstacle k nearest to x_i (so boxes and
/// convex polygons work like the paper's circles).
///
/// Outside an obstacle the push points from ψ_k to x_i as in eq. (28). Inside one (the world never
/// should allow it, but a robot may start there or be pushed in), ψ_k is the nearest point of the
/// boundary and the push points from x_i towards it, i.e. out of the obstacle the shortest way,
/// with the strength eq. (28) has at 1 nm: larger than any protocol input, so the saturated input
/// points straight out. On the boundary itself (within 1 nm) the push points away from the
/// obstacle's centre, with the same strength.
pub fn obstacle_repulsion(
    own: Vector2<f64>,
    obstacles: &[Obstacle],
    p: &AvoidanceParams,
) -> Vector2<f64> {
    obstacles.iter().fold(Vector2::zeros(), |acc, obstacle| {
        let (nearest, inside) = obstacle.nearest_point([own.x, own.y]);
        let to_robot = own - Vector2::new(nearest[0], nearest[1]);
        let r = to_robot.norm();
        let (away, r) = if r < COINCIDENT {
            (
                crate::laws::unit_or_zero(own - centre(obstacle.shape())),
                COINCIDENT,
            )
        } else if inside {
            (-to_robot / r, COINCIDENT)
        } else {
            (to_robot / r, r)
        };
        acc + repulsion(away, r, p.theta_o, p.d_o)
    })
}

/// A point inside a convex obstacle: its centre, or the mean of a polygon's vertices.
fn centre(shape: &ObstacleShape) -> Vector2<f64> {
    match shape {
        ObstacleShape::Circle { center, .. } | ObstacleShape::Box { center, .. } => {
            Vector2::new(center[0], center[1])
        }
        ObstacleShape::Polygon { points } => {
            let sum: Vector2<f64> = points.iter().map(|q| Vector2::new(q[0], q[1])).sum();
            sum / points.len().max(1) as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn validation_names_the_field() {
        assert_eq!(AvoidanceParams::default().validate(), Ok(()));
        let p = AvoidanceParams {
            theta_c: 0.0,
            ..AvoidanceParams::default()
        };
        assert_eq!(p.validate(), Ok(()), "theta = 0 disables robot repulsion");
        let p = AvoidanceParams {
            d_o: 0.0,
            ..AvoidanceParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .starts_with("agent.avoidance.d_o ")
        );
        let p = AvoidanceParams {
            theta_o: -1.0,
            ..AvoidanceParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .starts_with("agent.avoidance.theta_o ")
        );
        let p = AvoidanceParams {
            d_c: f64::NAN,
            ..AvoidanceParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("d_c must be a finite")
        );
        let err = serde_json::from_str::<AvoidanceParams>(r#"{"radius": 1}"#).unwrap_err();
        assert!(err.to_string().contains("radius"), "{err}");
    }

    #[test]
    fn disabled_repulsion_is_zero() {
        let p = AvoidanceParams {
            theta_c: 0.0,
            ..AvoidanceParams::default()
        };
        assert_eq!(robot_repulsion(v(0.0, 0.0), [v(0.1, 0.0)], &p), v(0.0, 0.0));
    }

    #[test]
    fn robot_repulsion_vanishes_beyond_d_c_grows_closer_and_points_away() {
        let p = AvoidanceParams::default();
        let own = v(1.0, 1.0);
        let dir = v(0.6, 0.8);
        assert_eq!(robot_repulsion(own, [own + dir * 0.51], &p), v(0.0, 0.0));
        let mut last = 0.0;
        for r in [0.5, 0.4, 0.3, 0.2, 0.1, 0.05] {
            let u = robot_repulsion(own, [own + dir * r], &p);
            assert!(u.norm() >= last, "repulsion shrank at {r}");
            assert!(
                r == 0.5 || (u.normalize() + dir).norm() < 1e-12,
                "not away at {r}: {u}"
            );
            last = u.norm();
        }
        // The continuous-at-d_c law: exactly zero on the safe circle, 4 m/s at 0.1 m.
        assert!(robot_repulsion(own, [own + dir * 0.5], &p).norm() < 1e-12);
        assert!((robot_repulsion(own, [own + dir * 0.1], &p).norm() - 4.0).abs() < 1e-9);
    }

    #[test]
    fn repulsions_from_several_robots_add_and_coincident_ones_are_skipped() {
        let p = AvoidanceParams::default();
        let pair = robot_repulsion(v(0.0, 0.0), [v(0.2, 0.0), v(-0.2, 0.0)], &p);
        assert!(pair.norm() < 1e-12, "symmetric pushes cancel: {pair}");
        let one = robot_repulsion(v(0.0, 0.0), [v(0.2, 0.0)], &p);
        let with_twin = robot_repulsion(v(0.0, 0.0), [v(0.2, 0.0), v(0.0, 0.0)], &p);
        assert_eq!(one, with_twin);
    }

    #[test]
    fn obstacle_repulsion_vanishes_beyond_d_o_grows_closer_and_points_away() {
        let p = AvoidanceParams::default();
        let boxed = Obstacle::new(ObstacleShape::Box {
            center: [0.0, 0.0],
            half_extents: [1.0, 0.5],
        })
        .unwrap();
        let obstacles = [boxed];
        assert_eq!(
            obstacle_repulsion(v(0.0, 1.01), &obstacles, &p),
            v(0.0, 0.0)
        );
        let mut last = 0.0;
        for gap in [0.45, 0.3, 0.2, 0.1, 0.02] {
            let u = obstacle_repulsion(v(0.3, 0.5 + gap), &obstacles, &p);
            assert!(
                u.norm() > last && u.x.abs() < 1e-12 && u.y > 0.0,
                "gap {gap}: {u}"
            );
            last = u.norm();
        }
        // Near a corner the nearest point is the corner, not the centre of a side.
        let u = obstacle_repulsion(v(1.2, 0.7), &obstacles, &p);
        assert!(
            (u.normalize() - v(1.0, 1.0).normalize()).norm() < 1e-12,
            "{u}"
        );
    }

    #[test]
    fn inside_an_obstacle_the_push_leads_out_the_shortest_way() {
        let p = AvoidanceParams::default();
        let disc = Obstacle::new(ObstacleShape::Circle {
            center: [0.0, 0.0],
            radius: 1.0,
        })
        .unwrap();
        let obstacles = [disc];
        let u = obstacle_repulsion(v(0.7, 0.0), &obstacles, &p);
        assert!(u.x > 1e6 && u.y.abs() < 1e-6 * u.x, "{u}");
        let on_boundary = obstacle_repulsion(v(0.0, -1.0), &obstacles, &p);
        assert!(
            on_boundary.y < -1e6 && on_boundary.norm().is_finite(),
            "{on_boundary}"
        );
    }
}
