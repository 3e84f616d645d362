//! The iceoryx2 back end of the wire: every robot and the world are separate OS processes that
//! exchange messages through shared memory, with no broker in between.
//!
//! | module | what it carries |
//! | --- | --- |
//! | [`namespace`] | one run's isolated iceoryx2 instance: config, nodes, service names, clean-up |
//! | [`peer`] | robot-to-robot packets ([`crate::transport::Transport`] over publish-subscribe and boards) |
//! | [`board`] | each robot's latest states on a blackboard, for the peers that need no GRAPE message |
//! | [`clock`] | the world's ticks (localization) and the robots' control replies, woken through the run's [`crate::broadcast`] segment |
//! | [`barrier`] | a bare lockstep barrier over iceoryx2 events, a floor the clock's tick cost is measured against |
//! | [`wake`] | blocking on an event listener in one `poll` (the barrier's wait) |
//!
//! Every service is sized explicitly for the run (iceoryx2's defaults allow only a handful of
//! ports), every blocking wait is a timed wait (on the clock segment's futex words or on an
//! event listener: no spinning), and every failure is an [`IceoryxError`] that names the
//! service or port involved.

pub mod barrier;
pub mod board;
pub mod clock;
pub mod namespace;
pub mod peer;
pub mod wake;

use std::fmt::Display;
use std::time::Duration;

pub use namespace::RunNamespace;

/// What can go wrong in the iceoryx2 back end. iceoryx2's own error is kept as its text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IceoryxError {
    /// A run name that cannot become part of an iceoryx2 prefix.
    #[error("invalid run name {name:?}: {reason}")]
    InvalidRunName {
        /// The rejected name.
        name: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A node or service name that iceoryx2 does not accept.
    #[error("invalid {kind} name {name:?}: {reason}")]
    InvalidName {
        /// "node" or "service".
        kind: &'static str,
        /// The rejected name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A node could not be created.
    #[error("creating node {node:?} failed: {reason}")]
    NodeCreation {
        /// The node's name.
        node: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A service could not be opened or created.
    #[error("opening or creating service {service:?} failed: {reason}")]
    Service {
        /// The service's name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("creating a {port} on service {service:?} failed: {reason}")]
    Port {
        /// The service's name.
        service: String,
        /// The kind of port.
        port: &'static str,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A sample could not be loaned or sent, or a notification could not be delivered.
    #[error("sending on service {service:?} failed: {reason}")]
    Send {
        /// The service's name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A sample could not be received.
    #[error("receiving on service {service:?} failed: {reason}")]
    Receive {
        /// The service's name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Waiting on an event listener failed (for instance interrupted by a signal).
    #[error("waiting on event {service:?} failed: {reason}")]
    Wait {
        /// The event service's name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A signal cut a wait short. The world takes it as the end of the run (its launcher is
    /// gone); an agent just waits again.
    #[error("waiting on {service:?} was interrupted by a signal")]
    Interrupted {
        /// What was waited on: an event service's name, or the run's clock segment.
        service: String,
    },
    /// Something awaited did not happen in time.
    #[error("timed out after {waited:?} waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: String,
        /// How long it was awaited.
        waited: Duration,
    },
    /// The run's clock segment (the tick's wake-up) failed.
    #[error(transparent)]
    Clock(#[from] crate::broadcast::ClockError),
    /// A localization whose body count does not match the run's.
    #[error("localization has {got} bodies, the run has {expected}")]
    BodyCount {
        /// The run's robot count.
        expected: usize,
        /// Bodies in the localization.
        got: usize,
    },
}

impl IceoryxError {
    pub(crate) fn service(service: &impl Display, reason: impl Display) -> Self {
        IceoryxError::Service {
            service: service.to_string(),
            reason: reason.to_string(),
        }
    }

    pub(crate) fn port(service: &impl Display, port: &'static str, reason: impl Display) -> Self {
        IceoryxError::Port {
            service: service.to_string(),
            port,
            reason: reason.to_string(),
        }
    }

    pub(crate) fn send(service: &impl Display, reason: impl Display) -> Self {
        IceoryxError::Send {
            service: service.to_string(),
            reason: reason.to_string(),
        }
    }

    pub(crate) fn receive(service: &impl Display, reason: impl Display) -> Self {
        IceoryxError::Receive {
            service: service.to_string(),
            reason: reason.to_string(),
        }
    }

    pub(crate) fn wait(service: &impl Display, reason: impl Display) -> Self {
        IceoryxError::Wait {
            service: service.to_string(),
            reason: reason.to_string(),
        }
    }
}

/// Lets iceoryx2 log only errors, unless its log-level environment variable says otherwise: its
/// warnings (e.g. that no config file was loaded, which is intended) would drown a run's output.
pub fn quiet_logs() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// The ids of the processes on this machine now (from `/proc`), for checks that a run left
/// none of its own behind.
pub fn process_ids() -> Vec<u32> {
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .collect()
}
