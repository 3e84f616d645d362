//! The link model's configuration, read from a scenario's `[net.link]`, and its validation.

use serde::{Deserialize, Serialize};

/// Delay, jitter and loss applied to every directed link, e.g.
///
/// ```toml
/// [net.link]
/// delay_s = 0.05
/// jitter = { kind = "uniform", half_width_s = 0.01 }
/// loss = { kind = "gilbert_elliott", p_good_to_bad = 0.01, p_bad_to_good = 0.3 }
/// ```
///
/// Every field has a default (no delay beyond the one-tick minimum, no jitter, no loss).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkConfig {
    /// Constant part of the delay (s), finite and >= 0.
    pub delay_s: f64,
    /// Random part of the delay, drawn per packet.
    pub jitter: Jitter,
    /// Packet loss process.
    pub loss: Loss,
}

/// Random part of a packet's delay. The total delay is clamped at 0 before it is turned into
/// ticks (where the one-tick minimum then applies). `None {}` has braces so that a stray field
/// next to `kind = "none"` is rejected rather than ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Jitter {
    /// No jitter: every packet has the constant delay (the default).
    None {},
    /// Delay + U(-h, h).
    Uniform {
        /// Half width h (s), finite and >= 0.
        half_width_s: f64,
    },
    /// Delay + N(0, std²).
    Normal {
        /// Standard deviation (s), finite and >= 0.
        std_s: f64,
    },
}

/// Packet loss process of a directed link. `None {}` has braces so that a stray field next to
/// `kind = "none"` is rejected rather than ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Loss {
    /// Every packet arrives (the default).
    None {},
    /// Every packet is lost independently with probability `p`.
    Bernoulli {
        /// Loss probability in [0, 1].
        p: f64,
    },
    /// Two-state Markov chain (good, bad) per directed link, stepped once per packet; in each
    /// state a packet is lost with that state's probability. Gives loss in bursts: with
    /// `loss_good = 0` and `loss_bad = 1` the mean burst length is 1 / `p_bad_to_good` and the
    /// long-run loss rate `p_good_to_bad` / (`p_good_to_bad` + `p_bad_to_good`).
    GilbertElliott {
        /// Probability of moving from good to bad at a packet, in [0, 1].
        p_good_to_bad: f64,
        /// Probability of moving from bad to good at a packet, in [0, 1].
        p_bad_to_good: f64,
        /// Loss probability in the good state, in [0, 1]; default 0.
        #[serde(default)]
        loss_good: f64,
        /// Loss probability in the bad state, in [0, 1]; default 1.
        #[serde(default = "certain")]
        loss_bad: f64,
    },
}

impl Default for Jitter {
    fn default() -> Self {
        Jitter::None {}
    }
}

impl Default for Loss {
    fn default() -> Self {
        Loss::None {}
    }
}

/// Serde default of [`Loss::GilbertElliott::loss_bad`].
fn certain() -> f64 {
    1.0
}

/// Why a link configuration (or the tick length it is used with) cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinkConfigError {
    /// A number is outside its allowed range.
    #[error("{field} must be {expected}, got {got}")]
    OutOfRange {
        /// Path of the offending field, e.g. `net.link.loss.p`.
        field: String,
        /// The allowed range, in words.
        expected: &'static str,
        /// The value found.
        got: f64,
    },
}

/// The allowed range of a configured number.
#[derive(Clone, Copy)]
enum Range {
    /// A finite value >= 0 (durations that may be zero).
    NonNegative,
    /// A finite value > 0 (the tick length).
    Positive,
    /// A probability.
    Probability,
}

impl Range {
    /// The range in words, as error messages print it.
    fn describe(self) -> &'static str {
        match self {
            Range::NonNegative => "finite and >= 0",
            Range::Positive => "finite and > 0",
            Range::Probability => "in [0, 1]",
        }
    }

    /// Whether `value` lies in the range (NaN never does).
    fn contains(self, value: f64) -> bool {
        match self {
            Range::NonNegative => value.is_finite() && value >= 0.0,
            Range::Positive => value.is_finite() && value > 0.0,
            Range::Probability => (0.0..=1.0).contains(&value),
        }
    }

    /// `Ok` if `value` lies in the range, else the error naming `field`.
    fn check(self, field: &str, value: f64) -> Result<(), LinkConfigError> {
        if self.contains(value) {
            Ok(())
        } else {
            Err(LinkConfigError::OutOfRange {
                field: field.to_owned(),
                expected: self.describe(),
                got: value,
            })
        }
    }
}

impl LinkConfig {
    /// Checks every field; the error names the first offending field by its path under `[net.link]`
    /// (e.g. "net.link.loss.p must be in [0, 1], got 1.5").
    pub fn validate(&self) -> Result<(), LinkConfigError> {
        use Range::{NonNegative, Probability};
        NonNegative.check("net.link.delay_s", self.delay_s)?;
        match self.jitter {
            Jitter::None {} => {}
            Jitter::Uniform { half_width_s } => {
                NonNegative.check("net.link.jitter.half_width_s", half_width_s)?
            }
            Jitter::Normal { std_s } => NonNegative.check("net.link.jitter.std_s", std_s)?,
        }
        match self.loss {
            Loss::None {} => {}
            Loss::Bernoulli { p } => Probability.check("net.link.loss.p", p)?,
            Loss::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                Probability.check("net.link.loss.p_good_to_bad", p_good_to_bad)?;
                Probability.check("net.link.loss.p_bad_to_good", p_bad_to_good)?;
                Probability.check("net.link.loss.loss_good", loss_good)?;
                Probability.check("net.link.loss.loss_bad", loss_bad)?;
            }
        }
        Ok(())
    }
}

/// Checks the tick length (s) the link model turns delays into ticks with.
pub(super) fn check_tick(dt_s: f64) -> Result<(), LinkConfigError> {
    Range::Positive.check("dt_s", dt_s)
}
