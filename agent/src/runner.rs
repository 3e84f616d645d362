//! Drives one [`Agent`] over any [`Transport`]: receive, check, link model, tick, publish.
//!
//! The runner is where the network meets the controller: it rejects and counts malformed
//! packets, applies the communication graph in force at each packet's send tick (leaders:
//! the scheduled graph; followers: the sensing disk, Assumption 4), runs the receiver's link
//! model, and hands the agent exactly the packets due at its tick. Packets stamped with the
//! current tick are held to the next one, so the order in which robots run within a tick never
//! changes what any of them hears.

use std::collections::BTreeSet;

use broker_free_net::graph::{CompiledSchedule, GraphError, GraphSpec};
use broker_free_net::link::{Delivered, Inbox, LinkConfigError, LinkModel};
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{ControlMsg, Packet, RobotId, Role};
use broker_free_net::transport::Transport;

use crate::agent::{Agent, AgentError, TickInput};
use crate::config::{AgentConfig, Team};

/// Packets a robot refused before the link model.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct RejectCounters {
    /// Failed [`broker_free_net::message::StateMsg::check`] or
    /// [`broker_free_net::message::GrapeMsg::check`], or claimed a role the sender does not have.
    malformed: u64,
    /// Stamped with a tick that has not happened yet.
    from_the_future: u64,
    /// Sent over a link that the graph did not have at the send tick.
    no_link: u64,
}

/// Why a runner cannot start.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// The agent cannot start.
    #[error(transparent)]
    Agent(#[from] AgentError),
    /// The link model's settings are invalid.
    #[error(transparent)]
    Link(#[from] LinkConfigError),
    /// The graph or its schedule is invalid.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// The transport failed while subscribing.
    #[error("transport: {0}")]
    Transport(String),
}

/// Whom a robot subscribes to: a fixed set of publishers, plus — where links depend on distance
/// (a disk graph among leaders, a follower's sensing range) — the candidates near enough to
/// matter, subscribed as they come within range plus a margin and dropped once well beyond it.
/// The ranged subscriptions are brought up to date every [`HEARING_PERIOD`] ticks.
struct Hearing {
    fixed: Vec<RobotId>,
    ranged: Option<Ranged>,
    /// The peers heard now, ascending.
    current: Vec<RobotId>,
    /// Scratch of [`Hearing::update`], kept so that a tick allocates nothing.
    changed: Vec<RobotId>,
    /// The tick of the positions of the last update of the ranged subscriptions (0 for the
    /// start positions a runner begins with); `None` before it.
    updated_at: Option<u64>,
}

/// Ticks between two updates of a robot's ranged subscriptions. Looking for peers in range costs
/// a pass over the team's positions, while the margin that makes an update last this long adds
/// only a few centimetres to the range (0.22 m at 1 m/s and dt = 10 ms).
const HEARING_PERIOD: u64 = 10;

struct Ranged {
    /// Who may be heard when near enough.
    candidates: std::ops::Range<RobotId>,
    radius: f64,
    /// Covers the relative motion of two robots at the actuator limit over
    /// [`HEARING_PERIOD`] + 1 ticks, so a subscription made at one update exists one tick
    /// before any link up to the next update can.
    margin: f64,
}

impl Hearing {
    fn new(config: &AgentConfig) -> Result<Hearing, GraphError> {
        let team = &config.team;
        let id = config.id;
        let p = team.targets.len() as RobotId;
        let leaders = p..p + team.leaders as RobotId;
        let margin = 2.0 * config.actuator_limit * config.dt * (HEARING_PERIOD + 1) as f64 + 1e-6;
        let (fixed, ranged) = match team.role_of(id) {
            Some(Role::Leader) => {
                let slot = team.leader_slot(id).unwrap_or(0);
                let mut fixed: BTreeSet<RobotId> = (0..p).collect();
                let mut radius: Option<f64> = None;
                let net = &config.net;
                for spec in std::iter::once(&net.graph).chain(net.schedule.iter().map(|s| &s.graph))
                {
                    match spec {
                        GraphSpec::Disk { radius: r } => {
                            radius = Some(radius.map_or(*r, |m| m.max(*r)))
                        }
                        _ => {
                            let graph = spec.compile(team.leaders)?;
                            let near = graph.neighbours_static(slot).unwrap_or_default();
                            fixed.extend(near.into_iter().map(|s| team.leader_id(s)));
                        }
                    }
                }
                let ranged = radius.map(|radius| Ranged {
                    candidates: leaders,
                    radius,
                    margin,
                });
                (fixed.into_iter().collect(), ranged)
            }
            Some(Role::Follower) => {
                // A lost robot also hears the explorers that come within the detection radius.
                let detection = config.mission.detection_radius;
                let first = if detection.is_some() {
                    0
                } else {
                    leaders.start
                };
                let radius = detection.map_or(config.section.sensing_range, |d| {
                    d.max(config.section.sensing_range)
                });
                (
                    Vec::new(),
                    Some(Ranged {
                        candidates: first..team.robots() as RobotId,
                        radius,
                        margin,
                    }),
                )
            }
            _ => (Vec::new(), None),
        };
        Ok(Hearing {
            fixed,
            ranged,
            current: Vec::new(),
            changed: Vec::new(),
            updated_at: None,
        })
    }

    /// Subscribes to the fixed publishers, once, before the first tick.
    fn subscribe_fixed<T: Transport>(&mut self, transport: &mut T) -> Result<(), T::Error> {
        for &peer in &self.fixed {
            if let Err(at) = self.current.binary_search(&peer) {
                self.current.insert(at, peer);
                transport.subscribe(peer)?;
            }
        }
        Ok(())
    }

    /// Brings the ranged subscriptions up to date with the camera's positions `loc`, unless
    /// they were brought up to date less than [`HEARING_PERIOD`] ticks before `loc.tick`.
    fn update<T: Transport>(
        &mut self,
        me: RobotId,
        loc: &Localization,
        grid: &SpatialGrid,
        transport: &mut T,
    ) -> Result<(), T::Error> {
        let Some(r) = &self.ranged else { return Ok(()) };
        if self
            .updated_at
            .is_some_and(|at| loc.tick < at.saturating_add(HEARING_PERIOD))
        {
            return Ok(());
        }
        self.updated_at = Some(loc.tick);
        let here = loc.positions[me as usize];
        let (current, near) = (&self.current, &mut self.changed);
        near.clear();
        grid.for_each_within(&loc.positions, here, r.radius + r.margin, |j| {
            if j != me && r.candidates.contains(&j) && current.binary_search(&j).is_err() {
                near.push(j);
            }
        });
        for &peer in near.iter() {
            if let Err(at) = self.current.binary_search(&peer) {
                self.current.insert(at, peer);
            }
            transport.subscribe(peer)?;
        }
        // Opening a link costs files and milliseconds, keeping one a board load or two
        // receive calls a tick (0.2 or 0.8 µs): a peer is dropped once it is 15 % of a range
        // beyond reach, so robots that hover at the edge of the range do not churn links,
        // while a packed cluster does not poll peers far outside its sensing range (1.5 ranges
        // cost 20 % more wall time at N = 100 with the followers packed in one hull).
        let far = 1.15 * r.radius + r.margin;
        let gone = &mut self.changed;
        gone.clear();
        gone.extend(
            self.current
                .iter()
                .copied()
                .filter(|&j| r.candidates.contains(&j) && !self.fixed.contains(&j))
                .filter(|&j| {
                    let q = loc.positions[j as usize];
                    (q[0] - here[0]).powi(2) + (q[1] - here[1]).powi(2) > far * far
                }),
        );
        for &peer in gone.iter() {
            if let Ok(at) = self.current.binary_search(&peer) {
                self.current.remove(at);
            }
            transport.unsubscribe(peer)?;
        }
        Ok(())
    }
}

/// One robot's agent wired to a transport.
pub struct AgentRunner<T: Transport> {
    agent: Agent,
    transport: T,
    inbox: Inbox<Packet>,
    schedule: CompiledSchedule,
    hearing: Hearing,
    team: std::sync::Arc<Team>,
    id: RobotId,
    sensing_range: f64,
    /// How far an explorer's broadcast reaches a lost follower, if followers are lost.
    detection_radius: Option<f64>,
    /// Packets stamped with the current tick, offered at the next one.
    held: Vec<Packet>,
    /// This tick's packets as they came from the transport.
    arrived: Vec<Packet>,
    /// The buffer `held` will take over at the next tick (no tick allocates).
    spare: Vec<Packet>,
    delivered: Vec<Delivered<Packet>>,
    /// This robot's position at the previous tick (the disk graph is evaluated at send time).
    previous_position: [f64; 2],
    rejects: RejectCounters,
}

impl<T: Transport> AgentRunner<T> {
    /// The runner of robot `config.id` over `transport`.
    pub fn new(config: AgentConfig, transport: T) -> Result<Self, RunnerError> {
        let n = config.team.robots();
        let model = LinkModel::new(
            config.net.link.clone(),
            config.seed,
            config.dt,
            config.id,
            n,
        )?;
        let schedule = config
            .net
            .topology()
            .compile(config.team.leaders, config.dt)?;
        let mut hearing = Hearing::new(&config)?;
        let mut transport = transport;
        let start = Localization {
            tick: 0,
            positions: config.start_positions.to_vec(),
            stopped: vec![false; config.start_positions.len()],
        };
        // One question, so a scan of the N start positions, not an index of them (an index per
        // robot made the reference's start-up quadratic in cost: 13 G instructions at N = 10,000).
        let grid = SpatialGrid::scanning();
        hearing
            .subscribe_fixed(&mut transport)
            .and_then(|()| hearing.update(config.id, &start, &grid, &mut transport))
            .map_err(|e| RunnerError::Transport(e.to_string()))?;
        let previous_position = start
            .positions
            .get(config.id as usize)
            .copied()
            .unwrap_or([f64::NAN; 2]);
        Ok(AgentRunner {
            hearing,
            team: config.team.clone(),
            id: config.id,
            sensing_range: config.section.sensing_range,
            detection_radius: config.mission.detection_radius,
            agent: Agent::new(config)?,
            transport,
            inbox: Inbox::new(model),
            schedule,
            held: Vec::new(),
            arrived: Vec::new(),
            spare: Vec::new(),
            delivered: Vec::new(),
            previous_position,
            rejects: RejectCounters::default(),
        })
    }

    /// Runs one tick: hear what is due, compute, publish. Returns the answer for the world.
    pub fn step(&mut self, loc: &Localization, grid: &SpatialGrid) -> Result<ControlMsg, T::Error> {
        let tick = loc.tick;
        self.hearing
            .update(self.id, loc, grid, &mut self.transport)?;
        let arrived = &mut self.arrived;
        let mut impostors = 0;
        self.transport.receive(&mut |from, p| {
            // A packet that claims another sender than the channel it came through is forged.
            if p.state.sender == from {
                arrived.push(p);
            } else {
                impostors += 1;
            }
        })?;
        self.rejects.malformed += impostors;
        // Last tick's held packets first, then this tick's arrivals; admitting refills
        // `held`, which takes over the emptied buffer of the tick before.
        let mut previous = std::mem::replace(&mut self.held, std::mem::take(&mut self.spare));
        let mut arrived = std::mem::take(&mut self.arrived);
        // Held packets passed their checks when they arrived.
        for packet in previous.drain(..) {
            self.route(packet, tick);
        }
        for packet in arrived.drain(..) {
            self.admit(packet, tick);
        }
        (self.spare, self.arrived) = (previous, arrived);
        self.delivered.clear();
        self.inbox.release(tick, &mut self.delivered);
        let out = self.agent.tick(&TickInput {
            tick,
            localization: loc,
            grid,
            heard: &self.delivered,
        });
        self.previous_position = loc.positions[self.id as usize];
        self.transport.publish(&out.packet)?;
        let (c, r) = (self.inbox.counters(), self.rejects);
        let mut control = out.control;
        control.link_counts = [c.offered, c.delivered, c.dropped];
        control.reject_counts = [r.malformed, r.from_the_future, r.no_link];
        Ok(control)
    }

    /// Checks a packet that arrived at `tick` and routes it ([`AgentRunner::route`]).
    fn admit(&mut self, mut packet: Packet, tick: u64) {
        let team = &self.team;
        if team.role_of(self.id) != Some(Role::Leader) {
            // Only leaders take part in GRAPE: the others need the sender's state alone.
            packet.grape = None;
        }
        let (robots, targets) = (team.robots(), team.targets.len());
        let s = &packet.state;
        let valid = s.check(robots, targets).is_ok()
            && team.role_of(s.sender).map(|r| r as u8) == Some(s.role)
            && packet.grape.as_ref().is_none_or(|g| {
                g.check(robots, team.leaders, targets).is_ok() && g.header.sender == s.sender
            });
        if !valid {
            self.rejects.malformed += 1;
            return;
        }
        if s.tick > tick {
            self.rejects.from_the_future += 1;
            return;
        }
        self.route(packet, tick);
    }

    /// Holds a checked packet stamped with `tick` (or later) to the next tick, and sends an
    /// earlier one through the graph and the link model.
    fn route(&mut self, packet: Packet, tick: u64) {
        let s = &packet.state;
        if s.tick >= tick {
            self.held.push(packet);
            return;
        }
        if !self.link_exists(&packet) {
            self.rejects.no_link += 1;
            return;
        }
        let (sender, sent) = (s.sender, s.tick);
        if self.inbox.offer(sender, sent, packet).is_err() {
            self.rejects.malformed += 1;
        }
    }

    fn link_exists(&self, packet: &Packet) -> bool {
        let s = &packet.state;
        let team = &self.team;
        match (team.role_of(s.sender), team.role_of(self.id)) {
            (Some(Role::Target), Some(Role::Leader)) => true,
            (Some(Role::Leader), Some(Role::Leader)) => {
                let (Some(a), Some(b)) = (team.leader_slot(s.sender), team.leader_slot(self.id))
                else {
                    return false;
                };
                self.schedule
                    .graph_at(s.tick)
                    .connects(a, b, s.position, self.previous_position)
            }
            (Some(Role::Leader | Role::Follower), Some(Role::Follower)) => {
                within(s.position, self.previous_position, self.sensing_range)
            }
            (Some(Role::Target), Some(Role::Follower)) => self
                .detection_radius
                .is_some_and(|r| within(s.position, self.previous_position, r)),
            _ => false,
        }
    }
}

/// Whether `p` and `q` are at most `range` apart.
fn within(p: [f64; 2], q: [f64; 2], range: f64) -> bool {
    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) <= range * range
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;
    use std::sync::Arc;

    use super::*;
    use crate::config::{AgentSection, GrapeWeights, TargetInfo};
    use crate::mission::MissionRules;

    /// A transport that only remembers whom it is subscribed to.
    #[derive(Default)]
    struct Subscriptions(BTreeSet<RobotId>);

    impl Transport for Subscriptions {
        type Error = std::convert::Infallible;
        fn publish(&mut self, _: &Packet) -> Result<(), Self::Error> {
            Ok(())
        }
        fn receive(&mut self, _: &mut dyn FnMut(RobotId, Packet)) -> Result<(), Self::Error> {
            Ok(())
        }
        fn subscribe(&mut self, peer: RobotId) -> Result<(), Self::Error> {
            self.0.insert(peer);
            Ok(())
        }
        fn unsubscribe(&mut self, peer: RobotId) -> Result<(), Self::Error> {
            self.0.remove(&peer);
            Ok(())
        }
    }

    /// Robot `id` of a team of 1 target, 2 leaders and 3 followers, with `start` positions.
    fn config(id: RobotId, start: &[[f64; 2]]) -> AgentConfig {
        let target = TargetInfo {
            position: start[0],
            importance: 1.0,
            formation: None,
            physical: false,
        };
        AgentConfig {
            id,
            seed: 1,
            dt: 0.01,
            actuator_limit: 1.0,
            team: Arc::new(Team {
                targets: vec![target],
                leaders: 2,
                followers: 3,
            }),
            section: Arc::new(AgentSection::default()),
            net: Arc::default(),
            obstacles: Arc::default(),
            weights: GrapeWeights { w_r: 1.0, w_d: 1.0 },
            behaviour: None,
            depart_s: 0.0,
            mission: MissionRules::default(),
            start_positions: Arc::new(start.to_vec()),
        }
    }

    #[test]
    fn a_ranged_subscription_exists_a_tick_before_any_link_although_updates_are_periodic() {
        // Follower 3 holds still at the origin; every other leader and follower comes at it at
        // the actuator limit from 8 m, passes it and goes on, each along its own line. Its sensing
        // range is 3 m (the default), so links appear and vanish while updates are 10 ticks
        // apart. A packet stamped at tick s crosses a link that exists at s (sender at s,
        // receiver at s - 1); the sender may publish before the receiver's update of tick s, so
        // the subscription must already stand after the receiver's update of tick s - 1.
        let me: RobotId = 3;
        let dirs = [[1.0, 0.0], [0.0, 1.0], [-0.6, 0.8], [0.8, -0.6]];
        let movers: [RobotId; 4] = [1, 2, 4, 5];
        let (dt, speed) = (0.01, 1.0);
        let at = |tick: u64| -> Vec<[f64; 2]> {
            let mut p = vec![
                [50.0, 50.0],
                [0.0; 2],
                [0.0; 2],
                [0.0; 2],
                [0.0; 2],
                [0.0; 2],
            ];
            for (&id, d) in movers.iter().zip(dirs) {
                // Each starts at a different tick, so the updates meet them at every phase.
                let travelled = speed * dt * (tick as f64 + 3.0 * id as f64) - 8.0;
                p[id as usize] = [d[0] * travelled, d[1] * travelled];
            }
            p
        };
        let start = at(0);
        let config = config(me, &start);
        let range = config.section.sensing_range;
        let mut hearing = Hearing::new(&config).expect("a follower's hearing");
        let mut transport = Subscriptions::default();
        let grid = SpatialGrid::scanning();
        let mut before: BTreeSet<RobotId> = BTreeSet::new();
        let mut links = 0;
        for tick in 0..2_000 {
            let loc = Localization {
                tick,
                positions: at(tick),
                stopped: vec![false; start.len()],
            };
            if tick > 0 {
                let receiver_then = at(tick - 1)[me as usize];
                for &j in &movers {
                    if within(loc.positions[j as usize], receiver_then, range) {
                        links += 1;
                        assert!(
                            before.contains(&j),
                            "tick {tick}: a link from {j} exists, no subscription did"
                        );
                    }
                }
            }
            hearing
                .update(me, &loc, &grid, &mut transport)
                .expect("infallible");
            before = transport.0.clone();
        }
        assert!(
            links > 1_000,
            "the movers were in range for {links} link-ticks"
        );
        assert!(
            transport.0.is_empty(),
            "all movers are far away at the end: {:?}",
            transport.0
        );
    }
}
