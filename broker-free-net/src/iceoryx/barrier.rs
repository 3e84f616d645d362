//! A bare iceoryx2 lockstep barrier: the floor against which the cost of a corral tick is
//! measured. Nothing of corral's runs on top, only a tick number going out and an id coming back.
//!
//! The world publishes a `Beat` and notifies; every peer wakes, reads it, publishes an
//! `Answer` and notifies; the world blocks until every peer answered, then sends the next beat.
//! Peers may be threads or processes. Both sides block with the same [`wait_notified`] as the
//! world and the agents of a run, and the answers go through one service per
//! [`CONTROL_SHARD`] peers as a run's replies do (one service for all N peers would cost the
//! world's receiving about N²/2 connection checks a tick, a cost of iceoryx2's subscriber, not of
//! the machine), so the barrier differs from a corral tick only in what a tick carries and
//! computes.

use std::time::{Duration, Instant};

use iceoryx2::prelude::{Node, PortFactory as _, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use super::clock::{CONTROL_SHARD, control_shard_count};
use super::wake::{event_service, wait_notified};
use super::{IceoryxError, RunNamespace};

/// How long the world waits for all peers to connect.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(120);
/// How long the world waits for the answers to one beat.
const TICK_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a peer waits for the next beat before it gives up on the world.
const PEER_TIMEOUT: Duration = Duration::from_secs(60);

/// What the world sends every tick.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, Default)]
struct Beat {
    /// The tick number.
    tick: u64,
    /// Non-zero: the run is over, peers exit.
    stop: u64,
}

/// What a peer answers.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, Default)]
struct Answer {
    /// The peer's id.
    id: u64,
    /// The tick answered.
    tick: u64,
}

/// What [`barrier_world`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarrierStats {
    /// Completed lockstep ticks per second of wall time.
    pub ticks_per_s: f64,
    /// Seconds from the world's start until every peer was connected.
    pub startup_s: f64,
}

struct Named<T> {
    name: ServiceName,
    service: T,
}

type AnswerService = publish_subscribe::PortFactory<ipc::Service, Answer, ()>;

struct BarrierServices {
    beats: Named<publish_subscribe::PortFactory<ipc::Service, Beat, ()>>,
    beat_signal: Named<event::PortFactory<ipc::Service>>,
    answer_signal: Named<event::PortFactory<ipc::Service>>,
}

fn open(
    node: &Node<ipc::Service>,
    ns: &RunNamespace,
    robots: usize,
) -> Result<BarrierServices, IceoryxError> {
    let peers = robots.max(1);
    let nodes = peers + 1;
    let name = |part| ns.service_name(&["barrier", part]);

    let beats_name = name("beats")?;
    let beats = node
        .service_builder(&beats_name)
        .publish_subscribe::<Beat>()
        .max_publishers(1)
        .max_subscribers(peers)
        .max_nodes(nodes)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true)
        .history_size(0)
        .open_or_create()
        .map_err(|e| IceoryxError::service(&beats_name, e))?;
    let event = |part, listeners, notifiers| -> Result<_, IceoryxError> {
        let name = name(part)?;
        let service = event_service(node, &name, listeners, notifiers, nodes)?;
        Ok(Named { name, service })
    };
    Ok(BarrierServices {
        beats: Named {
            name: beats_name,
            service: beats,
        },
        beat_signal: event("beat-signal", peers, 1)?,
        answer_signal: event("answer-signal", 1, peers)?,
    })
}

/// Opens or creates the answers service of the peers of shard `index` (of [`CONTROL_SHARD`]
/// peers each) of a barrier of `robots` peers: the world opens every shard, a peer its own.
fn open_answers(
    node: &Node<ipc::Service>,
    ns: &RunNamespace,
    robots: usize,
    index: usize,
) -> Result<Named<AnswerService>, IceoryxError> {
    let name = ns.service_name(&["barrier", "answers", &index.to_string()])?;
    let in_shard = robots
        .saturating_sub(index * CONTROL_SHARD)
        .clamp(1, CONTROL_SHARD);
    let service = node
        .service_builder(&name)
        .publish_subscribe::<Answer>()
        .max_publishers(in_shard)
        .max_subscribers(1)
        .max_nodes(in_shard + 1)
        .subscriber_max_buffer_size(4)
        .enable_safe_overflow(true)
        .history_size(0)
        .open_or_create()
        .map_err(|e| IceoryxError::service(&name, e))?;
    Ok(Named { name, service })
}

/// Runs the world's side for `robots` peers and `ticks` ticks, then tells the peers to stop.
pub fn barrier_world(
    ns: &RunNamespace,
    robots: usize,
    ticks: u64,
) -> Result<BarrierStats, IceoryxError> {
    let start = Instant::now();
    let node = ns.node("barrier-world")?;
    let s = open(&node, ns, robots)?;
    let beats = s.beats.service.publisher_builder().create();
    let beats = beats.map_err(|e| IceoryxError::port(&s.beats.name, "publisher", e))?;
    let beat_signal = s.beat_signal.service.notifier_builder().create();
    let beat_signal =
        beat_signal.map_err(|e| IceoryxError::port(&s.beat_signal.name, "notifier", e))?;
    // Every answers shard with the world's subscriber to it.
    let answers = (0..control_shard_count(robots))
        .map(|index| {
            let shard = open_answers(&node, ns, robots, index)?;
            let subscriber = shard.service.subscriber_builder().buffer_size(4).create();
            let subscriber =
                subscriber.map_err(|e| IceoryxError::port(&shard.name, "subscriber", e))?;
            Ok((shard, subscriber))
        })
        .collect::<Result<Vec<_>, IceoryxError>>()?;
    let answer_signal = s.answer_signal.service.listener_builder().create();
    let answer_signal =
        answer_signal.map_err(|e| IceoryxError::port(&s.answer_signal.name, "listener", e))?;
    let wait = |timeout| wait_notified(&s.answer_signal.name, &answer_signal, timeout);
    let beat = |tick, stop| -> Result<(), IceoryxError> {
        beats
            .send_copy(Beat { tick, stop })
            .map_err(|e| IceoryxError::send(&s.beats.name, e))?;
        beat_signal
            .notify()
            .map_err(|e| IceoryxError::send(&s.beat_signal.name, e))?;
        Ok(())
    };

    // Every peer creates its answer publisher last and then notifies once.
    let startup_deadline = start + STARTUP_TIMEOUT;
    let connected = || {
        (answers.iter())
            .map(|(shard, _)| shard.service.dynamic_config().number_of_publishers())
            .sum::<usize>()
    };
    while connected() < robots {
        let now = Instant::now();
        if now >= startup_deadline {
            return Err(IceoryxError::Timeout {
                what: format!("{robots} barrier peers to connect"),
                waited: now - start,
            });
        }
        wait(startup_deadline - now)?;
    }
    let startup_s = start.elapsed().as_secs_f64();

    let mut answered_tick = vec![u64::MAX; robots];
    let run = Instant::now();
    for tick in 0..ticks {
        beat(tick, 0)?;
        let deadline = Instant::now() + TICK_TIMEOUT;
        let mut answered = 0;
        loop {
            for (shard, subscriber) in &answers {
                while let Some(sample) = subscriber
                    .receive()
                    .map_err(|e| IceoryxError::receive(&shard.name, e))?
                {
                    let Answer { id, tick: t } = *sample.payload();
                    match answered_tick.get_mut(id as usize) {
                        Some(last) if t == tick && *last != tick => {
                            *last = tick;
                            answered += 1;
                        }
                        _ => {}
                    }
                }
            }
            if answered == robots {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(IceoryxError::Timeout {
                    what: format!("{} answers to barrier tick {tick}", robots - answered),
                    waited: TICK_TIMEOUT,
                });
            }
            wait(deadline - now)?;
        }
    }
    let elapsed = run.elapsed().as_secs_f64();
    beat(ticks, 1)?;
    Ok(BarrierStats {
        ticks_per_s: ticks as f64 / elapsed,
        startup_s,
    })
}

/// Runs peer `id`'s side of a barrier of `robots` peers until the world says stop.
pub fn barrier_peer(ns: &RunNamespace, id: u32, robots: usize) -> Result<(), IceoryxError> {
    let node = ns.node(&format!("barrier-peer-{id}"))?;
    let s = open(&node, ns, robots)?;
    let beats = s.beats.service.subscriber_builder().buffer_size(1).create();
    let beats = beats.map_err(|e| IceoryxError::port(&s.beats.name, "subscriber", e))?;
    let beat_signal = s.beat_signal.service.listener_builder().create();
    let beat_signal =
        beat_signal.map_err(|e| IceoryxError::port(&s.beat_signal.name, "listener", e))?;
    let answer_signal = s.answer_signal.service.notifier_builder().create();
    let answer_signal =
        answer_signal.map_err(|e| IceoryxError::port(&s.answer_signal.name, "notifier", e))?;
    if id as usize >= robots {
        let reason = format!("peer {id} of a barrier of {robots}");
        return Err(IceoryxError::port(&s.beats.name, "answers", reason));
    }
    let shard = open_answers(&node, ns, robots, id as usize / CONTROL_SHARD)?;
    let answers = shard.service.publisher_builder().create();
    let answers = answers.map_err(|e| IceoryxError::port(&shard.name, "publisher", e))?;
    let signal = || {
        answer_signal
            .notify()
            .map_err(|e| IceoryxError::send(&s.answer_signal.name, e))
    };
    signal()?;

    let mut last = None;
    let mut idle_since = Instant::now();
    loop {
        let mut newest = None;
        while let Some(sample) = beats
            .receive()
            .map_err(|e| IceoryxError::receive(&s.beats.name, e))?
        {
            newest = Some(*sample.payload());
        }
        match newest {
            Some(beat) if beat.stop != 0 => return Ok(()),
            Some(beat) if last != Some(beat.tick) => {
                let answer = Answer {
                    id: u64::from(id),
                    tick: beat.tick,
                };
                answers
                    .send_copy(answer)
                    .map_err(|e| IceoryxError::send(&shard.name, e))?;
                signal()?;
                last = Some(beat.tick);
                idle_since = Instant::now();
            }
            _ => {
                let idle = idle_since.elapsed();
                if idle >= PEER_TIMEOUT {
                    return Err(IceoryxError::Timeout {
                        what: "a beat of the barrier world".to_string(),
                        waited: idle,
                    });
                }
                wait_notified(&s.beat_signal.name, &beat_signal, PEER_TIMEOUT - idle)?;
            }
        }
    }
}
