//! The process runtime: one `corral-world` process and one `corral-agent` process per robot,
//! talking only through iceoryx2 inside the run's own namespace.
//!
//! The launcher creates the run's clock segment (a memfd, [`broker_free_net::broadcast`]) and
//! spawns every child before it touches iceoryx2 (no descriptor but the segment's can leak into
//! a child), puts the world and the agents in process groups of their own, and asks the kernel to
//! end them when the launcher dies (`PR_SET_PDEATHSIG`: agents are killed, the world is told
//! to clean up). It carries out the scenario's faults with SIGKILL when the world asks, reaps
//! every child (their peak RSS comes from `wait4`), and removes the run's shared memory.

mod child;
mod interrupt;
mod pids;
mod supervise;

use std::collections::BTreeSet;
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use broker_free_net::broadcast::create_segment;
use broker_free_net::iceoryx::RunNamespace;
use corral_world::plan::ZenohPlan;
use corral_world::plan::{Clock, WorldPlan};
use corral_world::process::ProcessReport;
use serde::Serialize;

pub(crate) use child::{on_interrupt_signals, spawn};
use supervise::{Launch, Supervisor};

use crate::fleet::ids::format_ids;
use crate::fleet::manifest::Manifest;
use crate::fleet::{self, ZenohSetup};
use crate::progress;
use crate::scenario::RunPlan;

/// How the processes of a run ended.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ProcessCounts {
    /// Children started: the world and every agent.
    pub spawned: usize,
    /// Children that exited with status 0.
    pub exited_clean: usize,
    /// Children ended by SIGKILL (faults, or a child that ignored SIGTERM at shutdown).
    pub killed: usize,
    /// Every child that did not exit with status 0, with how it ended: empty in a clean run.
    pub not_clean: Vec<ChildEnding>,
}

/// How a child that did not exit cleanly ended.
#[derive(Clone, Debug, Serialize)]
pub struct ChildEnding {
    /// Which process: `world`, `robot 5`, `extra program 0`.
    pub process: String,
    /// Its pid.
    pub pid: i32,
    /// How it ended: `exit code 3`, `signal 9 (SIGKILL)`, `not reaped`, and why the launcher
    /// signalled it where it did (`killed for the scenario's fault`, `terminated at shutdown,
    /// still running 2 s after the world ended`, …).
    pub ending: String,
}

/// What the launcher measured about the processes of a run.
#[derive(Clone, Debug, Serialize)]
pub struct ProcessStats {
    /// How the children ended.
    pub processes: ProcessCounts,
    /// Peak resident set of each robot's process (KiB), by robot id.
    pub agent_peak_rss_kib: Vec<u64>,
    /// Proportional set of each robot's process as it ended (KiB), by robot id; none for a
    /// robot whose process did not end cleanly.
    pub agent_pss_kib: Vec<Option<u64>>,
    /// Peak resident set of the world process (KiB).
    pub world_peak_rss_kib: u64,
    /// Proportional set of the world process at the end of the run (KiB).
    pub world_pss_kib: Option<u64>,
    /// Wall time from the first spawn until every agent was connected (s).
    pub startup_s: f64,
    /// Wall time from the world's end of the run until every child was reaped (s).
    pub shutdown_s: f64,
}

/// What carries a process run's messages.
#[derive(Clone, Debug, PartialEq)]
pub enum Wire {
    /// iceoryx2 shared memory, woken through the run's clock segment: one host.
    Iceoryx2,
    /// Zenoh peers over TCP or TLS, laid out as the set-up says (loopback by default).
    Zenoh(ZenohSetup),
}

impl Wire {
    /// The name summaries and tables give it.
    pub fn name(&self) -> &'static str {
        match self {
            Wire::Iceoryx2 => "iceoryx2",
            Wire::Zenoh(_) => "zenoh",
        }
    }
}

/// Options of a process run.
#[derive(Clone, Debug)]
pub struct ProcessOptions {
    /// What carries the messages.
    pub wire: Wire,
    /// The clock.
    pub clock: Clock,
    /// Lockstep deadline per tick (ms); on the realtime clock, the silence after which the
    /// world checks that a robot's process is still there.
    pub deadline_ms: u64,
    /// Serve the run live (Foxglove WebSocket) on this address.
    pub live: Option<std::net::SocketAddr>,
    /// Lockstep: simulated seconds per wall second to hold the run to.
    pub pace: Option<f64>,
}

/// Replaces robot `robot`'s process with another program (misbehaving peers in tests, the idle
/// agents of `corral bench`).
#[derive(Clone, Debug)]
pub struct AgentOverride {
    /// The robot.
    pub robot: u32,
    /// The program run instead of `corral-agent`, with the same arguments and input.
    pub program: PathBuf,
}

/// Programs that take a robot's place or join the run beside the robots (misbehaving peers in
/// tests, the idle agents of `corral bench`).
#[derive(Clone, Debug, Default)]
pub struct Intruders {
    /// Robots whose process is another program.
    pub overrides: Vec<AgentOverride>,
    /// Extra programs started with the arguments `RUN ROBOTS LEADER_SLOTS TARGETS`, ended
    /// with the agents.
    pub extra: Vec<PathBuf>,
}

/// A directory of the binaries: the one `corral` itself was started from.
pub(crate) fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the corral binary")?;
    let path = exe
        .parent()
        .map(|d| d.join(name))
        .context("corral has no directory")?;
    if !path.exists() {
        bail!(
            "{} not found next to corral (build the workspace's binaries)",
            path.display()
        );
    }
    Ok(path)
}

/// Raises the open-file limit to its hard maximum: every iceoryx2 connection costs descriptors.
fn raise_open_file_limit() {
    // SAFETY: getrlimit/setrlimit with a valid struct.
    unsafe {
        let mut lim: libc::rlimit = std::mem::zeroed();
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 {
            lim.rlim_cur = lim.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
    }
}

/// Whether the launcher that named `run` (see [`unique_run_name`]) is still running: a run
/// being started or cleaned up by a live launcher is not stale.
fn launcher_alive(run: &str) -> bool {
    let pid = run
        .strip_prefix('r')
        .and_then(|r| r.split('-').next())
        .and_then(|h| u32::from_str_radix(h, 16).ok());
    pid.is_some_and(|pid| Path::new(&format!("/proc/{pid}")).exists())
}

/// A run name that no other run on this machine has: `r<launcher pid, hex>-<ns, hex>`.
pub(crate) fn unique_run_name() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("r{:x}-{:x}", std::process::id(), nanos)
}

/// Runs `plan` through processes; writes trace.csv and world_report.json into `out`.
pub fn run_processes(
    plan: &RunPlan,
    out: &Path,
    options: &ProcessOptions,
    intruders: &Intruders,
) -> anyhow::Result<(ProcessReport, ProcessStats)> {
    let no_one = BTreeSet::new();
    let remote = match &options.wire {
        Wire::Zenoh(setup) => {
            check_remote(plan, &setup.remote)?;
            &setup.remote
        }
        Wire::Iceoryx2 => &no_one,
    };
    let world_bin = sibling("corral-world")?;
    let agent_bin = sibling(match options.wire {
        Wire::Iceoryx2 => "corral-agent",
        Wire::Zenoh(_) => "corral-zenoh-agent",
    })?;
    for stale in RunNamespace::remove_stale_runs(launcher_alive) {
        eprintln!("corral: removed the files left by crashed run {stale}");
    }
    raise_open_file_limit();
    let run = unique_run_name();
    let ns = RunNamespace::new(&run)?;
    // Held until every child is reaped (restarted robots inherit it too); it goes with the last
    // process of the run that holds it, however the run ends.
    let clock = match options.wire {
        Wire::Iceoryx2 => {
            Some(create_segment(&run, plan.bodies.len()).context("creating the run's clock")?)
        }
        Wire::Zenoh(_) => None,
    };
    let (zenoh, robots_session) = match &options.wire {
        Wire::Iceoryx2 => (None, None),
        Wire::Zenoh(setup) => {
            let (world, robots) = fleet::sessions(setup)?;
            let manifest = serde_json::to_string(&Manifest::of(plan, remote)?)?;
            if !remote.is_empty() {
                eprintln!(
                    "corral: waiting up to {:.0} s for robots {} to join: on their host, corral node {} --connect {} --robots {} --seed {}",
                    setup.join_timeout_s,
                    format_ids(remote),
                    plan.name,
                    world.listen[0],
                    format_ids(remote),
                    plan.seed
                );
            }
            let plan = ZenohPlan {
                session: world,
                manifest,
            };
            (Some(plan), Some(serde_json::to_string(&robots)?))
        }
    };
    let join_timeout = match &options.wire {
        Wire::Zenoh(setup) if !remote.is_empty() => setup.join_timeout_s,
        _ => 0.0,
    };
    let world_plan = WorldPlan {
        run: run.clone(),
        world: plan.scenario.world.clone(),
        bodies: plan.bodies.clone(),
        ticks: plan.ticks,
        trace_every: plan.scenario.run.trace_every,
        clock: options.clock,
        deadline_ms: options.deadline_ms,
        connect_timeout_s: (30.0 + plan.bodies.len() as f64 * 0.05).max(join_timeout),
        faults: plan.faults.clone(),
        phases: Some(plan.phases.clone()),
        team_errors: plan.team_errors.clone(),
        starts: plan.starts.clone(),
        progress_every: progress::report_every(plan.ticks),
        out_dir: out.to_path_buf(),
        live: options.live,
        pace: options.pace,
        zenoh,
    };
    let plan_path = out.join("world_plan.json");
    std::fs::write(&plan_path, serde_json::to_string(&world_plan)?)
        .context("writing world_plan.json")?;
    let outcome = supervise(Launch {
        plan,
        world_plan: &world_plan,
        plan_path: &plan_path,
        world_bin: &world_bin,
        agent_bin: &agent_bin,
        intruders,
        clock: clock.as_ref().map(|c| c.as_fd()),
        zenoh: robots_session.as_deref(),
        remote,
    });
    // Every child has been reaped: what is left is garbage, deleted as plain files (iceoryx2's
    // dead-node cleanup could wait forever on a file a killed child was still creating).
    ns.remove_leftovers()
        .context("removing the run's shared memory")?;
    outcome
}

/// Refuses remote robots that are not in the run, or that a scenario's fault or start names:
/// the launcher carries those out on processes of its own host only.
fn check_remote(plan: &RunPlan, remote: &BTreeSet<u32>) -> anyhow::Result<()> {
    fleet::ids::check_in_run(remote, plan.agents.len()).map_err(anyhow::Error::msg)?;
    let faulted = plan.faults.iter().map(|f| f.robot);
    let started = plan.starts.iter().map(|s| s.robot);
    if let Some(id) = faulted.chain(started).find(|id| remote.contains(id)) {
        bail!(
            "robot {id} is remote (--remote) and the scenario kills or starts it: faults and starts are carried out on the world's host only"
        );
    }
    Ok(())
}

/// Supervises the run `launch` describes, step by step, to its end.
fn supervise(launch: Launch<'_>) -> anyhow::Result<(ProcessReport, ProcessStats)> {
    let (mut run, pipes) = Supervisor::launch(launch)?;
    run.serve(pipes)?;
    let shutdown_s = run.shut_down();
    run.report(shutdown_s)
}
