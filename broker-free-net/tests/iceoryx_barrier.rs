//! The bare iceoryx2 barrier completes its ticks with peers as threads and stops them.

mod iceoryx_common;

use broker_free_net::iceoryx::barrier::{barrier_peer, barrier_world};
use iceoryx_common::TestRun;

/// More than one answers shard, the last one partly filled: the world completes a tick only
/// when every peer's answer came through its shard.
const PEERS: usize = 40;
const TICKS: u64 = 200;

#[test]
fn barrier_world_drives_its_peers() {
    let run = TestRun::new("barrier");
    let peers: Vec<_> = (0..PEERS as u32)
        .map(|id| {
            let ns = run.ns.clone();
            std::thread::spawn(move || barrier_peer(&ns, id, PEERS))
        })
        .collect();
    let stats = barrier_world(&run.ns, PEERS, TICKS).unwrap();
    for peer in peers {
        peer.join()
            .expect("peer thread")
            .expect("peer stopped on the stop flag");
    }
    println!(
        "bare iceoryx2 barrier, {PEERS} peer threads: {:.0} ticks/s, startup {:.3} s",
        stats.ticks_per_s, stats.startup_s
    );
    assert!(stats.ticks_per_s > 0.0 && stats.ticks_per_s.is_finite());
    assert!(stats.startup_s >= 0.0);
    run.finish();
}

#[test]
fn a_peer_beyond_the_barrier_is_refused() {
    let run = TestRun::new("barrier-beyond");
    let refused = barrier_peer(&run.ns, PEERS as u32, PEERS);
    assert!(
        refused.is_err_and(|e| e
            .to_string()
            .contains(&format!("peer {PEERS} of a barrier of {PEERS}"))),
        "a peer id outside the barrier must be refused before it opens a shard"
    );
    run.finish();
}
