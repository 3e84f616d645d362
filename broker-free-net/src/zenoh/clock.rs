//! The tick between the world and the robots over Zenoh ([`ZenohWorld`], [`ZenohAgent`]), and
//! who takes part in the run.
//!
//! Who takes part: every robot's process declares the liveliness token `alive/<id>` once its
//! session is up, and `ready/<id>` once its handshake is done; the world counts the ready tokens
//! to start the run and takes a late robot whose token is gone for a process that ended (Zenoh
//! removes a token when its session's link closes, as a killed process's does).
//!
//! The handshake: a robot that starts must be heard by every process already in the run, and
//! hear them, before the first tick it takes part in. Declarations travel on the link between
//! two peers in order with everything else, so a reply from a peer to a query sent after the
//! robot's declarations proves that the peer holds them, and the reply itself comes after the
//! peer's own. The robot queries `hello/*` until it has a reply from the world (which names the
//! robots whose `alive` token it sees) and from each of them.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, QueryTarget, Queryable};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use super::ZenohError;
use super::keys::RunKeys;
use super::peer::{InboxCounts, PeerInbox};
use super::wire::{TickMsg, decode_control, decode_tick, encode_control, encode_tick};
use crate::localization::Localization;
use crate::message::{ControlMsg, RobotId};
use crate::tick::{
    AgentEnd, AnswerSheet, Collected, Drained, TickHeader, TickWait, WorldEnd, keep_newest,
};

/// How often a wait asks whether to give up.
const GIVE_UP_CHECK: Duration = Duration::from_millis(50);
/// How long one handshake query waits for its replies.
const HELLO_TIMEOUT: Duration = Duration::from_secs(1);
/// The pause between two handshake queries that did not reach everyone.
const HELLO_RETRY: Duration = Duration::from_millis(20);
/// How long the world waits, after the stop, for the robots to leave before it closes.
const LEAVE_PATIENCE: Duration = Duration::from_secs(5);
/// How often a robot waiting for a tick looks whether the world is still there.
const WORLD_CHECK: Duration = Duration::from_millis(100);
/// The world's liveliness token, under the run's keys: a robot whose world is gone (it ended,
/// failed or was interrupted, perhaps on another host) ends too.
const WORLD_TOKEN: &str = "alive/world";

/// Which robots have a session (`alive`) and which are ready, from their liveliness tokens.
#[derive(Default)]
struct Members {
    alive: BTreeSet<RobotId>,
    ready: BTreeSet<RobotId>,
}

/// [`Members`] shared with Zenoh's receiving threads, with a condition to wait on.
#[derive(Default)]
struct Membership {
    members: Mutex<Members>,
    changed: Condvar,
}

impl Membership {
    fn lock(&self) -> MutexGuard<'_, Members> {
        self.members.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Notes a token's arrival or departure.
    fn note(&self, ready: bool, id: RobotId, present: bool) {
        let mut m = self.lock();
        let set = if ready { &mut m.ready } else { &mut m.alive };
        if present {
            set.insert(id);
        } else {
            set.remove(&id);
        }
        drop(m);
        self.changed.notify_all();
    }
}

/// The ids in a `hello/world` reply: the robots with a session, as little-endian u32s.
fn encode_ids(ids: &BTreeSet<RobotId>) -> Vec<u8> {
    ids.iter().flat_map(|id| id.to_le_bytes()).collect()
}

fn decode_ids(bytes: &[u8]) -> Vec<RobotId> {
    bytes
        .chunks_exact(4)
        .map(|c| RobotId::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect()
}

/// The world's end of the tick over Zenoh.
pub struct ZenohWorld {
    session: Session,
    keys: RunKeys,
    robots: usize,
    tick_key: String,
    ticks: Publisher<'static>,
    controls: Subscriber<FifoChannelHandler<Sample>>,
    membership: Arc<Membership>,
    /// Per robot, whether it answered the tick collected last: sent with the next tick.
    answered: Vec<bool>,
    _tokens: [Subscriber<()>; 2],
    _queryables: [Queryable<()>; 2],
    _alive: LivelinessToken,
}

impl ZenohWorld {
    /// The world's end of run `keys` with `robots` robots, on `session`. It answers `manifest`
    /// with `manifest` (what a host joining the run checks it against, see
    /// [`find_run`]).
    pub fn new(
        session: &Session,
        keys: &RunKeys,
        robots: usize,
        manifest: Vec<u8>,
    ) -> Result<Self, ZenohError> {
        let tick_key = keys.key("tick");
        let ticks = session
            .declare_publisher(tick_key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| ZenohError::declare("a publisher", &tick_key, e))?;
        let controls_key = keys.all("control");
        let controls = session
            .declare_subscriber(controls_key.clone())
            .with(FifoChannel::new(robots * 8 + 64))
            .wait()
            .map_err(|e| ZenohError::declare("a subscriber", &controls_key, e))?;
        let membership = Arc::new(Membership::default());
        let watch = |kind: &'static str| {
            let key = keys.all(kind);
            let (members, keys) = (Arc::clone(&membership), keys.clone());
            session
                .liveliness()
                .declare_subscriber(key.clone())
                .history(true)
                .callback(move |sample| {
                    if let Some(id) = keys.id_in(kind, sample.key_expr().as_str(), robots) {
                        members.note(kind == "ready", id, sample.kind() == SampleKind::Put);
                    }
                })
                .wait()
                .map_err(|e| ZenohError::declare("a liveliness subscriber", &key, e))
        };
        let tokens = [watch("alive")?, watch("ready")?];
        let hello_key = keys.key("hello/world");
        let roster = Arc::clone(&membership);
        let reply_key = hello_key.clone();
        let hello = session
            .declare_queryable(hello_key.clone())
            .callback(move |query| {
                let alive = encode_ids(&roster.lock().alive);
                // A query whose asker left has nobody to reply to.
                let _ = query.reply(reply_key.clone(), alive).wait();
            })
            .wait()
            .map_err(|e| ZenohError::declare("a queryable", &hello_key, e))?;
        let manifest_key = keys.key("manifest");
        let reply_key = manifest_key.clone();
        let manifest = session
            .declare_queryable(manifest_key.clone())
            .callback(move |query| {
                let _ = query.reply(reply_key.clone(), manifest.clone()).wait();
            })
            .wait()
            .map_err(|e| ZenohError::declare("a queryable", &manifest_key, e))?;
        let alive_key = keys.key(WORLD_TOKEN);
        let alive = session
            .liveliness()
            .declare_token(alive_key.clone())
            .wait()
            .map_err(|e| ZenohError::declare("a liveliness token", &alive_key, e))?;
        Ok(ZenohWorld {
            session: session.clone(),
            keys: keys.clone(),
            robots,
            tick_key,
            ticks,
            controls,
            membership,
            answered: vec![false; robots],
            _tokens: tokens,
            _queryables: [hello, manifest],
            _alive: alive,
        })
    }

    /// The robot a control came from, if its key names one and the control says the same.
    fn control_of(&self, sample: &Sample) -> Option<ControlMsg> {
        let id = self
            .keys
            .id_in("control", sample.key_expr().as_str(), self.robots)?;
        let msg = decode_control(&sample.payload().to_bytes()).ok()?;
        (msg.sender == id).then_some(msg)
    }

    fn receive(&self, sample: zenoh::Result<Option<Sample>>) -> Result<Option<Sample>, ZenohError> {
        sample.map_err(|e| ZenohError::Receive {
            key: self.keys.all("control"),
            reason: e.to_string(),
        })
    }
}

impl WorldEnd for ZenohWorld {
    type Error = ZenohError;

    fn wait_for_agents(
        &mut self,
        count: usize,
        timeout: Duration,
        give_up: &dyn Fn() -> bool,
    ) -> Result<Duration, ZenohError> {
        let start = Instant::now();
        let deadline = start + timeout;
        let mut m = self.membership.lock();
        loop {
            if give_up() {
                return Err(ZenohError::Interrupted("the robots to be ready".into()));
            }
            if m.ready.len() >= count {
                return Ok(start.elapsed());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(ZenohError::Timeout {
                    what: format!(
                        "{count} robots to be ready (ready: {:?}; connected, not ready: {:?})",
                        m.ready,
                        m.alive.difference(&m.ready).collect::<Vec<_>>()
                    ),
                    waited: now - start,
                });
            }
            let wait = (deadline - now).min(GIVE_UP_CHECK);
            m = self
                .membership
                .changed
                .wait_timeout(m, wait)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Sends the tick with the robots that answered the tick collected last, then forgets them:
    /// a tick after a realtime drain (or the first) makes nobody wait.
    fn publish_tick(&mut self, loc: &Localization, flags: u32) -> Result<(), ZenohError> {
        for got in [loc.positions.len(), loc.stopped.len()] {
            if got != self.robots {
                return Err(ZenohError::BodyCount {
                    expected: self.robots,
                    got,
                });
            }
        }
        let bytes = encode_tick(loc, flags, &self.answered);
        self.answered.fill(false);
        self.ticks
            .put(bytes)
            .wait()
            .map_err(|e| ZenohError::send(&self.tick_key, e))
    }

    fn collect(
        &mut self,
        tick: u64,
        awaited: &[bool],
        deadline: Instant,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Collected, ZenohError> {
        let mut sheet = AnswerSheet::new(tick, self.robots, awaited, answers);
        let mut dropped = 0;
        while !sheet.complete() {
            let Some(sample) = self.receive(self.controls.recv_deadline(deadline))? else {
                break;
            };
            if !self.control_of(&sample).is_some_and(|msg| sheet.file(msg)) {
                dropped += 1;
            }
        }
        let collected = sheet.collected(dropped);
        // A tick may be collected in several calls (a robot's first answer, see the world's
        // process): every answer of the tick counts until the next tick is sent.
        for (a, answer) in self.answered.iter_mut().zip(answers.iter()) {
            *a |= answer.is_some();
        }
        Ok(collected)
    }

    fn collect_available(
        &mut self,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<Drained, ZenohError> {
        let mut drained = Drained::default();
        while let Some(sample) = self.receive(self.controls.try_recv())? {
            match self.control_of(&sample) {
                Some(msg) if keep_newest(answers, self.robots, msg) => drained.stored += 1,
                _ => drained.dropped += 1,
            }
        }
        Ok(drained)
    }

    /// A robot's process has ended when its `ready` token is gone.
    fn ended(&self, late: &[RobotId]) -> Vec<RobotId> {
        let m = self.membership.lock();
        late.iter()
            .copied()
            .filter(|id| !m.ready.contains(id))
            .collect()
    }

    /// After the stop: waits (bounded) until every robot has left, so that the stop reached
    /// them before the world's links close, then closes the session.
    fn close(&mut self) {
        let until = Instant::now() + LEAVE_PATIENCE;
        let mut m = self.membership.lock();
        while !m.alive.is_empty() && Instant::now() < until {
            m = self
                .membership
                .changed
                .wait_timeout(m, GIVE_UP_CHECK)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        drop(m);
        super::session::close(&self.session);
    }
}

/// A robot's end of the tick over Zenoh.
pub struct ZenohAgent {
    session: Session,
    robots: usize,
    ticks: Subscriber<FifoChannelHandler<Sample>>,
    tick_key: String,
    control_key: String,
    controls: Publisher<'static>,
    inbox: Arc<PeerInbox>,
    /// How long a tick waits for the packets of the tick before (see [`PeerInbox`]).
    round_patience: Duration,
    last_tick: Option<u64>,
    scratch: TickMsg,
    me: RobotId,
    /// Set once the world's token is gone.
    world_gone: Arc<AtomicBool>,
    _tokens: [LivelinessToken; 2],
    _hello: Queryable<()>,
    _world: Subscriber<()>,
}

impl ZenohAgent {
    /// Robot `me`'s end of run `keys` with `robots` robots, on `session`, whose packets arrive in
    /// `inbox` (declare the robot's [`super::peer::ZenohPeer`] and its first subscriptions
    /// first: a peer that answers this robot's `hello` has taken them in). Returns once the
    /// handshake is done and the robot is ready, or fails after `patience`.
    pub fn new(
        session: &Session,
        keys: &RunKeys,
        (me, robots): (RobotId, usize),
        inbox: Arc<PeerInbox>,
        patience: Duration,
    ) -> Result<Self, ZenohError> {
        let tick_key = keys.key("tick");
        let ticks = session
            .declare_subscriber(tick_key.clone())
            .with(FifoChannel::new(64))
            .wait()
            .map_err(|e| ZenohError::declare("a subscriber", &tick_key, e))?;
        let control_key = keys.of("control", me);
        let controls = session
            .declare_publisher(control_key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| ZenohError::declare("a publisher", &control_key, e))?;
        let hello = declare_hello(session, keys, me)?;
        let token = |kind: &str| {
            let key = keys.of(kind, me);
            session
                .liveliness()
                .declare_token(key.clone())
                .wait()
                .map_err(|e| ZenohError::declare("a liveliness token", &key, e))
        };
        let world_gone = Arc::new(AtomicBool::new(false));
        let gone = Arc::clone(&world_gone);
        let world_key = keys.key(WORLD_TOKEN);
        let world = session
            .liveliness()
            .declare_subscriber(world_key.clone())
            .callback(move |sample| {
                if sample.kind() == SampleKind::Delete {
                    gone.store(true, Ordering::SeqCst);
                }
            })
            .wait()
            .map_err(|e| ZenohError::declare("a liveliness subscriber", &world_key, e))?;
        let alive = token("alive")?;
        handshake(session, keys, (me, robots), patience)?;
        let ready = token("ready")?;
        Ok(ZenohAgent {
            session: session.clone(),
            robots,
            ticks,
            tick_key,
            control_key,
            controls,
            inbox,
            round_patience: patience,
            last_tick: None,
            scratch: TickMsg::default(),
            me,
            world_gone,
            _tokens: [alive, ready],
            _hello: hello,
            _world: world,
        })
    }

    /// The newest tick waiting, blocking until `deadline` for one; fails once the world is
    /// gone.
    fn next_tick(&mut self, deadline: Instant) -> Result<Option<Sample>, ZenohError> {
        let receive = |r: zenoh::Result<Option<Sample>>| {
            r.map_err(|e| ZenohError::Receive {
                key: self.tick_key.clone(),
                reason: e.to_string(),
            })
        };
        let mut sample = loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if let Some(s) = receive(self.ticks.recv_deadline(deadline.min(now + WORLD_CHECK)))? {
                break s;
            }
            if self.world_gone.load(Ordering::SeqCst) {
                return Err(ZenohError::WorldGone);
            }
        };
        while let Some(newer) = receive(self.ticks.try_recv())? {
            sample = newer;
        }
        Ok(Some(sample))
    }

    /// Closes the session once the run is over, so that the last answer goes out first, and
    /// says what the robot's inbox refused or gave up on, if anything.
    pub fn close(self) {
        let counts = self.inbox.counts();
        if counts != InboxCounts::default() {
            eprintln!(
                "corral-zenoh-agent {}: over Zenoh, {} packets did not decode, {} were dropped from a full queue, {} ticks went on without every packet",
                self.me, counts.undecodable, counts.overflowed, counts.rounds_incomplete
            );
        }
        super::session::close(&self.session);
    }
}

/// The run whose world `session` reaches: its name and the manifest its world answers with.
/// Asks until one answers or `patience` passed (a host may be started before the world).
pub fn find_run(session: &Session, patience: Duration) -> Result<(String, Vec<u8>), ZenohError> {
    let started = Instant::now();
    let any = "corral/*/manifest";
    loop {
        let replies = session
            .get(any)
            .timeout(HELLO_TIMEOUT)
            .wait()
            .map_err(|e| ZenohError::send(&any, e))?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else { continue };
            let key = sample.key_expr().as_str();
            let run = key
                .strip_prefix("corral/")
                .and_then(|k| k.strip_suffix("/manifest"));
            if let Some(run) = run.filter(|r| RunKeys::new(r).is_ok()) {
                return Ok((run.to_string(), sample.payload().to_bytes().into_owned()));
            }
        }
        if started.elapsed() >= patience {
            return Err(ZenohError::NoRun(format!("after {patience:?}")));
        }
        std::thread::sleep(HELLO_RETRY);
    }
}

/// Robot `me`'s `hello/<me>` queryable, which answers every query with an empty reply: the
/// handshake's, and a peer's confirming a new subscription's route
/// ([`super::peer::ZenohPeer`]).
pub(crate) fn declare_hello(
    session: &Session,
    keys: &RunKeys,
    me: RobotId,
) -> Result<Queryable<()>, ZenohError> {
    let hello_key = keys.of("hello", me);
    let reply_key = hello_key.clone();
    session
        .declare_queryable(hello_key.clone())
        .callback(move |query| {
            let _ = query.reply(reply_key.clone(), Vec::<u8>::new()).wait();
        })
        .wait()
        .map_err(|e| ZenohError::declare("a queryable", &hello_key, e))
}

/// Queries `hello/*` until the world and every robot it sees replied (see the module's
/// documentation), or `patience` passed.
fn handshake(
    session: &Session,
    keys: &RunKeys,
    (me, robots): (RobotId, usize),
    patience: Duration,
) -> Result<(), ZenohError> {
    let started = Instant::now();
    let world = keys.key("hello/world");
    let mut missing = String::from("the world");
    loop {
        let replies = session
            .get(keys.all("hello"))
            .target(QueryTarget::All)
            .consolidation(ConsolidationMode::None)
            .timeout(HELLO_TIMEOUT)
            .wait()
            .map_err(|e| ZenohError::send(&keys.all("hello"), e))?;
        let (mut heard, mut roster) = (BTreeSet::new(), None);
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else { continue };
            let key = sample.key_expr().as_str();
            if key == world {
                roster = Some(decode_ids(&sample.payload().to_bytes()));
            } else if let Some(id) = keys.id_in("hello", key, robots) {
                heard.insert(id);
            }
        }
        if let Some(roster) = roster {
            let absent: Vec<RobotId> = roster
                .into_iter()
                .filter(|&id| id != me && !heard.contains(&id))
                .collect();
            if absent.is_empty() {
                return Ok(());
            }
            missing = format!("robots {absent:?}");
        }
        if started.elapsed() >= patience {
            return Err(ZenohError::Timeout {
                what: format!("a reply to robot {me}'s handshake from {missing}"),
                waited: started.elapsed(),
            });
        }
        std::thread::sleep(HELLO_RETRY);
    }
}

impl AgentEnd for ZenohAgent {
    type Error = ZenohError;

    /// Takes the newest tick; on a lockstep tick, then waits for the packets of the tick before
    /// from the peers that answered it (see [`PeerInbox::wait_for_round`]).
    fn wait_tick(
        &mut self,
        loc: &mut Localization,
        timeout: Duration,
    ) -> Result<TickWait, ZenohError> {
        let deadline = Instant::now() + timeout;
        loop {
            let Some(sample) = self.next_tick(deadline)? else {
                return Ok(TickWait::TimedOut);
            };
            let scratch = &mut self.scratch;
            if decode_tick(&sample.payload().to_bytes(), scratch).is_err()
                || scratch.localization.positions.len() != self.robots
            {
                // Not a tick of this run (a misbehaving publisher): nothing to act on.
                continue;
            }
            let tick = scratch.localization.tick;
            let stop = scratch.flags & TickHeader::FLAG_STOP != 0;
            if !stop && self.last_tick.is_some_and(|last| tick <= last) {
                continue;
            }
            self.last_tick = Some(tick);
            if !stop {
                self.inbox.begin_tick(tick);
                let until = Instant::now() + self.round_patience;
                let absent = match tick {
                    0 => Vec::new(),
                    _ => (self.inbox).wait_for_round(tick - 1, &scratch.answered_before, until),
                };
                if !absent.is_empty() {
                    eprintln!(
                        "corral-zenoh-agent {}: the packets of tick {} from robots {absent:?} were not in after {:?}; tick {tick} goes on without them",
                        self.me,
                        tick - 1,
                        self.round_patience
                    );
                }
            }
            loc.clone_from(&scratch.localization);
            let header = TickHeader {
                tick,
                robots: self.robots as u32,
                flags: scratch.flags,
            };
            return Ok(if stop {
                TickWait::Stop
            } else {
                TickWait::Tick(header)
            });
        }
    }

    fn reply(&mut self, msg: &ControlMsg) -> Result<(), ZenohError> {
        self.controls
            .put(encode_control(msg))
            .wait()
            .map_err(|e| ZenohError::send(&self.control_key, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_roster_comes_back_as_it_was_sent() {
        let ids: BTreeSet<RobotId> = [0, 3, 70_000].into();
        assert_eq!(decode_ids(&encode_ids(&ids)), [0, 3, 70_000]);
        // A reply with a torn last id names only the whole ones.
        let mut torn = encode_ids(&ids);
        torn.pop();
        assert_eq!(decode_ids(&torn), [0, 3]);
    }
}
