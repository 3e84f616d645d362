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

/// One lockstep tick's answers as both back ends' [`WorldEnd::collect`] file them: indexed by
/// robot, the first answer to the tick of every awaited robot of the run.
pub(crate) struct AnswerSheet<'a> {
    tick: u64,
    awaited: &'a [bool],
    answers: &'a mut [Option<ControlMsg>],
    /// The run's robots that both `awaited` and `answers` have room for.
    robots: usize,
    expected: usize,
    filed: usize,
}

impl<'a> AnswerSheet<'a> {
    /// A blank sheet (`answers` cleared) for `tick` of a run of `robots` robots.
    pub(crate) fn new(
        tick: u64,
        robots: usize,
        awaited: &'a [bool],
        answers: &'a mut [Option<ControlMsg>],
    ) -> Self {
        answers.fill(None);
        let robots = robots.min(awaited.len()).min(answers.len());
        let expected = awaited[..robots].iter().filter(|&&a| a).count();
        AnswerSheet {
            tick,
            awaited,
            answers,
            robots,
            expected,
            filed: 0,
        }
    }

    /// Files `msg` if it answers the tick for an awaited robot of the run that has not
    /// answered yet; returns whether it did (otherwise the caller counts it as dropped).
    pub(crate) fn file(&mut self, msg: ControlMsg) -> bool {
        let id = msg.sender as usize;
        if msg.tick != self.tick
            || id >= self.robots
            || !self.awaited[id]
            || self.answers[id].is_some()
        {
            return false;
        }
        self.answers[id] = Some(msg);
        self.filed += 1;
        true
    }

    /// Whether every awaited robot has answered.
    pub(crate) fn complete(&self) -> bool {
        self.filed >= self.expected
    }

    /// The awaited robots without an answer, ascending.
    pub(crate) fn late(&self) -> Vec<RobotId> {
        (0..self.robots)
            .filter(|&id| self.awaited[id] && self.answers[id].is_none())
            .map(|id| id as RobotId)
            .collect()
    }

    /// What the sheet gathered, with the `dropped` replies its caller counted.
    pub(crate) fn collected(&self, dropped: usize) -> Collected {
        Collected {
            answered: self.filed,
            late: self.late(),
            dropped,
        }
    }
}

/// Realtime, both back ends' [`WorldEnd::collect_available`]: stores `msg` in `answers`
/// (indexed by robot, a run of `robots` robots) unless its sender is not of the run or the
/// stored answer is to a newer tick; returns whether it stored it.
pub(crate) fn keep_newest(
    answers: &mut [Option<ControlMsg>],
    robots: usize,
    msg: ControlMsg,
) -> bool {
    let id = msg.sender as usize;
    if id >= robots.min(answers.len()) || answers[id].is_some_and(|old| old.tick > msg.tick) {
        return false;
    }
    answers[id] = Some(msg);
    true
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::Role;

    fn answer(sender: RobotId, tick: u64) -> ControlMsg {
        ControlMsg::idle(sender, Role::Follower, tick)
    }

    #[test]
    fn a_sheet_files_each_awaited_robots_first_answer_to_its_tick_and_nothing_else() {
        // Robots 0, 1 and 3 awaited, 2 not (stopped); room for 4 answers in a run of 4.
        let awaited = [true, true, false, true];
        let mut answers = [Some(answer(1, 6)), None, None, None];
        let mut sheet = AnswerSheet::new(7, 4, &awaited, &mut answers);
        assert!(sheet.file(answer(1, 7)));
        assert!(!sheet.file(answer(1, 7)), "a second answer of robot 1");
        assert!(!sheet.file(answer(0, 6)), "an answer to another tick");
        assert!(!sheet.file(answer(2, 7)), "a robot not awaited");
        assert!(!sheet.file(answer(4, 7)), "an id beyond the run");
        assert!(!sheet.file(answer(RobotId::MAX, 7)), "an id beyond the run");
        assert!(!sheet.complete());
        assert_eq!(sheet.late(), vec![0, 3]);
        assert!(sheet.file(answer(3, 7)) && sheet.file(answer(0, 7)));
        assert!(sheet.complete());
        assert!(sheet.late().is_empty());
        // The sheet began blank: robot 1's answer to tick 6 is gone, robot 2 has none.
        assert_eq!(
            answers.map(|a| a.map(|a| (a.sender, a.tick))),
            [Some((0, 7)), Some((1, 7)), None, Some((3, 7))]
        );
    }

    #[test]
    fn a_sheet_only_files_robots_that_both_slices_and_the_run_have_room_for() {
        let awaited = [true; 3];
        let mut answers = [None; 5];
        let mut sheet = AnswerSheet::new(1, 8, &awaited, &mut answers);
        assert!(!sheet.file(answer(3, 1)), "robot 3 has no awaited flag");
        assert!(sheet.file(answer(2, 1)));
        assert_eq!(sheet.late(), vec![0, 1]);
    }

    #[test]
    fn realtime_keeps_the_newest_answer_of_each_robot_of_the_run() {
        let mut answers = [None; 3];
        assert!(keep_newest(&mut answers, 3, answer(1, 5)));
        assert!(
            keep_newest(&mut answers, 3, answer(1, 5)),
            "as new as the stored one"
        );
        assert!(keep_newest(&mut answers, 3, answer(1, 9)));
        assert!(
            !keep_newest(&mut answers, 3, answer(1, 8)),
            "older than the stored one"
        );
        assert!(
            !keep_newest(&mut answers, 3, answer(3, 9)),
            "beyond the run"
        );
        assert!(
            !keep_newest(&mut answers, 2, answer(2, 9)),
            "beyond a run of 2"
        );
        assert_eq!(answers[1].map(|a| a.tick), Some(9));
        assert!(answers[0].is_none() && answers[2].is_none());
    }
}
