//! What every iceoryx2 test shares: a run of its own whose files are removed however it ends,
//! and whose clock segment its world and agents share.

use std::os::fd::{AsFd, OwnedFd};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use broker_free_net::broadcast::{ClockSegment, create_segment};
use broker_free_net::iceoryx::RunNamespace;

/// A test's run namespace. Dropping it removes the run's files, so that `/dev/shm` and
/// `/tmp/iceoryx2` stay clean even when the test fails.
pub struct TestRun {
    pub ns: RunNamespace,
    /// The run's clock segment, made for the robot count of the first [`TestRun::clock`].
    segment: OnceLock<OwnedFd>,
}

impl TestRun {
    /// A run named after this process, `tag` and a counter, so that no two runs collide.
    pub fn new(tag: &str) -> TestRun {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let name = format!("t{}-{tag}-{n}", std::process::id());
        TestRun {
            ns: RunNamespace::new(&name).expect("valid run name"),
            segment: OnceLock::new(),
        }
    }

    /// A mapping of the run's clock segment for `robots` robots (one per world or agent, as
    /// each process of a run maps it).
    #[allow(dead_code)] // Not every test file runs a clock.
    pub fn clock(&self, robots: usize) -> ClockSegment {
        let fd = self
            .segment
            .get_or_init(|| create_segment(self.ns.run(), robots).expect("a clock segment"));
        ClockSegment::map(fd.as_fd(), robots).expect("the run's clock segment")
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
