//! Robot-to-robot packets over Zenoh: [`ZenohPeer`] implements [`Transport`].
//!
//! Every robot puts its packet on `peer/<id>` and declares one subscriber per peer it hears,
//! `peer/<p>`, so a packet travels only to the robots that hear its sender: a team of n robots
//! sends about n·k packets a tick (k peers heard each), not n·(n − 1).
//!
//! A subscriber's declaration travels to the publisher on the link between the two robots, and
//! the publisher routes its packets to the robot only once it has taken the declaration in.
//! So a subscription confirms its route before the robot goes on ([`ZenohPeer::subscribe`]): it
//! asks the peer's `hello/<p>` queryable, on the same link and after the declaration, and the
//! peer's reply says it took the declaration in. Made at tick t, before the robot answers the
//! tick, a subscription then holds every packet the peer publishes at t + 1 and after (the
//! world starts t + 1 only once the robot answered t); packets of t itself are not kept, as
//! the peer may have published them before. Whom a robot hears and from which tick is its
//! [`PeerInbox`]'s business.
//!
//! The inbox is also where a lockstep tick waits ([`PeerInbox::wait_for_round`]): the world's
//! tick says which robots answered the tick before, and each of them had published its packet
//! of that tick before answering, so a robot that hears them waits until their packets are in.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use super::ZenohError;
use super::keys::RunKeys;
use super::wire::{decode_packet, encode_packet};
use crate::message::{Packet, RobotId};
use crate::transport::Transport;

/// Packets an inbox keeps per peer before it drops the oldest: in lockstep one or two are
/// waiting (this tick's and perhaps the next one's), so more means a peer that floods.
const QUEUE_LIMIT: usize = 16;

/// How long a new subscription waits for its peer to confirm the route. A peer that is not in
/// the run (not started yet, or gone) has no queryable, and the question ends at once; one that
/// does not answer for this long is in no state to publish either.
const ROUTE_PATIENCE: Duration = Duration::from_secs(2);

/// What arrived from the network for one robot, shared with Zenoh's receiving threads.
pub struct PeerInbox {
    state: Mutex<InboxState>,
    arrived: Condvar,
}

/// What a [`PeerInbox`] counts of what it did not hand on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InboxCounts {
    /// Packets whose bytes do not decode.
    pub undecodable: u64,
    /// Packets dropped because their peer's queue was full.
    pub overflowed: u64,
    /// Rounds whose awaited packets were not all in when the wait gave up.
    pub rounds_incomplete: u64,
}

struct InboxState {
    /// Per peer: the first tick whose packets are kept, while the robot hears it.
    hearing: Vec<Option<u64>>,
    /// Per peer: packets kept and not yet received, oldest first.
    queues: Vec<VecDeque<Packet>>,
    /// Per peer: the newest tick of a packet that arrived while the robot heard it.
    newest: Vec<Option<u64>>,
    /// The tick the robot is at (subscriptions made now keep packets from this tick on).
    tick: u64,
    /// The first tick this robot took part in: it cannot have heard anything published before.
    first_tick: Option<u64>,
    counts: InboxCounts,
}

impl PeerInbox {
    /// An empty inbox for a run of `robots` robots, hearing nobody.
    pub fn new(robots: usize) -> Arc<PeerInbox> {
        Arc::new(PeerInbox {
            state: Mutex::new(InboxState {
                hearing: vec![None; robots],
                queues: (0..robots).map(|_| VecDeque::new()).collect(),
                newest: vec![None; robots],
                tick: 0,
                first_tick: None,
                counts: InboxCounts::default(),
            }),
            arrived: Condvar::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, InboxState> {
        // A receiving thread that panicked cannot leave the state half-changed: every change
        // below is one assignment or one push.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Files the bytes `payload` put on `peer`'s key.
    pub fn arrive(&self, peer: RobotId, payload: &[u8]) {
        let packet = decode_packet(payload);
        let mut s = self.lock();
        let p = peer as usize;
        let Ok(packet) = packet else {
            s.counts.undecodable += 1;
            return;
        };
        let Some(Some(from)) = s.hearing.get(p).copied() else {
            return;
        };
        let tick = packet.state.tick;
        if tick < from {
            return;
        }
        s.newest[p] = Some(s.newest[p].map_or(tick, |n| n.max(tick)));
        if s.queues[p].len() >= QUEUE_LIMIT {
            s.queues[p].pop_front();
            s.counts.overflowed += 1;
        }
        s.queues[p].push_back(packet);
        drop(s);
        self.arrived.notify_all();
    }

    /// The robot is at `tick` now. Its first tick also starts everything it heard so far there:
    /// nothing published before it took part can reach it.
    pub fn begin_tick(&self, tick: u64) {
        let mut s = self.lock();
        s.tick = tick;
        if s.first_tick.is_none() {
            s.first_tick = Some(tick);
            for from in s.hearing.iter_mut().flatten() {
                *from = (*from).max(tick);
            }
        }
    }

    /// Lockstep: blocks until, of every peer `p` with `answered[p]` that the robot heard at
    /// `tick` already, a packet of `tick` or later is in, or `until` passes (then counted in
    /// [`InboxCounts::rounds_incomplete`]). Returns the peers whose packets did not come.
    pub fn wait_for_round(&self, tick: u64, answered: &[bool], until: Instant) -> Vec<RobotId> {
        let mut s = self.lock();
        if s.first_tick.is_none_or(|first| tick < first) {
            return Vec::new();
        }
        loop {
            let missing = |s: &InboxState| {
                let waited = s.hearing.iter().zip(&s.newest).enumerate();
                waited
                    .filter(|(p, (h, n))| {
                        answered.get(*p).copied().unwrap_or(false)
                            && h.is_some_and(|from| from <= tick)
                            && n.is_none_or(|n| n < tick)
                    })
                    .map(|(p, _)| p as RobotId)
                    .collect::<Vec<_>>()
            };
            let now = Instant::now();
            if now >= until {
                let absent = missing(&s);
                if !absent.is_empty() {
                    s.counts.rounds_incomplete += 1;
                }
                return absent;
            }
            if missing(&s).is_empty() {
                return Vec::new();
            }
            s = self
                .arrived
                .wait_timeout(s, until - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// What was dropped or given up on so far.
    pub fn counts(&self) -> InboxCounts {
        self.lock().counts
    }

    /// Starts hearing `peer`: before the robot's first tick, from that tick on; at tick t, from
    /// t + 1 on (see the module's documentation: what the peer published at t may not come).
    fn hear(&self, peer: RobotId) {
        let mut s = self.lock();
        let from = match s.first_tick {
            None => s.tick,
            Some(_) => s.tick + 1,
        };
        if let Some(h) = s.hearing.get_mut(peer as usize)
            && h.is_none()
        {
            *h = Some(from);
        }
    }

    fn stop_hearing(&self, peer: RobotId) {
        let mut s = self.lock();
        let p = peer as usize;
        if p < s.hearing.len() {
            s.hearing[p] = None;
            s.queues[p].clear();
            s.newest[p] = None;
        }
    }

    /// Hands every kept packet to `sink`, peers in ascending order, each peer's in the order
    /// they arrived. The lock is held meanwhile: `sink` must not use the inbox.
    fn drain(&self, sink: &mut dyn FnMut(RobotId, &Packet)) {
        let mut s = self.lock();
        for (p, queue) in s.queues.iter_mut().enumerate() {
            for packet in queue.drain(..) {
                sink(p as RobotId, &packet);
            }
        }
    }
}

/// One robot's packets over Zenoh.
pub struct ZenohPeer {
    session: Session,
    keys: RunKeys,
    me: RobotId,
    inbox: Arc<PeerInbox>,
    key: String,
    publisher: Publisher<'static>,
    /// Per peer: the subscriber to its packets, while the robot hears it.
    subscribers: Vec<Option<Subscriber<()>>>,
}

impl ZenohPeer {
    /// Robot `me`'s packets in run `keys` of `robots` robots, on `session`: a publisher on
    /// `peer/<me>`, hearing nobody yet, and a fresh inbox.
    pub fn new(
        session: &Session,
        keys: &RunKeys,
        me: RobotId,
        robots: usize,
    ) -> Result<ZenohPeer, ZenohError> {
        let key = keys.of("peer", me);
        let publisher = session
            .declare_publisher(key.clone())
            // Lockstep needs every packet: a full queue waits instead of dropping.
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| ZenohError::declare("a publisher", &key, e))?;
        Ok(ZenohPeer {
            session: session.clone(),
            keys: keys.clone(),
            me,
            inbox: PeerInbox::new(robots),
            key,
            publisher,
            subscribers: (0..robots).map(|_| None).collect(),
        })
    }

    /// The inbox the robot's tick waits on.
    pub fn inbox(&self) -> Arc<PeerInbox> {
        Arc::clone(&self.inbox)
    }

    /// Returns once `peer` has taken in every declaration this robot sent it so far (its
    /// `hello/<peer>` queryable answered, on the same link), or has no queryable (it is not in
    /// the run: when it comes, it learns the declarations as its links open, before its
    /// handshake ends), or [`ROUTE_PATIENCE`] passed.
    fn confirm_route(&self, peer: RobotId) -> Result<(), ZenohError> {
        let hello = self.keys.of("hello", peer);
        let replies = self
            .session
            .get(hello.clone())
            .timeout(ROUTE_PATIENCE)
            .wait()
            .map_err(|e| ZenohError::send(&hello, e))?;
        while replies.recv().is_ok() {}
        Ok(())
    }
}

impl Transport for ZenohPeer {
    type Error = ZenohError;

    fn publish(&mut self, packet: &Packet) -> Result<(), ZenohError> {
        self.publisher
            .put(encode_packet(packet))
            .wait()
            .map_err(|e| ZenohError::send(&self.key, e))
    }

    fn receive(&mut self, sink: &mut dyn FnMut(RobotId, &Packet)) -> Result<(), ZenohError> {
        self.inbox.drain(sink);
        Ok(())
    }

    /// Declares a subscriber to `peer/<peer>` and waits until the peer confirmed the route (see
    /// the module's documentation). Robots outside the run, the robot itself and peers heard
    /// already are left as they are.
    fn subscribe(&mut self, peer: RobotId) -> Result<(), ZenohError> {
        let Some(slot) = self.subscribers.get_mut(peer as usize) else {
            return Ok(());
        };
        if peer == self.me || slot.is_some() {
            return Ok(());
        }
        self.inbox.hear(peer);
        let key = self.keys.of("peer", peer);
        let filing = Arc::clone(&self.inbox);
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample| filing.arrive(peer, &sample.payload().to_bytes()))
            .wait()
            .map_err(|e| ZenohError::declare("a subscriber", &key, e))?;
        *slot = Some(subscriber);
        self.confirm_route(peer)
    }

    fn unsubscribe(&mut self, peer: RobotId) -> Result<(), ZenohError> {
        if let Some(slot) = self.subscribers.get_mut(peer as usize) {
            // Dropping the subscriber undeclares it.
            *slot = None;
        }
        self.inbox.stop_hearing(peer);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use zenoh::query::Queryable;

    use super::*;
    use crate::message::{Role, StateMsg};

    fn packet(sender: RobotId, tick: u64) -> Vec<u8> {
        let state = StateMsg {
            sender,
            role: Role::Leader as u8,
            tick,
            ..StateMsg::ZEROED
        };
        encode_packet(&Packet { state, grape: None })
    }

    fn drained(inbox: &PeerInbox) -> Vec<(RobotId, u64)> {
        let mut got = Vec::new();
        inbox.drain(&mut |p, packet| got.push((p, packet.state.tick)));
        got
    }

    #[test]
    fn an_inbox_keeps_only_the_peers_it_hears_from_the_tick_after_it_began_hearing_them() {
        let inbox = PeerInbox::new(3);
        inbox.begin_tick(5);
        inbox.hear(1);
        inbox.arrive(1, &packet(1, 4)); // published before the subscription
        inbox.arrive(1, &packet(1, 5)); // may or may not have come: not kept
        inbox.arrive(1, &packet(1, 6));
        inbox.arrive(2, &packet(2, 6)); // not heard
        inbox.arrive(7, &packet(7, 6)); // no robot of the run
        inbox.arrive(0, b"garbage");
        assert_eq!(drained(&inbox), [(1, 6)]);
        assert_eq!(inbox.counts().undecodable, 1);
        inbox.stop_hearing(1);
        inbox.arrive(1, &packet(1, 7));
        assert!(drained(&inbox).is_empty());
        // A flooding peer costs its own queue, not the robot's memory.
        inbox.hear(2);
        for t in 0..40 {
            inbox.arrive(2, &packet(2, 6 + t));
        }
        assert_eq!(drained(&inbox).len(), QUEUE_LIMIT);
        assert_eq!(inbox.counts().overflowed, 40 - QUEUE_LIMIT as u64);
    }

    /// Robot `id`'s session on loopback, listening on a free port and connecting to `world`,
    /// with the `hello/<id>` queryable a robot's clock declares; and the endpoint it listens on.
    fn robot_session(
        keys: &RunKeys,
        id: RobotId,
        world: &[String],
    ) -> (Session, Queryable<()>, String) {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .unwrap()
            .port();
        let listen = format!("tcp/127.0.0.1:{port}");
        let options = super::super::session::SessionOptions {
            listen: vec![listen.clone()],
            connect: world.to_vec(),
            tls: None,
        };
        let session = super::super::session::open(&options).unwrap();
        let queryable = super::super::clock::declare_hello(&session, keys, id).unwrap();
        (session, queryable, listen)
    }

    #[test]
    fn a_subscription_holds_the_peers_next_packet_and_nothing_of_robots_not_heard() {
        let keys = RunKeys::new(&format!("peer-test-{}", std::process::id())).unwrap();
        let (a, _qa, world) = robot_session(&keys, 0, &[]);
        let (b, _qb, _) = robot_session(&keys, 1, std::slice::from_ref(&world));
        let (c, _qc, _) = robot_session(&keys, 2, &[world]);
        let mut ends: Vec<ZenohPeer> = [&a, &b, &c]
            .iter()
            .enumerate()
            .map(|(id, s)| ZenohPeer::new(s, &keys, id as RobotId, 3).unwrap())
            .collect();
        let state = |sender, tick| Packet {
            state: StateMsg {
                sender,
                tick,
                ..StateMsg::ZEROED
            },
            grape: None,
        };
        for tick in 0..3 {
            let inbox = ends[0].inbox();
            inbox.begin_tick(tick);
            if tick == 1 {
                // Heard from tick 2 on; the subscription returns once robot 1 routes to it.
                ends[0].subscribe(1).unwrap();
            }
            for sender in [1, 2] {
                ends[sender as usize].publish(&state(sender, tick)).unwrap();
            }
            let answered = [false, true, true];
            let patient = Instant::now() + Duration::from_secs(10);
            assert!(inbox.wait_for_round(tick, &answered, patient).is_empty());
            let mut got = Vec::new();
            ends[0]
                .receive(&mut |p, packet| got.push((p, packet.state.tick)))
                .unwrap();
            // Packets of the tick the subscription was made at are not kept.
            let expected: &[(RobotId, u64)] = if tick == 2 { &[(1, 2)] } else { &[] };
            assert_eq!(got, expected, "tick {tick}");
        }
        assert_eq!(ends[0].inbox().counts(), InboxCounts::default());
        for s in [a, b, c] {
            super::super::session::close(&s);
        }
    }

    #[test]
    fn a_round_waits_for_the_packets_of_the_peers_that_answered_and_only_those() {
        let inbox = PeerInbox::new(4);
        inbox.hear(1);
        inbox.hear(2);
        inbox.hear(3);
        inbox.begin_tick(0);
        inbox.arrive(1, &packet(1, 0));
        inbox.begin_tick(1);
        // Robot 3 did not answer tick 0 (it died): only 1 and 2 are waited for.
        let answered = [false, true, true, false];
        let soon = Instant::now() + Duration::from_millis(20);
        assert_eq!(
            inbox.wait_for_round(0, &answered, soon),
            [2],
            "2's packet is missing"
        );
        assert_eq!(inbox.counts().rounds_incomplete, 1);
        let late = Arc::clone(&inbox);
        let sender = std::thread::spawn(move || late.arrive(2, &packet(2, 0)));
        let patient = Instant::now() + Duration::from_secs(10);
        assert!(inbox.wait_for_round(0, &answered, patient).is_empty());
        sender.join().unwrap();
        // A robot cannot wait for what was published before its first tick.
        let newcomer = PeerInbox::new(4);
        newcomer.hear(1);
        newcomer.begin_tick(7);
        assert!(
            newcomer
                .wait_for_round(6, &answered, Instant::now())
                .is_empty()
        );
    }
}
