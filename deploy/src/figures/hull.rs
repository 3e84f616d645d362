//! Convex hulls by Andrew's monotone chain.

/// A point in the plane.
pub type Point = (f64, f64);

/// The convex hull of `points`, counter-clockwise from the lowest-leftmost point, without
/// collinear or repeated points. Fewer than three distinct points (or all on a line) give the
/// distinct extreme points only.
pub fn convex_hull(points: &[Point]) -> Vec<Point> {
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    sorted.dedup();
    if sorted.len() < 3 {
        return sorted;
    }
    let mut lower = half_hull(sorted.iter());
    let mut upper = half_hull(sorted.iter().rev());
    lower.pop();
    upper.pop();
    lower.append(&mut upper);
    lower
}

/// The chain of `points` (sorted along x) that turns left only.
fn half_hull<'a>(points: impl Iterator<Item = &'a Point>) -> Vec<Point> {
    let mut chain: Vec<Point> = Vec::new();
    for &p in points {
        while let [.., a, b] = chain[..] {
            if cross(a, b, p) > 0.0 {
                break;
            }
            chain.pop();
        }
        chain.push(p);
    }
    chain
}

/// The z component of (a − o) × (b − o): positive when o → a → b turns left.
fn cross(o: Point, a: Point, b: Point) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_interior_and_collinear_points() {
        let points = [
            (1.0, 1.0),
            (0.0, 0.0),
            (2.0, 0.0),
            (1.0, 0.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (0.5, 1.5),
            (0.0, 0.0),
        ];
        assert_eq!(
            convex_hull(&points),
            [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
        );
    }

    #[test]
    fn degenerate_sets() {
        assert!(convex_hull(&[]).is_empty());
        assert_eq!(convex_hull(&[(1.0, 1.0), (1.0, 1.0)]), [(1.0, 1.0)]);
        assert_eq!(
            convex_hull(&[(2.0, 2.0), (0.0, 0.0), (1.0, 1.0)]),
            [(0.0, 0.0), (2.0, 2.0)]
        );
    }

    #[test]
    fn triangle_is_counter_clockwise() {
        let hull = convex_hull(&[(0.0, 1.0), (1.0, 0.0), (0.0, 0.0)]);
        assert_eq!(hull, [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]);
    }
}
