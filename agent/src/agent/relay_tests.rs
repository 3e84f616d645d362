//! A leader that does not hear its target, pinned to what its neighbour relays
//! (`agent.target_relay`): the estimate's freshness, its preference for the target itself, and
//! its end once the target falls silent.

use super::*;
use crate::config::{AgentSection, small_team_config};

/// Target 0 at the origin and leaders 1 and 2 beside it (the followers 3–5 are not run).
const START: [[f64; 2]; 6] = [
    [0.0, 0.0],
    [1.0, 0.0],
    [-1.0, 0.0],
    [0.0, 3.0],
    [0.0, -3.0],
    [3.0, 3.0],
];

/// Robot `id` of the small team, relaying targets or not.
fn config(id: RobotId, relay: bool) -> AgentConfig {
    let mut config = small_team_config(id, &START);
    config.section = Arc::new(AgentSection {
        target_relay: relay,
        ..AgentSection::default()
    });
    config
}

/// The target, leader 1 (which hears it) and leader 2 (which hears only leader 1), stepped
/// together; each tick delivers what was sent the tick before, as links of one tick do.
struct Team {
    robots: [Agent; 3],
    sent: Vec<Packet>,
    /// Until this tick, exclusive, the target's packets reach leader 1.
    target_heard_until: u64,
}

impl Team {
    fn new(relay: bool) -> Team {
        let agent = |id| Agent::new(config(id, relay)).expect("a robot of the small team");
        Team {
            robots: [agent(0), agent(1), agent(2)],
            sent: Vec::new(),
            target_heard_until: u64::MAX,
        }
    }

    /// Runs tick `tick` and returns the three answers. `extra` is delivered to leader 1 on top.
    fn step(&mut self, tick: u64, extra: &[Packet]) -> Vec<ControlMsg> {
        let loc = Localization {
            tick,
            positions: START.to_vec(),
            stopped: vec![false; START.len()],
        };
        let grid = SpatialGrid::scanning();
        let delivered = |from: &[Packet], to: RobotId, until: u64| -> Vec<Delivered<Packet>> {
            let mut due: Vec<Delivered<Packet>> = (from.iter())
                .filter(|p| p.state.sender != to)
                .filter(|p| match (p.state.sender, to) {
                    (0, 1) => p.state.tick < until,
                    (0, _) => false,
                    _ => true,
                })
                .map(|p| Delivered {
                    sender: p.state.sender,
                    sent_tick: p.state.tick,
                    payload: p.clone(),
                })
                .collect();
            due.sort_by_key(|d| (d.sender, d.sent_tick));
            due
        };
        let mut to_one = delivered(&self.sent, 1, self.target_heard_until);
        to_one.extend(delivered(extra, 1, u64::MAX));
        to_one.sort_by_key(|d| (d.sender, d.sent_tick));
        let heard = [Vec::new(), to_one, delivered(&self.sent, 2, 0)];
        let outs: Vec<TickOutput> = (self.robots.iter_mut().zip(&heard))
            .map(|(robot, heard)| {
                robot.tick(&TickInput {
                    tick,
                    localization: &loc,
                    grid: &grid,
                    heard,
                    grape: &[],
                })
            })
            .collect();
        self.sent = outs.iter().map(|o| o.packet.clone()).collect();
        outs.into_iter().map(|o| o.control).collect()
    }
}

#[test]
fn a_leader_that_does_not_hear_its_target_is_pinned_to_the_relayed_estimate() {
    // w_2 counts leader 1 and, once relayed, the target: 2 with relays, 1 without.
    for (relay, pinned) in [(true, 2.0), (false, 1.0)] {
        let mut team = Team::new(relay);
        let last = (0..50).map(|tick| team.step(tick, &[])).last().unwrap();
        assert_eq!(last[2].weight, pinned, "relay {relay}");
        assert_eq!(
            last[1].weight, 2.0,
            "relay {relay}: leader 1 hears the target"
        );
        // What leader 1 relays: the target's state of the tick before, as the target sent it.
        let relayed = team.sent[1].state.relay;
        if relay {
            assert_eq!((relayed.target(), relayed.tick), (Some(0), 48));
            assert_eq!(relayed.position, START[0]);
        } else {
            assert_eq!(relayed, RelayedTarget::NONE);
        }
    }
}

#[test]
fn a_leader_that_hears_its_target_prefers_it_to_a_relay_of_the_same_state() {
    // A forged relay of the target's latest state, at another place, reaches leader 1 along
    // with the target's own state: leader 1 keeps what it heard from the target.
    let mut team = Team::new(true);
    for tick in 0..20u64 {
        let mut liar = team.sent.get(2).cloned().unwrap_or(Packet {
            state: StateMsg::ZEROED,
            grape: None,
        });
        liar.state.sender = 2;
        liar.state.role = Role::Leader as u8;
        liar.state.tick = tick.saturating_sub(1);
        liar.state.relay = RelayedTarget {
            target: 0,
            tick: tick.saturating_sub(1),
            position: [5.0, 5.0],
            ..RelayedTarget::NONE
        };
        liar.grape = None;
        team.step(tick, &[liar]);
        if tick > 1 {
            assert_eq!(team.sent[1].state.relay.position, START[0], "tick {tick}");
        }
    }
}

#[test]
fn a_relayed_estimate_counts_from_the_targets_send_tick_and_ends_after_the_timeout() {
    // The target's last packet to reach leader 1 is the one it sent at tick 29; the heartbeat
    // timeout is 1 s = 100 ticks. Leader 2 hears the relay two hops (ticks) later, yet it is
    // pinned only while that state is at most 100 ticks old: up to tick 129.
    let mut team = Team::new(true);
    team.target_heard_until = 30;
    let timeout = timeout_ticks(&config(2, true));
    assert_eq!(timeout, 100);
    let pinned: Vec<u64> = (0..200)
        .filter(|&tick| team.step(tick, &[])[2].weight == 2.0)
        .collect();
    assert_eq!(
        pinned.first(),
        Some(&2),
        "relayed one hop after the target's first packet"
    );
    assert_eq!(pinned.last(), Some(&(29 + timeout)));
    assert_eq!(pinned.len() as u64, 29 + timeout - 1, "pinned throughout");
}
