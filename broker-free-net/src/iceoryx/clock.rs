//! The tick channel between the world and the robots.
//!
//! These services, each sized for the run's robot count, carry the data:
//!
//! | service | pattern | who sends → who receives |
//! | --- | --- | --- |
//! | `world/localization` | publish-subscribe, `[BodyState]` + [`TickHeader`] | world → every agent |
//! | `world/controls/<s>` | publish-subscribe, [`ControlMsg`] | the agents of shard s → world |
//!
//! and the run's [`ClockSegment`] the wake-ups: one broadcast of the tick word wakes every
//! agent, and the answer that completes the count wakes the world.
//!
//! The controls go through one service per [`CONTROL_SHARD`] robots (shard s: robots
//! `s·CONTROL_SHARD ..`), because iceoryx2's subscriber looks through its publishers' connections
//! from the first one on every receive: one service for all N agents made draining a tick's N
//! replies cost about N²/2 connection checks, shards about N·CONTROL_SHARD/2.
//!
//! Lockstep: the world publishes tick k and bumps the tick word ([`WorldPorts::publish_tick`]);
//! every agent wakes ([`AgentPorts::wait_tick`]), computes, sends its control and counts its
//! answer ([`AgentPorts::reply`]); the world blocks until every awaited agent's control for tick
//! k is there or the tick's deadline passed ([`WorldPorts::collect`]), looking for them when
//! the count says that every robot the tick shows moving answered, and at the deadline.
//! Realtime: the world ticks on the wall clock and takes whatever arrived
//! ([`WorldPorts::collect_available`]). Every wait is a timed futex wait on the segment.
//!
//! Readiness: an agent creates its controls publisher last and then joins the segment once, so
//! [`WorldPorts::wait_for_agents`] can block until enough publishers are connected.

use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{
    CallbackProgression, Node, PortFactory as _, PortName, ServiceName, ZeroCopySend, ipc,
};
use iceoryx2::service::port_factory::publish_subscribe;

use super::namespace::agent_node_name;
use super::{IceoryxError, RunNamespace};
use crate::broadcast::{ClockSegment, Waited};
use crate::localization::Localization;
use crate::message::{ControlMsg, RobotId};
pub use crate::tick::{AgentEnd, Collected, Drained, TickHeader, TickWait, WorldEnd};
use crate::tick::{AnswerSheet, keep_newest};

/// Ports and nodes allowed beyond the run's robots (tools, tests, a restarted world).
const SPARE: usize = 4;
/// Replies a world's subscriber keeps per agent; in lockstep one per tick is outstanding.
const CONTROL_BUFFER: usize = 8;
/// Robots per controls service (see the module's documentation).
pub const CONTROL_SHARD: usize = 32;

/// How many controls shards a run of `robots` robots has.
pub(super) fn control_shard_count(robots: usize) -> usize {
    robots.div_ceil(CONTROL_SHARD).max(1)
}

/// One body's entry in the localization: what the overhead camera reports.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyState {
    /// The body's position x_i (m).
    pub position: [f64; 2],
    /// 1 when the body has stopped (killed or not answering), else 0.
    pub stopped: u8,
    /// Padding, always zero.
    pub reserved: [u8; 7],
}

type LocalizationService = publish_subscribe::PortFactory<ipc::Service, [BodyState], TickHeader>;
type ControlService = publish_subscribe::PortFactory<ipc::Service, ControlMsg, ()>;

/// One controls service: the replies of the robots `robots`.
struct ControlShard {
    name: ServiceName,
    robots: std::ops::Range<usize>,
    service: ControlService,
}

impl ControlShard {
    /// Opens or creates shard `index` of a run of `robots` robots, sized for its robots (the
    /// same on every side).
    fn open(
        node: &Node<ipc::Service>,
        ns: &RunNamespace,
        index: usize,
        robots: usize,
    ) -> Result<ControlShard, IceoryxError> {
        let robots = (index * CONTROL_SHARD).min(robots)..((index + 1) * CONTROL_SHARD).min(robots);
        let name = ns.service_name(&["world", "controls", &index.to_string()])?;
        let service = node
            .service_builder(&name)
            .publish_subscribe::<ControlMsg>()
            .max_publishers(robots.len() + SPARE)
            .max_subscribers(1 + SPARE)
            .max_nodes(robots.len() + 1 + 2 * SPARE)
            .subscriber_max_buffer_size(CONTROL_BUFFER)
            .subscriber_max_borrowed_samples(1)
            .enable_safe_overflow(true)
            .history_size(0)
            .open_or_create()
            .map_err(|e| IceoryxError::service(&name, e))?;
        Ok(ControlShard {
            name,
            robots,
            service,
        })
    }
}

/// The localization service of a run, opened or created with the same sizing on every side.
struct LocalizationChannel {
    name: ServiceName,
    localization: LocalizationService,
}

impl LocalizationChannel {
    fn open(
        node: &Node<ipc::Service>,
        ns: &RunNamespace,
        robots: usize,
    ) -> Result<LocalizationChannel, IceoryxError> {
        let nodes = robots + 1 + 2 * SPARE;
        let name = ns.service_name(&["world", "localization"])?;
        let localization = node
            .service_builder(&name)
            .publish_subscribe::<[BodyState]>()
            .user_header::<TickHeader>()
            .max_publishers(1 + SPARE)
            .max_subscribers(robots + SPARE)
            .max_nodes(nodes)
            // Only the newest localization matters; the buffer holds one, overwritten.
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(2)
            .enable_safe_overflow(true)
            .history_size(0)
            .open_or_create()
            .map_err(|e| IceoryxError::service(&name, e))?;
        Ok(LocalizationChannel { name, localization })
    }
}

/// An agent's controls publisher is named this followed by its id, so the world can tell who is
/// connected.
const AGENT_PORT_PREFIX: &str = "agent-";

/// How often [`WorldPorts::wait_for_agents`] asks whether to give up.
pub const GIVE_UP_CHECK: Duration = Duration::from_millis(50);

/// What a wait on the clock segment is called in errors.
const CLOCK: &str = "the run's clock segment";

/// The world's end of the tick channel.
pub struct WorldPorts {
    robots: usize,
    localization_name: ServiceName,
    localization: Publisher<ipc::Service, [BodyState], TickHeader>,
    /// Every controls shard with the world's subscriber to it.
    controls: Vec<(ControlShard, Subscriber<ipc::Service, ControlMsg, ()>)>,
    segment: ClockSegment,
    /// To ask whether a late robot's process is still there.
    ns: RunNamespace,
}

impl WorldPorts {
    /// The world's ports for a run of `robots` robots (up to 500 and more: every service is sized
    /// for the count), woken through the run's clock `segment`.
    pub fn new(
        node: &Node<ipc::Service>,
        ns: &RunNamespace,
        robots: usize,
        segment: ClockSegment,
    ) -> Result<Self, IceoryxError> {
        let channel = LocalizationChannel::open(node, ns, robots)?;
        let localization = channel
            .localization
            .publisher_builder()
            .initial_max_slice_len(robots.max(1))
            .create()
            .map_err(|e| IceoryxError::port(&channel.name, "publisher", e))?;
        let controls = (0..control_shard_count(robots))
            .map(|index| {
                let shard = ControlShard::open(node, ns, index, robots)?;
                let subscriber = shard
                    .service
                    .subscriber_builder()
                    .buffer_size(CONTROL_BUFFER)
                    .create()
                    .map_err(|e| IceoryxError::port(&shard.name, "subscriber", e))?;
                Ok((shard, subscriber))
            })
            .collect::<Result<Vec<_>, IceoryxError>>()?;
        Ok(WorldPorts {
            robots,
            localization_name: channel.name,
            localization,
            controls,
            segment,
            ns: ns.clone(),
        })
    }

    /// Blocks until at least `count` agents are connected (their controls publishers exist) or
    /// `timeout` passed, or `give_up` says so (asked at least every [`GIVE_UP_CHECK`]: a
    /// signal that arrives between two waits does not interrupt the next one). Returns how long
    /// it waited.
    pub fn wait_for_agents(
        &mut self,
        count: usize,
        timeout: Duration,
        give_up: impl Fn() -> bool,
    ) -> Result<Duration, IceoryxError> {
        let start = Instant::now();
        let deadline = start + timeout;
        loop {
            if give_up() {
                return Err(interrupted());
            }
            // Read before looking, so that a robot joining after the look ends the wait.
            let joined = self.segment.joined();
            // Only publishers named after a robot of this run count: a stray process that opens
            // the service cannot make the world start early.
            let mut ids = self.connected_agents();
            ids.retain(|&id| (id as usize) < self.robots);
            ids.dedup();
            if ids.len() >= count {
                return Ok(start.elapsed());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(IceoryxError::Timeout {
                    what: format!(
                        "{count} agents to connect (connected: {:?})",
                        self.connected_agents()
                    ),
                    waited: now - start,
                });
            }
            let wait = (deadline - now).min(GIVE_UP_CHECK);
            if self.segment.wait_joined(joined, wait)? == Waited::Interrupted {
                return Err(interrupted());
            }
        }
    }

    /// The ids of the agents whose controls publishers are connected, ascending.
    pub fn connected_agents(&self) -> Vec<RobotId> {
        let mut ids = Vec::new();
        for (shard, _) in &self.controls {
            shard.service.dynamic_config().list_publishers(|details| {
                let id = details
                    .publisher_name
                    .as_str()
                    .strip_prefix(AGENT_PORT_PREFIX);
                if let Some(id) = id.and_then(|id| id.parse().ok()) {
                    ids.push(id);
                }
                CallbackProgression::Continue
            });
        }
        ids.sort_unstable();
        ids
    }

    /// Publishes `loc` as tick `loc.tick` with `flags` (e.g. [`TickHeader::FLAG_STOP`]) and wakes
    /// every agent, expecting an answer from every robot `loc` shows moving (an agent answers
    /// only when it is not stopped). `loc` must hold one entry per robot.
    pub fn publish_tick(&self, loc: &Localization, flags: u32) -> Result<(), IceoryxError> {
        for got in [loc.positions.len(), loc.stopped.len()] {
            if got != self.robots {
                return Err(IceoryxError::BodyCount {
                    expected: self.robots,
                    got,
                });
            }
        }
        let name = &self.localization_name;
        let mut sample = self
            .localization
            .loan_slice_uninit(self.robots)
            .map_err(|e| IceoryxError::send(name, e))?;
        *sample.user_header_mut() = TickHeader {
            tick: loc.tick,
            robots: self.robots as u32,
            flags,
        };
        sample
            .write_from_fn(|i| BodyState {
                position: loc.positions[i],
                stopped: loc.stopped[i] as u8,
                reserved: [0; 7],
            })
            .send()
            .map_err(|e| IceoryxError::send(name, e))?;
        let moving = loc.stopped.iter().filter(|&&stopped| !stopped).count();
        self.segment.publish(moving)?;
        Ok(())
    }

    /// Lockstep: gathers the answers to `tick` into `answers` (cleared first; indexed by robot)
    /// until every robot with `awaited[id]` answered or `deadline` passed. It looks for them when
    /// the segment's count says that every robot the tick showed moving answered (see
    /// [`WorldPorts::publish_tick`]), and once more at the deadline, and sleeps in between.
    pub fn collect(
        &mut self,
        tick: u64,
        awaited: &[bool],
        deadline: Instant,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Collected, IceoryxError> {
        let mut sheet = AnswerSheet::new(tick, self.robots, awaited, answers);
        let mut dropped = 0;
        loop {
            let (counted, moving) = self.segment.answers();
            let now = Instant::now();
            if counted >= moving || now >= deadline {
                dropped += self.drain(|msg| sheet.file(msg))?.1;
                if sheet.complete() || now >= deadline {
                    break;
                }
            }
            // A count that reached the robots moving without their controls all here (an answer
            // to an older tick was counted): every later answer wakes the world again.
            if self.segment.wait_answers(counted, deadline - now)? == Waited::Interrupted {
                return Err(interrupted());
            }
        }
        Ok(sheet.collected(dropped))
    }

    /// Realtime: drains what arrived without waiting and keeps, per robot, the newest answer in
    /// `answers` (indexed by robot; an answer replaces the stored one when its tick is not older).
    pub fn collect_available(
        &mut self,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Drained, IceoryxError> {
        let (stored, dropped) = self.drain(|msg| keep_newest(answers, self.robots, msg))?;
        Ok(Drained { stored, dropped })
    }

    /// Receives every pending reply and offers it to `accept`; counts (accepted, refused). A
    /// reply that came through another shard than its sender's is refused without an offer.
    fn drain(
        &self,
        mut accept: impl FnMut(ControlMsg) -> bool,
    ) -> Result<(usize, usize), IceoryxError> {
        let (mut accepted, mut refused) = (0, 0);
        for (shard, subscriber) in &self.controls {
            while let Some(sample) = subscriber
                .receive()
                .map_err(|e| IceoryxError::receive(&shard.name, e))?
            {
                let msg = *sample.payload();
                if shard.robots.contains(&(msg.sender as usize)) && accept(msg) {
                    accepted += 1;
                } else {
                    refused += 1;
                }
            }
        }
        Ok((accepted, refused))
    }
}

impl WorldEnd for WorldPorts {
    type Error = IceoryxError;

    fn wait_for_agents(
        &mut self,
        count: usize,
        timeout: Duration,
        give_up: &dyn Fn() -> bool,
    ) -> Result<Duration, IceoryxError> {
        WorldPorts::wait_for_agents(self, count, timeout, give_up)
    }

    fn publish_tick(&mut self, loc: &Localization, flags: u32) -> Result<(), IceoryxError> {
        WorldPorts::publish_tick(self, loc, flags)
    }

    fn collect(
        &mut self,
        tick: u64,
        awaited: &[bool],
        deadline: Instant,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Collected, IceoryxError> {
        WorldPorts::collect(self, tick, awaited, deadline, answers)
    }

    fn collect_available(
        &mut self,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Drained, IceoryxError> {
        WorldPorts::collect_available(self, answers)
    }

    /// A robot's process has ended when its iceoryx2 node is no longer alive.
    fn ended(&self, late: &[RobotId]) -> Vec<RobotId> {
        if late.is_empty() {
            return Vec::new();
        }
        let alive = self.ns.alive_node_names();
        late.iter()
            .copied()
            .filter(|&id| !alive.contains(&agent_node_name(id)))
            .collect()
    }
}

/// A wait on the clock segment cut short by a signal.
fn interrupted() -> IceoryxError {
    IceoryxError::Interrupted {
        service: CLOCK.to_string(),
    }
}

/// One robot's end of the tick channel.
pub struct AgentPorts {
    localization_name: ServiceName,
    /// The name of this robot's controls shard.
    controls_name: ServiceName,
    localization: Subscriber<ipc::Service, [BodyState], TickHeader>,
    controls: Publisher<ipc::Service, ControlMsg, ()>,
    segment: ClockSegment,
    last_tick: Option<u64>,
    /// The tick word when the localization was last looked at.
    looked_at: Option<u32>,
    /// The run's robot count: a localization of another length is not the world's.
    robots: usize,
}

impl AgentPorts {
    /// Robot `me`'s ports for a run of `robots` robots, woken through the run's clock `segment`.
    /// The controls publisher is created last and then announced on the segment, so that
    /// [`WorldPorts::wait_for_agents`] sees a robot only when it can receive ticks.
    pub fn new(
        node: &Node<ipc::Service>,
        ns: &RunNamespace,
        me: RobotId,
        robots: usize,
        segment: ClockSegment,
    ) -> Result<Self, IceoryxError> {
        let channel = LocalizationChannel::open(node, ns, robots)?;
        let localization = channel
            .localization
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| IceoryxError::port(&channel.name, "subscriber", e))?;
        // A robot outside the run sends through the last shard, where the world refuses it.
        let index = (me as usize / CONTROL_SHARD).min(control_shard_count(robots) - 1);
        let shard = ControlShard::open(node, ns, index, robots)?;
        let port_name = PortName::new(&format!("{AGENT_PORT_PREFIX}{me}"))
            .map_err(|e| IceoryxError::port(&shard.name, "publisher", e))?;
        let controls = shard
            .service
            .publisher_builder()
            .name(&port_name)
            .create()
            .map_err(|e| IceoryxError::port(&shard.name, "publisher", e))?;
        segment.join()?;
        Ok(AgentPorts {
            localization_name: channel.name,
            controls_name: shard.name,
            localization,
            controls,
            segment,
            last_tick: None,
            looked_at: None,
            robots,
        })
    }

    /// Blocks until a tick newer than the last one returned arrives, the world stops the run, or
    /// `timeout` passes. On a tick or a stop, `loc` holds the newest localization.
    pub fn wait_tick(
        &mut self,
        loc: &mut Localization,
        timeout: Duration,
    ) -> Result<TickWait, IceoryxError> {
        // The clock is read only once there is nothing to read: one read per tick, not two.
        let mut deadline = None;
        loop {
            // The world bumps the word after sending the localization: a word not seen before
            // means a localization to read, and one read after the word cannot miss it.
            let word = self.segment.tick();
            if self.looked_at != Some(word) {
                self.looked_at = Some(word);
                if let Some(outcome) = self.read_newest(loc)? {
                    return Ok(outcome);
                }
            }
            let now = Instant::now();
            let deadline = *deadline.get_or_insert(now + timeout);
            if now >= deadline {
                return Ok(TickWait::TimedOut);
            }
            // A signal the agent does not act on (a debugger attaching, say): wait again.
            self.segment.wait_tick(word, deadline - now)?;
        }
    }

    /// Takes the localization waiting, if any, and fills `loc` from it if it is a new tick or a
    /// stop. The subscriber's buffer holds one sample, overwritten by a newer one, so one
    /// receive gets the newest.
    fn read_newest(&mut self, loc: &mut Localization) -> Result<Option<TickWait>, IceoryxError> {
        let Some(sample) = self
            .localization
            .receive()
            .map_err(|e| IceoryxError::receive(&self.localization_name, e))?
        else {
            return Ok(None);
        };
        let header = *sample.user_header();
        let bodies = sample.payload();
        if bodies.len() != self.robots || header.robots as usize != self.robots {
            // Not a localization of this run (a misbehaving publisher): nothing to act on.
            return Ok(None);
        }
        let stop = header.flags & TickHeader::FLAG_STOP != 0;
        if !stop && self.last_tick.is_some_and(|last| header.tick <= last) {
            return Ok(None);
        }
        self.last_tick = Some(header.tick);
        loc.tick = header.tick;
        loc.positions.clear();
        loc.positions.extend(bodies.iter().map(|b| b.position));
        loc.stopped.clear();
        loc.stopped.extend(bodies.iter().map(|b| b.stopped != 0));
        Ok(Some(if stop {
            TickWait::Stop
        } else {
            TickWait::Tick(header)
        }))
    }

    /// Answers the newest tick with `msg`: [`AgentPorts::send_control`], then
    /// [`AgentPorts::count_answer`].
    pub fn reply(&self, msg: &ControlMsg) -> Result<(), IceoryxError> {
        self.send_control(msg)?;
        self.count_answer()
    }

    /// Sends `msg` to the world without waking it (the first half of [`AgentPorts::reply`];
    /// test peers call it alone to die between the two halves).
    pub fn send_control(&self, msg: &ControlMsg) -> Result<(), IceoryxError> {
        let name = &self.controls_name;
        let sample = self
            .controls
            .loan_uninit()
            .map_err(|e| IceoryxError::send(name, e))?;
        sample
            .write_payload(*msg)
            .send()
            .map_err(|e| IceoryxError::send(name, e))?;
        Ok(())
    }

    /// Counts an answer on the run's clock segment, waking the world if it is the last one the
    /// newest tick expects (the second half of [`AgentPorts::reply`]).
    pub fn count_answer(&self) -> Result<(), IceoryxError> {
        Ok(self.segment.count_answer()?)
    }

    /// The run's clock segment (test peers watch its count of answers).
    pub fn segment(&self) -> &ClockSegment {
        &self.segment
    }
}

impl AgentEnd for AgentPorts {
    type Error = IceoryxError;

    fn wait_tick(
        &mut self,
        loc: &mut Localization,
        timeout: Duration,
    ) -> Result<TickWait, IceoryxError> {
        AgentPorts::wait_tick(self, loc, timeout)
    }

    fn reply(&mut self, msg: &ControlMsg) -> Result<(), IceoryxError> {
        AgentPorts::reply(self, msg)
    }
}
