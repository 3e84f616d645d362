//! A robot's side of every link: what it accepts of the packets its transport brings.
//!
//! Each packet is checked (a malformed one, or one claiming another sender than its channel, is
//! rejected and counted), held to the next tick if stamped with the current one (so the order in
//! which robots run within a tick never changes what any of them hears), then sent through the
//! communication graph in force at its send tick (leaders: the scheduled graph; followers: the
//! sensing disk, Assumption 4), the partition in force then (`[[net.partitions]]`: no link
//! between robots of two groups) and the receiver's link model, which keeps it until it is due.
//!
//! With `[net.link.grape]`, GRAPE's messages have links of their own: a packet that passes the
//! checks, the hold, the graph and the partition offers its state (with `grape: None`) to the
//! states' link model and its GRAPE message to a second one, GRAPE's, so the two meet
//! independent fates. Without it a packet is one message with one fate, as it always was.
//!
//! Where a link depends on distance (a disk graph, the sensing range, the range-dependent
//! radio of `[net.link]`), it is the sender's position at its send tick (in its state) against
//! this robot's position at the tick before the one the packet is routed at. A packet stamped
//! k is routed at k + 1 (one that arrives within tick k is held to k + 1; one that arrives at
//! k + 1 is routed then), so that is this robot's position at the send tick; only a packet that
//! arrives later still (on the realtime clock) is judged against a later position.

use std::sync::Arc;

use broker_free_net::graph::CompiledSchedule;
use broker_free_net::link::{Delivered, Inbox, LinkModel};
use broker_free_net::message::{GrapeMsg, Packet, RobotId, Role};
use broker_free_net::net_config::TargetLinks;
use broker_free_net::partition::Partitions;

use crate::config::{AgentConfig, Team};

/// Packets a robot refused before the link model.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RejectCounters {
    /// Failed [`broker_free_net::message::StateMsg::check`] or
    /// [`broker_free_net::message::GrapeMsg::check`], claimed a role the sender does not have,
    /// or came through another sender's channel.
    pub malformed: u64,
    /// Stamped with a tick that has not happened yet.
    pub from_the_future: u64,
    /// Sent over a link that the graph did not have at the send tick.
    pub no_link: u64,
    /// Sent over a link of the graph that a partition in force at the send tick cut.
    pub partitioned: u64,
}

/// The receiving end of one robot's links.
pub struct Reception {
    team: Arc<Team>,
    /// This robot's role and, for a leader, its GRAPE slot.
    role: Option<Role>,
    slot: Option<usize>,
    /// This robot's id, the receiving end of every link judged here.
    id: RobotId,
    schedule: CompiledSchedule,
    partitions: Partitions,
    target_links: TargetLinks,
    sensing_range: f64,
    /// How far an explorer's broadcast reaches a lost follower, if followers are lost.
    detection_radius: Option<f64>,
    inbox: Inbox<Packet>,
    /// GRAPE's messages on links of their own (`[net.link.grape]`); `None`: they travel with
    /// the states, in `inbox`.
    grape_inbox: Option<Inbox<Arc<GrapeMsg>>>,
    /// Checked packets stamped with the current tick, routed at the next one.
    held: Vec<Packet>,
    /// The packets held at the tick before, being routed now (kept so no tick allocates).
    holding_over: Vec<Packet>,
    /// This robot's position at the previous tick: links that depend on distance are judged
    /// at the send tick (see the module's doc).
    previous_position: [f64; 2],
    rejects: RejectCounters,
}

impl Reception {
    /// The reception of robot `config.id` at its start position, whose packets go through
    /// `partitions` and `schedule` (the leaders' graphs), then `model`, GRAPE's messages with
    /// their states (see [`Reception::with_grape_link`]).
    pub fn new(
        config: &AgentConfig,
        (schedule, partitions): (CompiledSchedule, Partitions),
        model: LinkModel,
    ) -> Self {
        let position = config.start_positions.get(config.id as usize);
        Reception {
            team: config.team.clone(),
            role: config.team.role_of(config.id),
            slot: config.team.leader_slot(config.id),
            id: config.id,
            schedule,
            partitions,
            target_links: config.net.target_links,
            sensing_range: config.section.sensing_range,
            detection_radius: config.mission.detection_radius,
            inbox: Inbox::new(model),
            grape_inbox: None,
            held: Vec::new(),
            holding_over: Vec::new(),
            previous_position: position.copied().unwrap_or([f64::NAN; 2]),
            rejects: RejectCounters::default(),
        }
    }

    /// This reception with GRAPE's messages on links of their own, through `model` (a
    /// [`broker_free_net::link::LinkKind::Grape`] model): the states go through the first model
    /// alone.
    pub fn with_grape_link(self, model: LinkModel) -> Self {
        Reception {
            grape_inbox: Some(Inbox::new(model)),
            ..self
        }
    }

    /// Starts tick `tick`: routes the packets held at the tick before.
    pub fn begin(&mut self, tick: u64) {
        // `held` takes over the buffer emptied at the tick before.
        let spare = std::mem::take(&mut self.holding_over);
        let mut previous = std::mem::replace(&mut self.held, spare);
        // Held packets passed their checks when they arrived.
        for packet in previous.drain(..) {
            self.route(packet, tick);
        }
        self.holding_over = previous;
    }

    /// Checks a packet that came through `from`'s channel at `tick` and routes a copy of what
    /// this robot needs of it.
    pub fn admit(&mut self, from: RobotId, packet: &Packet, tick: u64) {
        let team = &self.team;
        // Only leaders take part in GRAPE: the others need the sender's state alone.
        let grape = packet
            .grape
            .as_ref()
            .filter(|_| self.role == Some(Role::Leader));
        let (robots, targets) = (team.robots(), team.targets.len());
        let s = &packet.state;
        // A packet that claims another sender than the channel it came through is forged.
        let valid = s.sender == from
            && s.check(robots, targets).is_ok()
            && team.role_of(s.sender).map(|r| r as u8) == Some(s.role)
            && grape.is_none_or(|g| {
                // A sender stamps its state and its GRAPE message with the same tick: a GRAPE
                // tick of its own would let one packet claim liveness far into the future.
                g.check(robots, team.leaders, targets).is_ok()
                    && g.header.sender == s.sender
                    && g.header.tick == s.tick
            });
        if !valid {
            self.rejects.malformed += 1;
            return;
        }
        if s.tick > tick {
            self.rejects.from_the_future += 1;
            return;
        }
        let kept = Packet {
            state: *s,
            grape: grape.cloned(),
        };
        self.route(kept, tick);
    }

    /// Ends tick `tick`: notes where this robot is, for the links of the packets it will receive
    /// next, and lends `read` the packets due now and the GRAPE messages due now on their own
    /// links (empty when they travel with the states), each sorted by (sender, sent tick) (see
    /// [`Inbox::release`]).
    pub fn release<R>(
        &mut self,
        tick: u64,
        position: [f64; 2],
        read: impl FnOnce(&[Delivered<Packet>], &[Delivered<Arc<GrapeMsg>>]) -> R,
    ) -> R {
        self.previous_position = position;
        let grape = &mut self.grape_inbox;
        self.inbox.release(tick, |packets| match grape {
            Some(inbox) => inbox.release(tick, |messages| read(packets, messages)),
            None => read(packets, &[]),
        })
    }

    /// The link model's counts (`LinkCounters::as_array`: offered, delivered, dropped,
    /// duplicated, congested, in flight) and (malformed, from the future, no link,
    /// partitioned) of the checks, so far.
    pub fn counts(&self) -> ([u64; 6], [u64; 4]) {
        let r = self.rejects;
        (
            self.inbox.counters().as_array(),
            [r.malformed, r.from_the_future, r.no_link, r.partitioned],
        )
    }

    /// The link-model counts of GRAPE's messages on their own links, in the order of
    /// [`Reception::counts`]' first part; all zero when they travel with the states.
    pub fn grape_link_counts(&self) -> [u64; 6] {
        (self.grape_inbox.as_ref()).map_or([0; 6], |inbox| inbox.counters().as_array())
    }

    /// Holds a checked packet stamped with `tick` (or later) to the next tick, and sends an
    /// earlier one through the graph and the link model (its GRAPE message through GRAPE's,
    /// if it has links of its own).
    fn route(&mut self, mut packet: Packet, tick: u64) {
        let s = &packet.state;
        if s.tick >= tick {
            self.held.push(packet);
            return;
        }
        if !self.link_exists(&packet) {
            self.rejects.no_link += 1;
            return;
        }
        if self.partitions.cuts(s.sender, self.id, s.tick) {
            self.rejects.partitioned += 1;
            return;
        }
        let (sender, sent) = (s.sender, s.tick);
        let distance = distance(s.position, self.previous_position);
        let mut refused = false;
        if let Some(inbox) = &mut self.grape_inbox
            && let Some(grape) = packet.grape.take()
        {
            refused |= inbox.offer(sender, sent, distance, grape).is_err();
        }
        refused |= self.inbox.offer(sender, sent, distance, packet).is_err();
        if refused {
            self.rejects.malformed += 1;
        }
    }

    fn link_exists(&self, packet: &Packet) -> bool {
        let s = &packet.state;
        let team = &self.team;
        match (team.role_of(s.sender), self.role) {
            (Some(Role::Target), Some(Role::Leader)) => self.slot.is_some_and(|slot| {
                (self.target_links).hears(s.sender as usize, slot, team.leaders)
            }),
            (Some(Role::Leader), Some(Role::Leader)) => {
                let (Some(a), Some(b)) = (team.leader_slot(s.sender), self.slot) else {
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

/// The distance between `p` and `q` (coordinates are within ±1e7 m, so the squares cannot
/// overflow).
fn distance(p: [f64; 2], q: [f64; 2]) -> f64 {
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
}

/// Whether `p` and `q` are at most `range` apart.
pub(crate) fn within(p: [f64; 2], q: [f64; 2], range: f64) -> bool {
    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) <= range * range
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::small_team_config;
    use broker_free_net::link::{GrapeLinkConfig, LinkConfig, LinkCounters};
    use broker_free_net::message::StateMsg;

    /// Robot `sender`'s packet stamped `tick`, at `position`, with its true role.
    fn packet(sender: RobotId, tick: u64, position: [f64; 2]) -> Packet {
        let role = match sender {
            0 => Role::Target,
            1 | 2 => Role::Leader,
            _ => Role::Follower,
        };
        let state = StateMsg {
            sender,
            role: role as u8,
            cluster: -1,
            tick,
            position,
            ..StateMsg::ZEROED
        };
        Packet { state, grape: None }
    }

    /// Robot `id`'s reception in the smallest all-roles team started at `start`, with ideal
    /// links (one tick of delay).
    fn reception_of(id: RobotId, start: &[[f64; 2]]) -> Reception {
        let config = small_team_config(id, start);
        let schedule = config.net.topology().compile(2, config.dt).unwrap();
        let partitions = Partitions::compile(&config.net.partitions, 6, config.dt).unwrap();
        let model = LinkModel::new(config.net.link.clone(), 1, config.dt, id, 6).unwrap();
        Reception::new(&config, (schedule, partitions), model)
    }

    /// The (sender, sent tick) of what `reception` releases at `tick`.
    fn released(reception: &mut Reception, tick: u64) -> Vec<(RobotId, u64)> {
        reception.release(tick, [0.0; 2], |due, _| {
            due.iter().map(|d| (d.sender, d.sent_tick)).collect()
        })
    }

    #[test]
    fn a_follower_accepts_what_is_due_holds_the_current_tick_and_counts_the_rest() {
        // Follower 3 at the origin with the default 3 m sensing range and ideal links (one tick
        // of delay).
        let start = [
            [9.0, 9.0],
            [1.0, 0.0],
            [0.0, 1.0],
            [0.0, 0.0],
            [2.0, 0.0],
            [50.0, 0.0],
        ];
        let mut reception = reception_of(3, &start);

        reception.begin(5);
        reception.admit(1, &packet(1, 4, [1.0, 0.0]), 5); // due now
        reception.admit(4, &packet(4, 5, [2.0, 0.0]), 5); // stamped now: held to tick 6
        reception.admit(2, &packet(4, 4, [0.0, 1.0]), 5); // through 2's channel, claims 4
        reception.admit(5, &packet(5, 4, [50.0, 0.0]), 5); // beyond the sensing range
        reception.admit(2, &packet(2, 9, [0.0, 1.0]), 5); // from the future
        reception.admit(2, &packet(2, 4, [f64::NAN, 1.0]), 5); // a non-finite position
        let mut wrong_role = packet(4, 4, [2.0, 0.0]);
        wrong_role.state.role = Role::Leader as u8;
        reception.admit(4, &wrong_role, 5); // claims a role robot 4 does not have
        assert_eq!(released(&mut reception, 5), [(1, 4)]);

        reception.begin(6);
        assert_eq!(released(&mut reception, 6), [(4, 5)]);
        let (links, rejects) = reception.counts();
        assert_eq!(
            links,
            [2, 2, 0, 0, 0, 0],
            "(offered, delivered, dropped, duplicated, congested, in flight)"
        );
        assert_eq!(
            rejects,
            [3, 1, 1, 0],
            "(malformed, from the future, no link, partitioned)"
        );
    }

    #[test]
    fn a_partition_cuts_every_kind_of_link_across_groups_at_the_send_tick_only() {
        // Ticks [3, 6) at dt = 0.01 s: target 0, leader 1 and follower 3 in one group, leader 2
        // and follower 4 in the other, follower 5 in none. Everyone is within sensing range.
        let start = [
            [0.0, 0.0],
            [0.5, 0.0],
            [0.0, 0.5],
            [0.5, 0.5],
            [1.0, 0.5],
            [1.0, 0.0],
        ];
        let split = broker_free_net::partition::Partition {
            t: 0.03,
            until: Some(0.06),
            groups: vec![vec![0, 1, 3], vec![2, 4]],
        };
        let reception_in_split = |id| {
            let mut config = small_team_config(id, &start);
            let mut net = (*config.net).clone();
            net.partitions = vec![split.clone()];
            config.net = Arc::new(net);
            let schedule = config.net.topology().compile(2, config.dt).unwrap();
            let partitions = Partitions::compile(&config.net.partitions, 6, config.dt).unwrap();
            let model = LinkModel::new(config.net.link.clone(), 1, config.dt, id, 6).unwrap();
            Reception::new(&config, (schedule, partitions), model)
        };
        let mut leader = reception_in_split(1);
        let mut follower = reception_in_split(3);
        let mut cut_off = reception_in_split(5);
        for (tick, sent) in [(3, 2), (4, 3), (6, 5), (7, 6)] {
            for r in [&mut leader, &mut follower, &mut cut_off] {
                r.begin(tick);
                let me = r.id;
                for sender in (0..6).filter(|&s| s != me) {
                    r.admit(sender, &packet(sender, sent, start[sender as usize]), tick);
                }
            }
        }
        let heard = |r: &mut Reception| -> Vec<Vec<RobotId>> {
            [3, 4, 6, 7]
                .into_iter()
                .map(|tick| released(r, tick).iter().map(|d| d.0).collect())
                .collect()
        };
        // Released at ticks 3, 4, 6, 7: what was sent at ticks 2 (before the split), 3 and 5
        // (in it) and 6 (healed). A leader hears the target and the other leader; a follower
        // the leaders and followers in range.
        let all_but = |me| (1..6).filter(|&s| s != me).collect::<Vec<RobotId>>();
        assert_eq!(
            heard(&mut leader),
            [vec![0, 2], vec![0], vec![0], vec![0, 2]]
        );
        assert_eq!(
            heard(&mut follower),
            [all_but(3), vec![1], vec![1], all_but(3)]
        );
        assert_eq!(
            heard(&mut cut_off),
            [all_but(5), vec![], vec![], all_but(5)]
        );
        // Two ticks in the split, counting the links the graph has and the split cuts: the
        // leader loses leader 2 (followers are no link of a leader's), the follower robots 2, 4
        // and 5, the robot in no group the four robots it hears.
        let partitioned = |r: &Reception| r.counts().1[3];
        assert_eq!(partitioned(&leader), 2);
        assert_eq!(partitioned(&follower), 2 * 3);
        assert_eq!(partitioned(&cut_off), 2 * 4);
    }

    /// Leaders 1 and 2 a metre apart, the target and the followers far from them.
    const LEADERS_NEAR: [[f64; 2]; 6] = [
        [9.0, 9.0],
        [0.0, 0.0],
        [1.0, 0.0],
        [0.0, 5.0],
        [5.0, 0.0],
        [5.0, 5.0],
    ];

    /// Leader `sender`'s packet stamped `tick` with its GRAPE message (stamped the same tick).
    fn leader_packet(sender: RobotId, tick: u64) -> Packet {
        let mut p = packet(sender, tick, [1.0, 0.0]);
        p.grape = Some(Arc::new(GrapeMsg {
            header: broker_free_net::message::GrapeHeader {
                sender,
                evolution: 1,
                stamp: 0.5,
                tick,
            },
            partition: Arc::from([0u16, 0u16].as_slice()),
            liveness: None,
        }));
        p
    }

    /// Leader 1's reception, next to leader 2, over links with `link` (GRAPE's of their own if
    /// it has `[net.link.grape]`), built as its runner builds it.
    fn leader_over(link: LinkConfig) -> Reception {
        let mut config = small_team_config(1, &LEADERS_NEAR);
        let mut net = (*config.net).clone();
        net.link = link;
        config.net = Arc::new(net);
        crate::runner::reception_of(&config).expect("a valid configuration")
    }

    /// The (sender, sent tick, carries a GRAPE message) of released packets.
    type PacketsDue = Vec<(RobotId, u64, bool)>;

    /// The (sender, sent tick) of released GRAPE messages on their own links.
    type GrapeDue = Vec<(RobotId, u64)>;

    /// What `reception` releases at `tick`: the packets and the GRAPE messages on their own
    /// links.
    fn released_apart(reception: &mut Reception, tick: u64) -> (PacketsDue, GrapeDue) {
        reception.release(tick, [0.0; 2], |packets, grape| {
            let packets = packets.iter();
            let packets = packets.map(|d| (d.sender, d.sent_tick, d.payload.grape.is_some()));
            let grape = grape.iter().map(|d| (d.sender, d.sent_tick));
            (packets.collect(), grape.collect())
        })
    }

    /// Sends leader 2's packets stamped `sent` to `reception`, one a tick, and returns what it
    /// releases at each tick from the first packet's arrival to `until`.
    fn hear_leader_two(
        reception: &mut Reception,
        sent: &[u64],
        until: u64,
    ) -> Vec<(u64, PacketsDue, GrapeDue)> {
        let first = sent.first().map_or(0, |&k| k + 1);
        (first..=until)
            .map(|tick| {
                reception.begin(tick);
                for &k in sent.iter().filter(|&&k| k + 1 == tick) {
                    reception.admit(2, &leader_packet(2, k), tick);
                }
                let (packets, grape) = released_apart(reception, tick);
                (tick, packets, grape)
            })
            .filter(|(_, packets, grape)| !packets.is_empty() || !grape.is_empty())
            .collect()
    }

    #[test]
    fn with_grape_links_of_their_own_a_state_and_its_grape_message_meet_their_own_fates() {
        // States delayed 100 ticks (1 s), GRAPE's messages not at all (one tick).
        let split = LinkConfig {
            delay_s: 1.0,
            grape: Some(GrapeLinkConfig {
                delay_s: Some(0.0),
                ..GrapeLinkConfig::default()
            }),
            ..LinkConfig::default()
        };
        let mut reception = leader_over(split);
        // Sent at k = 4, routed at 5 (its arrival): GRAPE's due at 5, the state at 104.
        let heard = hear_leader_two(&mut reception, &[4], 104);
        assert_eq!(
            heard,
            [
                (5, vec![], vec![(2, 4)]),
                (104, vec![(2, 4, false)], vec![])
            ]
        );
        assert_eq!(reception.counts().0, [1, 1, 0, 0, 0, 0], "the state's link");
        assert_eq!(reception.grape_link_counts(), [1, 1, 0, 0, 0, 0], "GRAPE's");
        // The other way round: GRAPE's delayed, the states not.
        let mut reception = leader_over(LinkConfig {
            grape: Some(GrapeLinkConfig {
                delay_s: Some(1.0),
                ..GrapeLinkConfig::default()
            }),
            ..LinkConfig::default()
        });
        let heard = hear_leader_two(&mut reception, &[4], 60);
        assert_eq!(heard, [(5, vec![(2, 4, false)], vec![])]);
        assert_eq!(
            reception.grape_link_counts(),
            [1, 0, 0, 0, 0, 1],
            "in flight"
        );
        // Without the table: one packet, GRAPE inside, one fate; GRAPE's counts stay zero.
        let mut together = leader_over(LinkConfig {
            delay_s: 1.0,
            ..LinkConfig::default()
        });
        let heard = hear_leader_two(&mut together, &[4], 104);
        assert_eq!(heard, [(104, vec![(2, 4, true)], vec![])]);
        assert_eq!(together.grape_link_counts(), [0; 6]);
    }

    #[test]
    fn each_kind_loses_on_its_own_draws_and_books_its_own_capacity() {
        // Both kinds lose half their messages, on draws of their own, and each link delivers
        // at most one message of each kind per tick, with 3 ± 2 ticks of delay.
        let lossy = LinkConfig {
            delay_s: 0.03,
            jitter: broker_free_net::link::Jitter::Uniform { half_width_s: 0.02 },
            loss: broker_free_net::link::Loss::Bernoulli { p: 0.5 },
            capacity_per_tick: Some(1),
            grape: Some(GrapeLinkConfig {
                duplicate_p: Some(0.0),
                ..GrapeLinkConfig::default()
            }),
            ..LinkConfig::default()
        };
        let mut reception = leader_over(lossy);
        let sent: Vec<u64> = (0..2_000).collect();
        let heard = hear_leader_two(&mut reception, &sent, 2_010);
        let states: Vec<u64> = heard
            .iter()
            .flat_map(|(_, p, _)| p.iter().map(|d| d.1))
            .collect();
        let grape: Vec<u64> = heard
            .iter()
            .flat_map(|(_, _, g)| g.iter().map(|d| d.1))
            .collect();
        // At most one of each kind at a tick, and sometimes one of each: bookings apart.
        assert!(heard.iter().all(|(_, p, g)| p.len() <= 1 && g.len() <= 1));
        let both = heard
            .iter()
            .filter(|(_, p, g)| p.len() == 1 && g.len() == 1)
            .count();
        assert!(both > 100, "a state and a GRAPE message at {both} ticks");
        // Which packets came through differs between the kinds.
        let only_state = states.iter().filter(|k| !grape.contains(k)).count();
        let only_grape = grape.iter().filter(|k| !states.contains(k)).count();
        assert!(
            only_state > 200 && only_grape > 200,
            "{only_state}, {only_grape}"
        );
        // Each kind's counts balance on their own: offered = dropped + congested + delivered.
        for counts in [reception.counts().0, reception.grape_link_counts()] {
            let c = LinkCounters::from_array(counts);
            assert_eq!(c.offered, 2_000, "{c:?}");
            let through = c.dropped + c.congested + c.delivered + c.in_flight;
            assert_eq!(c.offered + c.duplicated, through, "{c:?}");
            assert!(c.dropped > 800 && c.congested > 0, "{c:?}");
        }
        assert_eq!(reception.counts().0[1] as usize, states.len());
        assert_eq!(reception.grape_link_counts()[1] as usize, grape.len());
    }

    #[test]
    fn a_leader_refuses_a_grape_message_stamped_with_another_tick_than_its_state() {
        // Leader 1 hears leader 2; a GRAPE tick beyond the state's would keep 2 "alive" forever.
        let mut reception = reception_of(1, &LEADERS_NEAR);
        let with_grape = |grape_tick: u64| {
            let mut p = leader_packet(2, 4);
            if let Some(grape) = p.grape.as_mut() {
                Arc::make_mut(grape).header.tick = grape_tick;
            }
            p
        };
        reception.begin(5);
        reception.admit(2, &with_grape(4), 5);
        reception.admit(2, &with_grape(u64::MAX), 5);
        assert_eq!(released(&mut reception, 5), [(2, 4)]);
        let (_, rejects) = reception.counts();
        assert_eq!(
            rejects,
            [1, 0, 0, 0],
            "(malformed, from the future, no link, partitioned)"
        );
    }
}
