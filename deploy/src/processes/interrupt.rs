//! What the launcher does when it is interrupted (SIGINT, SIGTERM): it kills the agents, asks
//! the world to clean up, and exits once every child is reaped, so that whoever waits for the
//! launcher finds nothing of the run left.
//!
//! The handler may run on the thread that answers the world's requests, and then no answer
//! comes: a world waiting for one (the confirmation of a fault, a robot's start) would wait for
//! good. So the handler also takes over the launcher's ends of the world's pipes and points them
//! at `/dev/null`: the world reads EOF (or its next line fails with EPIPE), takes that for the
//! launcher's end, and cleans up at once.

use std::io::{Read, Write};
use std::mem::ManuallyDrop;
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicI32, AtomicPtr, AtomicU32, Ordering};

/// Process group of the agents, pid of the world and path of `pids.json` (a C string, or
/// null), for the signal handler.
pub(super) static AGENTS_GROUP: AtomicI32 = AtomicI32::new(0);
pub(super) static WORLD_PID: AtomicI32 = AtomicI32::new(0);
pub(super) static PIDS_PATH: AtomicPtr<libc::c_char> = AtomicPtr::new(std::ptr::null_mut());

/// The launcher's ends of the world's standard input and output (descriptors, or -1). Whoever
/// takes one out first, swapping in -1, owns it from then on: the [`PipeEnd`] closes it, the
/// handler points it at `/dev/null` and leaves it open, so that no other file can take its
/// number while a supervising thread may still use it.
static WORLD_STDIN: AtomicI32 = AtomicI32::new(-1);
static WORLD_STDOUT: AtomicI32 = AtomicI32::new(-1);

/// How long an interrupted launcher waits for its children to be gone (s) before it dies of
/// SIGALRM, set per run by [`allow_for_clean_up`].
static GRACE_S: AtomicU32 = AtomicU32::new(MIN_GRACE_S);

/// The grace of a small run: the world's wait for the agents' nodes to be gone (at most 5 s,
/// `corral_world::process`) and some.
const MIN_GRACE_S: u32 = 10;

/// Seconds of grace per million shared-memory files the world may have to delete: an
/// interrupted run of the `crowd` scenario (500 robots, 631,512 files) ended 9.0–9.3 s after its
/// SIGTERM on this project's machine (docs/architecture.md), about 15 s per million; doubled.
const GRACE_S_PER_MILLION_FILES: f64 = 30.0;

/// iceoryx2 files a run of `robots` robots may leave: about 2.5 per robot squared (every
/// robot's subscriptions to the peers it may hear, with their connections; 2.5 at the crowd's
/// 500 agent processes).
fn files_left_at_most(robots: usize) -> f64 {
    2.5 * (robots * robots) as f64
}

/// Gives an interrupted launcher of a run of `robots` robots time for the world to delete what
/// the run left: the world's cleanup deletes files in proportion to the pairs of robots.
pub(super) fn allow_for_clean_up(robots: usize) {
    let grace = MIN_GRACE_S as f64 + GRACE_S_PER_MILLION_FILES * files_left_at_most(robots) / 1e6;
    GRACE_S.store(grace.ceil() as u32, Ordering::SeqCst);
}

/// SIGINT or SIGTERM: kill the agents, close the world's pipes and ask it to clean up, and exit
/// once every child is reaped.
pub(super) extern "C" fn on_interrupt(signal: libc::c_int) {
    let (group, world, pids) = (
        AGENTS_GROUP.load(Ordering::SeqCst),
        WORLD_PID.load(Ordering::SeqCst),
        PIDS_PATH.load(Ordering::SeqCst),
    );
    // SAFETY: kill, open, dup2, unlink, alarm, waitpid and _exit are async-signal-safe; `pids`
    // is null or a C string that is never freed; a pipe's descriptor taken out of its slot is
    // this handler's alone (see `WORLD_STDIN`).
    unsafe {
        if group > 0 {
            libc::kill(-group, libc::SIGKILL);
        }
        if world > 0 {
            libc::kill(world, libc::SIGTERM);
        }
        let null = libc::open(c"/dev/null".as_ptr(), libc::O_RDWR);
        for slot in [&WORLD_STDIN, &WORLD_STDOUT] {
            let fd = slot.swap(-1, Ordering::SeqCst);
            if fd >= 0 && null >= 0 {
                libc::dup2(null, fd);
            }
        }
        if !pids.is_null() {
            libc::unlink(pids);
        }
        libc::signal(libc::SIGALRM, libc::SIG_DFL);
        libc::alarm(GRACE_S.load(Ordering::SeqCst));
        // Until no child is left (ECHILD); a reap by the supervisor's own thread meanwhile
        // only shortens the loop.
        while libc::waitpid(-1, std::ptr::null_mut(), 0) > 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR)
        {}
        libc::_exit(128 + signal);
    }
}

/// The launcher's end of one of the world's pipes, which the interrupt handler may take over.
pub(super) struct PipeEnd<T: AsRawFd> {
    end: ManuallyDrop<T>,
    slot: &'static AtomicI32,
}

impl<T: AsRawFd> PipeEnd<T> {
    fn new(end: T, slot: &'static AtomicI32) -> PipeEnd<T> {
        slot.store(end.as_raw_fd(), Ordering::SeqCst);
        PipeEnd {
            end: ManuallyDrop::new(end),
            slot,
        }
    }
}

impl PipeEnd<std::process::ChildStdin> {
    /// The world's standard input, written by the launcher.
    pub(super) fn to_world(end: std::process::ChildStdin) -> Self {
        PipeEnd::new(end, &WORLD_STDIN)
    }
}

impl PipeEnd<std::process::ChildStdout> {
    /// The world's standard output, read by the launcher.
    pub(super) fn from_world(end: std::process::ChildStdout) -> Self {
        PipeEnd::new(end, &WORLD_STDOUT)
    }
}

impl<T: AsRawFd + Read> Read for PipeEnd<T> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.end.read(buf)
    }
}

impl<T: AsRawFd + Write> Write for PipeEnd<T> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.end.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.end.flush()
    }
}

impl<T: AsRawFd> Drop for PipeEnd<T> {
    fn drop(&mut self) {
        if self.slot.swap(-1, Ordering::SeqCst) == self.end.as_raw_fd() {
            // SAFETY: taken out of the slot, so the handler will never touch it; dropped once.
            unsafe { ManuallyDrop::drop(&mut self.end) };
        }
        // Otherwise the handler has it, and the process is ending.
    }
}
