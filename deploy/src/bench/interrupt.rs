//! Ctrl-C (SIGINT) or SIGTERM during a bare row of `corral bench` (`barrier`, `floor`).
//!
//! In a run, an interrupted launcher kills the agents and the world process cleans up the run's
//! shared memory (`crate::processes`). In a bare row the bench process is itself the world: its
//! peers wait on it and would not end, and nobody else removes the row's iceoryx2 files. So
//! while a [`RowInterrupts`] lives, both signals are blocked in the bench's thread and taken by
//! a watcher thread, which kills the row's peers, reaps them, removes the row's files and exits
//! with 128 + the signal, as an interrupted run does.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::Context;
use broker_free_net::iceoryx::RunNamespace;

/// How often the watcher looks whether its row has ended.
const POLL: Duration = Duration::from_millis(100);

/// SIGINT and SIGTERM taken over for one bare row; given back when dropped.
pub(super) struct RowInterrupts {
    /// The process group of the row's peers (0: none started yet).
    group: Arc<AtomicI32>,
    ended: Arc<AtomicBool>,
    watcher: Option<JoinHandle<()>>,
    /// This thread's signal mask before the row.
    before: libc::sigset_t,
}

impl RowInterrupts {
    /// Takes SIGINT and SIGTERM over for a row whose iceoryx2 files are those of run `run`
    /// (`None`: a row without files). Call it before the row starts its first peer, from the
    /// thread that runs the row; the peers start with an empty signal mask (the standard
    /// library clears it in a spawned child).
    pub(super) fn take_over(run: Option<String>) -> anyhow::Result<Self> {
        let signals = interrupt_signals();
        // SAFETY: an all-zero sigset_t is a valid (empty) set for pthread_sigmask to fill.
        let mut before: libc::sigset_t = unsafe { std::mem::zeroed() };
        // SAFETY: both sets are valid for the call.
        let rc = unsafe { libc::pthread_sigmask(libc::SIG_BLOCK, &signals, &mut before) };
        if rc != 0 {
            return Err(std::io::Error::from_raw_os_error(rc))
                .context("blocking SIGINT and SIGTERM");
        }
        let group = Arc::new(AtomicI32::new(0));
        let ended = Arc::new(AtomicBool::new(false));
        let (g, e) = (group.clone(), ended.clone());
        let watcher = std::thread::Builder::new()
            .name("bench-interrupts".into())
            .spawn(move || watch(&g, &e, run.as_deref()));
        match watcher {
            Ok(watcher) => Ok(RowInterrupts {
                group,
                ended,
                watcher: Some(watcher),
                before,
            }),
            Err(e) => {
                restore_mask(&before);
                Err(e).context("starting the bench's interrupt watcher")
            }
        }
    }

    /// The row's peers are in process group `group`.
    pub(super) fn peers_in(&self, group: i32) {
        self.group.store(group, Ordering::SeqCst);
    }
}

impl Drop for RowInterrupts {
    fn drop(&mut self) {
        self.ended.store(true, Ordering::SeqCst);
        if let Some(watcher) = self.watcher.take() {
            let _ = watcher.join();
        }
        // A signal that came after the watcher stopped is pending and is delivered now, to
        // whatever handles it outside a bare row.
        restore_mask(&self.before);
    }
}

/// Gives this thread back its signal mask `before`.
fn restore_mask(before: &libc::sigset_t) {
    // SAFETY: `before` is a mask pthread_sigmask filled.
    unsafe { libc::pthread_sigmask(libc::SIG_SETMASK, before, std::ptr::null_mut()) };
}

/// The set {SIGINT, SIGTERM}.
fn interrupt_signals() -> libc::sigset_t {
    // SAFETY: sigemptyset initialises the set before sigaddset adds to it.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        set
    }
}

/// The watcher: until the row ends, takes SIGINT or SIGTERM and stops the row.
fn watch(group: &AtomicI32, ended: &AtomicBool, run: Option<&str>) {
    let signals = interrupt_signals();
    let poll = libc::timespec {
        tv_sec: 0,
        tv_nsec: POLL.as_nanos() as libc::c_long,
    };
    while !ended.load(Ordering::SeqCst) {
        // SAFETY: valid set and timeout; the signal's details are not asked for.
        let signal = unsafe { libc::sigtimedwait(&signals, std::ptr::null_mut(), &poll) };
        if signal > 0 {
            stop_row(group.load(Ordering::SeqCst), run, signal);
        }
    }
}

/// Kills the row's peers (process group `group`), reaps them, removes run `run`'s files and
/// exits with 128 + `signal`.
fn stop_row(group: i32, run: Option<&str>, signal: libc::c_int) -> ! {
    if group > 0 {
        // SAFETY: signalling and reaping our own children's process group.
        unsafe {
            libc::kill(-group, libc::SIGKILL);
            while libc::waitpid(-group, std::ptr::null_mut(), 0) > 0
                || std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR)
            {}
        }
    }
    let files =
        run.map(|run| -> anyhow::Result<usize> { Ok(RunNamespace::new(run)?.remove_leftovers()?) });
    match files {
        None => eprintln!("corral: interrupted; the bench row's peers are stopped"),
        Some(Ok(_)) => eprintln!(
            "corral: interrupted; the bench row's peers are stopped and its shared memory removed"
        ),
        Some(Err(e)) => eprintln!("corral: interrupted; removing the bench row's files: {e:#}"),
    }
    std::process::exit(128 + signal);
}
