//! What every iceoryx2 test shares: a run of its own whose files are removed however it ends.

use std::sync::atomic::{AtomicUsize, Ordering};

use broker_free_net::iceoryx::RunNamespace;

/// A test's run namespace. Dropping it removes the run's files, so that `/dev/shm` and
/// `/tmp/iceoryx2` stay clean even when the test fails.
pub struct TestRun {
    pub ns: RunNamespace,
}

impl TestRun {
    /// A run named after this process, `tag` and a counter, so that no two runs collide.
    pub fn new(tag: &str) -> TestRun {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let name = format!("t{}-{tag}-{n}", std::process::id());
        TestRun {
            ns: RunNamespace::new(&name).expect("valid run name"),
        }
    }

    /// Ends the run: removes its files and asserts that none is left. Call it after every node
    /// of the run was dropped.
    pub fn finish(self) {
        self.ns.remove_leftovers().expect("leftovers removed");
        assert_eq!(self.ns.leftover_files(), Vec::<std::path::PathBuf>::new());
    }
}

impl Drop for TestRun {
    fn drop(&mut self) {
        // Best effort on the failure path; `finish` checks the normal one.
        let _ = self.ns.remove_leftovers();
    }
}
