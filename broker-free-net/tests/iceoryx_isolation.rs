//! Two runs on one machine use the same service names without seeing each other.

mod iceoryx_common;

use std::time::Duration;

use broker_free_net::iceoryx::clock::{AgentPorts, WorldPorts};
use broker_free_net::iceoryx::peer::{PeerLinks, PeerSizing};
use broker_free_net::message::{Packet, Role, StateMsg};
use broker_free_net::transport::Transport;
use iceoryx_common::TestRun;

const SIZING: PeerSizing = PeerSizing {
    partition_len: 2,
    max_subscribers: 4,
    max_readers: 4,
    wide_boards: 0,
    extra_readers: 0,
    max_publishers: 4,
};

fn packet(tick: u64) -> Packet {
    let state = StateMsg {
        sender: 0,
        role: Role::Target as u8,
        flags: 0,
        reserved: [0; 2],
        cluster: -1,
        tick,
        position: [0.0; 2],
        offset: [0.0; 2],
        ..StateMsg::ZEROED
    };
    Packet { state, grape: None }
}

fn ticks(links: &mut PeerLinks) -> Vec<u64> {
    let mut got = Vec::new();
    links.receive(&mut |_, p| got.push(p.state.tick)).unwrap();
    got
}

#[test]
fn runs_do_not_see_each_other() {
    let (a, b) = (TestRun::new("iso"), TestRun::new("iso"));
    {
        let nodes_a = [a.ns.node("agent-0").unwrap(), a.ns.node("agent-1").unwrap()];
        let nodes_b = [b.ns.node("agent-0").unwrap(), b.ns.node("agent-1").unwrap()];
        let mut a0 = PeerLinks::new(&nodes_a[0], &a.ns, 0, &[], 0..0, SIZING).unwrap();
        let mut a1 = PeerLinks::new(&nodes_a[1], &a.ns, 1, &[0], 0..0, SIZING).unwrap();
        let mut b0 = PeerLinks::new(&nodes_b[0], &b.ns, 0, &[], 0..0, SIZING).unwrap();
        let mut b1 = PeerLinks::new(&nodes_b[1], &b.ns, 1, &[0], 0..0, SIZING).unwrap();

        a0.publish(&packet(10)).unwrap();
        b0.publish(&packet(20)).unwrap();
        b0.publish(&packet(21)).unwrap();
        assert_eq!(ticks(&mut a1), vec![10]);
        assert_eq!(ticks(&mut b1), vec![20, 21]);

        // B's agent does not count as connected to A's world.
        let mut world_a = WorldPorts::new(&nodes_a[0], &a.ns, 1, a.clock(1)).unwrap();
        let _agent_b = AgentPorts::new(&nodes_b[1], &b.ns, 0, 1, b.clock(1)).unwrap();
        assert!(
            world_a
                .wait_for_agents(1, Duration::from_millis(20), || false)
                .is_err()
        );
        assert!(world_a.connected_agents().is_empty());

        // Each run's files carry its own prefix only.
        let (files_a, files_b) = (a.ns.leftover_files(), b.ns.leftover_files());
        assert!(!files_a.is_empty() && !files_b.is_empty());
        assert!(files_a.iter().all(|f| !files_b.contains(f)));
    }
    a.finish();
    b.finish();
}
