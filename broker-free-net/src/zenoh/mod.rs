//! The Zenoh back end of the wire: the world and every robot are Zenoh peers (no router, no
//! broker), so the same robots, lockstep and link model run across hosts on a network.
//!
//! | module | what it carries |
//! | --- | --- |
//! | [`session`] | one peer's session: endpoints, scouting off but gossip, timeouts, TLS |
//! | [`keys`] | the run's key expressions, all under `corral/<run>/` |
//! | [`wire`] | the messages' bytes |
//! | [`peer`] | robot-to-robot packets ([`crate::transport::Transport`]) and the inbox a tick waits on |
//! | [`clock`] | the tick (localization), the controls, who is connected and who is ready |
//!
//! Lockstep over a network: iceoryx2 delivers a packet before its publisher's control reaches
//! the world (both are writes to this machine's memory); over Zenoh the two travel on different
//! links. So each tick tells which robots answered the tick before, and a robot waits, before it
//! computes, until it holds the packets those peers published then ([`peer::PeerInbox`]): a run
//! over Zenoh hears exactly what the reference hears.

pub mod clock;
pub mod keys;
pub mod peer;
pub mod session;
pub mod wire;

use std::time::Duration;

/// What can go wrong in the Zenoh back end. Zenoh's own error is kept as its text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ZenohError {
    /// The session's configuration was refused (an endpoint that does not parse, a TLS file).
    #[error("zenoh configuration {key}: {reason}")]
    Config {
        /// The configuration key.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// The session could not be opened (nothing listening at the endpoint, a TLS handshake
    /// refused).
    #[error("opening a zenoh session failed: {0}")]
    Open(String),
    /// A run name that cannot become part of a key expression.
    #[error("invalid run name {name:?}: {reason}")]
    InvalidRunName {
        /// The rejected name.
        name: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A publisher, subscriber, queryable or token could not be declared.
    #[error("declaring {what} on {key} failed: {reason}")]
    Declare {
        /// What was declared.
        what: &'static str,
        /// Its key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// A message could not be sent.
    #[error("sending on {key} failed: {reason}")]
    Send {
        /// The key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// The session stopped delivering (it was closed under us).
    #[error("receiving on {key} failed: {reason}")]
    Receive {
        /// The key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// Something awaited did not happen in time.
    #[error("timed out after {waited:?} waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: String,
        /// How long it was awaited.
        waited: Duration,
    },
    /// A signal or the launcher asked to stop while waiting.
    #[error("interrupted while waiting for {0}")]
    Interrupted(String),
    /// The world's session is gone (its run ended, failed or was interrupted).
    #[error("the world left the run")]
    WorldGone,
    /// No run answered at the endpoint.
    #[error("no corral run answered at {0}")]
    NoRun(String),
    /// A localization whose body count does not match the run's.
    #[error("localization has {got} bodies, the run has {expected}")]
    BodyCount {
        /// The run's robot count.
        expected: usize,
        /// Bodies in the localization.
        got: usize,
    },
}

impl ZenohError {
    pub(crate) fn declare(what: &'static str, key: &impl ToString, reason: impl ToString) -> Self {
        ZenohError::Declare {
            what,
            key: key.to_string(),
            reason: reason.to_string(),
        }
    }

    pub(crate) fn send(key: &impl ToString, reason: impl ToString) -> Self {
        ZenohError::Send {
            key: key.to_string(),
            reason: reason.to_string(),
        }
    }
}
