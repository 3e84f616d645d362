//! The control laws of the paper as pure functions: the leaders' cluster formation tracking
//! (CFT) protocol, eqs. (15), (18), (19), and the followers' containment protocol, eqs. (23)–(25),
//! with unit edge weights a_ij = 1 for every neighbour heard, stepped at the world's dt as
//! [`Discretization`] says (see [`crate::discrete`]).
//!
//! Sums over neighbours are taken in the order the caller gives them; callers pass neighbours in
//! peer-id order so that every process computes the same floating-point result.

use nalgebra::Vector2;

use crate::discrete::{Discretization, StepBound};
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

/// One robot's row of the closed loop: its error (ξ_i of eq. 15 or ς_i of eq. 23) and the sum
/// of its weights, w_i = Σ_j a_ij + a_ik (the row sum of L + B): the number of terms with unit
/// weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorRow {
    /// ξ_i or ς_i.
    pub error: Vector2<f64>,
    /// w_i: the weights of the neighbours heard, plus the target's for a leader pinned to it.
    pub weight: f64,
}

impl ErrorRow {
    /// No row: a robot outside every cluster, or with no slot in it.
    pub const NONE: ErrorRow = ErrorRow {
        error: Vector2::new(0.0, 0.0),
        weight: 0.0,
    };
}

/// ξ_i of eq. (15) with unit weights: Σ_j ((x_i − h_i) − (x_j − h_j)) + a_ik ((x_i − h_i) − x_k).
///
/// `own_z` is x_i − h_i, `neighbour_z` the x_j − h_j of the same-cluster leaders heard, and
/// `target` the cluster's target position x_k if leader i hears it (a_ik = 1), else `None`.
pub fn formation_error(
    own_z: Vector2<f64>,
    neighbour_z: impl IntoIterator<Item = Vector2<f64>>,
    target: Option<Vector2<f64>>,
) -> ErrorRow {
    weighted_formation_error(own_z, neighbour_z, 1.0, target)
}

/// ξ_i of eq. (15) with every neighbour weighted a_ij = `neighbour_weight` and the target
/// a_ik = 1: α_i Σ_j ((x_i − h_i) − (x_j − h_j)) + a_ik ((x_i − h_i) − x_k). With a weight of 1
/// it is [`formation_error`], bit for bit; the delay-aware weight is
/// [`crate::delay_weight::neighbour_weight`].
pub fn weighted_formation_error(
    own_z: Vector2<f64>,
    neighbour_z: impl IntoIterator<Item = Vector2<f64>>,
    neighbour_weight: f64,
    target: Option<Vector2<f64>>,
) -> ErrorRow {
    let row = disagreement(own_z, neighbour_z);
    let row = ErrorRow {
        error: row.error * neighbour_weight,
        weight: row.weight * neighbour_weight,
    };
    match target {
        Some(x_k) => ErrorRow {
            error: row.error + (own_z - x_k),
            weight: row.weight + 1.0,
        },
        None => row,
    }
}

/// ς_i of eq. (23) with unit weights: Σ_j (x_i − x_j) over the cluster's leaders and followers
/// that follower i senses.
pub fn containment_error(
    own_x: Vector2<f64>,
    neighbours_x: impl IntoIterator<Item = Vector2<f64>>,
) -> ErrorRow {
    disagreement(own_x, neighbours_x)
}

/// Σ_j (own − other_j), the Laplacian row shared by eqs. (15) and (23).
fn disagreement(own: Vector2<f64>, others: impl IntoIterator<Item = Vector2<f64>>) -> ErrorRow {
    others
        .into_iter()
        .fold(ErrorRow::NONE, |acc, other| ErrorRow {
            error: acc.error + (own - other),
            weight: acc.weight + 1.0,
        })
}

/// The adaptive coupling gain c_i of eq. (18), or ĉ_i of eq. (24).
///
/// It integrates ċ = Q eᵀe by forward Euler, so it never decreases; under
/// [`Discretization::Bounded`] it stops at [`StepBound::coupling_cap`], past which a larger
/// c_i could not be applied anyway (conditional integration, so c_i ≤ max(c_i(0), 1/(2 dt |k|))).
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

    /// One forward-Euler step of ċ = Q eᵀe over `dt` seconds for the row `row`, as
    /// `gains.discretization` says. An increment that is negative or not finite (bad `q`, `dt`
    /// or error) is ignored, so c never decreases and never becomes NaN; a bounded c at or above
    /// its cap stays where it is.
    pub fn advance(&mut self, row: ErrorRow, gains: &Gains, dt: f64) {
        let increment = gains.q * row.error.norm_squared() * dt;
        if !(increment.is_finite() && increment > 0.0) {
            return;
        }
        match gains.discretization {
            Discretization::Literal => self.value += increment,
            Discretization::Bounded => {
                let cap = StepBound::new(dt, row.weight).coupling_cap(-gains.k_gain());
                if self.value < cap {
                    self.value = (self.value + increment).min(cap);
                }
            }
        }
    }
}

/// The feedback part of a law, u = −g e, and the effective gain g it applied (1/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feedback {
    /// The control input (m/s), before saturation and avoidance.
    pub u: Vector2<f64>,
    /// g_i with −g_i e_i the feedback part of u (see [`crate::discrete`]); at e_i = 0 the
    /// adaptive part alone.
    pub gain: f64,
}

impl Feedback {
    /// No input: a robot that holds still.
    pub const NONE: Feedback = Feedback {
        u: Vector2::new(0.0, 0.0),
        gain: 0.0,
    };
}

/// u_i of eq. (18), the leaders' CFT input: (c_i + ρ_i) K ξ_i + ḣ_i − μ f(ξ_i), with
/// ρ_i = sqrt(QR) ξ_iᵀξ_i, K = −sqrt(Q/R) I and `dh` = ḣ_i, the velocity of leader i's slot,
/// stepped every `dt` s.
pub fn formation_tracking_control(
    xi: ErrorRow,
    coupling: f64,
    gains: &Gains,
    dh: Vector2<f64>,
    dt: f64,
) -> Feedback {
    let f = adaptive_feedback(xi, coupling, gains, gains.mu, dt);
    Feedback { u: f.u + dh, ..f }
}

/// u_i of eq. (24), the followers' containment input: (ĉ_i + ρ̂_i) K ς_i − η f(ς_i), with
/// ρ̂_i = sqrt(QR) ς_iᵀς_i, stepped every `dt` s.
pub fn containment_control(varsigma: ErrorRow, coupling: f64, gains: &Gains, dt: f64) -> Feedback {
    adaptive_feedback(varsigma, coupling, gains, gains.eta, dt)
}

/// (c + ρ(e)) K e − r f(e), the part eqs. (18) and (24) have in common, written −g e with the
/// effective gain g = (c + ρ)|k| + r/‖e‖: literally, or with g clipped to the step's budget so
/// that dt g w ≤ 1/2 ([`StepBound`]).
fn adaptive_feedback(
    row: ErrorRow,
    coupling: f64,
    gains: &Gains,
    robust: f64,
    dt: f64,
) -> Feedback {
    let e = row.error;
    let norm = e.norm();
    let robust_gain = if norm > 0.0 { robust / norm } else { 0.0 };
    let literal = (coupling + gains.rho(e)) * -gains.k_gain() + robust_gain;
    let gain = match gains.discretization {
        Discretization::Literal => literal,
        Discretization::Bounded => literal.min(StepBound::new(dt, row.weight).budget),
    };
    if !gain.is_finite() {
        return Feedback {
            u: Vector2::zeros(),
            gain: 0.0,
        };
    }
    Feedback { u: -e * gain, gain }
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

    fn row(error: Vector2<f64>, weight: usize) -> ErrorRow {
        ErrorRow {
            error,
            weight: weight as f64,
        }
    }

    fn literal() -> Gains {
        Gains {
            discretization: Discretization::Literal,
            ..Gains::default()
        }
    }

    #[test]
    fn f_is_the_unit_vector_or_zero() {
        assert!((unit_or_zero(v(3.0, -4.0)) - v(0.6, -0.8)).norm() < 1e-15);
        assert_eq!(unit_or_zero(v(0.0, 0.0)), v(0.0, 0.0));
        assert_eq!(unit_or_zero(v(f64::NAN, 1.0)), v(0.0, 0.0));
    }

    #[test]
    fn formation_error_is_a_laplacian_row_with_its_weight() {
        // Leader at z = (1, 0), neighbours at (0, 0) and (1, 2), target at (0, 1):
        // (1,0) + (0,-2) + (1,-1) = (2,-3), three terms.
        let xi = formation_error(v(1.0, 0.0), [v(0.0, 0.0), v(1.0, 2.0)], Some(v(0.0, 1.0)));
        assert_eq!(xi, row(v(2.0, -3.0), 3));
        let xi = formation_error(v(1.0, 0.0), [v(0.0, 0.0), v(1.0, 2.0)], None);
        assert_eq!(xi, row(v(1.0, -2.0), 2));
        assert_eq!(containment_error(v(1.0, 1.0), []), row(v(0.0, 0.0), 0));
    }

    #[test]
    fn a_neighbour_weight_scales_the_neighbour_terms_alone() {
        let (own, others, target) = (v(1.0, 0.0), [v(0.0, 0.0), v(1.0, 2.0)], Some(v(0.0, 1.0)));
        // 0.25 (1, −2) + (1, −1), weight 0.25 · 2 + 1.
        let xi = weighted_formation_error(own, others, 0.25, target);
        assert_eq!(
            xi,
            ErrorRow {
                error: v(1.25, -1.5),
                weight: 1.5
            }
        );
        // Weight 1 is the paper's row, bit for bit.
        let third = 1.0 / 3.0;
        let odd = [v(third, 0.1), v(-0.7, third)];
        assert_eq!(
            weighted_formation_error(own, odd, 1.0, target),
            formation_error(own, odd, target)
        );
    }

    #[test]
    fn literal_coupling_integrates_q_e_squared_and_never_decreases() {
        let g = Gains {
            q: 0.1,
            ..literal()
        };
        let mut c = AdaptiveCoupling::new(0.5);
        c.advance(row(v(3.0, 4.0), 1), &g, 0.01);
        assert!((c.value() - (0.5 + 0.1 * 25.0 * 0.01)).abs() < 1e-15);
        let before = c.value();
        c.advance(
            row(v(1.0, 0.0), 1),
            &Gains {
                q: -1.0,
                ..g.clone()
            },
            0.01,
        );
        c.advance(row(v(f64::NAN, 0.0), 1), &g, 0.01);
        c.advance(row(v(1.0, 0.0), 1), &g, -0.01);
        assert_eq!(c.value(), before);
        assert_eq!(AdaptiveCoupling::new(-2.0).value(), 0.0);
        assert_eq!(AdaptiveCoupling::new(f64::NAN).value(), 0.0);
    }

    #[test]
    fn bounded_coupling_stops_at_its_cap_and_never_decreases() {
        let g = Gains::default();
        let k = -g.k_gain();
        let cap = StepBound::new(0.01, 4.0).coupling_cap(k);
        let mut c = AdaptiveCoupling::new(1.0);
        let far = row(v(100.0, 0.0), 4);
        c.advance(far, &g, 0.01);
        assert!(c.value() <= cap + 1e-12 && c.value() > 1.0, "{}", c.value());
        for _ in 0..1000 {
            c.advance(far, &g, 0.01);
        }
        assert!((c.value() - cap).abs() < 1e-12);
        // More neighbours lower the cap; c stays where it is rather than decreasing.
        c.advance(row(v(100.0, 0.0), 40), &g, 0.01);
        assert!((c.value() - cap).abs() < 1e-12);
    }

    #[test]
    fn literal_cft_and_containment_inputs_follow_eqs_18_and_24() {
        let g = Gains {
            q: 0.04,
            r: 1.0,
            mu: 0.3,
            eta: 0.5,
            ..literal()
        };
        let xi = row(v(2.0, 0.0), 3);
        // k = -0.2, rho = 0.2 * 4 = 0.8: (1 + 0.8)(-0.2)(2, 0) + (0, 0.1) - 0.3 (1, 0)
        let u = formation_tracking_control(xi, 1.0, &g, v(0.0, 0.1), 0.01).u;
        assert!((u - v(-0.72 - 0.3, 0.1)).norm() < 1e-12, "{u}");
        let u = containment_control(xi, 1.0, &g, 0.01).u;
        assert!((u - v(-0.72 - 0.5, 0.0)).norm() < 1e-12, "{u}");
        // At zero error only the slot velocity remains.
        let at_zero = formation_tracking_control(row(v(0.0, 0.0), 3), 3.0, &g, v(0.1, 0.2), 0.01);
        assert_eq!(at_zero.u, v(0.1, 0.2));
    }

    #[test]
    fn bounded_inputs_agree_with_the_literal_law_within_the_budget() {
        let g = Gains::default();
        let lit = literal();
        // One step of 10 ms with three terms: budget 16.7/s; at ‖ξ‖ = 0.5 the literal gain is
        // (1 + 0.0079) 0.316 + 0.3 / 0.5 = 0.92/s.
        let xi = row(v(0.3, -0.4), 3);
        let bounded = formation_tracking_control(xi, 1.0, &g, v(0.0, 0.1), 0.01);
        let literal = formation_tracking_control(xi, 1.0, &lit, v(0.0, 0.1), 0.01);
        assert!((bounded.u - literal.u).norm() < 1e-12);
        assert!((bounded.gain - literal.gain).abs() < 1e-12);
    }

    #[test]
    fn bounded_inputs_keep_the_step_share_and_fall_with_the_error() {
        let g = Gains::default();
        let dt = 0.01;
        let mut previous = f64::INFINITY;
        // From far outside the cap down into the boundary layer, with a large coupling.
        for e in [1e3, 10.0, 1.0, 0.1, 0.01, 1e-4, 0.0] {
            let xi = row(v(e, 0.0), 10);
            let f = formation_tracking_control(xi, 500.0, &g, v(0.0, 0.0), dt);
            assert!(dt * f.gain * 10.0 <= 0.5 + 1e-12, "e {e}: gain {}", f.gain);
            assert!(f.u.norm() <= previous, "e {e}: |u| {}", f.u.norm());
            previous = f.u.norm();
        }
        assert_eq!(previous, 0.0);
        // The literal law asks for the robust gain μ however small the error.
        let f =
            formation_tracking_control(row(v(1e-4, 0.0), 10), 500.0, &literal(), v(0.0, 0.0), dt);
        assert!(f.u.norm() >= g.mu, "{}", f.u.norm());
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
