//! Chatter, as the law tests count it: robots whose input reverses from one step to the next
//! (a limit cycle of period two reverses every step).

use nalgebra::Vector2;

/// How many robots reversed their input from one step to the next (u(t) · u(t − dt) < 0, both
/// inputs above 1 mm/s so that rounding about zero does not count).
pub fn reversals(before: &[Vector2<f64>], after: &[Vector2<f64>]) -> usize {
    let moving = |u: &Vector2<f64>| u.norm() > 1e-3;
    before
        .iter()
        .zip(after)
        .filter(|(a, b)| moving(a) && moving(b) && a.dot(b) < 0.0)
        .count()
}
