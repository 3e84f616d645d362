//! A child process of the run as the launcher sees it: started in its process group with a
//! death signal, signalled, reaped with `wait4` for its peak memory.

use std::io::{BufRead, BufReader};
use std::os::fd::{AsRawFd, BorrowedFd};
use std::os::unix::process::CommandExt;
use std::process::{ChildStdout, Command};
use std::time::{Duration, Instant};

use anyhow::Context;
use broker_free_net::broadcast::INHERITED_FD_VAR;
use broker_free_net::memory::MemoryReport;

/// A process of the run: the world, an agent or an extra program.
pub(super) struct Child {
    pub(super) pid: i32,
    /// Its wait status and peak resident set (KiB) once reaped.
    exited: Option<(i32, u64)>,
    /// The robot an agent process runs (None for the world and extra programs).
    pub(super) robot: Option<u32>,
    /// An agent's standard output, where it reports its own memory as it ends.
    report: Option<BufReader<ChildStdout>>,
    /// Why the launcher last signalled it while it ran, if it did.
    signalled: Option<Signalled>,
}

/// Why the launcher signalled a child.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Signalled {
    /// SIGKILL for a scenario's fault.
    Fault,
    /// SIGKILL once the world had found it crashed and stopped its body.
    Crashed,
    /// SIGTERM at shutdown: still running 2 s after the world ended.
    ShutdownTerm,
    /// SIGKILL at shutdown: still running 3 s after the world ended.
    ShutdownKill,
    /// SIGKILL as the run ended (an extra program, which never ends by itself).
    RunEnded,
}

impl Signalled {
    /// Why, in words.
    fn words(self) -> &'static str {
        match self {
            Signalled::Fault => "killed for the scenario's fault",
            Signalled::Crashed => "killed after the world found it crashed",
            Signalled::ShutdownTerm => {
                "terminated at shutdown, still running 2 s after the world ended"
            }
            Signalled::ShutdownKill => {
                "killed at shutdown, still running 3 s after the world ended"
            }
            Signalled::RunEnded => "killed as the run ended",
        }
    }
}

/// A signal's number with its name, where it is one a child of the run may end by.
fn signal_name(signal: libc::c_int) -> String {
    let name = match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGILL => "SIGILL",
        libc::SIGFPE => "SIGFPE",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGALRM => "SIGALRM",
        libc::SIGHUP => "SIGHUP",
        _ => return format!("signal {signal}"),
    };
    format!("signal {signal} ({name})")
}

/// How a reaped child ended, as [`ProcessCounts`](super::ProcessCounts) counts it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Ending {
    /// Exited with status 0.
    Clean,
    /// Ended by SIGKILL.
    Killed,
    /// Any other ending, or not reaped yet.
    Other,
}

impl Child {
    /// Child `pid`, running robot `robot` (None for the world and extra programs), whose memory
    /// report is read from `report` once it has ended.
    pub(super) fn new(
        pid: i32,
        robot: Option<u32>,
        report: Option<BufReader<ChildStdout>>,
    ) -> Self {
        Child {
            pid,
            exited: None,
            robot,
            report,
            signalled: None,
        }
    }

    /// Whether it is still running (not reaped).
    pub(super) fn running(&self) -> bool {
        self.exited.is_none()
    }

    /// Reaps the child if it has exited (`block`: wait for it). Returns whether it has.
    pub(super) fn reap(&mut self, block: bool) -> bool {
        if self.exited.is_some() {
            return true;
        }
        let mut status = 0;
        // SAFETY: rusage is plain data that wait4 fills.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        let flags = if block { 0 } else { libc::WNOHANG };
        // SAFETY: waiting on our own child with valid pointers.
        let r = unsafe { libc::wait4(self.pid, &mut status, flags, &mut usage) };
        if r == self.pid {
            self.exited = Some((status, usage.ru_maxrss.max(0) as u64));
        }
        self.exited.is_some()
    }

    /// How it ended.
    pub(super) fn ending(&self) -> Ending {
        match self.exited {
            Some((status, _)) if libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0 => {
                Ending::Clean
            }
            Some((status, _))
                if libc::WIFSIGNALED(status) && libc::WTERMSIG(status) == libc::SIGKILL =>
            {
                Ending::Killed
            }
            _ => Ending::Other,
        }
    }

    /// How it ended, in words: `exit code 3`, `signal 9 (SIGKILL)`, `not reaped`, with why the
    /// launcher signalled it where it did.
    pub(super) fn ending_words(&self) -> String {
        let how = match self.exited {
            None => "not reaped".to_string(),
            Some((status, _)) if libc::WIFEXITED(status) => {
                format!("exit code {}", libc::WEXITSTATUS(status))
            }
            Some((status, _)) if libc::WIFSIGNALED(status) => signal_name(libc::WTERMSIG(status)),
            Some((status, _)) => format!("wait status {status}"),
        };
        match self.signalled {
            Some(why) => format!("{how}: {}", why.words()),
            None => how,
        }
    }

    /// The memory of an exited child: what it reported itself on its standard output, else
    /// [`Child::waited_memory`].
    pub(super) fn memory(&mut self) -> MemoryReport {
        let reported = self.report.take().and_then(|out| {
            out.lines()
                .map_while(Result::ok)
                .find_map(|l| MemoryReport::parse(&l))
        });
        reported.unwrap_or_else(|| self.waited_memory())
    }

    /// What `wait4` tells of an exited child's memory: its peak resident set (which also counts
    /// the launcher's pages between fork and exec) and no proportional set.
    pub(super) fn waited_memory(&self) -> MemoryReport {
        MemoryReport {
            peak_rss_kib: self.exited.map_or(0, |e| e.1),
            pss_kib: None,
        }
    }

    /// Sends `signal` to it for `why` unless it has exited (reaped, its pid may be another
    /// process's; a zombie, it ended by itself and keeps its own ending). Returns whether it
    /// sent it.
    pub(super) fn signal(&mut self, signal: libc::c_int, why: Signalled) -> bool {
        if self.reap(false) {
            return false;
        }
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.pid, signal) };
        self.signalled = Some(why);
        true
    }
}

/// Sends SIGINT and SIGTERM to `handler`, which must be async-signal-safe.
pub(crate) fn on_interrupt_signals(handler: extern "C" fn(libc::c_int)) {
    // SAFETY: installing an async-signal-safe handler.
    unsafe {
        libc::signal(libc::SIGINT, handler as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, handler as *const () as libc::sighandler_t);
    }
}

/// Spawns `cmd` in process group `group` (0: a new one) with `death_signal` sent when the
/// launcher dies and every inherited descriptor above stderr closed on exec, except `clock`
/// (the run's clock segment, see [`broker_free_net::broadcast`]), which the child inherits on
/// purpose, its number in [`INHERITED_FD_VAR`].
pub(crate) fn spawn(
    mut cmd: Command,
    group: i32,
    death_signal: libc::c_int,
    clock: Option<BorrowedFd<'_>>,
) -> anyhow::Result<(std::process::Child, i32)> {
    let clock = clock.map(|fd| fd.as_raw_fd());
    if let Some(fd) = clock {
        cmd.env(INHERITED_FD_VAR, fd.to_string());
    }
    // SAFETY: only async-signal-safe calls between fork and exec; `clock` stays open in the
    // launcher until every child is reaped.
    unsafe {
        cmd.pre_exec(move || {
            libc::setpgid(0, group);
            libc::prctl(libc::PR_SET_PDEATHSIG, death_signal as libc::c_ulong);
            libc::syscall(
                libc::SYS_close_range,
                3u32,
                u32::MAX,
                libc::CLOSE_RANGE_CLOEXEC,
            );
            if let Some(fd) = clock
                && libc::fcntl(fd, libc::F_SETFD, 0) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = cmd.spawn().context("starting a process of the run")?;
    let pid = child.id() as i32;
    Ok((child, pid))
}

/// Waits for `children` to exit after the world's stop; SIGTERM after 2 s, SIGKILL after 1 s
/// more.
pub(super) fn shut_down(children: &mut [Child]) {
    let started = Instant::now();
    let mut termed = false;
    loop {
        let remaining = children
            .iter_mut()
            .map(|a| a.reap(false))
            .filter(|done| !done)
            .count();
        if remaining == 0 {
            return;
        }
        let waited = started.elapsed();
        if waited > Duration::from_secs(3) {
            for a in children.iter_mut() {
                a.signal(libc::SIGKILL, Signalled::ShutdownKill);
            }
            children.iter_mut().for_each(|a| {
                a.reap(true);
            });
            return;
        }
        if waited > Duration::from_secs(2) && !termed {
            for a in children.iter_mut() {
                a.signal(libc::SIGTERM, Signalled::ShutdownTerm);
            }
            termed = true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
