//! How packets travel between robots, behind one trait, so the agent's per-tick code never knows
//! which back end carries them.
//!
//! | back end | where | used by |
//! | --- | --- | --- |
//! | [`MemoryNetwork`] | one process, shared queues | the in-process reference, unit tests |
//!
//! A transport only moves bytes. Delay, loss and topology are the receiver's link model
//! ([`crate::link`]), applied after [`Transport::receive`].

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use crate::message::{Packet, RobotId};

/// One robot's end of the network.
pub trait Transport {
    /// What can go wrong in this back end.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Sends `packet` to every robot subscribed to this one.
    fn publish(&mut self, packet: &Packet) -> Result<(), Self::Error>;

    /// Lends `sink` every packet that arrived since the last call, with the peer whose channel
    /// it came through (which a receiver compares with the sender the packet claims). Lent, not
    /// given: a receiver keeps only what it needs of a packet (a follower, a leader's state and
    /// not its GRAPE message), and a back end that keeps one copy for many receivers hands that.
    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, &Packet)) -> Result<(), Self::Error>;

    /// Starts hearing `peer` (no effect if already subscribed).
    fn subscribe(&mut self, peer: RobotId) -> Result<(), Self::Error>;

    /// Stops hearing `peer` (no effect if not subscribed).
    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), Self::Error>;
}

/// The in-memory back end: each publisher's packets kept once, in its own outbox, until every
/// subscriber has read them. A publish writes one packet whatever the number of subscribers, and
/// a subscriber reads its publishers' outboxes, which many subscribers share, instead of a queue
/// of copies of its own.
///
/// The network delivers in rounds, as a lockstep tick does: what is published becomes receivable
/// at the next [`MemoryNetwork::deliver`]. The reference ends every tick with one, so no robot
/// hears within a tick what another sent in it, whatever order they run in.
#[derive(Clone, Default)]
pub struct MemoryNetwork {
    inner: Rc<RefCell<MemoryQueues>>,
}

#[derive(Default)]
struct MemoryQueues {
    /// `outboxes[p]`: what publisher `p` sent that some subscriber has not read yet.
    outboxes: Vec<Outbox>,
    /// `hears[s]`: whom subscriber `s` hears, ascending, each with the sequence number of the
    /// next packet of that publisher it will read.
    hears: Vec<Vec<(RobotId, u64)>>,
    /// The current round: packets published in it are not receivable yet.
    round: u64,
}

/// One publisher's packets that are still to be read.
#[derive(Default)]
struct Outbox {
    /// Sequence number of the first packet in `packets`.
    first: u64,
    /// Each packet with the number of its subscribers that have not read it yet, and the round
    /// it was published in.
    packets: VecDeque<Unread>,
    /// Number of current subscribers.
    subscribers: usize,
}

impl Outbox {
    /// Sequence number the next packet published will have.
    fn end(&self) -> u64 {
        self.first + self.packets.len() as u64
    }

    /// Marks the packets from sequence number `from` on, up to the first one of round `until`,
    /// as read by one subscriber, handing each to `read`; forgets those that every subscriber
    /// has now read. Returns the sequence number of the first packet not read.
    fn read_from(&mut self, from: u64, until: u64, mut read: impl FnMut(&Packet)) -> u64 {
        let skip = from.saturating_sub(self.first) as usize;
        let mut next = from.max(self.first);
        for unread in self.packets.iter_mut().skip(skip) {
            if unread.round >= until {
                break;
            }
            read(&unread.packet);
            unread.readers = unread.readers.saturating_sub(1);
            next += 1;
        }
        while self.packets.front().is_some_and(|u| u.readers == 0) {
            self.packets.pop_front();
            self.first += 1;
        }
        next
    }
}

/// A packet in an outbox.
struct Unread {
    packet: Packet,
    /// Subscribers that have not read it yet.
    readers: usize,
    /// The round it was published in.
    round: u64,
}

impl MemoryNetwork {
    /// A network for robots `0..robots`, with no subscriptions yet.
    pub fn new(robots: usize) -> Self {
        let queues = MemoryQueues {
            outboxes: (0..robots).map(|_| Outbox::default()).collect(),
            hears: vec![Vec::new(); robots],
            round: 0,
        };
        MemoryNetwork {
            inner: Rc::new(RefCell::new(queues)),
        }
    }

    /// The endpoint of robot `id`, subscribed to nobody and with nothing waiting: a robot whose
    /// process starts again begins from nothing, as a new process would.
    pub fn endpoint(&self, id: RobotId) -> MemoryEndpoint {
        self.forget(id);
        MemoryEndpoint {
            id,
            network: self.clone(),
        }
    }

    /// Ends the current round: everything published so far becomes receivable.
    pub fn deliver(&self) {
        self.inner.borrow_mut().round += 1;
    }

    /// Drops every subscription of robot `id` and what waits for it (its process ended).
    pub fn forget(&self, id: RobotId) {
        let mut q = self.inner.borrow_mut();
        let MemoryQueues {
            outboxes, hears, ..
        } = &mut *q;
        if let Some(heard) = hears.get_mut(id as usize) {
            for (p, next) in heard.drain(..) {
                leave(&mut outboxes[p as usize], next);
            }
        }
    }
}

/// One subscriber whose next unread packet is `next` stops hearing `outbox`.
fn leave(outbox: &mut Outbox, next: u64) {
    outbox.read_from(next, u64::MAX, |_| {});
    outbox.subscribers -= 1;
}

/// One robot's endpoint of a [`MemoryNetwork`].
pub struct MemoryEndpoint {
    id: RobotId,
    network: MemoryNetwork,
}

/// The in-memory back end cannot fail.
#[derive(Debug, thiserror::Error)]
#[error("in-memory transport error")]
pub enum MemoryError {}

impl Transport for MemoryEndpoint {
    type Error = MemoryError;

    fn publish(&mut self, packet: &Packet) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let round = q.round;
        if let Some(outbox) = q.outboxes.get_mut(self.id as usize)
            && outbox.subscribers > 0
        {
            outbox.packets.push_back(Unread {
                packet: packet.clone(),
                readers: outbox.subscribers,
                round,
            });
        }
        Ok(())
    }

    /// Hands on the packets published before the current round, in publisher order (each
    /// publisher's in the order it sent them). `sink` must not use this network: the network is
    /// borrowed while it runs.
    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, &Packet)) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let MemoryQueues {
            outboxes,
            hears,
            round,
        } = &mut *q;
        if let Some(heard) = hears.get_mut(self.id as usize) {
            for (p, next) in heard.iter_mut() {
                let outbox = &mut outboxes[*p as usize];
                *next = outbox.read_from(*next, *round, |packet| sink(*p, packet));
            }
        }
        Ok(())
    }

    fn subscribe(&mut self, peer: RobotId) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let MemoryQueues {
            outboxes, hears, ..
        } = &mut *q;
        if let (Some(outbox), Some(heard)) = (
            outboxes.get_mut(peer as usize),
            hears.get_mut(self.id as usize),
        ) && let Err(at) = heard.binary_search_by_key(&peer, |&(p, _)| p)
        {
            // A new subscriber hears what is published from now on.
            heard.insert(at, (peer, outbox.end()));
            outbox.subscribers += 1;
        }
        Ok(())
    }

    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let MemoryQueues {
            outboxes, hears, ..
        } = &mut *q;
        if let Some(heard) = hears.get_mut(self.id as usize)
            && let Ok(at) = heard.binary_search_by_key(&peer, |&(p, _)| p)
        {
            let (_, next) = heard.remove(at);
            leave(&mut outboxes[peer as usize], next);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{Role, StateMsg};

    fn packet(sender: RobotId) -> Packet {
        let state = StateMsg {
            sender,
            role: Role::Leader as u8,
            flags: 0,
            reserved: [0; 2],
            cluster: -1,
            tick: 0,
            position: [0.0; 2],
            offset: [0.0; 2],
            ..StateMsg::ZEROED
        };
        Packet { state, grape: None }
    }

    /// The senders of what `end` receives now.
    fn received(end: &mut MemoryEndpoint) -> Vec<RobotId> {
        let mut got = Vec::new();
        end.receive(&mut |_, p| got.push(p.state.sender)).unwrap();
        got
    }

    #[test]
    fn only_subscribers_receive_and_only_after_the_round_ends() {
        let net = MemoryNetwork::new(3);
        let mut a = net.endpoint(0);
        let mut b = net.endpoint(1);
        let mut c = net.endpoint(2);
        b.subscribe(0).unwrap();
        c.subscribe(1).unwrap();
        a.publish(&packet(0)).unwrap();
        assert!(
            received(&mut b).is_empty(),
            "published in the current round"
        );
        net.deliver();
        assert_eq!(received(&mut b), [0]);
        assert!(received(&mut b).is_empty(), "read once");
        assert!(received(&mut c).is_empty());
        a.publish(&packet(0)).unwrap();
        b.unsubscribe(0).unwrap();
        net.deliver();
        assert!(received(&mut b).is_empty());
    }

    #[test]
    fn an_outbox_keeps_a_packet_only_until_every_subscriber_has_read_it() {
        let net = MemoryNetwork::new(3);
        let mut ends: Vec<MemoryEndpoint> = (0..3).map(|id| net.endpoint(id)).collect();
        ends[1].subscribe(0).unwrap();
        ends[2].subscribe(0).unwrap();
        let waiting = || net.inner.borrow().outboxes[0].packets.len();
        for round in 0..1_000 {
            ends[0].publish(&packet(0)).unwrap();
            net.deliver();
            assert_eq!(received(&mut ends[1]), [0]);
            assert_eq!(waiting(), 1, "round {round}: robot 2 has not read it");
            assert_eq!(received(&mut ends[2]), [0]);
            assert_eq!(waiting(), 0, "round {round}");
        }
        // A subscriber that leaves no longer holds back what it did not read.
        ends[0].publish(&packet(0)).unwrap();
        net.deliver();
        ends[2].unsubscribe(0).unwrap();
        assert_eq!(received(&mut ends[1]), [0]);
        assert_eq!(waiting(), 0);
    }

    /// Who receives what robot 0 and robot 1 publish, in that order, in one round.
    fn deliveries(net: &MemoryNetwork, ends: &mut [MemoryEndpoint]) -> Vec<Vec<RobotId>> {
        ends[0].publish(&packet(0)).unwrap();
        ends[1].publish(&packet(1)).unwrap();
        net.deliver();
        ends.iter_mut().map(received).collect()
    }

    #[test]
    fn a_forgotten_robot_loses_its_links_and_its_queue_and_no_one_else_does() {
        let net = MemoryNetwork::new(3);
        let mut ends: Vec<MemoryEndpoint> = (0..3).map(|id| net.endpoint(id)).collect();
        for (who, peer) in [(1, 0), (2, 0), (2, 1), (0, 1)] {
            ends[who].subscribe(peer).unwrap();
        }
        assert_eq!(deliveries(&net, &mut ends), [vec![1], vec![0], vec![0, 1]]);
        ends[0].publish(&packet(0)).unwrap();
        net.deliver();
        net.forget(2);
        // Robot 2's waiting packet is gone and it hears no one; 0 and 1 still hear each other.
        assert!(received(&mut ends[2]).is_empty());
        assert_eq!(received(&mut ends[1]), [0]);
        assert_eq!(deliveries(&net, &mut ends), [vec![1], vec![0], vec![]]);
        // A robot started again begins from nothing, and can subscribe again.
        ends[2] = net.endpoint(2);
        ends[2].subscribe(1).unwrap();
        assert_eq!(deliveries(&net, &mut ends), [vec![1], vec![0], vec![1]]);
        // An endpoint whose id is outside the network is never subscribed (and so never fed).
        let mut stray = net.endpoint(7);
        stray.subscribe(0).unwrap();
        assert_eq!(deliveries(&net, &mut ends), [vec![1], vec![0], vec![1]]);
    }
}
