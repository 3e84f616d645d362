//! The process runtime: one `corral-world` process and one `corral-agent` process per robot,
//! talking only through iceoryx2 inside the run's own namespace.
//!
//! The launcher creates the run's clock segment (a memfd, [`broker_free_net::broadcast`]) and
//! spawns every child before it touches iceoryx2 (no descriptor but the segment's can leak into
//! a child), puts the world and the agents in process groups of their own, and asks the kernel to
//! end them when the launcher dies (`PR_SET_PDEATHSIG`: agents are killed, the world is told
//! to clean up). It carries out the scenario's faults with SIGKILL when the world asks, reaps
//! every child (their peak RSS comes from `wait4`), and removes the run's shared memory.

use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsFd, AsRawFd, BorrowedFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use broker_free_net::broadcast::{INHERITED_FD_VAR, create_segment};
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::memory::MemoryReport;
use corral_world::plan::{Clock, WorldPlan};
use corral_world::process::ProcessReport;
use serde::Serialize;

use crate::progress;
use crate::scenario::RunPlan;

/// Process group of the agents and pid of the world, for the signal handler.
static AGENTS_GROUP: AtomicI32 = AtomicI32::new(0);
static WORLD_PID: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_interrupt(signal: libc::c_int) {
    let (group, world) = (
        AGENTS_GROUP.load(Ordering::SeqCst),
        WORLD_PID.load(Ordering::SeqCst),
    );
    // SAFETY: kill and _exit are async-signal-safe.
    unsafe {
        if group > 0 {
            libc::kill(-group, libc::SIGKILL);
        }
        if world > 0 {
            libc::kill(world, libc::SIGTERM);
        }
        libc::_exit(128 + signal);
    }
}

/// How the processes of a run ended.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ProcessCounts {
    /// Children started: the world and every agent.
    pub spawned: usize,
    /// Children that exited with status 0.
    pub exited_clean: usize,
    /// Children ended by SIGKILL (faults, or a child that ignored SIGTERM at shutdown).
    pub killed: usize,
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

/// Options of a process run.
#[derive(Clone, Copy, Debug)]
pub struct ProcessOptions {
    /// The clock.
    pub clock: Clock,
    /// Lockstep deadline per tick (ms).
    pub deadline_ms: u64,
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

struct Child {
    pid: i32,
    exited: Option<(i32, u64)>,
    /// The robot an agent process runs (None for the world and extra programs).
    robot: Option<u32>,
    /// An agent's standard output, where it reports its own memory as it ends.
    report: Option<BufReader<std::process::ChildStdout>>,
}

impl Child {
    /// Reaps the child if it has exited (`block`: wait for it). Returns whether it has.
    fn reap(&mut self, block: bool) -> bool {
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

    /// The memory of an exited child: what it reported itself on its standard output, else
    /// [`Child::waited_memory`].
    fn memory(&mut self) -> MemoryReport {
        let reported = self.report.take().and_then(|out| {
            out.lines()
                .map_while(Result::ok)
                .find_map(|l| MemoryReport::parse(&l))
        });
        reported.unwrap_or_else(|| self.waited_memory())
    }

    /// What `wait4` tells of an exited child's memory: its peak resident set (which also counts
    /// the launcher's pages between fork and exec) and no proportional set.
    fn waited_memory(&self) -> MemoryReport {
        MemoryReport {
            peak_rss_kib: self.exited.map_or(0, |e| e.1),
            pss_kib: None,
        }
    }

    fn signal(&self, signal: libc::c_int) {
        if self.exited.is_none() {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(self.pid, signal) };
        }
    }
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
    options: ProcessOptions,
    intruders: &Intruders,
) -> anyhow::Result<(ProcessReport, ProcessStats)> {
    let world_bin = sibling("corral-world")?;
    let agent_bin = sibling("corral-agent")?;
    for stale in RunNamespace::remove_stale_runs(launcher_alive) {
        eprintln!("corral: removed the files left by crashed run {stale}");
    }
    raise_open_file_limit();
    let run = unique_run_name();
    let ns = RunNamespace::new(&run)?;
    // Held until every child is reaped (restarted robots inherit it too); it goes with the last
    // process of the run that holds it, however the run ends.
    let clock = create_segment(&run, plan.bodies.len()).context("creating the run's clock")?;
    let world_plan = WorldPlan {
        run: run.clone(),
        world: plan.scenario.world.clone(),
        bodies: plan.bodies.clone(),
        ticks: plan.ticks,
        trace_every: plan.scenario.run.trace_every,
        clock: options.clock,
        deadline_ms: options.deadline_ms,
        connect_timeout_s: 30.0 + plan.bodies.len() as f64 * 0.05,
        faults: plan.faults.clone(),
        phases: Some(plan.phases.clone()),
        starts: plan.starts.clone(),
        progress_every: progress::report_every(plan.ticks),
        out_dir: out.to_path_buf(),
    };
    let plan_path = out.join("world_plan.json");
    std::fs::write(&plan_path, serde_json::to_string(&world_plan)?)
        .context("writing world_plan.json")?;
    let launched = Instant::now();
    let outcome = supervise(
        plan,
        &world_plan,
        &world_bin,
        &agent_bin,
        &plan_path,
        intruders,
        clock.as_fd(),
        launched,
    );
    // Every child has been reaped: what is left is garbage, deleted as plain files (iceoryx2's
    // dead-node cleanup could wait forever on a file a killed child was still creating).
    ns.remove_leftovers()
        .context("removing the run's shared memory")?;
    outcome
}

#[allow(clippy::too_many_arguments)]
fn supervise(
    plan: &RunPlan,
    world_plan: &WorldPlan,
    world_bin: &Path,
    agent_bin: &Path,
    plan_path: &Path,
    intruders: &Intruders,
    clock: BorrowedFd<'_>,
    launched: Instant,
) -> anyhow::Result<(ProcessReport, ProcessStats)> {
    let mut world_cmd = Command::new(world_bin);
    world_cmd
        .arg(plan_path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped());
    let (mut world_child, world_pid) = spawn(world_cmd, 0, libc::SIGTERM, Some(clock))?;
    WORLD_PID.store(world_pid, Ordering::SeqCst);
    // SAFETY: installing an async-signal-safe handler.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_interrupt as *const () as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGTERM,
            on_interrupt as *const () as libc::sighandler_t,
        );
    }
    let mut world = Child {
        pid: world_pid,
        exited: None,
        robot: None,
        report: None,
    };
    // Every agent process ever started, in spawn order (a restarted robot has two).
    let mut agents: Vec<Child> = Vec::with_capacity(plan.agents.len());
    let group = std::cell::Cell::new(0);
    let mut extras: Vec<Child> = Vec::new();
    let start_agent = |id: usize, wait_ready: bool, agents: &mut Vec<Child>| {
        let config = plan.agents.get(id).context("no such robot")?;
        let program = intruders
            .overrides
            .iter()
            .find(|o| o.robot == config.id)
            .map_or(agent_bin, |o| o.program.as_path());
        let mut cmd = Command::new(program);
        cmd.arg(&world_plan.run)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped());
        let (mut child, pid) = spawn(cmd, group.get(), libc::SIGKILL, Some(clock))?;
        if group.get() == 0 {
            group.set(pid);
            AGENTS_GROUP.store(pid, Ordering::SeqCst);
        }
        let text = serde_json::to_vec(config)?;
        if let Some(mut stdin) = child.stdin.take() {
            // A child that exits before reading its configuration shows up when it is reaped.
            let _ = stdin.write_all(&text);
        }
        let out = child.stdout.take().map(BufReader::new);
        if !wait_ready {
            // Read when it has ended: a pipe keeps what was written until then.
            agents.push(Child {
                pid,
                exited: None,
                robot: Some(config.id),
                report: out,
            });
            return anyhow::Ok(true);
        }
        // Its "ready" line, EOF if it died, or nothing within the connect timeout if it hangs.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let ok = out.map(|mut out| {
                let ready = out.read_line(&mut line).is_ok() && line.trim() == "ready";
                (ready, out)
            });
            let _ = tx.send(ok);
        });
        let timeout = Duration::from_secs_f64(world_plan.connect_timeout_s);
        let (ready, report) = match rx.recv_timeout(timeout) {
            Ok(Some((ready, out))) => (ready, Some(out)),
            _ => (false, None),
        };
        agents.push(Child {
            pid,
            exited: None,
            robot: Some(config.id),
            report,
        });
        anyhow::Ok(ready)
    };
    for body in 0..plan.agents.len() {
        if !plan.bodies[body].joins_later {
            start_agent(body, false, &mut agents)?;
        }
    }
    for program in &intruders.extra {
        let mut cmd = Command::new(program);
        let team = &plan.team;
        let args = [team.robots(), team.leaders, team.targets.len()].map(|n| n.to_string());
        cmd.arg(&world_plan.run)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        // Strangers to the run: they get no clock.
        let (_child, pid) = spawn(cmd, group.get(), libc::SIGKILL, None)?;
        extras.push(Child {
            pid,
            exited: None,
            robot: None,
            report: None,
        });
    }
    let mut to_world = world_child.stdin.take().context("world stdin")?;
    let from_world = BufReader::new(world_child.stdout.take().context("world stdout")?);
    let mut startup_s = None;
    let mut killed_by_fault = 0;
    let dt = plan.scenario.world.dt;
    let bar = progress::run_bar(&plan.name, plan.ticks, dt);
    for line in from_world.lines() {
        let line = line.context("reading the world's requests")?;
        if line == "connected" {
            startup_s = Some(launched.elapsed().as_secs_f64());
        } else if let Some(tick) = line.strip_prefix("tick ").and_then(|s| s.parse().ok()) {
            progress::advance(&bar, tick, dt);
        } else if let Some(id) = line
            .strip_prefix("kill ")
            .and_then(|s| s.parse::<usize>().ok())
        {
            let current = agents
                .iter_mut()
                .rev()
                .find(|a| a.robot == Some(id as u32) && a.exited.is_none());
            if let Some(a) = current {
                a.signal(libc::SIGKILL);
                a.reap(true);
                killed_by_fault += 1;
            }
            writeln!(to_world, "killed {id}").context("confirming a kill to the world")?;
            to_world.flush()?;
        } else if let Some(id) = line
            .strip_prefix("start ")
            .and_then(|s| s.parse::<usize>().ok())
        {
            let answer = match start_agent(id, true, &mut agents) {
                Ok(true) => "started",
                Ok(false) | Err(_) => "failed",
            };
            writeln!(to_world, "{answer} {id}").context("answering the world")?;
            to_world.flush()?;
        }
    }
    bar.finish();
    let ended = Instant::now();
    world.reap(true);
    shut_down(&mut agents);
    extras.iter().for_each(|c| c.signal(libc::SIGKILL));
    extras.iter_mut().for_each(|c| {
        c.reap(true);
    });
    let shutdown_s = ended.elapsed().as_secs_f64();
    AGENTS_GROUP.store(0, Ordering::SeqCst);
    WORLD_PID.store(0, Ordering::SeqCst);
    let mut counts = ProcessCounts {
        spawned: agents.len() + extras.len() + 1,
        ..Default::default()
    };
    for c in agents.iter().chain(&extras).chain(std::iter::once(&world)) {
        match c.exited {
            Some((status, _)) if libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0 => {
                counts.exited_clean += 1
            }
            Some((status, _))
                if libc::WIFSIGNALED(status) && libc::WTERMSIG(status) == libc::SIGKILL =>
            {
                counts.killed += 1
            }
            _ => {}
        }
    }
    debug_assert!(counts.killed >= killed_by_fault);
    let world_status = world.exited.map_or(-1, |(s, _)| s);
    if !(libc::WIFEXITED(world_status) && libc::WEXITSTATUS(world_status) == 0) {
        bail!("the world process failed (see its message above)");
    }
    let report_path = world_plan.out_dir.join("world_report.json");
    let text = std::fs::read_to_string(&report_path)
        .with_context(|| format!("reading {}", report_path.display()))?;
    let report: ProcessReport = serde_json::from_str(&text).context("parsing world_report.json")?;
    // Each robot's processes in turn (a robot restarted after a kill has several): the peak
    // of them all, and the proportional set of the one that ended the run.
    let memory: Vec<(u64, Option<u64>)> = (0..plan.agents.len() as u32)
        .map(|id| {
            let runs: Vec<MemoryReport> = agents
                .iter_mut()
                .filter(|a| a.robot == Some(id))
                .map(Child::memory)
                .collect();
            let peak = runs.iter().map(|m| m.peak_rss_kib).max().unwrap_or(0);
            (peak, runs.iter().rev().find_map(|m| m.pss_kib))
        })
        .collect();
    let world_memory = report.memory.unwrap_or_else(|| world.waited_memory());
    let stats = ProcessStats {
        processes: counts,
        agent_peak_rss_kib: memory.iter().map(|m| m.0).collect(),
        agent_pss_kib: memory.iter().map(|m| m.1).collect(),
        world_peak_rss_kib: world_memory.peak_rss_kib,
        world_pss_kib: world_memory.pss_kib,
        startup_s: startup_s.unwrap_or(f64::NAN),
        shutdown_s,
    };
    Ok((report, stats))
}

/// Waits for the agents to exit after the world's stop; SIGTERM after 2 s, SIGKILL after 1 s more.
fn shut_down(agents: &mut [Child]) {
    let started = Instant::now();
    let mut termed = false;
    loop {
        let remaining = agents
            .iter_mut()
            .map(|a| a.reap(false))
            .filter(|done| !done)
            .count();
        if remaining == 0 {
            return;
        }
        let waited = started.elapsed();
        if waited > Duration::from_secs(3) {
            agents.iter().for_each(|a| a.signal(libc::SIGKILL));
            agents.iter_mut().for_each(|a| {
                a.reap(true);
            });
            return;
        }
        if waited > Duration::from_secs(2) && !termed {
            agents.iter().for_each(|a| a.signal(libc::SIGTERM));
            termed = true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
