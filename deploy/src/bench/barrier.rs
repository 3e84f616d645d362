//! The `barrier` rows: the bare iceoryx2 lockstep barrier with one process per peer, the floor
//! under a lockstep tick through processes.

use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::Context;
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::barrier::barrier_world;

use super::BenchRow;
use crate::processes::{spawn, unique_run_name};

/// The peer processes of a barrier run, in one process group; killed if still running when
/// dropped.
struct BarrierPeers {
    children: Vec<std::process::Child>,
    group: i32,
}

impl BarrierPeers {
    /// Starts `n` peers of barrier run `run` (`corral barrier-peer`), before this process
    /// touches the run's iceoryx2 files. The peers run this very binary (`/proc/self/exe`),
    /// even if its file was replaced by a rebuild since it started.
    fn start(run: &str, n: usize) -> anyhow::Result<Self> {
        let exe = Path::new("/proc/self/exe");
        let mut peers = BarrierPeers {
            children: Vec::with_capacity(n),
            group: 0,
        };
        for id in 0..n {
            let mut cmd = Command::new(exe);
            cmd.args(["barrier-peer", run, &id.to_string(), &n.to_string()])
                .stdin(Stdio::null())
                .stdout(Stdio::null());
            let (child, pid) = spawn(cmd, peers.group, libc::SIGKILL)?;
            if peers.group == 0 {
                peers.group = pid;
            }
            peers.children.push(child);
        }
        Ok(peers)
    }

    /// Waits for every peer to exit (they do on the world's stop beat); fails if one failed.
    fn join(mut self) -> anyhow::Result<()> {
        let mut failed = 0;
        for mut child in std::mem::take(&mut self.children) {
            if !child
                .wait()
                .context("waiting for a barrier peer")?
                .success()
            {
                failed += 1;
            }
        }
        anyhow::ensure!(failed == 0, "{failed} barrier peers failed");
        Ok(())
    }
}

impl Drop for BarrierPeers {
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
/// run's shared memory.
pub fn barrier_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let run = unique_run_name();
    let peers = BarrierPeers::start(&run, n)?;
    let ns = RunNamespace::new(&run)?;
    let stats = barrier_world(&ns, n, ticks);
    let joined = match stats {
        Ok(_) => peers.join(),
        Err(_) => {
            drop(peers);
            Ok(())
        }
    };
    ns.remove_leftovers()
        .context("removing the barrier's shared memory")?;
    let stats = stats?;
    joined?;
    Ok(BenchRow {
        kind: "barrier".into(),
        n,
        ticks_per_s: Some(stats.ticks_per_s),
        robot_steps_per_s: Some(n as f64 * stats.ticks_per_s),
        wall_s: Some(ticks as f64 / stats.ticks_per_s),
        ticks: Some(ticks),
        startup_s: Some(stats.startup_s),
        ..BenchRow::default()
    })
}
