//! The bare iceoryx2 barrier completes its ticks with peers as threads and stops them.

mod iceoryx_common;

use broker_free_net::iceoryx::barrier::{barrier_peer, barrier_world};
use iceoryx_common::TestRun;

const PEERS: usize = 4;
const TICKS: u64 = 500;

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
