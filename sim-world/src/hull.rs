//! Convex hulls of clusters: "is a follower inside the safe region of its leaders?"

use parry2d_f64::math::Vector2;
use parry2d_f64::transformation::convex_hull as convex_hull2;
use parry2d_f64::utils::point_in_convex_poly2d;

use broker_free_net::geometry::spans_area;

/// The convex hull of `points`, counter-clockwise; fewer than three points give what they are,
/// and points that enclose no area (all on one line, or all at one place, as leaders that
/// started at the same spot) give the two ends of their segment, or their one point.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if points.len() < 3 {
        return points.to_vec();
    }
    if !spans_area(points) {
        return segment_ends(points);
    }
    let pts: Vec<Vector2> = points.iter().map(|p| Vector2::new(p[0], p[1])).collect();
    convex_hull2(&pts).into_iter().map(|v| [v.x, v.y]).collect()
}

/// Whether `p` lies in the convex hull of `points`, allowing `margin` metres outside it
/// (a hull of one or two points is a point or segment: within `margin` of it counts).
pub fn inside_hull(points: &[[f64; 2]], p: [f64; 2], margin: f64) -> bool {
    inside_convex_hull(&convex_hull(points), p, margin)
}

/// [`inside_hull`] for a hull already built by [`convex_hull`], so that many points can be
/// tested against one cluster's hull without building it again.
pub fn inside_convex_hull(hull: &[[f64; 2]], p: [f64; 2], margin: f64) -> bool {
    if hull.len() >= 3 {
        let q = Vector2::new(p[0], p[1]);
        let poly: Vec<Vector2> = hull.iter().map(|v| Vector2::new(v[0], v[1])).collect();
        if point_in_convex_poly2d(q, &poly) {
            return true;
        }
    }
    distance_to_boundary(hull, p) <= margin
}

/// The two points of `points` (all on one line) farthest apart along it, or the one point if
/// they all coincide.
fn segment_ends(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let a = points[0];
    let far = |from: [f64; 2]| {
        let d2 = |p: &[f64; 2]| (p[0] - from[0]).powi(2) + (p[1] - from[1]).powi(2);
        *points
            .iter()
            .max_by(|p, q| d2(p).total_cmp(&d2(q)))
            .unwrap_or(&from)
    };
    let b = far(a);
    if b == a {
        return vec![a];
    }
    let c = far(b);
    vec![b, c]
}

fn distance_to_boundary(hull: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let seg = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        let s = if len2 > 0.0 {
            (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        ((a[0] + s * dx - p[0]).powi(2) + (a[1] + s * dy - p[1]).powi(2)).sqrt()
    };
    match hull.len() {
        0 => f64::INFINITY,
        1 => seg(hull[0], hull[0]),
        n => (0..n)
            .map(|i| seg(hull[i], hull[(i + 1) % n]))
            .fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_inside_and_outside_a_square() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]];
        assert_eq!(convex_hull(&sq).len(), 4);
        assert!(inside_hull(&sq, [0.5, 0.2], 0.0));
        assert!(!inside_hull(&sq, [1.5, 0.5], 0.1));
        assert!(inside_hull(&sq, [1.05, 0.5], 0.1));
        assert!(inside_hull(&sq[..2], [0.5, 0.01], 0.02));
    }

    #[test]
    fn points_without_area_make_a_segment_or_a_point() {
        // Leaders that start at one spot, or on one line, must not reach parry's hull.
        let same = [[1.0, 2.0]; 3];
        assert_eq!(convex_hull(&same), vec![[1.0, 2.0]]);
        assert!(inside_hull(&same, [1.0, 2.01], 0.02));
        let line = [[1.0, 1.0], [3.0, 3.0], [0.0, 0.0], [2.0, 2.0]];
        let hull = convex_hull(&line);
        assert_eq!(hull.len(), 2);
        assert!(hull.contains(&[0.0, 0.0]) && hull.contains(&[3.0, 3.0]));
        assert!(inside_hull(&line, [1.5, 1.5], 0.0));
        assert!(!inside_hull(&line, [1.5, 1.0], 0.1));
    }
}
