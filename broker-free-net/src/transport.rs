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
use std::rc::Rc;

use crate::message::{Packet, RobotId};

/// One robot's end of the network.
pub trait Transport {
    /// What can go wrong in this back end.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Sends `packet` to every robot subscribed to this one.
    fn publish(&mut self, packet: &Packet) -> Result<(), Self::Error>;

    /// Hands every packet that arrived since the last call to `sink` with the peer whose
    /// channel it came through (which a receiver compares with the sender the packet claims).
    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, Packet)) -> Result<(), Self::Error>;

    /// Starts hearing `peer` (no effect if already subscribed).
    fn subscribe(&mut self, peer: RobotId) -> Result<(), Self::Error>;

    /// Stops hearing `peer` (no effect if not subscribed).
    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), Self::Error>;
}

/// The in-memory back end: per-subscriber queues shared by all endpoints of one process.
#[derive(Clone, Default)]
pub struct MemoryNetwork {
    inner: Rc<RefCell<MemoryQueues>>,
}

#[derive(Default)]
struct MemoryQueues {
    /// `subscribers[p]`: who hears publisher `p`.
    subscribers: Vec<Vec<RobotId>>,
    /// `hears[s]`: whom subscriber `s` hears (the same links, indexed the other way, so that
    /// forgetting a robot visits only its own links).
    hears: Vec<Vec<RobotId>>,
    /// `queues[s]`: (publisher, packet) waiting for subscriber `s`.
    queues: Vec<Vec<(RobotId, Packet)>>,
}

impl MemoryNetwork {
    /// A network for robots `0..robots`, with no subscriptions yet.
    pub fn new(robots: usize) -> Self {
        let queues = MemoryQueues {
            subscribers: vec![Vec::new(); robots],
            hears: vec![Vec::new(); robots],
            queues: vec![Vec::new(); robots],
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
            taken: Vec::new(),
        }
    }

    /// Drops every subscription of robot `id` and what waits for it (its process ended).
    pub fn forget(&self, id: RobotId) {
        let mut q = self.inner.borrow_mut();
        let MemoryQueues {
            subscribers,
            hears,
            queues,
        } = &mut *q;
        if let Some(heard) = hears.get_mut(id as usize) {
            for p in heard.drain(..) {
                subscribers[p as usize].retain(|&s| s != id);
            }
        }
        if let Some(queue) = queues.get_mut(id as usize) {
            queue.clear();
        }
    }
}

/// One robot's endpoint of a [`MemoryNetwork`].
pub struct MemoryEndpoint {
    id: RobotId,
    network: MemoryNetwork,
    /// The queue taken by the last [`Transport::receive`], swapped back in empty by the next,
    /// so that neither vector is reallocated tick after tick.
    taken: Vec<(RobotId, Packet)>,
}

/// The in-memory back end cannot fail.
#[derive(Debug, thiserror::Error)]
#[error("in-memory transport error")]
pub enum MemoryError {}

impl Transport for MemoryEndpoint {
    type Error = MemoryError;

    fn publish(&mut self, packet: &Packet) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let MemoryQueues {
            subscribers,
            queues,
            ..
        } = &mut *q;
        if let Some(list) = subscribers.get(self.id as usize) {
            for &s in list {
                queues[s as usize].push((self.id, packet.clone()));
            }
        }
        Ok(())
    }

    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, Packet)) -> Result<(), MemoryError> {
        if let Some(queue) = self
            .network
            .inner
            .borrow_mut()
            .queues
            .get_mut(self.id as usize)
        {
            std::mem::swap(queue, &mut self.taken);
        }
        self.taken.drain(..).for_each(|(from, p)| sink(from, p));
        Ok(())
    }

    fn subscribe(&mut self, peer: RobotId) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let MemoryQueues {
            subscribers, hears, ..
        } = &mut *q;
        if let (Some(list), Some(heard)) = (
            subscribers.get_mut(peer as usize),
            hears.get_mut(self.id as usize),
        ) && !list.contains(&self.id)
        {
            list.push(self.id);
            heard.push(peer);
        }
        Ok(())
    }

    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), MemoryError> {
        let mut q = self.network.inner.borrow_mut();
        let MemoryQueues {
            subscribers, hears, ..
        } = &mut *q;
        if let Some(list) = subscribers.get_mut(peer as usize) {
            list.retain(|&s| s != self.id);
        }
        if let Some(heard) = hears.get_mut(self.id as usize) {
            heard.retain(|&p| p != peer);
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
        };
        Packet { state, grape: None }
    }

    #[test]
    fn only_subscribers_receive() {
        let net = MemoryNetwork::new(3);
        let mut a = net.endpoint(0);
        let mut b = net.endpoint(1);
        let mut c = net.endpoint(2);
        b.subscribe(0).unwrap();
        c.subscribe(1).unwrap();
        a.publish(&packet(0)).unwrap();
        let mut got_b = Vec::new();
        b.receive(&mut |_, p| got_b.push(p.state.sender)).unwrap();
        let mut got_c = Vec::new();
        c.receive(&mut |_, p| got_c.push(p.state.sender)).unwrap();
        assert_eq!(got_b, vec![0]);
        assert!(got_c.is_empty());
        b.unsubscribe(0).unwrap();
        a.publish(&packet(0)).unwrap();
        got_b.clear();
        b.receive(&mut |_, p| got_b.push(p.state.sender)).unwrap();
        assert!(got_b.is_empty());
    }

    /// Who receives what robot 0 and robot 1 publish, in that order.
    fn deliveries(ends: &mut [MemoryEndpoint]) -> Vec<Vec<RobotId>> {
        ends[0].publish(&packet(0)).unwrap();
        ends[1].publish(&packet(1)).unwrap();
        ends.iter_mut()
            .map(|e| {
                let mut got = Vec::new();
                e.receive(&mut |_, p| got.push(p.state.sender)).unwrap();
                got
            })
            .collect()
    }

    #[test]
    fn a_forgotten_robot_loses_its_links_and_its_queue_and_no_one_else_does() {
        let net = MemoryNetwork::new(3);
        let mut ends: Vec<MemoryEndpoint> = (0..3).map(|id| net.endpoint(id)).collect();
        for (who, peer) in [(1, 0), (2, 0), (2, 1), (0, 1)] {
            ends[who].subscribe(peer).unwrap();
        }
        assert_eq!(deliveries(&mut ends), [vec![1], vec![0], vec![0, 1]]);
        ends[0].publish(&packet(0)).unwrap();
        net.forget(2);
        // Robot 2's waiting packet is gone and it hears no one; 0 and 1 still hear each other.
        let mut got = Vec::new();
        ends[2]
            .receive(&mut |_, p| got.push(p.state.sender))
            .unwrap();
        assert!(got.is_empty());
        ends[1].receive(&mut |_, _| {}).unwrap();
        assert_eq!(deliveries(&mut ends), [vec![1], vec![0], vec![]]);
        // A robot started again begins from nothing, and can subscribe again.
        ends[2] = net.endpoint(2);
        ends[2].subscribe(1).unwrap();
        assert_eq!(deliveries(&mut ends), [vec![1], vec![0], vec![1]]);
        // An endpoint whose id is outside the network is never subscribed (and so never fed).
        let mut stray = net.endpoint(7);
        stray.subscribe(0).unwrap();
        assert_eq!(deliveries(&mut ends), [vec![1], vec![0], vec![1]]);
    }
}
