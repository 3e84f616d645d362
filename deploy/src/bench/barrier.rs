//! The bare rows: the iceoryx2 lockstep barrier (`barrier`, events one by one) and the broadcast
//! wake-up alone (`floor`, one futex wake per tick), each with one process per peer and no
//! work: the floors under a lockstep tick through processes.

use std::os::fd::{AsFd, BorrowedFd};
use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::Context;
use broker_free_net::broadcast::{ClockSegment, create_segment};
use broker_free_net::floor::floor_world;
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::barrier::barrier_world;

use super::BenchRow;
use super::interrupt::RowInterrupts;
use crate::processes::{spawn, unique_run_name};

/// The peer processes of a barrier or floor run, in one process group; killed if still running
/// when dropped.
struct BenchPeers {
    children: Vec<std::process::Child>,
    group: i32,
}

impl BenchPeers {
    /// Starts `n` peers, peer `id` with the arguments `args(id)` (`barrier-peer …` or
    /// `floor-peer …`) and the run's `clock` segment if it has one, before this process touches
    /// the run's iceoryx2 files, and tells `interrupts` their process group. The peers run this
    /// very binary (`/proc/self/exe`), even if its file was replaced by a rebuild since it
    /// started.
    fn start(
        n: usize,
        args: impl Fn(usize) -> Vec<String>,
        clock: Option<BorrowedFd<'_>>,
        interrupts: &RowInterrupts,
    ) -> anyhow::Result<Self> {
        let exe = Path::new("/proc/self/exe");
        let mut peers = BenchPeers {
            children: Vec::with_capacity(n),
            group: 0,
        };
        for id in 0..n {
            let mut cmd = Command::new(exe);
            cmd.args(args(id))
                .stdin(Stdio::null())
                .stdout(Stdio::null());
            let (child, pid) = spawn(cmd, peers.group, libc::SIGKILL, clock)?;
            if peers.group == 0 {
                peers.group = pid;
                interrupts.peers_in(pid);
            }
            peers.children.push(child);
        }
        Ok(peers)
    }

    /// Waits for every peer to exit (they do at the world's last tick); fails if one failed.
    fn join(mut self) -> anyhow::Result<()> {
        let mut failed = 0;
        for mut child in std::mem::take(&mut self.children) {
            if !child.wait().context("waiting for a bench peer")?.success() {
                failed += 1;
            }
        }
        anyhow::ensure!(failed == 0, "{failed} bench peers failed");
        Ok(())
    }

    /// Ends the run of the world's `outcome`: on success waits for every peer, on failure kills
    /// them; returns the first failure.
    fn end<T>(self, outcome: anyhow::Result<T>) -> anyhow::Result<T> {
        match outcome {
            Ok(stats) => self.join().map(|()| stats),
            Err(e) => {
                drop(self);
                Err(e)
            }
        }
    }
}

impl Drop for BenchPeers {
    fn drop(&mut self) {
        if self.group > 0 && !self.children.is_empty() {
            // SAFETY: signalling our own children's process group.
            unsafe { libc::kill(-self.group, libc::SIGKILL) };
        }
        for child in &mut self.children {
            let _ = child.wait();
        }
    }
}

/// Runs the bare iceoryx2 barrier with `n` peer processes for `ticks` ticks, then removes the
/// run's shared memory (also when interrupted, see [`RowInterrupts`]).
pub fn barrier_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let run = unique_run_name();
    let interrupts = RowInterrupts::take_over(Some(run.clone()))?;
    let args = |id: usize| {
        let args = ["barrier-peer", &run, &id.to_string(), &n.to_string()];
        args.map(String::from).to_vec()
    };
    let peers = BenchPeers::start(n, args, None, &interrupts)?;
    let ns = RunNamespace::new(&run)?;
    let stats = peers.end(barrier_world(&ns, n, ticks).map_err(anyhow::Error::from));
    ns.remove_leftovers()
        .context("removing the barrier's shared memory")?;
    drop(interrupts);
    let stats = stats?;
    Ok(bare_row(
        "barrier",
        n,
        ticks,
        stats.ticks_per_s,
        stats.startup_s,
    ))
}

/// Runs the broadcast wake-up alone ([`floor_world`]) with `n` peer processes for `ticks`
/// ticks: the floor of a lockstep tick through processes on this machine. Interrupted, it stops
/// its peers at once ([`RowInterrupts`]).
pub fn floor_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let interrupts = RowInterrupts::take_over(None)?;
    let clock = create_segment(&unique_run_name(), n).context("creating the floor's clock")?;
    let args = |_| {
        ["floor-peer", &n.to_string(), &ticks.to_string()]
            .map(String::from)
            .to_vec()
    };
    let peers = BenchPeers::start(n, args, Some(clock.as_fd()), &interrupts)?;
    let world = ClockSegment::map(clock.as_fd(), n)?;
    let stats = peers.end(floor_world(&world, n, ticks).map_err(anyhow::Error::from))?;
    drop(interrupts);
    Ok(bare_row(
        "floor",
        n,
        ticks,
        stats.ticks_per_s,
        stats.startup_s,
    ))
}

/// The row of a bare lockstep (`barrier` or `floor`) of `n` peers that ran `ticks` ticks.
fn bare_row(kind: &str, n: usize, ticks: u64, ticks_per_s: f64, startup_s: f64) -> BenchRow {
    BenchRow {
        kind: kind.into(),
        n,
        ticks_per_s: Some(ticks_per_s),
        robot_steps_per_s: Some(n as f64 * ticks_per_s),
        wall_s: Some(ticks as f64 / ticks_per_s),
        ticks: Some(ticks),
        startup_s: Some(startup_s),
        ..BenchRow::default()
    }
}
