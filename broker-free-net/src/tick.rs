//! The lockstep tick between the world and the robots, whatever carries it: the world publishes
//! a tick's localization and gathers one control per robot ([`WorldEnd`]); a robot waits for the
//! tick and answers it ([`AgentEnd`]).
//!
//! | back end | world's end | robot's end |
//! | --- | --- | --- |
//! | iceoryx2 (one host) | [`crate::iceoryx::clock::WorldPorts`] | [`crate::iceoryx::clock::AgentPorts`] |
//! | Zenoh (hosts on a network) | [`crate::zenoh::clock::ZenohWorld`] | [`crate::zenoh::clock::ZenohAgent`] |

use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;

use crate::localization::Localization;
use crate::message::{ControlMsg, RobotId};

/// The header of a localization sample.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TickHeader {
    /// The tick the localization belongs to.
    pub tick: u64,
    /// The number of bodies in the sample.
    pub robots: u32,
    /// Bit flags, see [`TickHeader::FLAG_STOP`].
    pub flags: u32,
}

impl TickHeader {
    /// The run is over: agents exit.
    pub const FLAG_STOP: u32 = 1;
}

/// What [`WorldEnd::collect`] gathered for one tick.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Collected {
    /// Awaited robots that answered the tick.
    pub answered: usize,
    /// Awaited robots that did not answer before the deadline, ascending.
    pub late: Vec<RobotId>,
    /// Replies dropped: for another tick, from a robot not awaited or not of this run, or a
    /// second answer of the same robot.
    pub dropped: usize,
}

/// What [`WorldEnd::collect_available`] drained.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Drained {
    /// Replies stored (each at least as new as the one it replaced).
    pub stored: usize,
    /// Replies dropped: from a robot not of this run, or older than the stored one.
    pub dropped: usize,
}

/// How [`AgentEnd::wait_tick`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TickWait {
    /// A tick newer than the last one arrived; the localization was filled.
    Tick(TickHeader),
    /// The world ended the run (the localization was filled with the final state).
    Stop,
    /// No new tick before the timeout.
    TimedOut,
}

/// The world's end of the tick.
pub trait WorldEnd {
    /// What can go wrong in this back end.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Blocks until at least `count` robots are connected and ready for the first tick, or
    /// `timeout` passed (an error naming who is there), or `give_up` says so (asked at least
    /// every 50 ms). Returns how long it waited.
    fn wait_for_agents(
        &mut self,
        count: usize,
        timeout: Duration,
        give_up: &dyn Fn() -> bool,
    ) -> Result<Duration, Self::Error>;

    /// Publishes `loc` as tick `loc.tick` with `flags` (e.g. [`TickHeader::FLAG_STOP`]),
    /// expecting an answer from every robot `loc` shows moving. `loc` must hold one entry per
    /// robot.
    fn publish_tick(&mut self, loc: &Localization, flags: u32) -> Result<(), Self::Error>;

    /// Lockstep: gathers the answers to `tick` into `answers` (cleared first; indexed by robot)
    /// until every robot with `awaited[id]` answered or `deadline` passed. A tick may be
    /// collected in several calls, each awaiting robots still missing.
    fn collect(
        &mut self,
        tick: u64,
        awaited: &[bool],
        deadline: Instant,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Collected, Self::Error>;

    /// Realtime: takes what arrived without waiting and keeps, per robot, the newest answer in
    /// `answers` (an answer replaces the stored one when its tick is not older).
    fn collect_available(
        &mut self,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Drained, Self::Error>;

    /// Of the `late` robots (no answer within the deadline), those whose process has ended.
    fn ended(&self, late: &[RobotId]) -> Vec<RobotId>;

    /// After the stop was published: lets the robots have it before the world goes (a back end
    /// whose stop is in shared memory has nothing to do).
    fn close(&mut self) {}
}

/// A robot's end of the tick.
pub trait AgentEnd {
    /// What can go wrong in this back end.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Blocks until a tick newer than the last one returned arrives, the world stops the run, or
    /// `timeout` passes. On a tick or a stop, `loc` holds the newest localization.
    fn wait_tick(
        &mut self,
        loc: &mut Localization,
        timeout: Duration,
    ) -> Result<TickWait, Self::Error>;

    /// Answers the newest tick with `msg`.
    fn reply(&mut self, msg: &ControlMsg) -> Result<(), Self::Error>;
}
