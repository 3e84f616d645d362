//! Gains of the CFT protocol (eq. 18) and the containment protocol (eq. 24), as written in a
//! scenario's `[agent.gains]`, with the conditions of Theorems 2 and 3 checked up front.
//!
//! # Defaults
//!
//! The defaults are for robots with an actuator limit of about 0.5–1 m/s, stepped at dt = 0.01 s
//! with the bounded discretization ([`crate::discrete`]):
//!
//! - `q = 0.01`, `r = 0.1`: Q/R = 0.1, in the range the paper's Fig. 10(b) explores (0.01–0.2),
//!   beyond which faster responses stop paying off because the actuators saturate; so
//!   k = −sqrt(Q/R) ≈ −0.32. The coupling gain integrates ċ = Q ξᵀξ over the whole approach,
//!   while the robots are saturated and ξ is large; the bounded discretization stops it where
//!   one explicit step can no longer apply it (c_i |k| = 1/(4 dt w_i)), the literal one lets it
//!   grow (to c ≈ 25 for six leaders starting 7 m from their slots, far more with ten).
//! - `target_speed_bound = 0.2` m/s (σ), `mu = 0.3` m/s (μ > σ, Theorem 2), `eta = 0.4` m/s
//!   (η > μ, Theorem 3): each robust term stays below the actuator limit, so the linear part still
//!   has authority. Literally stepped, the discontinuous terms chatter by μ dt = 3 mm and
//!   η dt = 4 mm per step; bounded, they act linearly inside a boundary layer.
//! - `initial_coupling = 1`: c_i(0) = ĉ_i(0) ≥ 0 (Theorems 2, 3). A positive start gives the linear
//!   part a gain of |k| ≈ 0.3 /s from the first tick instead of waiting for ċ to build it up.
//! - `discretization = "bounded"`; `"literal"` steps the laws as written.
//! - `delay_aware = true`, `delay_rate = 0.35` /s: a pinned leader's neighbour terms are weighted
//!   down once their states are old enough that unit weights would let its error decay slower
//!   than λ = 0.35 /s (`crate::delay_weight`; for ten leaders from about 0.3 s of delay on);
//!   below that the weights are the paper's.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::delay_weight::DEFAULT_DELAY_RATE;
use crate::discrete::Discretization;

/// Gains of the leaders' CFT protocol (eq. 18) and the followers' containment protocol (eq. 24).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gains {
    /// Q > 0: weight of the error in the coupling-gain adaptation ċ = Q ξᵀξ and in K = −sqrt(Q/R) I.
    pub q: f64,
    /// R > 0: the control weight in K = −sqrt(Q/R) I and ρ = sqrt(QR) ξᵀξ.
    pub r: f64,
    /// μ (m/s): the leaders' robust gain against the target's motion in eq. (18).
    pub mu: f64,
    /// η (m/s): the followers' robust gain against the leaders' motion in eq. (24).
    pub eta: f64,
    /// σ (m/s) of Theorems 2 and 3: the bound on the targets' speed that μ must exceed.
    pub target_speed_bound: f64,
    /// c_i(0) = ĉ_i(0) ≥ 0: the initial coupling gain of eqs. (18) and (24).
    pub initial_coupling: f64,
    /// Run with gains that violate η > μ > σ (outside what Theorems 2 and 3 prove).
    pub allow_unproven_gains: bool,
    /// How the laws are stepped at the world's dt: `"bounded"` (default) or `"literal"`.
    pub discretization: Discretization,
    /// Weight a pinned leader's neighbour terms by the age of their states, so that its error
    /// keeps decaying at `delay_rate` however long the delay (`crate::delay_weight`). Default
    /// true; false: unit weights, the paper's law.
    pub delay_aware: bool,
    /// λ (1/s): the decay rate the delay-aware weight keeps, finite and > 0.
    pub delay_rate: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            q: 0.01,
            r: 0.1,
            mu: 0.3,
            eta: 0.4,
            target_speed_bound: 0.2,
            initial_coupling: 1.0,
            allow_unproven_gains: false,
            discretization: Discretization::Bounded,
            delay_aware: true,
            delay_rate: DEFAULT_DELAY_RATE,
        }
    }
}

/// Why a set of gains is rejected; each message names the `agent.gains` field(s) at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainError {
    /// A gain is NaN or infinite.
    #[error("agent.gains.{field} must be a finite number, got {value}")]
    NotFinite {
        /// The field's name inside `agent.gains`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A gain that must be strictly positive is not.
    #[error("agent.gains.{field} must be greater than 0, got {value}")]
    NotPositive {
        /// The field's name inside `agent.gains`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A gain that must not be negative is.
    #[error("agent.gains.{field} must not be negative, got {value}")]
    Negative {
        /// The field's name inside `agent.gains`.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// η ≤ μ: Theorem 3 does not apply.
    #[error(
        "agent.gains: eta ({eta}) must be greater than mu ({mu}) for containment (Theorem 3); \
         set allow_unproven_gains = true to run anyway"
    )]
    EtaNotAboveMu {
        /// The followers' robust gain η.
        eta: f64,
        /// The leaders' robust gain μ.
        mu: f64,
    },
    /// μ ≤ σ: Theorem 2 does not apply.
    #[error(
        "agent.gains: mu ({mu}) must be greater than target_speed_bound ({target_speed_bound}) \
         for formation tracking of moving targets (Theorem 2); set allow_unproven_gains = true \
         to run anyway"
    )]
    MuNotAboveTargetSpeed {
        /// The leaders' robust gain μ.
        mu: f64,
        /// The bound σ on the targets' speed.
        target_speed_bound: f64,
    },
}

impl Gains {
    /// Checks the gains: all finite, Q, R, μ > 0, c(0), η, σ ≥ 0, and, unless
    /// `allow_unproven_gains`, η > μ (Theorem 3) and μ > σ (Theorem 2).
    pub fn validate(&self) -> Result<(), GainError> {
        let fields = [
            ("q", self.q),
            ("r", self.r),
            ("mu", self.mu),
            ("eta", self.eta),
            ("target_speed_bound", self.target_speed_bound),
            ("initial_coupling", self.initial_coupling),
            ("delay_rate", self.delay_rate),
        ];
        if let Some(&(field, value)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(GainError::NotFinite { field, value });
        }
        for (field, value) in [
            ("q", self.q),
            ("r", self.r),
            ("mu", self.mu),
            ("delay_rate", self.delay_rate),
        ] {
            if value <= 0.0 {
                return Err(GainError::NotPositive { field, value });
            }
        }
        for (field, value) in [
            ("initial_coupling", self.initial_coupling),
            ("eta", self.eta),
            ("target_speed_bound", self.target_speed_bound),
        ] {
            if value < 0.0 {
                return Err(GainError::Negative { field, value });
            }
        }
        if self.allow_unproven_gains {
            return Ok(());
        }
        if self.eta <= self.mu {
            return Err(GainError::EtaNotAboveMu {
                eta: self.eta,
                mu: self.mu,
            });
        }
        if self.mu <= self.target_speed_bound {
            return Err(GainError::MuNotAboveTargetSpeed {
                mu: self.mu,
                target_speed_bound: self.target_speed_bound,
            });
        }
        Ok(())
    }

    /// k of the feedback matrix K = k I_n in eqs. (18) and (24): k = −sqrt(Q/R).
    pub fn k_gain(&self) -> f64 {
        -(self.q / self.r).sqrt()
    }

    /// ρ_i = sqrt(QR) eᵀe of eq. (18) (ρ̂_i of eq. 24), for the error e = ξ_i or ς_i.
    pub fn rho(&self, e: Vector2<f64>) -> f64 {
        (self.q * self.r).sqrt() * e.norm_squared()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_satisfy_theorems_2_and_3() {
        assert_eq!(Gains::default().validate(), Ok(()));
    }

    #[test]
    fn eta_not_above_mu_is_rejected_naming_both() {
        let g = Gains {
            eta: 0.25,
            mu: 0.3,
            ..Gains::default()
        };
        let err = g.validate().unwrap_err();
        assert_eq!(err, GainError::EtaNotAboveMu { eta: 0.25, mu: 0.3 });
        let msg = err.to_string();
        assert!(
            msg.contains("eta (0.25)") && msg.contains("mu (0.3)"),
            "{msg}"
        );
        assert!(
            msg.contains("Theorem 3") && msg.contains("allow_unproven_gains"),
            "{msg}"
        );
    }

    #[test]
    fn mu_not_above_target_speed_is_rejected_naming_both() {
        let g = Gains {
            mu: 0.2,
            target_speed_bound: 0.2,
            ..Gains::default()
        };
        let msg = g.validate().unwrap_err().to_string();
        assert!(
            msg.contains("mu (0.2)") && msg.contains("target_speed_bound (0.2)"),
            "{msg}"
        );
        assert!(msg.contains("Theorem 2"), "{msg}");
    }

    #[test]
    fn allow_unproven_gains_accepts_what_the_theorems_do_not_cover() {
        let g = Gains {
            eta: 0.1,
            mu: 0.3,
            target_speed_bound: 0.5,
            ..Gains::default()
        };
        assert!(g.validate().is_err());
        let g = Gains {
            allow_unproven_gains: true,
            ..g
        };
        assert_eq!(g.validate(), Ok(()));
    }

    #[test]
    fn allow_unproven_gains_still_rejects_meaningless_values() {
        let base = Gains {
            allow_unproven_gains: true,
            ..Gains::default()
        };
        let g = Gains {
            r: 0.0,
            ..base.clone()
        };
        assert_eq!(
            g.validate(),
            Err(GainError::NotPositive {
                field: "r",
                value: 0.0
            })
        );
        let g = Gains {
            initial_coupling: -1.0,
            ..base
        };
        let msg = g.validate().unwrap_err().to_string();
        assert!(msg.starts_with("agent.gains.initial_coupling"), "{msg}");
        for bad in [0.0, -0.35, f64::NAN] {
            let g = Gains {
                delay_rate: bad,
                ..Gains::default()
            };
            let msg = g.validate().unwrap_err().to_string();
            assert!(msg.starts_with("agent.gains.delay_rate"), "{msg}");
        }
    }

    #[test]
    fn nan_is_rejected_naming_its_field() {
        let g = Gains {
            q: f64::NAN,
            ..Gains::default()
        };
        let msg = g.validate().unwrap_err().to_string();
        assert!(
            msg.starts_with("agent.gains.q must be a finite number"),
            "{msg}"
        );
        let g = Gains {
            eta: f64::INFINITY,
            ..Gains::default()
        };
        assert!(
            g.validate()
                .unwrap_err()
                .to_string()
                .starts_with("agent.gains.eta ")
        );
    }

    #[test]
    fn unknown_fields_are_rejected_and_missing_ones_default() {
        let err = serde_json::from_str::<Gains>(r#"{"q": 0.1, "gamma": 2}"#).unwrap_err();
        assert!(err.to_string().contains("gamma"), "{err}");
        let g: Gains = serde_json::from_str(r#"{"mu": 0.35}"#).unwrap();
        assert_eq!(
            g,
            Gains {
                mu: 0.35,
                ..Gains::default()
            }
        );
    }

    #[test]
    fn k_and_rho_follow_their_definitions() {
        let g = Gains {
            q: 0.4,
            r: 0.1,
            ..Gains::default()
        };
        assert!((g.k_gain() + 2.0).abs() < 1e-12);
        assert!((g.rho(Vector2::new(3.0, 4.0)) - 0.2 * 25.0).abs() < 1e-12);
    }
}
