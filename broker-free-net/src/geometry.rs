//! Obstacle shapes shared by the world (collision metrics) and the agents (DAPF, eq. 28).
//!
//! Shapes are plain serde data; distances go through parry2d, so boxes and convex polygons work
//! as well as the paper's circles. Positions are `[f64; 2]` at this boundary and converted to
//! parry's glam vectors inside.

use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::query::PointQuery;
use parry2d_f64::shape::{Ball, ConvexPolygon, Cuboid};
use serde::{Deserialize, Serialize};

/// The largest magnitude (m) of any coordinate or length in a scenario: 10,000 km. Squared
/// distances between such points stay finite, and a coordinate this large still resolves
/// 2·10⁻⁹ m, far below one tick's motion (1 cm at 1 m/s and dt = 10 ms). Far beyond it
/// distances overflow to infinity and every law and metric that uses them is meaningless.
pub const MAX_COORDINATE: f64 = 1e7;

/// Whether every value is a number of magnitude at most [`MAX_COORDINATE`] (NaN is not).
pub fn within_reach(values: &[f64]) -> bool {
    values.iter().all(|v| v.abs() <= MAX_COORDINATE)
}

/// A static obstacle in the arena, as written in a scenario's `[[world.obstacles]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObstacleShape {
    /// A disc: `center`, `radius` (m).
    Circle {
        /// Centre of the disc (m).
        center: [f64; 2],
        /// Radius (m), > 0.
        radius: f64,
    },
    /// An axis-aligned box: `center`, `half_extents` (m).
    Box {
        /// Centre of the box (m).
        center: [f64; 2],
        /// Half widths along x and y (m), > 0.
        half_extents: [f64; 2],
    },
    /// A convex polygon given by its vertices (m), in any order; their convex hull is used.
    Polygon {
        /// At least three vertices, not all on one line.
        points: Vec<[f64; 2]>,
    },
}

/// Why an obstacle shape cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A coordinate or size is NaN or beyond [`MAX_COORDINATE`].
    #[error("a coordinate or size is not a number within ±1e7 m")]
    OutOfReach,
    /// A radius or half extent is zero or negative.
    #[error("sizes must be > 0, got {0}")]
    NonPositiveSize(f64),
    /// The polygon has fewer than three vertices or they are collinear.
    #[error("a polygon needs at least 3 vertices that are not on one line")]
    DegeneratePolygon,
}

enum Geometry {
    Ball(Ball),
    Cuboid(Cuboid),
    Polygon(ConvexPolygon),
}

/// An obstacle ready for distance queries.
pub struct Obstacle {
    shape: ObstacleShape,
    pose: Pose,
    geometry: Geometry,
}

impl std::fmt::Debug for Obstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.shape.fmt(f)
    }
}

impl Clone for Obstacle {
    fn clone(&self) -> Self {
        Obstacle::new(self.shape.clone()).expect("a built obstacle was valid")
    }
}

/// Whether `points` enclose an area: all finite, and at least three of them not on one line.
/// parry's convex hull asserts on fewer than two distinct points, so every hull of untrusted
/// points is built only after this check.
pub fn spans_area(points: &[[f64; 2]]) -> bool {
    if !points.iter().flatten().all(|v| v.is_finite()) {
        return false;
    }
    let Some(&a) = points.first() else {
        return false;
    };
    let Some(&b) = points.iter().find(|&&p| p != a) else {
        return false;
    };
    points
        .iter()
        .any(|p| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) != 0.0)
}

fn v(p: [f64; 2]) -> Vector {
    Vector::new(p[0], p[1])
}

impl Obstacle {
    /// Builds the query geometry of `shape`, rejecting non-finite or degenerate shapes.
    pub fn new(shape: ObstacleShape) -> Result<Self, ShapeError> {
        let (pose, geometry) = match &shape {
            ObstacleShape::Circle { center, radius } => {
                if !within_reach(center) || !within_reach(&[*radius]) {
                    return Err(ShapeError::OutOfReach);
                }
                if *radius <= 0.0 {
                    return Err(ShapeError::NonPositiveSize(*radius));
                }
                (
                    Pose::from_translation(v(*center)),
                    Geometry::Ball(Ball::new(*radius)),
                )
            }
            ObstacleShape::Box {
                center,
                half_extents,
            } => {
                if !within_reach(center) || !within_reach(half_extents) {
                    return Err(ShapeError::OutOfReach);
                }
                if let Some(bad) = half_extents.iter().find(|h| **h <= 0.0) {
                    return Err(ShapeError::NonPositiveSize(*bad));
                }
                let cuboid = Cuboid::new(v(*half_extents));
                (Pose::from_translation(v(*center)), Geometry::Cuboid(cuboid))
            }
            ObstacleShape::Polygon { points } => {
                if !within_reach(points.as_flattened()) {
                    return Err(ShapeError::OutOfReach);
                }
                if !spans_area(points) {
                    return Err(ShapeError::DegeneratePolygon);
                }
                let pts: Vec<Vector> = points.iter().map(|p| v(*p)).collect();
                let polygon = ConvexPolygon::from_convex_hull(&pts)
                    .filter(|p| p.points().len() >= 3)
                    .ok_or(ShapeError::DegeneratePolygon)?;
                (Pose::IDENTITY, Geometry::Polygon(polygon))
            }
        };
        Ok(Obstacle {
            shape,
            pose,
            geometry,
        })
    }

    /// The shape this obstacle was built from.
    pub fn shape(&self) -> &ObstacleShape {
        &self.shape
    }

    /// The point of the obstacle nearest to `p` (ψ_k of eq. 28 for an extended obstacle) and
    /// whether `p` lies inside the obstacle.
    pub fn nearest_point(&self, p: [f64; 2]) -> ([f64; 2], bool) {
        let q = v(p);
        let proj = match &self.geometry {
            Geometry::Ball(b) => return self.nearest_on_circle(b.radius, p),
            Geometry::Cuboid(c) => c.project_point(&self.pose, q, false),
            Geometry::Polygon(g) => g.project_point(&self.pose, q, false),
        };
        ([proj.point.x, proj.point.y], proj.is_inside)
    }

    /// The nearest boundary point of a circle, computed directly: at the very centre every
    /// boundary point is nearest, and the one along +x is taken.
    fn nearest_on_circle(&self, radius: f64, p: [f64; 2]) -> ([f64; 2], bool) {
        let c = self.pose.translation;
        let (dx, dy) = (p[0] - c.x, p[1] - c.y);
        let d = (dx * dx + dy * dy).sqrt();
        let (ux, uy) = if d > 0.0 {
            (dx / d, dy / d)
        } else {
            (1.0, 0.0)
        };
        ([c.x + radius * ux, c.y + radius * uy], d < radius)
    }

    /// Signed distance from `p` to the obstacle's boundary: positive outside, negative inside.
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        let (q, inside) = self.nearest_point(p);
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        if inside { -d } else { d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_to_each_shape_kind() {
        let c = Obstacle::new(ObstacleShape::Circle {
            center: [0.0, 0.0],
            radius: 1.0,
        })
        .unwrap();
        assert!((c.signed_distance([3.0, 0.0]) - 2.0).abs() < 1e-12);
        assert!((c.signed_distance([0.5, 0.0]) + 0.5).abs() < 1e-12);
        assert!(
            (c.signed_distance([0.0, 0.0]) + 1.0).abs() < 1e-12,
            "the centre is inside"
        );
        let b = Obstacle::new(ObstacleShape::Box {
            center: [1.0, 1.0],
            half_extents: [1.0, 0.5],
        })
        .unwrap();
        assert!((b.signed_distance([1.0, 3.0]) - 1.5).abs() < 1e-12);
        assert_eq!(b.nearest_point([4.0, 1.0]).0, [2.0, 1.0]);
        let p = Obstacle::new(ObstacleShape::Polygon {
            points: vec![[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]],
        })
        .unwrap();
        assert!((p.signed_distance([0.0, -1.0]) - 1.0).abs() < 1e-12);
        assert!(p.signed_distance([0.2, 0.2]) < 0.0);
    }

    #[test]
    fn degenerate_shapes_are_rejected() {
        let bad = ObstacleShape::Circle {
            center: [f64::NAN, 0.0],
            radius: 1.0,
        };
        assert_eq!(Obstacle::new(bad).unwrap_err(), ShapeError::OutOfReach);
        let far = ObstacleShape::Box {
            center: [0.0, 0.0],
            half_extents: [1.0, 2e7],
        };
        assert_eq!(Obstacle::new(far).unwrap_err(), ShapeError::OutOfReach);
        let reach = ObstacleShape::Polygon {
            points: vec![[-1e7, -1e7], [1e7, -1e7], [0.0, 1e7]],
        };
        assert!(Obstacle::new(reach).is_ok());
        let flat = ObstacleShape::Polygon {
            points: vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
        };
        assert_eq!(
            Obstacle::new(flat).unwrap_err(),
            ShapeError::DegeneratePolygon
        );
        // Fewer than two distinct vertices would trip parry's own hull assertions.
        for points in [vec![], vec![[1.0, 2.0]], vec![[1.0, 2.0]; 4]] {
            let few = ObstacleShape::Polygon { points };
            assert_eq!(
                Obstacle::new(few).unwrap_err(),
                ShapeError::DegeneratePolygon
            );
        }
        let neg = ObstacleShape::Box {
            center: [0.0, 0.0],
            half_extents: [1.0, -1.0],
        };
        assert_eq!(
            Obstacle::new(neg).unwrap_err(),
            ShapeError::NonPositiveSize(-1.0)
        );
    }
}
