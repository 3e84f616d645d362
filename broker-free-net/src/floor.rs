//! The floor of the broadcast wake-up: a world and N peers that share nothing but a run's
//! [`ClockSegment`]. Tick k: the world bumps the tick word and wakes every peer with one
//! `FUTEX_WAKE`; each peer wakes, counts its answer, and the last one wakes the world. No data
//! travels and nothing is computed, so a lockstep tick through processes cannot cost less than
//! this on the same machine.

use std::time::{Duration, Instant};

use crate::broadcast::{ClockError, ClockSegment};

/// How long the world waits for all peers to join.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(120);
/// How long the world waits for the answers to one tick.
const TICK_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a peer waits for the next tick before it gives up on the world.
const PEER_TIMEOUT: Duration = Duration::from_secs(60);

/// What can go wrong in a floor run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FloorError {
    /// The segment failed.
    #[error(transparent)]
    Clock(#[from] ClockError),
    /// Something awaited did not happen in time.
    #[error("timed out after {waited:?} waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: String,
        /// How long it was awaited.
        waited: Duration,
    },
}

/// What [`floor_world`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorStats {
    /// Completed ticks per second of wall time.
    pub ticks_per_s: f64,
    /// Seconds from the world's start until every peer had joined.
    pub startup_s: f64,
}

/// Blocks until `done()` holds, waiting on the word that `seen` reads and `wait` sleeps on,
/// for at most `timeout`; `what` names the awaited thing in the error.
fn wait_until(
    done: impl Fn() -> bool,
    seen: impl Fn() -> u32,
    wait: impl Fn(u32, Duration) -> Result<crate::broadcast::Waited, ClockError>,
    timeout: Duration,
    what: impl FnOnce() -> String,
) -> Result<(), FloorError> {
    let start = Instant::now();
    loop {
        let word = seen();
        if done() {
            return Ok(());
        }
        let waited = start.elapsed();
        if waited >= timeout {
            return Err(FloorError::Timeout {
                what: what(),
                waited,
            });
        }
        wait(word, timeout - waited)?;
    }
}

/// Runs the world's side for `peers` peers on `segment` for `ticks` ticks.
pub fn floor_world(
    segment: &ClockSegment,
    peers: usize,
    ticks: u64,
) -> Result<FloorStats, FloorError> {
    let start = Instant::now();
    wait_until(
        || segment.joined() as usize >= peers,
        || segment.joined(),
        |seen, timeout| segment.wait_joined(seen, timeout),
        STARTUP_TIMEOUT,
        || format!("{peers} floor peers to join"),
    )?;
    let startup_s = start.elapsed().as_secs_f64();
    let run = Instant::now();
    for tick in 0..ticks {
        segment.publish(peers)?;
        wait_until(
            || segment.answers().0 as usize >= peers,
            || segment.answers().0,
            |seen, timeout| segment.wait_answers(seen, timeout),
            TICK_TIMEOUT,
            || format!("the answers to floor tick {tick}"),
        )?;
    }
    Ok(FloorStats {
        ticks_per_s: ticks as f64 / run.elapsed().as_secs_f64(),
        startup_s,
    })
}

/// Runs one peer's side on `segment`: joins, then answers `ticks` ticks.
pub fn floor_peer(segment: &ClockSegment, ticks: u64) -> Result<(), FloorError> {
    let mut seen = segment.tick();
    segment.join()?;
    for tick in 0..ticks {
        let last = seen;
        wait_until(
            || segment.tick() != last,
            || last,
            |seen, timeout| segment.wait_tick(seen, timeout),
            PEER_TIMEOUT,
            || format!("floor tick {tick}"),
        )?;
        seen = segment.tick();
        segment.count_answer()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::os::fd::AsFd;

    use super::*;
    use crate::broadcast::create_segment;

    #[test]
    fn the_floor_world_drives_its_peers_through_every_tick() {
        const PEERS: usize = 3;
        const TICKS: u64 = 200;
        let fd = create_segment("floor-unit", PEERS).unwrap();
        let world = ClockSegment::map(fd.as_fd(), PEERS).unwrap();
        let stats = std::thread::scope(|s| {
            let peers: Vec<_> = (0..PEERS)
                .map(|_| {
                    let segment = ClockSegment::map(fd.as_fd(), PEERS).unwrap();
                    s.spawn(move || floor_peer(&segment, TICKS))
                })
                .collect();
            let stats = floor_world(&world, PEERS, TICKS);
            for peer in peers {
                peer.join().expect("a peer thread").expect("the peer ran");
            }
            stats.expect("the world ran")
        });
        assert!(stats.ticks_per_s > 0.0 && stats.startup_s >= 0.0);
        // Every peer answered every tick: the last count is all of them.
        assert_eq!(world.answers(), (PEERS as u32, PEERS as u32));
    }
}
