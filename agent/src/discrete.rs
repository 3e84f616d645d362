//! The continuous-time laws (18) and (24) in discrete time: how much gain one explicit step at
//! the world's dt can take, computed by each robot from what it knows of its own row of the
//! closed loop (the derivation, and what it guarantees, is in `docs/discrete-time.md`).
//!
//! Both laws have the form u_i = −g_i(e_i) e_i (+ ḣ_i) with e_i = ξ_i or ς_i a Laplacian row
//! (eqs. 15, 23) of w_i = Σ_j a_ij + a_ik terms and the effective gain
//!
//! g_i = (c_i + ρ_i) |k| + r / ‖e_i‖,  r = μ (eq. 18) or η (eq. 24), |k| = sqrt(Q/R).
//!
//! One forward-Euler step moves z_i = x_i − h_i (a follower: x_i) to
//! (1 − dt g_i w_i) z_i + dt g_i Σ_j a_ij z_j (+ dt g_i a_ik x_k): while dt g_i w_i ≤ 1/2 that is
//! a convex combination of the robot's own and its neighbours' (possibly delayed) values in
//! which the robot keeps at least half of its own, so no step overshoots, the largest distance to
//! the target never grows, and every eigenvalue of the step lies in the disc of radius 1/2 about
//! 1/2: errors decay without the period-2 oscillation that the literal step falls into once
//! c_i has grown or ‖e_i‖ is small (the limit cycle at the actuator limit). The bounded step
//! therefore applies g_i clipped to the budget γ_i = 1 / (2 dt w_i) ([`StepBound`]): far from
//! the formation it is the literal law, near it a linear law of gain γ_i, whose input falls with
//! the error. A target moving at speed σ is then followed with ‖e_i‖ ≤ σ / γ_i = 2 σ dt w_i.

use serde::{Deserialize, Serialize};

/// How eqs. (18) and (24) are stepped at the world's dt (`agent.gains.discretization`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Discretization {
    /// Each robot clips the gain it applies so that one explicit step keeps dt·g_i·w_i ≤ 1/2
    /// (module documentation), and c_i stops growing where c_i |k| alone would reach that. The
    /// default.
    #[default]
    Bounded,
    /// The laws as written, stepped with forward Euler: f(e) = e/‖e‖ and ċ_i = Q e_iᵀe_i without
    /// bound. Kept to show the difference: with a large c_i or a large w_i the step is unstable
    /// and the actuator limit turns it into a limit cycle.
    Literal,
}

/// The largest share dt·g_i·w_i of one step that a robot applies: half, so a robot always keeps
/// at least half of its own position in the convex combination (module documentation).
pub const STEP_SHARE: f64 = 0.5;

/// One robot's gain budget for one step (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepBound {
    /// γ_i = STEP_SHARE / (dt w_i): the most effective gain g_i (1/s) one step can take.
    pub budget: f64,
}

impl StepBound {
    /// The budget of a robot whose error's weights sum to `weight` (w_i; below 1, as for a
    /// robot that hears nobody, counts as 1), stepped every `dt` s.
    pub fn new(dt: f64, weight: f64) -> StepBound {
        StepBound {
            budget: STEP_SHARE / (dt * weight.max(1.0)),
        }
    }

    /// The largest coupling gain c_i worth integrating to: the one whose adaptive part alone,
    /// c_i |k|, takes the whole budget (`k` = |k| = sqrt(Q/R)).
    pub fn coupling_cap(&self, k: f64) -> f64 {
        self.budget / k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_keeps_half_the_step() {
        // Ten leaders of a complete cluster that hear their target: w = 10; dt = 10 ms.
        let b = StepBound::new(0.01, 10.0);
        assert!((b.budget - 5.0).abs() < 1e-12);
        assert!((b.coupling_cap(0.5) - 10.0).abs() < 1e-12);
        // A robot that hears nobody has no row to keep: it is given the budget of one term.
        assert_eq!(StepBound::new(0.01, 0.0), StepBound::new(0.01, 1.0));
    }

    #[test]
    fn discretization_is_written_in_snake_case_and_defaults_to_bounded() {
        assert_eq!(Discretization::default(), Discretization::Bounded);
        let d: Discretization = serde_json::from_str("\"literal\"").unwrap();
        assert_eq!(d, Discretization::Literal);
        assert!(serde_json::from_str::<Discretization>("\"euler\"").is_err());
    }
}
