//! Robots exchange packets through iceoryx2: a robot hears exactly the peers it subscribed to,
//! GRAPE partitions arrive intact, and whatever a peer sends is handed on for the receiver's
//! checks instead of breaking the link.

mod iceoryx_common;

use std::sync::Arc;

use broker_free_net::iceoryx::peer::{PacketHeader, PeerLinks, PeerSizing};
use broker_free_net::message::{GrapeHeader, GrapeMsg, Malformed, Packet, RobotId, Role, StateMsg};
use broker_free_net::transport::Transport;
use iceoryx_common::TestRun;

const SIZING: PeerSizing = PeerSizing {
    partition_len: 4,
    max_subscribers: 6,
    max_readers: 6,
    wide_boards: 0,
    extra_readers: 0,
    max_publishers: 4,
};

fn state(sender: RobotId, tick: u64) -> StateMsg {
    StateMsg {
        sender,
        role: Role::Leader as u8,
        flags: StateMsg::FLAG_ACTIVE,
        reserved: [0; 2],
        cluster: 1,
        tick,
        position: [sender as f64, tick as f64],
        offset: [0.5, -0.5],
        ..StateMsg::ZEROED
    }
}

/// A leader's packet with a GRAPE message whose partition depends on the sender and tick.
fn leader_packet(sender: RobotId, tick: u64) -> Packet {
    let header = GrapeHeader {
        sender,
        evolution: 3 + sender,
        stamp: 0.25,
        tick,
    };
    let partition: Arc<[u16]> = Arc::from(vec![sender as u16, 1, u16::MAX, tick as u16]);
    Packet {
        state: state(sender, tick),
        grape: Some(Arc::new(GrapeMsg {
            header,
            partition,
            // Odd senders also gossip liveness ages, so both wire layouts are exercised.
            liveness: (sender % 2 == 1).then(|| Arc::from(vec![0u16, 5, u16::MAX, tick as u16])),
        })),
    }
}

fn received(links: &mut PeerLinks) -> Vec<Packet> {
    let mut got = Vec::new();
    links
        .receive(&mut |_, p| got.push(p.clone()))
        .expect("receive");
    got
}

#[test]
fn robots_hear_exactly_their_subscriptions() {
    let run = TestRun::new("peers");
    let ns = &run.ns;
    {
        let nodes: Vec<_> = (0..3)
            .map(|i| ns.node(&format!("agent-{i}")).unwrap())
            .collect();
        // Robot 0 hears 1 and 2, robot 1 hears 0, robot 2 hears nobody yet.
        let mut r0 = PeerLinks::new(&nodes[0], ns, 0, &[2, 1], 0..8, SIZING).unwrap();
        let mut r1 = PeerLinks::new(&nodes[1], ns, 1, &[0], 0..8, SIZING).unwrap();
        let mut r2 = PeerLinks::new(&nodes[2], ns, 2, &[], 0..8, SIZING).unwrap();

        let plain = Packet {
            state: state(0, 1),
            grape: None,
        };
        r0.publish(&plain).unwrap();
        r1.publish(&leader_packet(1, 1)).unwrap();
        r2.publish(&leader_packet(2, 1)).unwrap();

        // Ascending peer order, partitions intact, the packet without GRAPE message stays so.
        assert_eq!(
            received(&mut r0),
            vec![leader_packet(1, 1), leader_packet(2, 1)]
        );
        assert_eq!(received(&mut r1), vec![plain]);
        assert_eq!(received(&mut r2), vec![]);
        // Drained: nothing arrives twice.
        assert_eq!(received(&mut r0), vec![]);

        // Robot 2 comes into robot 0's range; robot 0 stops hearing robot 2.
        r2.subscribe(0).unwrap();
        r2.subscribe(0).unwrap();
        r0.unsubscribe(2).unwrap();
        r0.unsubscribe(2).unwrap();
        assert!(r2.is_subscribed(0) && !r0.is_subscribed(2));
        let later = Packet {
            state: state(0, 2),
            grape: None,
        };
        r0.publish(&later).unwrap();
        r2.publish(&leader_packet(2, 2)).unwrap();
        r1.publish(&leader_packet(1, 2)).unwrap();
        assert_eq!(received(&mut r0), vec![leader_packet(1, 2)]);
        assert_eq!(received(&mut r2), vec![later.clone()]);
        assert_eq!(received(&mut r1), vec![later]);

        // Several packets of one peer arrive in send order.
        for tick in 3..6 {
            r1.publish(&leader_packet(1, tick)).unwrap();
        }
        let ticks: Vec<u64> = received(&mut r0).iter().map(|p| p.state.tick).collect();
        assert_eq!(ticks, vec![3, 4, 5]);

        // A robot that hears robot 1 on its board gets the state without the partition.
        let mut r3 = PeerLinks::new(&nodes[2], ns, 3, &[1], 0..0, SIZING).unwrap();
        r1.publish(&leader_packet(1, 6)).unwrap();
        let state_alone = Packet {
            grape: None,
            ..leader_packet(1, 6)
        };
        assert_eq!(received(&mut r3), vec![state_alone]);
    }
    run.finish();
}

#[test]
fn garbage_from_a_peer_reaches_the_checks() {
    let run = TestRun::new("garbage");
    let ns = &run.ns;
    {
        let node = ns.node("agent-0").unwrap();
        let mut r0 = PeerLinks::new(&node, ns, 0, &[5], 0..8, SIZING).unwrap();

        // A rogue process writes into robot 5's service directly, with a longer slice than the
        // run's partition and nonsense in every field.
        let rogue = ns.node("rogue").unwrap();
        let name = ns.service_name(&["peer", "5"]).unwrap();
        let service = rogue
            .service_builder(&name)
            .publish_subscribe::<[u16]>()
            .user_header::<PacketHeader>()
            .open()
            .unwrap();
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(9)
            .create()
            .unwrap();
        let send = |header: PacketHeader| {
            let mut sample = publisher.loan_slice_uninit(9).unwrap();
            *sample.user_header_mut() = header;
            sample.write_from_fn(|i| 1000 + i as u16).send().unwrap();
        };
        let mut header = PacketHeader::of(&leader_packet(5, 1));
        header.state.sender = 4_000_000;
        header.state.role = 77;
        header.has_grape = 200;
        header.has_liveness = 0;
        send(header);
        header.grape.stamp = f64::NAN;
        send(header);

        let got = received(&mut r0);
        assert_eq!(got.len(), 2);
        for packet in &got {
            assert_eq!(packet.state.sender, 4_000_000);
            assert_eq!(
                packet.state.check(10, 2),
                Err(Malformed::SenderOutOfRange(4_000_000))
            );
            let grape = packet
                .grape
                .as_ref()
                .expect("a non-zero flag means a GRAPE message");
            let expected: Vec<u16> = (1000..1009).collect();
            assert_eq!(&grape.partition[..], &expected[..]);
        }
        let grape = |i: usize| got[i].grape.as_ref().unwrap().check(10, 4, 2);
        assert_eq!(
            grape(0),
            Err(Malformed::PartitionLength {
                expected: 4,
                got: 9
            })
        );
        assert_eq!(grape(1), Err(Malformed::NonFinite));
    }
    run.finish();
}

#[test]
fn a_board_takes_as_many_readers_as_its_sizing_allows() {
    // Robot 0's board is wide (a target's, read by the leaders as well): 2 + 2 readers; robot
    // 1's takes 2.
    let sizing = PeerSizing {
        max_readers: 2,
        wide_boards: 1,
        extra_readers: 2,
        ..SIZING
    };
    assert_eq!((sizing.board_readers(0), sizing.board_readers(1)), (4, 2));
    let run = TestRun::new("readers");
    let ns = &run.ns;
    {
        let nodes: Vec<_> = (0..7)
            .map(|i| ns.node(&format!("agent-{i}")).unwrap())
            .collect();
        let mut robots: Vec<_> = (0..7)
            .map(|i| PeerLinks::new(&nodes[i], ns, i as RobotId, &[], 0..0, sizing).unwrap())
            .collect();
        let hears = |robots: &mut [PeerLinks], peer: RobotId| -> Vec<bool> {
            robots[2..]
                .iter_mut()
                .map(|r| r.subscribe(peer).is_ok())
                .collect()
        };
        assert_eq!(hears(&mut robots, 0), vec![true, true, true, true, false]);
        assert_eq!(hears(&mut robots, 1), vec![true, true, false, false, false]);
        // A reader that is given up frees its slot for another robot.
        robots[2].unsubscribe(1).unwrap();
        assert!(robots[4].subscribe(1).is_ok());
        // Every robot that got a reader hears the board's next state.
        robots[0].publish(&leader_packet(0, 1)).unwrap();
        let heard: Vec<usize> = robots[2..].iter_mut().map(|r| received(r).len()).collect();
        assert_eq!(heard, vec![1, 1, 1, 1, 0]);
    }
    run.finish();
}
