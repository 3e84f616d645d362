//! The control laws of the paper as pure functions: the leaders' cluster formation tracking
//! (CFT) protocol, eqs. (15), (18), (19), and the followers' containment protocol, eqs. (23)–(25),
//! with unit edge weights a_ij = 1 for every neighbour heard.
//!
//! Sums over neighbours are taken in the order the caller gives them; callers pass neighbours in
//! peer-id order so that every process computes the same floating-point result.

use nalgebra::Vector2;

use crate::gains::Gains;

/// f(v) of eqs. (19) and (25): v/‖v‖, or 0 when v = 0 (or not finite).
pub fn unit_or_zero(v: Vector2<f64>) -> Vector2<f64> {
    let n = v.norm();
    if n > 0.0 && n.is_finite() {
        v / n
    } else {
        Vector2::zeros()
    }
}

/// ξ_i of eq. (15) with unit weights: Σ_j ((x_i − h_i) − (x_j − h_j)) + a_ik ((x_i − h_i) − x_k).
///
/// `own_z` is x_i − h_i, `neighbour_z` the x_j − h_j of the same-cluster leaders heard, and
/// `target` the cluster's target position x_k if leader i hears it (a_ik = 1), else `None`.
pub fn formation_error(
    own_z: Vector2<f64>,
    neighbour_z: impl IntoIterator<Item = Vector2<f64>>,
    target: Option<Vector2<f64>>,
) -> Vector2<f64> {
    let from_leaders = disagreement(own_z, neighbour_z);
    match target {
        Some(x_k) => from_leaders + (own_z - x_k),
        None => from_leaders,
    }
}

/// ς_i of eq. (23) with unit weights: Σ_j (x_i − x_j) over the cluster's leaders and followers
/// that follower i senses.
pub fn containment_error(
    own_x: Vector2<f64>,
    neighbours_x: impl IntoIterator<Item = Vector2<f64>>,
) -> Vector2<f64> {
    disagreement(own_x, neighbours_x)
}

/// Σ_j (own − other_j), the Laplacian row shared by eqs. (15) and (23).
fn disagreement(own: Vector2<f64>, others: impl IntoIterator<Item = Vector2<f64>>) -> Vector2<f64> {
    others
        .into_iter()
        .fold(Vector2::zeros(), |acc, other| acc + (own - other))
}

/// The adaptive coupling gain c_i of eq. (18), or ĉ_i of eq. (24).
///
/// It integrates ċ = Q eᵀe by forward Euler, so it never decreases.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveCoupling {
    value: f64,
}

impl AdaptiveCoupling {
    /// Starts at c_i(0) = `c0`; a negative or non-finite `c0` starts at 0 (the theorems need
    /// c_i(0) ≥ 0, and `Gains::validate` rejects such values up front).
    pub fn new(c0: f64) -> Self {
        let value = if c0.is_finite() { c0.max(0.0) } else { 0.0 };
        AdaptiveCoupling { value }
    }

    /// The current c_i.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// One forward-Euler step of ċ = Q eᵀe over `dt` seconds for the error `error` (ξ_i or ς_i).
    /// An increment that is negative or not finite (bad `q`, `dt` or error) is ignored, so c never
    /// decreases and never becomes NaN.
    pub fn advance(&mut self, error: Vector2<f64>, q: f64, dt: f64) {
        let increment = q * error.norm_squared() * dt;
        if increment.is_finite() && increment > 0.0 {
            self.value += increment;
        }
    }
}

/// u_i of eq. (18), the leaders' CFT input: (c_i + ρ_i) K ξ_i + ḣ_i − μ f(ξ_i), with
/// ρ_i = sqrt(QR) ξ_iᵀξ_i, K = −sqrt(Q/R) I and `dh` = ḣ_i, the velocity of leader i's slot.
pub fn formation_tracking_control(
    xi: Vector2<f64>,
    coupling: f64,
    gains: &Gains,
    dh: Vector2<f64>,
) -> Vector2<f64> {
    adaptive_feedback(xi, coupling, gains, gains.mu) + dh
}

/// u_i of eq. (24), the followers' containment input: (ĉ_i + ρ̂_i) K ς_i − η f(ς_i), with
/// ρ̂_i = sqrt(QR) ς_iᵀς_i.
pub fn containment_control(varsigma: Vector2<f64>, coupling: f64, gains: &Gains) -> Vector2<f64> {
    adaptive_feedback(varsigma, coupling, gains, gains.eta)
}

/// (c + ρ(e)) K e − robust f(e), the part eqs. (18) and (24) have in common.
fn adaptive_feedback(e: Vector2<f64>, coupling: f64, gains: &Gains, robust: f64) -> Vector2<f64> {
    e * ((coupling + gains.rho(e)) * gains.k_gain()) - unit_or_zero(e) * robust
}

/// Limits ‖u‖ to `limit` keeping its direction (the actuator saturation ‖u_i‖ ≤ σ_max). A
/// non-finite input, or a limit that is not a number ≥ 0, gives zero: a robot never moves on
/// garbage.
pub fn saturate(u: Vector2<f64>, limit: f64) -> Vector2<f64> {
    let n = u.norm();
    if !n.is_finite() || limit.is_nan() || limit <= 0.0 {
        return Vector2::zeros();
    }
    if n > limit { u * (limit / n) } else { u }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn f_is_the_unit_vector_or_zero() {
        assert!((unit_or_zero(v(3.0, -4.0)) - v(0.6, -0.8)).norm() < 1e-15);
        assert_eq!(unit_or_zero(v(0.0, 0.0)), v(0.0, 0.0));
        assert_eq!(unit_or_zero(v(f64::NAN, 1.0)), v(0.0, 0.0));
    }

    #[test]
    fn formation_error_is_a_laplacian_row() {
        // Leader at z = (1, 0), neighbours at (0, 0) and (1, 2), target at (0, 1):
        // (1,0) + (0,-2) + (1,-1) = (2,-3).
        let xi = formation_error(v(1.0, 0.0), [v(0.0, 0.0), v(1.0, 2.0)], Some(v(0.0, 1.0)));
        assert_eq!(xi, v(2.0, -3.0));
        let xi = formation_error(v(1.0, 0.0), [v(0.0, 0.0), v(1.0, 2.0)], None);
        assert_eq!(xi, v(1.0, -2.0));
        assert_eq!(containment_error(v(1.0, 1.0), []), v(0.0, 0.0));
    }

    #[test]
    fn coupling_integrates_q_e_squared_and_never_decreases() {
        let mut c = AdaptiveCoupling::new(0.5);
        c.advance(v(3.0, 4.0), 0.1, 0.01);
        assert!((c.value() - (0.5 + 0.1 * 25.0 * 0.01)).abs() < 1e-15);
        let before = c.value();
        c.advance(v(1.0, 0.0), -1.0, 0.01);
        c.advance(v(f64::NAN, 0.0), 0.1, 0.01);
        c.advance(v(1.0, 0.0), 0.1, -0.01);
        assert_eq!(c.value(), before);
        assert_eq!(AdaptiveCoupling::new(-2.0).value(), 0.0);
        assert_eq!(AdaptiveCoupling::new(f64::NAN).value(), 0.0);
    }

    #[test]
    fn cft_and_containment_inputs_follow_eqs_18_and_24() {
        let g = Gains {
            q: 0.04,
            r: 1.0,
            mu: 0.3,
            eta: 0.5,
            ..Gains::default()
        };
        let xi = v(2.0, 0.0);
        // k = -0.2, rho = 0.2 * 4 = 0.8: (1 + 0.8)(-0.2)(2, 0) + (0, 0.1) - 0.3 (1, 0)
        let u = formation_tracking_control(xi, 1.0, &g, v(0.0, 0.1));
        assert!((u - v(-0.72 - 0.3, 0.1)).norm() < 1e-12, "{u}");
        let u = containment_control(xi, 1.0, &g);
        assert!((u - v(-0.72 - 0.5, 0.0)).norm() < 1e-12, "{u}");
        // At zero error only the slot velocity remains.
        assert_eq!(
            formation_tracking_control(v(0.0, 0.0), 3.0, &g, v(0.1, 0.2)),
            v(0.1, 0.2)
        );
    }

    #[test]
    fn saturation_keeps_direction_and_rejects_garbage() {
        assert!((saturate(v(3.0, 4.0), 1.0) - v(0.6, 0.8)).norm() < 1e-15);
        assert_eq!(saturate(v(0.3, 0.4), 1.0), v(0.3, 0.4));
        assert_eq!(saturate(v(f64::INFINITY, 0.0), 1.0), v(0.0, 0.0));
        assert_eq!(saturate(v(1.0, 0.0), f64::NAN), v(0.0, 0.0));
        assert_eq!(saturate(v(1.0, 0.0), f64::INFINITY), v(1.0, 0.0));
    }
}
