//! Drives one [`Agent`] over any [`Transport`]: receive, check, link model, tick, publish.
//!
//! The runner is where the network meets the controller: it keeps the robot subscribed to the
//! peers it may hear, hands what the transport brings to the robot's [`Reception`] (checks,
//! graph, link model), and gives the agent exactly the packets due at its tick.

use std::collections::BTreeSet;

use broker_free_net::graph::{GraphError, GraphSpec};
use broker_free_net::link::{LinkConfigError, LinkKind, LinkModel};
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{ControlMsg, RobotId, Role};
use broker_free_net::partition::Partitions;
use broker_free_net::transport::Transport;

use crate::agent::{Agent, AgentError, TickInput};
use crate::config::AgentConfig;
use crate::reception::Reception;

/// Why a runner cannot start.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// The agent cannot start.
    #[error(transparent)]
    Agent(#[from] AgentError),
    /// The link model's settings are invalid.
    #[error(transparent)]
    Link(#[from] LinkConfigError),
    /// The graph, its schedule or the partitions are invalid.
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
    reception: Reception,
    hearing: Hearing,
    id: RobotId,
}

/// Robot `config.id`'s reception: its communication graph, partitions and link models (GRAPE's
/// of its own with `[net.link.grape]`), compiled from its configuration as its runner does.
pub fn reception_of(config: &AgentConfig) -> Result<Reception, RunnerError> {
    let n = config.team.robots();
    let link = &config.net.link;
    let model =
        |kind| LinkModel::for_kind(kind, link.clone(), config.seed, config.dt, config.id, n);
    let schedule = config
        .net
        .topology()
        .compile(config.team.leaders, config.dt)?;
    let partitions = Partitions::compile(&config.net.partitions, n, config.dt)?;
    let reception = Reception::new(config, (schedule, partitions), model(LinkKind::Packet)?);
    Ok(match link.grape {
        Some(_) => reception.with_grape_link(model(LinkKind::Grape)?),
        None => reception,
    })
}

impl<T: Transport> AgentRunner<T> {
    /// The runner of robot `config.id` over `transport`.
    pub fn new(config: AgentConfig, transport: T) -> Result<Self, RunnerError> {
        let reception = reception_of(&config)?;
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
        Ok(AgentRunner {
            hearing,
            id: config.id,
            agent: Agent::new(config)?,
            transport,
            reception,
        })
    }

    /// Runs one tick: hear what is due, compute, publish. Returns the answer for the world.
    pub fn step(&mut self, loc: &Localization, grid: &SpatialGrid) -> Result<ControlMsg, T::Error> {
        let tick = loc.tick;
        self.hearing
            .update(self.id, loc, grid, &mut self.transport)?;
        let reception = &mut self.reception;
        reception.begin(tick);
        self.transport
            .receive(&mut |from, packet| reception.admit(from, packet, tick))?;
        let agent = &mut self.agent;
        let out = reception.release(tick, loc.positions[self.id as usize], |heard, grape| {
            agent.tick(&TickInput {
                tick,
                localization: loc,
                grid,
                heard,
                grape,
            })
        });
        self.transport.publish(&out.packet)?;
        let mut control = out.control;
        (control.link_counts, control.reject_counts) = self.reception.counts();
        control.grape_link_counts = self.reception.grape_link_counts();
        Ok(control)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;
    use std::sync::Arc;

    use super::*;
    use crate::config::small_team_config as config;
    use crate::reception::within;
    use broker_free_net::link::Delivered;
    use broker_free_net::message::{GrapeMsg, Packet};

    /// A transport that only remembers whom it is subscribed to.
    #[derive(Default)]
    struct Subscriptions(BTreeSet<RobotId>);

    impl Transport for Subscriptions {
        type Error = std::convert::Infallible;
        fn publish(&mut self, _: &Packet) -> Result<(), Self::Error> {
            Ok(())
        }
        fn receive(&mut self, _: &mut dyn FnMut(RobotId, &Packet)) -> Result<(), Self::Error> {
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

    #[test]
    fn a_leader_reads_grape_messages_on_their_own_links_as_it_reads_those_with_the_states() {
        // Target 0 and leaders 1 and 2 run GRAPE over links of one tick. Leader 1 has a twin
        // that hears the same packets with their GRAPE messages taken out and handed apart, as
        // a reception with `[net.link.grape]` releases them: both keep and send the same.
        let start = [
            [2.0, 1.0],
            [0.0, 0.0],
            [4.0, 0.5],
            [2.0, -2.0],
            [1.0, 3.0],
            [3.0, 3.0],
        ];
        let agent = |id| Agent::new(config(id, &start)).expect("a robot of the team");
        let (mut target, mut other, mut together, mut apart) =
            (agent(0), agent(2), agent(1), agent(1));
        let grid = SpatialGrid::scanning();
        let due = |p: &Packet| Delivered {
            sender: p.state.sender,
            sent_tick: p.state.tick,
            payload: p.clone(),
        };
        let mut last: Vec<Packet> = Vec::new();
        let mut evolutions = 0;
        for tick in 0..300u64 {
            let loc = Localization {
                tick,
                positions: start.to_vec(),
                stopped: vec![false; start.len()],
            };
            let to = |me: RobotId| -> Vec<Delivered<Packet>> {
                last.iter()
                    .filter(|p| p.state.sender != me)
                    .map(due)
                    .collect()
            };
            let heard = to(1);
            let states: Vec<Delivered<Packet>> = (heard.iter())
                .map(|d| Delivered {
                    payload: Packet {
                        grape: None,
                        ..d.payload.clone()
                    },
                    ..d.clone()
                })
                .collect();
            let grape: Vec<Delivered<Arc<GrapeMsg>>> = (heard.iter())
                .filter_map(|d| {
                    let g = d.payload.grape.clone()?;
                    Some(Delivered {
                        sender: d.sender,
                        sent_tick: d.sent_tick,
                        payload: g,
                    })
                })
                .collect();
            let input = |heard, grape| TickInput {
                tick,
                localization: &loc,
                grid: &grid,
                heard,
                grape,
            };
            let to_other = to(2);
            let from_target = target.tick(&input(&[], &[]));
            let from_other = other.tick(&input(&to_other, &[]));
            let from_together = together.tick(&input(&heard, &[]));
            let from_apart = apart.tick(&input(&states, &grape));
            assert_eq!(from_apart.control, from_together.control, "tick {tick}");
            assert_eq!(from_apart.packet, from_together.packet, "tick {tick}");
            evolutions = from_apart.control.evolution;
            last = vec![from_target.packet, from_other.packet, from_together.packet];
        }
        // GRAPE ran: the leaders' partition evolved.
        assert!(evolutions >= 1, "evolution {evolutions}");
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
