//! One robot's controller: the per-tick step of Algorithm 2, a plain function of what the robot
//! heard, where the camera says everything is, and the time.
//!
//! Lifecycle: [`Agent::new`] once, then [`Agent::tick`] once per world tick, in tick order. A tick
//! reads top to bottom like the paper: hear, cluster (a leader's GRAPE round), choose the law
//! (formation tracking, containment or the target's path), avoid, saturate, send.

use std::sync::Arc;

use broker_free_net::geometry::{Obstacle, ShapeError};
use broker_free_net::graph::{CompiledSchedule, GraphError};
use broker_free_net::link::Delivered;
use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::{
    ControlMsg, GrapeHeader, GrapeMsg, NO_CLUSTER, Packet, RelayedTarget, RobotId, Role, StateMsg,
};
use broker_free_net::seeded::{Purpose, unit};
use nalgebra::Vector2;

use crate::avoidance::{obstacle_repulsion, robot_repulsion};
use crate::config::{AgentConfig, Team};
use crate::delay_weight::neighbour_weight;
use crate::formation::slot_index;
use crate::grape::{ClusteringProblem, GrapeState, LeaderWeights, Partition, UtilityModel};
use crate::heard::{Heard, HeardStates};
use crate::laws::{
    AdaptiveCoupling, ErrorRow, Feedback, containment_control, containment_error,
    formation_tracking_control, saturate, weighted_formation_error,
};
use crate::liveness::Liveness;
use crate::mission::TargetGroups;
use crate::target_estimate::{TargetEstimate, TargetEstimates};
use crate::target_motion::TargetMotion;

/// What a robot gets each tick.
pub struct TickInput<'a> {
    /// The tick being computed.
    pub tick: u64,
    /// The camera's view at this tick.
    pub localization: &'a Localization,
    /// A spatial index over `localization.positions`.
    pub grid: &'a SpatialGrid,
    /// Packets the link model delivers at this tick, sorted by (sender, sent tick).
    pub heard: &'a [Delivered<Packet>],
    /// The GRAPE messages delivered at this tick by their own link model (`[net.link.grape]`),
    /// sorted by (sender, sent tick); empty when GRAPE rides with the states (in `heard`).
    pub grape: &'a [Delivered<Arc<GrapeMsg>>],
}

/// What a robot produces each tick.
pub struct TickOutput {
    /// Its control and diagnostics, for the world.
    pub control: ControlMsg,
    /// Its broadcast, for the peers.
    pub packet: Packet,
}

/// Why an agent cannot start.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The id is not part of the team.
    #[error("robot id {0} is not part of the team")]
    UnknownId(RobotId),
    /// An obstacle cannot be built.
    #[error("obstacle {index}: {source}")]
    Obstacle {
        /// Its index in the scenario.
        index: usize,
        /// What is wrong with it.
        source: ShapeError,
    },
    /// The leaders' graphs cannot be compiled.
    #[error("net: {0}")]
    Graph(#[from] GraphError),
}

/// The state of `id` if it was heard within `timeout` ticks of `tick`: a state older than the
/// heartbeat timeout counts as not heard.
fn fresh(heard: &HeardStates, id: RobotId, tick: u64, timeout: u64) -> Option<StateMsg> {
    heard
        .get(id)
        .filter(|h| tick.saturating_sub(h.at_tick) <= timeout)
        .map(|h| h.state)
}

/// Leader state: GRAPE (Algorithm 1) and the CFT protocol (eq. 18).
struct LeaderState {
    slot: usize,
    grape: GrapeState,
    problem: ClusteringProblem,
    draws: u64,
    coupling: AdaptiveCoupling,
    /// Which leaders are alive and which gone (Remark 7), heard directly or gossiped.
    liveness: Liveness,
    /// The leaders' graphs over time: a_ij(t) of eq. (15).
    schedule: CompiledSchedule,
    /// The partition as broadcast, rebuilt only when it changes, and the
    /// [`GrapeState::revision`] it was built from.
    wire: (u64, Arc<[u16]>),
    /// Which targets this leader has seen merge (Remark 5).
    groups: TargetGroups,
    /// The partition last found to need no edit for `gone` and `groups` as they were then
    /// (empty: none yet). While all three stay the same, the O(leaders) check is not repeated.
    settled: Vec<u16>,
    /// The freshest estimate of each target, heard or relayed (`agent.target_relay`; unused
    /// without it).
    estimates: TargetEstimates,
}

/// Follower state: the containment protocol (eq. 24), and for a lost robot (Section IV) the
/// explorer that found it.
struct FollowerState {
    cluster: Option<usize>,
    coupling: AdaptiveCoupling,
    /// Lost: holds still until an explorer finds it.
    lost: bool,
    found_by: Option<usize>,
}

enum RoleState {
    Target(TargetMotion),
    Leader(Box<LeaderState>),
    Follower(FollowerState),
}

/// One robot's controller.
pub struct Agent {
    config: AgentConfig,
    role: Role,
    obstacles: Vec<Obstacle>,
    heard: HeardStates,
    state: RoleState,
    scratch: Scratch,
}

/// Lists that one tick fills and the next refills, kept so that a tick allocates nothing.
#[derive(Default)]
struct Scratch {
    /// Every target's heard position ([`heard_targets`]).
    targets: Vec<Option<[f64; 2]>>,
    /// A leader's cluster members.
    members: ClusterMembers,
    /// The states a follower senses.
    sensed: Vec<StateMsg>,
    /// The robots within the avoidance distance.
    near: Vec<RobotId>,
}

/// The ids of the leaders of one cluster, in ascending slot order, kept while the partition
/// they were read from stays the same (reading them is a pass over every leader slot).
#[derive(Default)]
struct ClusterMembers {
    /// The partition's [`GrapeState::revision`] and the cluster they were read for.
    read_from: Option<(u64, usize)>,
    ids: Vec<RobotId>,
}

impl ClusterMembers {
    /// The members of cluster `k` of `grape`'s partition.
    fn of(&mut self, grape: &GrapeState, k: usize, team: &Team) -> &[RobotId] {
        let key = (grape.revision(), k);
        if self.read_from != Some(key) {
            self.ids.clear();
            self.ids
                .extend(grape.partition().members(k).map(|s| team.leader_id(s)));
            self.read_from = Some(key);
        }
        &self.ids
    }
}

/// The heartbeat timeout in ticks.
fn timeout_ticks(config: &AgentConfig) -> u64 {
    (config.section.heartbeat_timeout_s / config.dt).ceil() as u64
}

/// Puts a law's error row and applied gain into the robot's diagnostics.
fn note_row(control: &mut ControlMsg, row: ErrorRow, gain: f64) {
    control.error = [row.error.x, row.error.y];
    control.weight = row.weight;
    control.gain = gain;
}

fn vec2(p: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p[0], p[1])
}

impl Agent {
    /// The controller of robot `config.id`.
    pub fn new(config: AgentConfig) -> Result<Agent, AgentError> {
        let team = config.team.clone();
        let role = team
            .role_of(config.id)
            .ok_or(AgentError::UnknownId(config.id))?;
        let obstacles = config
            .obstacles
            .iter()
            .enumerate()
            .map(|(index, s)| {
                Obstacle::new(s.clone()).map_err(|source| AgentError::Obstacle { index, source })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let c0 = config.section.gains.initial_coupling;
        let state = match role {
            Role::Target => RoleState::Target(TargetMotion::new(
                config
                    .behaviour
                    .clone()
                    .unwrap_or(crate::target_motion::TargetBehaviour::Static {}),
            )),
            Role::Leader => {
                let slot = team
                    .leader_slot(config.id)
                    .ok_or(AgentError::UnknownId(config.id))?;
                let grape = GrapeState::new(slot, team.leaders);
                let wire = (grape.revision(), Arc::from(grape.partition().as_slice()));
                let weights = LeaderWeights::from(config.weights);
                let problem = ClusteringProblem {
                    leaders: vec![[0.0; 2]; team.leaders],
                    targets: team.targets.iter().map(|t| t.position).collect(),
                    importance: team.targets.iter().map(|t| t.importance).collect(),
                    utility: UtilityModel::eq3_uniform(team.leaders, weights),
                };
                RoleState::Leader(Box::new(LeaderState {
                    slot,
                    grape,
                    problem,
                    draws: 0,
                    coupling: AdaptiveCoupling::new(c0),
                    liveness: Liveness::new(slot, team.leaders, timeout_ticks(&config)),
                    schedule: config.net.topology().compile(team.leaders, config.dt)?,
                    wire,
                    groups: TargetGroups::new(team.targets.len()),
                    settled: Vec::new(),
                    estimates: TargetEstimates::new(team.targets.len()),
                }))
            }
            Role::Follower => RoleState::Follower(FollowerState {
                cluster: None,
                coupling: AdaptiveCoupling::new(c0),
                lost: config.mission.detection_radius.is_some(),
                found_by: None,
            }),
        };
        Ok(Agent {
            heard: HeardStates::new(),
            config,
            role,
            obstacles,
            state,
            scratch: Scratch::default(),
        })
    }

    /// One tick of Algorithm 2 for this robot.
    pub fn tick(&mut self, input: &TickInput<'_>) -> TickOutput {
        let id = self.config.id as usize;
        let x = vec2(input.localization.positions[id]);
        self.hear(input);
        let t = input.tick as f64 * self.config.dt;
        let mut control = ControlMsg::idle(self.config.id, self.role, input.tick);
        let mut grape = None;
        let mut relay = RelayedTarget::NONE;
        let mut offset = Vector2::zeros();
        let protocol = match &mut self.state {
            RoleState::Target(_) if t < self.config.depart_s => Vector2::zeros(),
            RoleState::Target(motion) => motion.velocity(x, self.config.dt),
            RoleState::Leader(leader) => {
                let config = &self.config;
                let scratch = &mut self.scratch;
                leader.known_targets(config, (&self.heard, input), &mut scratch.targets);
                let targets = &scratch.targets;
                leader.cluster(config, input.tick, x, targets);
                let (law, xi, h, cluster) = leader.track(
                    config,
                    t,
                    x,
                    (&self.heard, targets),
                    input.tick,
                    &mut scratch.members,
                );
                offset = h;
                relay = leader.relay(config, input.tick);
                note_row(&mut control, xi, law.gain);
                control.coupling = leader.coupling.value();
                control.cluster = cluster.map_or(NO_CLUSTER, |k| k as i32);
                control.evolution = leader.grape.evolution();
                control.stamp = leader.grape.stamp();
                control.merges = leader.groups.merges().min(u8::MAX as usize) as u8;
                grape = Some(Arc::new(GrapeMsg {
                    header: GrapeHeader {
                        sender: config.id,
                        evolution: leader.grape.evolution(),
                        stamp: leader.grape.stamp(),
                        tick: input.tick,
                    },
                    partition: leader.wire.1.clone(),
                    liveness: leader.liveness.gossip(input.tick),
                }));
                law.u
            }
            RoleState::Follower(follower) => {
                let sensed = &mut self.scratch.sensed;
                let (law, varsigma) =
                    follower.contain(&self.config, x, &self.heard, input.tick, sensed);
                note_row(&mut control, varsigma, law.gain);
                control.coupling = follower.coupling.value();
                control.cluster = follower.cluster.map_or(NO_CLUSTER, |k| k as i32);
                if follower.cluster.is_some() {
                    control.flags |= StateMsg::FLAG_ACTIVE;
                }
                if follower.found_by.is_some() {
                    control.flags |= ControlMsg::FLAG_DETECTED;
                }
                law.u
            }
        };
        let limit = self.config.actuator_limit;
        let u = saturate(saturate(protocol, limit) + self.avoidance(input, x), limit);
        control.control = [u.x, u.y];
        control.offset = [offset.x, offset.y];
        let state = StateMsg {
            sender: self.config.id,
            role: self.role as u8,
            flags: control.flags,
            reserved: [0; 2],
            cluster: control.cluster,
            tick: input.tick,
            position: [x.x, x.y],
            offset: control.offset,
            velocity: control.control,
            relay,
        };
        TickOutput {
            control,
            packet: Packet { state, grape },
        }
    }

    /// Hear: keep the newest state of every peer, and run GRAPE's consensus (Algorithm 1,
    /// lines 14–20) over the received messages in sender order.
    fn hear(&mut self, input: &TickInput<'_>) {
        let timeout = timeout_ticks(&self.config);
        let stale = |h: &Heard| input.tick.saturating_sub(h.at_tick) > timeout;
        // A stale state counts as absent wherever states are read (they all ask for fresh
        // ones); dropping them is only to bound memory, so it happens once per timeout.
        if input.tick.is_multiple_of(timeout.max(1)) {
            self.heard.retain(|h| !stale(h));
        }
        // Packets come sorted by sender, as the states are kept.
        let mut states = self.heard.ascending();
        for d in input.heard {
            let heard = Heard {
                state: d.payload.state,
                at_tick: input.tick,
            };
            // A fresh state stamped no earlier than this one stays: jitter may deliver an
            // older state after a newer one, and a duplicate is a second copy of the state held.
            let keep_old = |h: &Heard| !stale(h) && h.state.tick >= d.payload.state.tick;
            states.offer(d.sender, heard, keep_old);
            if let (RoleState::Leader(leader), Some(g)) = (&mut self.state, &d.payload.grape) {
                leader.hear_grape(&self.config, d.sender, g);
            }
        }
        // GRAPE's messages on links of their own, in the same order: a leader reads them as it
        // reads those that come with the states.
        if let RoleState::Leader(leader) = &mut self.state {
            for d in input.grape {
                leader.hear_grape(&self.config, d.sender, &d.payload);
            }
        }
    }

    /// Avoid: DAPF repulsion from robots within d_c (eq. 27) and obstacles within d_o (eq. 28),
    /// as the camera sees them. A virtual target does not avoid.
    fn avoidance(&mut self, input: &TickInput<'_>, x: Vector2<f64>) -> Vector2<f64> {
        if self.role == Role::Target {
            return Vector2::zeros();
        }
        let p = &self.config.section.avoidance;
        let loc = input.localization;
        let me = self.config.id;
        let near = &mut self.scratch.near;
        near.clear();
        input
            .grid
            .for_each_within(&loc.positions, [x.x, x.y], p.d_c, |j| {
                let virtual_target = self
                    .config
                    .team
                    .targets
                    .get(j as usize)
                    .is_some_and(|t| !t.physical);
                if j != me && !virtual_target {
                    near.push(j);
                }
            });
        // In peer-id order, whatever order the grid found them in: the sum's rounding must not
        // depend on how the neighbours were looked up.
        near.sort_unstable();
        let others = near.iter().map(|&j| vec2(loc.positions[j as usize]));
        robot_repulsion(x, others, p) + obstacle_repulsion(x, &self.obstacles, p)
    }
}

impl LeaderState {
    /// Fills `out` with every target's position by target index, as far as this leader knows it:
    /// as last heard within the heartbeat timeout of its arrival; with `agent.target_relay`, by
    /// the freshest estimate heard or relayed within the timeout of the target's send tick,
    /// taking in first what the packets delivered now (`input.heard`) tell.
    fn known_targets(
        &mut self,
        config: &AgentConfig,
        (heard, input): (&HeardStates, &TickInput<'_>),
        out: &mut Vec<Option<[f64; 2]>>,
    ) {
        let (tick, timeout) = (input.tick, timeout_ticks(config));
        let targets = 0..config.team.targets.len();
        out.clear();
        if !config.section.target_relay {
            let heard_position = |k| fresh(heard, k as RobotId, tick, timeout).map(|s| s.position);
            out.extend(targets.map(heard_position));
            return;
        }
        for d in input.heard {
            let state = &d.payload.state;
            match state.role() {
                Some(Role::Target) => self
                    .estimates
                    .offer(state.sender as usize, TargetEstimate::heard(state)),
                _ => state.relay.target().is_some_and(|k| {
                    (self.estimates).offer(k, TargetEstimate::relayed(&state.relay))
                }),
            };
        }
        if tick.is_multiple_of(timeout.max(1)) {
            self.estimates.forget_older_than(tick, timeout);
        }
        let extrapolate = config.section.extrapolate_target;
        out.extend(targets.map(|k| {
            let estimate = self.estimates.fresh(k, tick, timeout);
            estimate.map(|e| e.position_at(tick, config.dt, extrapolate))
        }));
    }

    /// What this leader's state relays (`agent.target_relay`): the freshest estimate it has of
    /// one target, the targets taken in turn (target `tick mod p` first, then the next it knows
    /// within the heartbeat timeout), so that every target it knows reaches its neighbours,
    /// whichever cluster it is in, at most p ticks apart.
    fn relay(&self, config: &AgentConfig, tick: u64) -> RelayedTarget {
        let p = config.team.targets.len() as u64;
        if !config.section.target_relay || p == 0 {
            return RelayedTarget::NONE;
        }
        let timeout = timeout_ticks(config);
        (0..p)
            .map(|i| ((tick + i) % p) as usize)
            .find_map(|k| Some(self.estimates.fresh(k, tick, timeout)?.to_relay(k)))
            .unwrap_or(RelayedTarget::NONE)
    }

    fn draw(&mut self, config: &AgentConfig) -> f64 {
        self.draws += 1;
        unit(&[
            config.seed,
            config.id as u64,
            Purpose::GrapeStamp as u64,
            self.draws,
        ])
    }

    /// Takes in `sender`'s GRAPE message `g`: who is alive, and its partition if it outranks
    /// this leader's (Algorithm 1, lines 14–20).
    fn hear_grape(&mut self, config: &AgentConfig, sender: RobotId, g: &GrapeMsg) {
        self.note_alive(config, sender, g);
        if (self.grape).consider(g.header.evolution, g.header.stamp, &g.partition) {
            self.refresh_wire();
        }
    }

    /// Records what `g` from `sender` says about who is alive.
    fn note_alive(&mut self, config: &AgentConfig, sender: RobotId, g: &GrapeMsg) {
        let sent = g.header.tick;
        if let Some(slot) = config.team.leader_slot(sender) {
            self.liveness.seen(slot, sent);
        }
        if let Some(ages) = &g.liveness {
            self.liveness.gossiped(sent, ages);
        }
    }

    fn refresh_wire(&mut self) {
        if self.wire.0 != self.grape.revision() {
            self.wire = (
                self.grape.revision(),
                Arc::from(self.grape.partition().as_slice()),
            );
        }
    }

    /// Cluster: notice leaders that fell silent (Remark 7) and targets that came closer than
    /// the merge distance (Remark 5), edit the partition if it still disagrees with either, then
    /// make a GRAPE decision if needed (Algorithm 1, lines 4–12), using the leader's position
    /// as its distance d_ik.
    fn cluster(
        &mut self,
        config: &AgentConfig,
        tick: u64,
        x: Vector2<f64>,
        targets: &[Option<[f64; 2]>],
    ) {
        let mut changed = self.liveness.update(tick);
        if let Some(distance) = config.mission.merge_distance
            && self.groups.observe(targets, distance)
        {
            changed = true;
            let team = &config.team;
            let base: Vec<[f64; 2]> = team.targets.iter().map(|t| t.position).collect();
            let importance: Vec<f64> = team.targets.iter().map(|t| t.importance).collect();
            (self.problem.targets, self.problem.importance) =
                self.groups.clustering_targets(&base, &importance);
        }
        let placement = |s: usize, p: &Partition, gone: &[bool], groups: &TargetGroups| {
            let k = p.cluster_of(s)?;
            if gone[s] { None } else { Some(groups.root(k)) }
        };
        if changed {
            // A snapshot holds only for the gone leaders and groups it was taken with.
            self.settled.clear();
        }
        let partition = self.grape.partition();
        let settled = self.settled == partition.as_slice();
        let gone = self.liveness.gone();
        let lingering = !settled
            && (0..gone.len())
                .any(|s| placement(s, partition, gone, &self.groups) != partition.cluster_of(s));
        if !settled && !lingering {
            self.settled.clear();
            self.settled.extend_from_slice(partition.as_slice());
        }
        if lingering {
            let (gone, groups) = (self.liveness.gone().to_vec(), self.groups.clone());
            let draw = self.draw(config);
            self.grape.edit(
                |p: &mut Partition| {
                    for s in 0..gone.len() {
                        let place = placement(s, p, &gone, &groups);
                        p.move_to(s, place);
                    }
                },
                &mut || draw,
            );
        }
        if !self.grape.satisfied() {
            self.problem.leaders[self.slot] = [x.x, x.y];
            let mut draws = self.draws;
            let (seed, id) = (config.seed, config.id as u64);
            self.grape.decide(&self.problem, &mut || {
                draws += 1;
                unit(&[seed, id, Purpose::GrapeStamp as u64, draws])
            });
            self.draws = draws;
        }
        self.refresh_wire();
    }

    /// Choose the law: formation tracking of eq. (18) with the error of eq. (15), over the
    /// leaders of this leader's cluster (by its own partition) whose states it has heard and the
    /// cluster's target, or the centroid of its merged targets (Remark 5), if heard. Returns the
    /// law's input, ξ_i's row, h_i and the cluster. `members` keeps the cluster's members
    /// between ticks.
    fn track(
        &mut self,
        config: &AgentConfig,
        t: f64,
        x: Vector2<f64>,
        (heard, targets): (&HeardStates, &[Option<[f64; 2]>]),
        tick: u64,
        members: &mut ClusterMembers,
    ) -> (Feedback, ErrorRow, Vector2<f64>, Option<usize>) {
        let team = &config.team;
        let section = &config.section;
        let Some(k) = self.grape.partition().cluster_of(self.slot) else {
            return (Feedback::NONE, ErrorRow::NONE, Vector2::zeros(), None);
        };
        let members = members.of(&self.grape, k, team);
        let me = team.leader_id(self.slot);
        let formation = team.formation_of(k, &section.formation);
        let slot = slot_index(me, members).and_then(|s| formation.slot(s, members.len(), t).ok());
        let Some(slot) = slot else {
            return (Feedback::NONE, ErrorRow::NONE, Vector2::zeros(), Some(k));
        };
        let timeout = timeout_ticks(config);
        // A neighbour's last state counts while the link it came over holds (a_ij(t) of
        // eq. 15): after a switch drops the link, what was heard before is no neighbour's.
        let me_at = x.into();
        let linked = |j: RobotId, s: &StateMsg| {
            team.leader_slot(j).is_some_and(|b| {
                let ticks = (s.tick, tick);
                (self.schedule).linked_throughout((self.slot, b), ticks, (me_at, s.position))
            })
        };
        let neighbours = || {
            (members.iter().filter(|&&j| j != me))
                .filter_map(|&j| fresh(heard, j, tick, timeout).filter(|s| linked(j, s)))
        };
        let target = self.groups.centroid(k, targets).map(vec2);
        let gains = &section.gains;
        let alpha = match target {
            Some(_) if gains.delay_aware => {
                let age = |s: StateMsg| tick.saturating_sub(s.tick) as f64 * config.dt;
                neighbour_weight(1.0, neighbours().map(age), gains.delay_rate)
            }
            _ => 1.0,
        };
        let z = neighbours().map(|s| vec2(s.position) - vec2(s.offset));
        let xi = weighted_formation_error(x - slot.h, z, alpha, target);
        if section.clustering_only {
            return (Feedback::NONE, xi, slot.h, Some(k));
        }
        let law = formation_tracking_control(xi, self.coupling.value(), gains, slot.dh, config.dt);
        self.coupling.advance(xi, gains, config.dt);
        (law, xi, slot.h, Some(k))
    }
}

impl FollowerState {
    /// Choose the law: containment of eq. (24) with the error of eq. (23), over the heard leaders
    /// of one cluster and the heard followers of the same cluster, all within the sensing range
    /// (Assumption 4). The cluster is kept while any of its leaders is heard; otherwise it is the
    /// cluster of the explorer that found this robot if one of its leaders is heard, else the
    /// nearest heard leader's. A lost robot holds still until an explorer has found it (heard
    /// within the detection radius). Returns the law's input and ς_i's row. `sensed` is scratch
    /// space.
    fn contain(
        &mut self,
        config: &AgentConfig,
        x: Vector2<f64>,
        heard: &HeardStates,
        tick: u64,
        sensed: &mut Vec<StateMsg>,
    ) -> (Feedback, ErrorRow) {
        let section = &config.section;
        let timeout = timeout_ticks(config);
        let range2 = section.sensing_range * section.sensing_range;
        sensed.clear();
        sensed.extend(
            heard
                .values()
                .filter(|h| tick.saturating_sub(h.at_tick) <= timeout)
                .map(|h| h.state)
                .filter(|s| {
                    s.cluster != NO_CLUSTER && (vec2(s.position) - x).norm_squared() <= range2
                }),
        );
        if self.lost && self.found_by.is_none() {
            self.found_by = self.explorer_in_reach(config, x, heard, tick);
            if self.found_by.is_none() {
                return (Feedback::NONE, ErrorRow::NONE);
            }
        }
        let leaders = || sensed.iter().filter(|s| s.role == Role::Leader as u8);
        let heard_in = |k: usize| leaders().any(|s| s.cluster as usize == k);
        if !self.cluster.is_some_and(heard_in) {
            self.cluster = self.found_by.filter(|&k| heard_in(k)).or_else(|| {
                leaders()
                    .min_by(|a, b| {
                        let da = (vec2(a.position) - x).norm();
                        let db = (vec2(b.position) - x).norm();
                        da.total_cmp(&db).then(a.sender.cmp(&b.sender))
                    })
                    .map(|s| s.cluster as usize)
            });
        }
        let Some(k) = self.cluster else {
            return (Feedback::NONE, ErrorRow::NONE);
        };
        let neighbours = sensed
            .iter()
            .filter(|s| s.cluster as usize == k && s.sender != config.id)
            .filter(|s| s.role == Role::Leader as u8 || s.flags & StateMsg::FLAG_ACTIVE != 0)
            .map(|s| vec2(s.position));
        let varsigma = containment_error(x, neighbours);
        let gains = &section.gains;
        let law = containment_control(varsigma, self.coupling.value(), gains, config.dt);
        self.coupling.advance(varsigma, gains, config.dt);
        (law, varsigma)
    }

    /// The nearest explorer heard within the detection radius, if any (lowest id on a tie).
    fn explorer_in_reach(
        &self,
        config: &AgentConfig,
        x: Vector2<f64>,
        heard: &HeardStates,
        tick: u64,
    ) -> Option<usize> {
        let reach = config.mission.detection_radius?;
        let timeout = timeout_ticks(config);
        (0..config.team.targets.len())
            .filter_map(|k| fresh(heard, k as RobotId, tick, timeout).map(|s| (k, s.position)))
            .map(|(k, p)| (k, (vec2(p) - x).norm()))
            .filter(|&(_, d)| d <= reach)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k)
    }
}

#[cfg(test)]
mod relay_tests;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::small_team_config;
    use crate::reception::Reception;
    use broker_free_net::link::{Jitter, LinkConfig, LinkModel};
    use broker_free_net::partition::Partitions;

    /// Target 0 at the origin, leaders 1 and 2 and followers 3–5 around it, all within the
    /// 3 m sensing range of follower 3.
    const START: [[f64; 2]; 6] = [
        [0.0, 0.0],
        [1.0, 0.0],
        [-1.0, 0.0],
        [0.0, 1.0],
        [0.0, -1.0],
        [1.0, 1.0],
    ];

    fn localization(tick: u64) -> Localization {
        Localization {
            tick,
            positions: START.to_vec(),
            stopped: vec![false; START.len()],
        }
    }

    /// Robot `id` of the small team over links with `link`.
    fn config_with(id: RobotId, link: LinkConfig) -> AgentConfig {
        let mut config = small_team_config(id, &START);
        let mut net = (*config.net).clone();
        net.link = link;
        config.net = Arc::new(net);
        config
    }

    #[test]
    fn jitter_reorders_and_duplicates_and_the_newest_sent_state_is_kept_from_its_first_copy() {
        // Leader 1 → follower 3 over 5 ± 4 ticks of delay (uniform jitter), every packet
        // duplicated: a packet sent later often arrives before one sent earlier, and its copy
        // may come ticks after it.
        let link = LinkConfig {
            delay_s: 0.05,
            jitter: Jitter::Uniform { half_width_s: 0.04 },
            duplicate_p: 1.0,
            ..LinkConfig::default()
        };
        let config = config_with(3, link.clone());
        let schedule = config.net.topology().compile(2, config.dt).unwrap();
        let partitions = Partitions::compile(&[], 6, config.dt).unwrap();
        let model = LinkModel::new(link, 1, config.dt, 3, 6).unwrap();
        let mut reception = Reception::new(&config, (schedule, partitions), model);
        let mut agent = Agent::new(config).unwrap();
        let grid = SpatialGrid::scanning();
        let state = |tick| StateMsg {
            sender: 1,
            role: Role::Leader as u8,
            cluster: NO_CLUSTER,
            tick,
            position: START[1],
            ..StateMsg::ZEROED
        };
        // The newest sent tick delivered so far, and the tick its first copy came at.
        let mut newest: Option<(u64, u64)> = None;
        let (mut reordered, mut late_copies) = (0, 0);
        for tick in 1..400u64 {
            reception.begin(tick);
            let packet = Packet {
                state: state(tick - 1),
                grape: None,
            };
            reception.admit(1, &packet, tick);
            let loc = localization(tick);
            let sent: Vec<u64> = reception.release(tick, START[3], |heard, grape| {
                agent.tick(&TickInput {
                    tick,
                    localization: &loc,
                    grid: &grid,
                    heard,
                    grape,
                });
                heard.iter().map(|d| d.sent_tick).collect()
            });
            for s in sent {
                match newest {
                    Some((n, _)) if s < n => reordered += 1,
                    Some((n, _)) if s == n => late_copies += 1,
                    _ => newest = Some((s, tick)),
                }
            }
            let kept = agent.heard.get(1).map(|h| (h.state.tick, h.at_tick));
            assert_eq!(kept, newest, "tick {tick}");
        }
        // Copies of one packet delivered at one tick count as late copies too; both kinds must
        // have happened many times for the test to mean something.
        assert!(
            reordered > 50 && late_copies > 50,
            "{reordered} reordered, {late_copies} late copies"
        );
    }

    /// The packets of `sent` not from `receiver`, each `times` over, as a receiver's batch
    /// (sorted by sender and sent tick).
    fn batch(sent: &[Packet], receiver: RobotId, times: usize) -> Vec<Delivered<Packet>> {
        let mut due: Vec<Delivered<Packet>> = (sent.iter())
            .filter(|p| p.state.sender != receiver)
            .flat_map(|p| std::iter::repeat_n(p, times))
            .map(|p| Delivered {
                sender: p.state.sender,
                sent_tick: p.state.tick,
                payload: p.clone(),
            })
            .collect();
        due.sort_by_key(|d| (d.sender, d.sent_tick));
        due
    }

    /// A leader's GRAPE state and liveness view.
    fn leader(agent: &Agent) -> &LeaderState {
        match &agent.state {
            RoleState::Leader(leader) => leader,
            _ => panic!("robot {} is not a leader", agent.config.id),
        }
    }

    #[test]
    fn a_duplicated_grape_message_changes_nothing_a_leader_keeps_or_sends() {
        // Target 0 and leaders 1 and 2 run GRAPE over links of one tick. Leader 1 hears only
        // the packets sent at every fourth tick (the others are lost), and has a twin that hears
        // each of those twice at once and a third time two ticks later, while it is still the
        // newest from its sender.
        let agent = |id| Agent::new(config_with(id, LinkConfig::default())).unwrap();
        let (mut target, mut other, mut once, mut twin) = (agent(0), agent(2), agent(1), agent(1));
        let grid = SpatialGrid::scanning();
        // The packets sent at each tick so far, and those of them leader 1 hears.
        let mut sent: Vec<Vec<Packet>> = Vec::new();
        let heard_by_one = |packets: &[Packet]| -> Vec<Packet> {
            let through = packets.iter().filter(|p| p.state.tick % 4 == 0);
            through.cloned().collect()
        };
        for tick in 0..300u64 {
            let loc = localization(tick);
            let step = |agent: &mut Agent, heard: &[Delivered<Packet>]| {
                agent.tick(&TickInput {
                    tick,
                    localization: &loc,
                    grid: &grid,
                    heard,
                    grape: &[],
                })
            };
            let last = sent.last().map_or(&[][..], Vec::as_slice);
            let to_one = heard_by_one(last);
            let mut doubled = batch(&to_one, 1, 2);
            if let Some(again) = sent.len().checked_sub(3).map(|i| heard_by_one(&sent[i])) {
                doubled.extend(batch(&again, 1, 1));
                doubled.sort_by_key(|d| (d.sender, d.sent_tick));
            }
            let from_target = step(&mut target, &[]);
            let from_other = step(&mut other, &batch(last, 2, 1));
            let from_once = step(&mut once, &batch(&to_one, 1, 1));
            let from_twin = step(&mut twin, &doubled);
            assert_eq!(from_twin.control, from_once.control, "tick {tick}");
            assert_eq!(from_twin.packet, from_once.packet, "tick {tick}");
            let heard = |a: &Agent| a.heard.values().copied().collect::<Vec<Heard>>();
            assert_eq!(heard(&twin), heard(&once), "tick {tick}");
            let (a, b) = (leader(&once), leader(&twin));
            assert_eq!(a.grape.revision(), b.grape.revision(), "tick {tick}");
            // Who is gone (and, in the packets above, the ages gossiped): the same.
            assert_eq!(a.liveness.gone(), b.liveness.gone(), "tick {tick}");
            sent.push(vec![
                from_target.packet,
                from_other.packet,
                from_once.packet,
            ]);
        }
        // GRAPE ran: both leaders moved into the one cluster and leader 1 adopted messages.
        let grape = &leader(&once).grape;
        assert!(grape.evolution() >= 2, "evolution {}", grape.evolution());
        assert_eq!(grape.partition().as_slice(), &[0, 0]);
        assert!(grape.revision() >= 2, "revision {}", grape.revision());
    }
}
