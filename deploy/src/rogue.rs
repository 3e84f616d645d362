//! The packets a rogue sends (`corral-rogue`, the `rogue` stress profile): every one breaks
//! exactly one rule a receiver checks (an id out of range, a NaN, an unknown role, a wrong
//! partition, a forged sender, …), and every one is stamped with the last possible tick, so one
//! that slipped through the structural checks would still be refused as coming from the future
//! and could never reach a robot's controller.

use broker_free_net::iceoryx::peer::PacketHeader;
use broker_free_net::message::{NO_CLUSTER, RobotId};
use corral_agent::config::Team;

/// A packet as it goes on the wire: the header and the slice behind it.
pub struct Garbage {
    /// The header: the state and the GRAPE message's fixed part.
    pub header: PacketHeader,
    /// The partition and liveness ages behind it.
    pub slice: Vec<u16>,
}

/// The malformed packets `corral-rogue` sends on robot `id`'s service, one of each kind.
pub fn garbage_for(id: RobotId, team: &Team) -> Vec<Garbage> {
    let robots = team.robots() as RobotId;
    let leaders = team.leaders;
    let targets = team.targets.len();
    let role = |r: RobotId| team.role_of(r).map_or(u8::MAX, |r| r as u8);
    // Well formed but for its tick: what robot `id` would send, stamped at the end of time.
    let mut base = PacketHeader::default();
    base.state.sender = id;
    base.state.role = role(id);
    base.state.cluster = NO_CLUSTER;
    base.state.tick = u64::MAX;
    base.state.position = [1.0, -1.0];
    base.grape.sender = id;
    base.grape.stamp = 0.5;
    base.grape.tick = u64::MAX;
    let state = |edit: &dyn Fn(&mut PacketHeader)| {
        let mut header = base;
        edit(&mut header);
        Garbage {
            header,
            slice: Vec::new(),
        }
    };
    let grape = |edit: &dyn Fn(&mut PacketHeader), slice: Vec<u16>| {
        let mut header = base;
        header.has_grape = 1;
        edit(&mut header);
        Garbage { header, slice }
    };
    let none = vec![u16::MAX; leaders];
    // Someone else, claiming a role that robot does not have, on `id`'s service.
    let other = if id == 0 { 1 } else { 0 };
    let wrong_role = role(other).wrapping_add(1) % 3;
    let mut all = vec![
        state(&|h| h.state.sender = robots + 1000),
        state(&|h| h.state.sender = RobotId::MAX),
        state(&|h| h.state.position[1] = f64::NAN),
        state(&|h| h.state.offset[0] = f64::INFINITY),
        state(&|h| h.state.role = 7),
        state(&|h| h.state.cluster = targets as i32),
        state(&|h| h.state.cluster = i32::MIN),
        state(&|h| {
            h.state.sender = other;
            h.state.role = wrong_role;
        }),
        grape(&|_| {}, vec![u16::MAX; leaders + 1]),
        grape(&|h| h.grape.stamp = f64::NAN, none.clone()),
        grape(&|h| h.grape.sender = other, none.clone()),
        // Liveness ages one short of the partition (the partition itself is complete).
        grape(&|h| h.has_liveness = 1, {
            let mut s = none.clone();
            s.extend(std::iter::repeat_n(0, leaders.saturating_sub(1)));
            s
        }),
        // The only rule this one breaks is its tick.
        state(&|_| {}),
    ];
    if leaders > 0 {
        let beyond = targets.min(u16::MAX as usize - 1) as u16;
        all.push(grape(&|_| {}, vec![beyond; leaders]));
    }
    all
}

#[cfg(test)]
mod tests {
    use super::*;
    use broker_free_net::message::Role;
    use corral_agent::runner::reception_of;

    #[test]
    fn every_rogue_packet_is_rejected_and_counted_once_by_every_receiver() {
        // `clusters`: 3 targets, 15 leaders, 5 followers. Every robot receives every kind of
        // garbage on every other robot's channel (in a run only leaders hear others' services
        // whole; a follower ignores GRAPE messages, so what is malformed for a leader may be
        // well formed but from the future for it).
        let plan = crate::scenario::plan_run("clusters", None).unwrap();
        let team = plan.agents[0].team.clone();
        for receiver in 0..team.robots() {
            let mut reception = reception_of(&plan.agents[receiver]).unwrap();
            let (mut sent, mut senders) = (0, 0);
            for from in (0..team.robots() as RobotId).filter(|&f| f as usize != receiver) {
                for g in garbage_for(from, &team) {
                    reception.admit(from, &g.header.packet(&g.slice), 10);
                    sent += 1;
                }
                senders += 1;
            }
            let (link, [malformed, future, no_link, partitioned]) = reception.counts();
            assert_eq!(malformed + future, sent, "robot {receiver}");
            assert_eq!((no_link, partitioned), (0, 0), "robot {receiver}");
            assert_eq!(
                link[0], 0,
                "robot {receiver}: a rogue packet reached the link model"
            );
            // A leader checks GRAPE messages too: only the packet wrong in its tick alone is
            // from the future, one per sender.
            if team.role_of(receiver as RobotId) == Some(Role::Leader) {
                assert_eq!(future, senders, "leader {receiver}");
            } else {
                assert!(future >= senders, "robot {receiver}");
            }
        }
    }
}
