//! The supervision of a run through processes, in named steps: [`Supervisor::launch`] starts
//! the world and the agents, [`Supervisor::serve`] answers the world's requests until it ends
//! the run, [`Supervisor::shut_down`] reaps every child and [`Supervisor::report`] gathers
//! what the world and the children reported.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Write};
use std::os::fd::BorrowedFd;
use std::path::Path;
use std::process::{ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use broker_free_net::memory::MemoryReport;
use corral_world::plan::WorldPlan;
use corral_world::process::ProcessReport;

use super::child::{Child, Ending, Signalled, shut_down, spawn};
use super::interrupt::{AGENTS_GROUP, PipeEnd, WORLD_PID, allow_for_clean_up, on_interrupt};
use super::pids::{PidFile, RunState};
use super::{ChildEnding, Intruders, ProcessCounts, ProcessStats};
use corral_agent::process::robot_arg;
use corral_agent::process::zenoh::ZENOH_VAR;

use crate::progress;
use crate::scenario::RunPlan;

/// What the launcher is given to supervise a run.
#[derive(Clone, Copy)]
pub(super) struct Launch<'a> {
    /// The run's plan.
    pub(super) plan: &'a RunPlan,
    /// The world's part of it, as written to `world_plan.json`.
    pub(super) world_plan: &'a WorldPlan,
    /// `world_plan.json`, the world's one argument.
    pub(super) plan_path: &'a Path,
    /// The `corral-world` binary.
    pub(super) world_bin: &'a Path,
    /// The robots' program: `corral-agent`, or `corral-zenoh-agent` over Zenoh.
    pub(super) agent_bin: &'a Path,
    /// Programs that take a robot's place or join beside the robots.
    pub(super) intruders: &'a Intruders,
    /// The run's clock segment, inherited by the world and every agent (none over Zenoh).
    pub(super) clock: Option<BorrowedFd<'a>>,
    /// Over Zenoh: the robots' session options as [`ZENOH_VAR`] carries them.
    pub(super) zenoh: Option<&'a str>,
    /// Robots that join from other hosts: not started here.
    pub(super) remote: &'a BTreeSet<u32>,
}

/// One line the world writes to the launcher (its standard output).
#[derive(Clone, Debug, PartialEq, Eq)]
enum WorldRequest {
    /// `live URL`: the world serves the run live at URL; no answer.
    Live(String),
    /// `connected`: every present agent is connected, the first tick follows.
    Connected,
    /// `tick K`: how far the run is.
    Tick(u64),
    /// `kill ID`: SIGKILL robot ID's process (a scenario's fault) and answer `killed ID`.
    Kill(usize),
    /// `start ID`: start robot ID's process (a join or a restart) and answer `started ID` once
    /// it is ready, or `failed ID`.
    Start(usize),
    /// `crashed ID`: robot ID's process ended without a fault (the world found its node dead
    /// and stopped its body); no answer.
    Crashed(usize),
}

impl WorldRequest {
    /// The request on `line`, if it is one (other lines are ignored).
    fn parse(line: &str) -> Option<WorldRequest> {
        if line == "connected" {
            return Some(WorldRequest::Connected);
        }
        let (verb, arg) = line.split_once(' ')?;
        match verb {
            "tick" => arg.parse().ok().map(WorldRequest::Tick),
            "kill" => arg.parse().ok().map(WorldRequest::Kill),
            "start" => arg.parse().ok().map(WorldRequest::Start),
            "crashed" => arg.parse().ok().map(WorldRequest::Crashed),
            "live" => Some(WorldRequest::Live(arg.to_string())),
            _ => None,
        }
    }
}

/// The live state of a run through processes: its children and what the launcher measured.
pub(super) struct Supervisor<'a> {
    launch: Launch<'a>,
    launched: Instant,
    world: Child,
    /// Every agent process ever started, in spawn order (a restarted robot has two).
    agents: Vec<Child>,
    /// The extra programs of [`Intruders::extra`].
    extras: Vec<Child>,
    /// The agents' process group: the first agent's pid (0 until it starts).
    group: i32,
    /// Wall time from the first spawn until the world reported every agent connected (s).
    startup_s: Option<f64>,
    /// Processes killed for a scenario's fault.
    killed_by_fault: usize,
    /// `pids.json`, removed when the supervisor is dropped at the end of the run.
    pids: PidFile,
    /// Whether the world has started ticking, as `pids.json` tells.
    state: RunState,
}

/// The world's standard input and output: the launcher's answers and the world's requests.
pub(super) struct WorldPipes {
    to_world: PipeEnd<ChildStdin>,
    from_world: BufReader<PipeEnd<ChildStdout>>,
}

impl<'a> Supervisor<'a> {
    /// Starts the world, installs the interrupt handler, then starts every agent present from
    /// the first tick and every extra program.
    pub(super) fn launch(launch: Launch<'a>) -> anyhow::Result<(Supervisor<'a>, WorldPipes)> {
        let launched = Instant::now();
        let mut world_cmd = Command::new(launch.world_bin);
        world_cmd
            .arg(launch.plan_path)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped());
        let (mut world_child, world_pid) = spawn(world_cmd, 0, libc::SIGTERM, launch.clock)?;
        WORLD_PID.store(world_pid, Ordering::SeqCst);
        allow_for_clean_up(launch.plan.bodies.len());
        super::child::on_interrupt_signals(on_interrupt);
        let pipes = WorldPipes {
            to_world: PipeEnd::to_world(world_child.stdin.take().context("world stdin")?),
            from_world: BufReader::new(PipeEnd::from_world(
                world_child.stdout.take().context("world stdout")?,
            )),
        };
        let mut run = Supervisor {
            launch,
            launched,
            world: Child::new(world_pid, None, None),
            agents: Vec::with_capacity(launch.plan.agents.len()),
            extras: Vec::new(),
            group: 0,
            startup_s: None,
            killed_by_fault: 0,
            pids: PidFile::new(
                &launch.world_plan.out_dir,
                &launch.world_plan.run,
                world_pid,
            ),
            state: RunState::Starting,
        };
        let plan = run.launch.plan;
        for body in 0..plan.agents.len() {
            if !plan.bodies[body].joins_later && !run.launch.remote.contains(&(body as u32)) {
                run.start_agent(body, false)?;
            }
        }
        for program in &run.launch.intruders.extra {
            let mut cmd = Command::new(program);
            let team = &plan.team;
            let args = [team.robots(), team.leaders, team.targets.len()].map(|n| n.to_string());
            cmd.arg(&run.launch.world_plan.run)
                .args(args)
                .stdin(Stdio::null())
                .stdout(Stdio::null());
            // Strangers to the run: they get no clock.
            let (_child, pid) = spawn(cmd, run.group, libc::SIGKILL, None)?;
            run.extras.push(Child::new(pid, None, None));
        }
        run.write_pids()?;
        Ok((run, pipes))
    }

    /// Starts robot `id`'s process and hands it its configuration. With `wait_ready`, waits
    /// for its `ready` line (bounded by the connect timeout) and returns whether it came;
    /// without, returns true at once.
    fn start_agent(&mut self, id: usize, wait_ready: bool) -> anyhow::Result<bool> {
        let launch = &self.launch;
        let config = launch.plan.agents.get(id).context("no such robot")?;
        let program = launch
            .intruders
            .overrides
            .iter()
            .find(|o| o.robot == config.id)
            .map_or(launch.agent_bin, |o| o.program.as_path());
        let mut cmd = Command::new(program);
        cmd.arg(robot_arg(config.id))
            .arg(&launch.world_plan.run)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped());
        if let Some(options) = launch.zenoh {
            cmd.env(ZENOH_VAR, options);
        }
        let (mut child, pid) = spawn(cmd, self.group, libc::SIGKILL, launch.clock)?;
        if self.group == 0 {
            self.group = pid;
            AGENTS_GROUP.store(pid, Ordering::SeqCst);
        }
        let text = serde_json::to_vec(config)?;
        if let Some(mut stdin) = child.stdin.take() {
            // A child that exits before reading its configuration shows up when it is reaped.
            let _ = stdin.write_all(&text);
        }
        let out = child.stdout.take().map(BufReader::new);
        let robot = Some(config.id);
        if !wait_ready {
            // Read when it has ended: a pipe keeps what was written until then.
            self.agents.push(Child::new(pid, robot, out));
            return Ok(true);
        }
        let timeout = Duration::from_secs_f64(launch.world_plan.connect_timeout_s);
        let (ready, report) = wait_ready_line(out, timeout);
        self.agents.push(Child::new(pid, robot, report));
        Ok(ready)
    }

    /// SIGKILLs robot `id`'s running process for `why`, if it has one, and reaps it. Returns
    /// whether it killed one (not one that had just ended by itself).
    fn end_robot(&mut self, id: usize, why: Signalled) -> bool {
        let current = self
            .agents
            .iter_mut()
            .rev()
            .find(|a| a.robot == Some(id as u32) && a.running());
        let Some(a) = current else {
            return false;
        };
        let signalled = a.signal(libc::SIGKILL, why);
        a.reap(true);
        signalled
    }

    /// Rewrites `pids.json` with every running agent's pid.
    fn write_pids(&self) -> anyhow::Result<()> {
        let robots: BTreeMap<u32, i32> = self
            .agents
            .iter()
            .filter(|a| a.running())
            .filter_map(|a| Some((a.robot?, a.pid)))
            .collect();
        self.pids.write(self.state, &robots)
    }

    /// Answers the world's requests until it closes its output (the run is over).
    pub(super) fn serve(&mut self, pipes: WorldPipes) -> anyhow::Result<()> {
        let WorldPipes {
            mut to_world,
            from_world,
        } = pipes;
        let plan = self.launch.plan;
        let dt = plan.scenario.world.dt;
        let bar = progress::run_bar(&plan.name, plan.ticks, dt);
        for line in from_world.lines() {
            let line = line.context("reading the world's requests")?;
            match WorldRequest::parse(&line) {
                Some(WorldRequest::Live(url)) => {
                    bar.suspend(|| {
                        eprintln!(
                            "corral: serving the run live on {url} (Foxglove: Open connection, then Foxglove WebSocket)"
                        )
                    });
                }
                Some(WorldRequest::Connected) => {
                    self.startup_s = Some(self.launched.elapsed().as_secs_f64());
                    self.state = RunState::Running;
                    self.write_pids()?;
                }
                Some(WorldRequest::Tick(tick)) => progress::advance(&bar, tick, dt),
                Some(WorldRequest::Kill(id)) => {
                    if self.end_robot(id, Signalled::Fault) {
                        self.killed_by_fault += 1;
                    }
                    self.write_pids()?;
                    writeln!(to_world, "killed {id}").context("confirming a kill to the world")?;
                    to_world.flush()?;
                }
                Some(WorldRequest::Start(id)) => {
                    let answer = match self.start_agent(id, true) {
                        Ok(true) => "started",
                        Ok(false) | Err(_) => "failed",
                    };
                    self.write_pids()?;
                    writeln!(to_world, "{answer} {id}").context("answering the world")?;
                    to_world.flush()?;
                }
                Some(WorldRequest::Crashed(id)) => {
                    // Its process is gone, or as good as gone: the world stopped its body and
                    // will never wait for it again, so a process it took for dead is ended.
                    self.end_robot(id, Signalled::Crashed);
                    self.write_pids()?;
                }
                None => {}
            }
        }
        bar.finish();
        Ok(())
    }

    /// Reaps the world, lets the agents exit (terminating those that do not), kills the extra
    /// programs. Returns how long it took (s).
    pub(super) fn shut_down(&mut self) -> f64 {
        let ended = Instant::now();
        self.world.reap(true);
        shut_down(&mut self.agents);
        for c in self.extras.iter_mut() {
            c.signal(libc::SIGKILL, Signalled::RunEnded);
        }
        self.extras.iter_mut().for_each(|c| {
            c.reap(true);
        });
        AGENTS_GROUP.store(0, Ordering::SeqCst);
        WORLD_PID.store(0, Ordering::SeqCst);
        ended.elapsed().as_secs_f64()
    }

    /// How the children ended.
    fn counts(&self) -> ProcessCounts {
        let mut counts = ProcessCounts {
            spawned: self.agents.len() + self.extras.len() + 1,
            ..Default::default()
        };
        let agents = self.agents.iter().map(|a| {
            let who = a
                .robot
                .map_or("an agent".to_string(), |r| format!("robot {r}"));
            (who, a)
        });
        let extras =
            (self.extras.iter().enumerate()).map(|(i, c)| (format!("extra program {i}"), c));
        let world = std::iter::once(("world".to_string(), &self.world));
        for (process, c) in agents.chain(extras).chain(world) {
            match c.ending() {
                Ending::Clean => counts.exited_clean += 1,
                Ending::Killed => counts.killed += 1,
                Ending::Other => {}
            }
            if c.ending() != Ending::Clean {
                counts.not_clean.push(ChildEnding {
                    process,
                    pid: c.pid,
                    ending: c.ending_words(),
                });
            }
        }
        debug_assert!(counts.killed >= self.killed_by_fault);
        counts
    }

    /// The world's report (`world_report.json`) and the processes' measurements, after
    /// [`Supervisor::shut_down`] took `shutdown_s`; fails if the world failed.
    pub(super) fn report(
        mut self,
        shutdown_s: f64,
    ) -> anyhow::Result<(ProcessReport, ProcessStats)> {
        let counts = self.counts();
        if self.world.ending() != Ending::Clean {
            bail!("the world process failed (see its message above)");
        }
        let report_path = self.launch.world_plan.out_dir.join("world_report.json");
        let text = std::fs::read_to_string(&report_path)
            .with_context(|| format!("reading {}", report_path.display()))?;
        let report: ProcessReport =
            serde_json::from_str(&text).context("parsing world_report.json")?;
        // Each robot's processes in turn (a robot restarted after a kill has several): the peak
        // of them all, and the proportional set of the one that ended the run.
        let memory: Vec<(u64, Option<u64>)> = (0..self.launch.plan.agents.len() as u32)
            .map(|id| {
                let runs: Vec<MemoryReport> = self
                    .agents
                    .iter_mut()
                    .filter(|a| a.robot == Some(id))
                    .map(Child::memory)
                    .collect();
                let peak = runs.iter().map(|m| m.peak_rss_kib).max().unwrap_or(0);
                (peak, runs.iter().rev().find_map(|m| m.pss_kib))
            })
            .collect();
        let world_memory = report.memory.unwrap_or_else(|| self.world.waited_memory());
        let stats = ProcessStats {
            processes: counts,
            agent_peak_rss_kib: memory.iter().map(|m| m.0).collect(),
            agent_pss_kib: memory.iter().map(|m| m.1).collect(),
            world_peak_rss_kib: world_memory.peak_rss_kib,
            world_pss_kib: world_memory.pss_kib,
            startup_s: self.startup_s.unwrap_or(f64::NAN),
            shutdown_s,
        };
        Ok((report, stats))
    }
}

/// Waits up to `timeout` for an agent's `ready` line on `out`: returns whether it came (EOF if
/// the agent died, nothing if it hangs) and the output to read its memory report from later.
fn wait_ready_line(
    out: Option<BufReader<ChildStdout>>,
    timeout: Duration,
) -> (bool, Option<BufReader<ChildStdout>>) {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let ok = out.map(|mut out| {
            let ready = out.read_line(&mut line).is_ok() && line.trim() == "ready";
            (ready, out)
        });
        let _ = tx.send(ok);
    });
    match rx.recv_timeout(timeout) {
        Ok(Some((ready, out))) => (ready, Some(out)),
        _ => (false, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_worlds_lines_parse_into_requests_and_others_are_ignored() {
        assert_eq!(
            WorldRequest::parse("connected"),
            Some(WorldRequest::Connected)
        );
        assert_eq!(WorldRequest::parse("tick 40"), Some(WorldRequest::Tick(40)));
        assert_eq!(WorldRequest::parse("kill 5"), Some(WorldRequest::Kill(5)));
        assert_eq!(
            WorldRequest::parse("live ws://127.0.0.1:8765"),
            Some(WorldRequest::Live("ws://127.0.0.1:8765".into()))
        );
        assert_eq!(WorldRequest::parse("start 7"), Some(WorldRequest::Start(7)));
        assert_eq!(
            WorldRequest::parse("crashed 5"),
            Some(WorldRequest::Crashed(5))
        );
        for other in [
            "",
            "kill",
            "kill five",
            "kill -1",
            "tick",
            "hello 3",
            "connected 1",
        ] {
            assert_eq!(WorldRequest::parse(other), None, "{other:?}");
        }
    }
}
