//! The link model, applied on the receiving side of every directed link (sender → receiver)
//! before a robot sees a message: loss (Bernoulli, Gilbert–Elliott bursts or a range-dependent
//! radio), duplicates, constant delay plus jitter, and a capacity per link and tick, each link
//! with the values `[net.link]` and its overrides give it. With `[net.link.grape]`, GRAPE's
//! messages travel on links of their own ([`LinkKind::Grape`]): a second model per receiver,
//! with its own values, draws, Gilbert–Elliott chains and capacity. `docs/network.md` tells the
//! whole model: the stages, the formulas, what reorders, the two kinds, the draws and the
//! counters.
//!
//! Time is counted in ticks of `dt` seconds. A message stamped at tick k is delivered at tick
//! k + max(1, round(delay / dt)), so within a tick the order in which processes run never matters.
//! Every random draw is counter-based ([`crate::seeded`]): a pure function of (run seed, purpose,
//! sender, receiver, sent tick), so the same seed gives the same drops and delays in every back
//! end and whatever the arrival order. Which links exist is the communication graph's business
//! ([`crate::graph`]); this module decides the fate of packets that travel on an existing link.

mod config;
mod inbox;
mod model;

pub use config::{
    GRAPE_PURPOSE_OFFSET, GrapeLinkConfig, Jitter, LinkConfig, LinkConfigError, LinkKind,
    LinkOverride, LinkParams, LinkProblem, Loss,
};
pub use inbox::{Delivered, Inbox, LinkCounters};
pub use model::{Admission, Fate, LinkModel, UnknownSender};
