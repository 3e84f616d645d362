//! The lockstep clock's wake-up: one futex word that the world bumps and wakes every robot with
//! in one `FUTEX_WAKE`, and a count of answers whose last increment wakes the world.
//!
//! Waking N processes one by one (an iceoryx2 event per listener: a `sendto` and a wake-up
//! each, then N notifications back) costs about four times one broadcast wake-up on this kind
//! of machine (README, Performance). So the tick's wake-up goes through a small segment of the
//! run instead, while every byte of data (localization, controls, peers' states) stays on
//! iceoryx2:
//!
//! | word | written by | waited on by | meaning |
//! | --- | --- | --- | --- |
//! | `tick` | the world, after publishing a localization | every agent | a new localization is there |
//! | `answers`, `expected` | agents count, the world resets | the world | how many robots answered the newest tick, how many it shows moving |
//! | `joined` | agents, once their ports exist | the world, before the first tick | a robot connected |
//!
//! The count is only a wake-up, never a record: the world decides who answered from the
//! controls it finds on iceoryx2 (`iceoryx::clock`), and every wait is timed. So a robot that
//! dies before it answers, or after it published its control but before it counted it, costs
//! the world one tick deadline, as with events; a count too high (an answer to an older tick
//! counted after the world reset the count) wakes the world early, and it waits again for the
//! answers still missing, woken by every later answer.
//!
//! **Whose segment.** The launcher creates the segment as a memfd (`memfd_create`, named
//! `corral-clock-<run>`, close-on-exec, sealed at its size) before it spawns anything, and
//! hands it to the run's world and agents as an inherited descriptor whose number is in
//! [`INHERITED_FD_VAR`]; every other descriptor stays close-on-exec. A memfd has no name in
//! any file system, so no other run (nor anything else on the machine) can open it, and it
//! disappears with the last process that holds it, however the run ends: a clean exit, a
//! failure, or SIGKILL of the launcher, whose children die with it. A named segment in
//! `/dev/shm`, even with owner-only permissions, would be visible to every process of the same
//! user and would need removing on every path out of a run, a SIGKILLed launcher's included.

use std::io;
use std::os::fd::{AsFd, AsRawFd, BorrowedFd, FromRawFd, OwnedFd, RawFd};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// The environment variable that carries the number of the inherited segment's descriptor.
pub const INHERITED_FD_VAR: &str = "CORRAL_CLOCK_FD";

/// Marks a segment made by [`create_segment`] (and its layout's version).
const MAGIC: u64 = u64::from_le_bytes(*b"corrclk1");

/// The segment's size: one page.
const SEGMENT_LEN: usize = 4096;

/// One word alone on its cache line, so that agents counting answers do not slow down agents
/// reading the tick.
#[repr(C, align(64))]
struct Line<T>(T);

/// The words in the segment.
#[repr(C)]
struct Layout {
    /// [`MAGIC`], written before the segment is handed out.
    magic: Line<u64>,
    /// Robots of the run the segment was made for.
    robots: u64,
    /// Bumped by the world after each localization.
    tick: Line<AtomicU32>,
    /// Answers counted since the world published the newest tick.
    answers: Line<AtomicU32>,
    /// Robots the newest tick shows moving (those that answer it).
    expected: AtomicU32,
    /// Robots whose ports are ready, bumped once by each.
    joined: Line<AtomicU32>,
}

const _: () = assert!(size_of::<Layout>() <= SEGMENT_LEN);

/// What can go wrong with a run's clock segment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClockError {
    /// No segment was inherited: the process was not started by `corral`.
    #[error(
        "no clock segment: {INHERITED_FD_VAR} is not set (the run's processes are started by corral)"
    )]
    NotInherited,
    /// The variable is not a descriptor number.
    #[error("{INHERITED_FD_VAR}={value:?} is not a file descriptor number")]
    BadDescriptor {
        /// The variable's value.
        value: String,
    },
    /// The descriptor is not a segment made for this run.
    #[error("the clock segment on descriptor {fd} is not a run's: {reason}")]
    NotASegment {
        /// The descriptor.
        fd: RawFd,
        /// What is wrong with it.
        reason: String,
    },
    /// A system call on the segment failed.
    #[error("{call} on the clock segment failed: {reason}")]
    System {
        /// The call.
        call: &'static str,
        /// The system's reason.
        reason: String,
    },
}

impl ClockError {
    fn system(call: &'static str) -> ClockError {
        ClockError::System {
            call,
            reason: io::Error::last_os_error().to_string(),
        }
    }
}

/// Creates the clock segment of run `run` for `robots` robots: a sealed memfd of one page,
/// close-on-exec (a launcher clears that for the children it hands it to).
pub fn create_segment(run: &str, robots: usize) -> Result<OwnedFd, ClockError> {
    let name =
        std::ffi::CString::new(format!("corral-clock-{run}")).map_err(|_| ClockError::System {
            call: "memfd_create",
            reason: format!("the run name {run:?} holds a NUL byte"),
        })?;
    // SAFETY: a valid C string; the flags are plain bits.
    let raw =
        unsafe { libc::memfd_create(name.as_ptr(), libc::MFD_CLOEXEC | libc::MFD_ALLOW_SEALING) };
    if raw < 0 {
        return Err(ClockError::system("memfd_create"));
    }
    // SAFETY: `raw` is a descriptor just opened and owned by nobody else.
    let fd = unsafe { OwnedFd::from_raw_fd(raw) };
    // SAFETY: resizing our own descriptor.
    if unsafe { libc::ftruncate(fd.as_raw_fd(), SEGMENT_LEN as libc::off_t) } != 0 {
        return Err(ClockError::system("ftruncate"));
    }
    // The mark and the robot count are written once, before any process maps the segment.
    let header = [
        (std::mem::offset_of!(Layout, magic), MAGIC),
        (std::mem::offset_of!(Layout, robots), robots as u64),
    ];
    for (at, value) in header {
        let bytes = value.to_ne_bytes();
        // SAFETY: writing 8 bytes from a valid buffer at an offset inside the segment.
        let written =
            unsafe { libc::pwrite(fd.as_raw_fd(), bytes.as_ptr().cast(), 8, at as libc::off_t) };
        if written != 8 {
            return Err(ClockError::system("pwrite"));
        }
    }
    // No process of the run can shrink the segment under the others' mappings (which would
    // turn their next access into SIGBUS) or grow it.
    let seals = libc::F_SEAL_SHRINK | libc::F_SEAL_GROW | libc::F_SEAL_SEAL;
    // SAFETY: sealing our own memfd.
    if unsafe { libc::fcntl(fd.as_raw_fd(), libc::F_ADD_SEALS, seals) } != 0 {
        return Err(ClockError::system("fcntl(F_ADD_SEALS)"));
    }
    Ok(fd)
}

/// How a timed wait on a word of the segment ended. Callers check their own condition after
/// every outcome: a futex may also wake for no reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Waited {
    /// Woken, or the word had changed before the wait began.
    Woken,
    /// The timeout passed.
    TimedOut,
    /// A signal cut the wait short.
    Interrupted,
}

/// A run's clock segment mapped into this process. Every access is atomic, so the world, the
/// agents and the threads of a test share it freely.
pub struct ClockSegment {
    layout: NonNull<Layout>,
}

// SAFETY: the mapping is shared memory that is only accessed through atomics (the magic and
// the robot count are written before the segment is handed out and only read after).
unsafe impl Send for ClockSegment {}
// SAFETY: as above.
unsafe impl Sync for ClockSegment {}

impl ClockSegment {
    /// Maps the segment on `fd`, which must have been made by [`create_segment`] for a run of
    /// `robots` robots.
    pub fn map(fd: BorrowedFd<'_>, robots: usize) -> Result<ClockSegment, ClockError> {
        let raw = fd.as_raw_fd();
        let not = |reason: String| ClockError::NotASegment { fd: raw, reason };
        // SAFETY: `stat` is plain data that fstat fills.
        let mut stat: libc::stat = unsafe { std::mem::zeroed() };
        // SAFETY: a valid descriptor and a valid pointer.
        if unsafe { libc::fstat(raw, &mut stat) } != 0 {
            return Err(ClockError::system("fstat"));
        }
        if stat.st_mode & libc::S_IFMT != libc::S_IFREG || stat.st_size != SEGMENT_LEN as i64 {
            return Err(not(format!(
                "a file of {} bytes (mode {:o}), not a segment of {SEGMENT_LEN}",
                stat.st_size, stat.st_mode
            )));
        }
        // SAFETY: mapping SEGMENT_LEN bytes of a file of that size; the result is checked.
        let at = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                SEGMENT_LEN,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                raw,
                0,
            )
        };
        if at == libc::MAP_FAILED {
            return Err(ClockError::system("mmap"));
        }
        let layout = NonNull::new(at.cast::<Layout>()).ok_or_else(|| not("mapped at 0".into()))?;
        let segment = ClockSegment { layout };
        let (magic, made_for) = {
            let l = segment.layout();
            (l.magic.0, l.robots)
        };
        if magic != MAGIC {
            return Err(not("it does not start with corral's mark".into()));
        }
        if made_for != robots as u64 {
            return Err(not(format!(
                "made for {made_for} robots, the run has {robots}"
            )));
        }
        Ok(segment)
    }

    /// Maps the segment this process inherited from its launcher (see [`INHERITED_FD_VAR`]) for
    /// a run of `robots` robots, and closes the descriptor: the mapping keeps the segment.
    pub fn inherited(robots: usize) -> Result<ClockSegment, ClockError> {
        let value = std::env::var(INHERITED_FD_VAR).map_err(|_| ClockError::NotInherited)?;
        let raw: RawFd =
            value
                .parse()
                .ok()
                .filter(|&fd| fd > 2)
                .ok_or_else(|| ClockError::BadDescriptor {
                    value: value.clone(),
                })?;
        // SAFETY: F_GETFD only asks whether the number is an open descriptor.
        if unsafe { libc::fcntl(raw, libc::F_GETFD) } < 0 {
            return Err(ClockError::NotASegment {
                fd: raw,
                reason: "not an open descriptor".into(),
            });
        }
        // SAFETY: the launcher opened this descriptor for this process alone, and nothing else
        // in the process owns it.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        ClockSegment::map(fd.as_fd(), robots)
    }

    fn layout(&self) -> &Layout {
        // SAFETY: the mapping lives as long as `self` and is at least a Layout long.
        unsafe { self.layout.as_ref() }
    }

    /// World: announces a new tick that `moving` robots will answer (call it after publishing
    /// the tick's localization): resets the count of answers, bumps the tick word and wakes
    /// every agent waiting in [`ClockSegment::wait_tick`].
    pub fn publish(&self, moving: usize) -> Result<(), ClockError> {
        let l = self.layout();
        l.answers.0.store(0, Ordering::SeqCst);
        l.expected
            .store(moving.min(u32::MAX as usize) as u32, Ordering::SeqCst);
        l.tick.0.fetch_add(1, Ordering::SeqCst);
        wake(&l.tick.0, i32::MAX)
    }

    /// The tick word now: a caller that finds nothing new after reading it waits for it to
    /// change with [`ClockSegment::wait_tick`].
    pub fn tick(&self) -> u32 {
        self.layout().tick.0.load(Ordering::SeqCst)
    }

    /// Agent: waits at most `timeout` for the tick word to differ from `seen`.
    pub fn wait_tick(&self, seen: u32, timeout: Duration) -> Result<Waited, ClockError> {
        wait(&self.layout().tick.0, seen, timeout)
    }

    /// Agent: counts one answer to the newest tick (call it after the answer was sent) and wakes
    /// the world if the count has reached the robots expected.
    pub fn count_answer(&self) -> Result<(), ClockError> {
        let l = self.layout();
        let counted = l.answers.0.fetch_add(1, Ordering::SeqCst).wrapping_add(1);
        if counted >= l.expected.load(Ordering::SeqCst) {
            wake(&l.answers.0, 1)?;
        }
        Ok(())
    }

    /// The answers counted since the last [`ClockSegment::publish`] and the robots it expected
    /// to answer (the count has to reach them before it wakes the world).
    pub fn answers(&self) -> (u32, u32) {
        let l = self.layout();
        let counted = l.answers.0.load(Ordering::SeqCst);
        (counted, l.expected.load(Ordering::SeqCst))
    }

    /// World: waits at most `timeout` for the count of answers to differ from `seen` (a value
    /// [`ClockSegment::answers`] returned) once it has reached the robots expected.
    pub fn wait_answers(&self, seen: u32, timeout: Duration) -> Result<Waited, ClockError> {
        wait(&self.layout().answers.0, seen, timeout)
    }

    /// Agent: says that its ports are ready, once, and wakes the world.
    pub fn join(&self) -> Result<(), ClockError> {
        let joined = &self.layout().joined.0;
        joined.fetch_add(1, Ordering::SeqCst);
        wake(joined, 1)
    }

    /// How many times agents joined: a caller that finds too few robots connected after reading
    /// it waits with [`ClockSegment::wait_joined`].
    pub fn joined(&self) -> u32 {
        self.layout().joined.0.load(Ordering::SeqCst)
    }

    /// World: waits at most `timeout` for another robot to join after `seen` joins.
    pub fn wait_joined(&self, seen: u32, timeout: Duration) -> Result<Waited, ClockError> {
        wait(&self.layout().joined.0, seen, timeout)
    }
}

impl Drop for ClockSegment {
    fn drop(&mut self) {
        // SAFETY: unmapping our own mapping of SEGMENT_LEN bytes; nothing refers to it after.
        unsafe { libc::munmap(self.layout.as_ptr().cast(), SEGMENT_LEN) };
    }
}

/// `FUTEX_WAIT` on `word` while it holds `seen`, for at most `timeout`. The segment is shared
/// between processes, so the futex is not a private one.
fn wait(word: &AtomicU32, seen: u32, timeout: Duration) -> Result<Waited, ClockError> {
    let timeout = libc::timespec {
        tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: `word` is a valid, aligned u32 in a shared mapping; the timeout is a valid
    // relative timespec; the remaining arguments are unused by FUTEX_WAIT.
    let r = unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            seen,
            &timeout as *const libc::timespec,
            std::ptr::null::<u32>(),
            0u32,
        )
    };
    if r == 0 {
        return Ok(Waited::Woken);
    }
    let error = io::Error::last_os_error();
    match error.raw_os_error() {
        Some(libc::EAGAIN) => Ok(Waited::Woken),
        Some(libc::ETIMEDOUT) => Ok(Waited::TimedOut),
        Some(libc::EINTR) => Ok(Waited::Interrupted),
        _ => Err(ClockError::System {
            call: "futex(FUTEX_WAIT)",
            reason: error.to_string(),
        }),
    }
}

/// `FUTEX_WAKE` of at most `waiters` processes waiting on `word`.
fn wake(word: &AtomicU32, waiters: i32) -> Result<(), ClockError> {
    // SAFETY: `word` is a valid, aligned u32 in a shared mapping; the remaining arguments are
    // unused by FUTEX_WAKE.
    let r = unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            waiters,
            std::ptr::null::<libc::timespec>(),
            std::ptr::null::<u32>(),
            0u32,
        )
    };
    if r < 0 {
        return Err(ClockError::system("futex(FUTEX_WAKE)"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::*;

    #[test]
    fn a_published_tick_wakes_every_waiting_agent_and_the_last_answer_wakes_the_world() {
        const AGENTS: usize = 4;
        let fd = create_segment("unit", AGENTS).unwrap();
        let world = ClockSegment::map(fd.as_fd(), AGENTS).unwrap();
        let seen = world.tick();
        std::thread::scope(|s| {
            for _ in 0..AGENTS {
                // Each agent its own mapping, as in its own process.
                let agent = ClockSegment::map(fd.as_fd(), AGENTS).unwrap();
                s.spawn(move || {
                    let mut waits = 0;
                    while agent.tick() == seen {
                        waits += 1;
                        assert!(waits < 100, "no tick after 100 waits");
                        agent.wait_tick(seen, Duration::from_secs(1)).unwrap();
                    }
                    agent.count_answer().unwrap();
                });
            }
            world.publish(AGENTS).unwrap();
            let deadline = Instant::now() + Duration::from_secs(10);
            loop {
                let (counted, expected) = world.answers();
                if counted >= expected {
                    assert_eq!(counted, AGENTS as u32);
                    break;
                }
                assert!(Instant::now() < deadline, "{counted} answers counted");
                world.wait_answers(counted, Duration::from_secs(1)).unwrap();
            }
        });
    }

    #[test]
    fn a_wait_on_an_unchanged_word_ends_at_its_timeout() {
        let fd = create_segment("unit", 1).unwrap();
        let segment = ClockSegment::map(fd.as_fd(), 1).unwrap();
        let timeout = Duration::from_millis(30);
        let before = Instant::now();
        let waited = segment.wait_tick(segment.tick(), timeout).unwrap();
        assert_eq!(waited, Waited::TimedOut);
        assert!(before.elapsed() >= timeout);
        // A word that has moved on returns at once.
        assert_eq!(
            segment
                .wait_tick(segment.tick().wrapping_add(1), timeout)
                .unwrap(),
            Waited::Woken
        );
    }

    #[test]
    fn a_segment_of_another_size_or_run_is_refused() {
        let fd = create_segment("unit", 3).unwrap();
        let err = ClockSegment::map(fd.as_fd(), 4).err().unwrap();
        assert!(err.to_string().contains("made for 3 robots"), "{err}");
        let file = std::fs::File::open("/proc/self/exe").unwrap();
        let err = ClockSegment::map(file.as_fd(), 3).err().unwrap();
        assert!(matches!(err, ClockError::NotASegment { .. }), "{err}");
        // The seals keep every process from resizing it under the others.
        // SAFETY: resizing a descriptor of this test.
        assert_ne!(unsafe { libc::ftruncate(fd.as_raw_fd(), 0) }, 0);
    }
}
