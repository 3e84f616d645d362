//! The world as its own process: robots answer over iceoryx2 and are woken through the run's
//! clock segment (inherited from the launcher, see [`broker_free_net::broadcast`]), faults are
//! carried out by the launcher, and the run's report is written for the launcher to summarize.
//!
//! The fault protocol runs over the world's standard streams: before publishing a tick at which
//! a robot must die, the world writes `kill <id>` to stdout and waits for `killed <id>` on stdin,
//! so the kill lands between two ticks whatever the machine's timing.

use std::fs::File;
use std::io::{BufRead, BufWriter, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use broker_free_net::broadcast::{ClockError, ClockSegment};
use broker_free_net::iceoryx::clock::{TickHeader, WorldPorts};
use broker_free_net::iceoryx::namespace::agent_node_name;
use broker_free_net::iceoryx::{IceoryxError, RunNamespace};
use broker_free_net::localization::Localization;
use broker_free_net::memory::MemoryReport;
use broker_free_net::message::ControlMsg;

use crate::events::Event;
use crate::pacing::{RealtimePacing, RealtimeTiming};
use crate::plan::{Clock, WorldPlan};
use crate::simulation::{Robots, Simulation, WorldReport};

/// Set by SIGTERM (the launcher died or asks the run to end).
static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_terminate(_: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Why the world process failed.
#[derive(Debug, thiserror::Error)]
pub enum WorldProcessError {
    /// iceoryx2 failed.
    #[error(transparent)]
    Iceoryx(#[from] IceoryxError),
    /// The run's clock segment is missing or not the run's.
    #[error(transparent)]
    Clock(#[from] ClockError),
    /// A file or the launcher's pipe failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The obstacles or settings are invalid.
    #[error("{0}")]
    Config(String),
    /// The launcher did not confirm a kill or a start.
    #[error("the launcher did not confirm killing or starting robot {0}")]
    FaultNotConfirmed(u32),
    /// The run was ended by SIGTERM.
    #[error("terminated")]
    Terminated,
}

/// The robots as the world process sees them: iceoryx2 ports.
struct RemoteRobots {
    ports: WorldPorts,
    deadline: Duration,
    /// The wall-clock schedule on the realtime clock; `None` in lockstep.
    pacing: Option<RealtimePacing>,
    awaited: Vec<bool>,
    late_before: Vec<bool>,
    late_events: Vec<Event>,
    dt: f64,
    /// To ask whether a late robot's process is still there.
    ns: RunNamespace,
    /// Robots found late whose process has ended on its own (not a scenario's fault).
    crashed: Vec<usize>,
}

impl Robots for RemoteRobots {
    type Error = WorldProcessError;

    fn answer(
        &mut self,
        loc: &Localization,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<(), WorldProcessError> {
        if TERMINATE.load(Ordering::SeqCst) {
            return Err(WorldProcessError::Terminated);
        }
        self.ports.publish_tick(loc, 0)?;
        match &mut self.pacing {
            None => {
                for (a, stopped) in self.awaited.iter_mut().zip(&loc.stopped) {
                    *a = !stopped;
                }
                let collected = self.ports.collect(
                    loc.tick,
                    &self.awaited,
                    Instant::now() + self.deadline,
                    answers,
                )?;
                if !collected.late.is_empty() {
                    // A robot whose process ended on its own answers no tick again: it
                    // becomes a stopped body instead of costing the deadline every tick.
                    let alive = self.ns.alive_node_names();
                    for &id in &collected.late {
                        if !alive.contains(&agent_node_name(id)) {
                            self.crashed.push(id as usize);
                        }
                    }
                }
                for id in collected.late {
                    let id = id as usize;
                    if !self.late_before[id] {
                        self.late_before[id] = true;
                        let t = loc.tick as f64 * self.dt;
                        let e = Event::new(t, "deadline_missed", Some(id as u32))
                            .with_detail("no answer within the tick deadline: held still");
                        self.late_events.push(e);
                    }
                }
            }
            Some(pacing) => {
                pacing.published(Instant::now());
                pacing.wait_for_next();
                self.ports.collect_available(answers)?;
                for (a, stopped) in answers.iter_mut().zip(&loc.stopped) {
                    if *stopped {
                        *a = None;
                    }
                }
                pacing.count_answers(loc, answers);
            }
        }
        Ok(())
    }
}

/// The launcher's next line; its end (the launcher is gone) is an `UnexpectedEof` error.
fn launcher_reply(input: &mut impl BufRead) -> std::io::Result<String> {
    let mut line = String::new();
    if input.read_line(&mut line)? == 0 {
        return Err(std::io::ErrorKind::UnexpectedEof.into());
    }
    Ok(line)
}

/// Whether `outcome` says the launcher is gone: SIGTERM (its death signal) or its pipe closed,
/// which the world can see a moment before the signal arrives.
fn launcher_gone(outcome: &Result<(), WorldProcessError>) -> bool {
    TERMINATE.load(Ordering::SeqCst)
        || matches!(outcome, Err(WorldProcessError::Io(e))
            if matches!(e.kind(), std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::UnexpectedEof))
}

/// Writes `line` to the launcher (standard output).
fn tell_launcher(line: &str) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    out.flush()
}

/// Sends `request` to the launcher and returns its reply, trimmed.
fn ask_launcher(request: &str, input: &mut impl BufRead) -> std::io::Result<String> {
    tell_launcher(request)?;
    Ok(launcher_reply(input)?.trim().to_string())
}

/// Asks the launcher to kill `robot` and waits for its confirmation.
fn carry_out_kill(robot: u32, input: &mut impl BufRead) -> Result<(), WorldProcessError> {
    if ask_launcher(&format!("kill {robot}"), input)? == format!("killed {robot}") {
        Ok(())
    } else {
        Err(WorldProcessError::FaultNotConfirmed(robot))
    }
}

/// Asks the launcher to start `robot`'s process and waits until it is ready to hear the next
/// tick (`started N`) or could not be started (`failed N`). Returns whether it started.
fn carry_out_start(robot: u32, input: &mut impl BufRead) -> Result<bool, WorldProcessError> {
    match ask_launcher(&format!("start {robot}"), input)?.as_str() {
        l if l == format!("started {robot}") => Ok(true),
        l if l == format!("failed {robot}") => Ok(false),
        _ => Err(WorldProcessError::FaultNotConfirmed(robot)),
    }
}

/// Waits (bounded) until no other node of the run is alive, then deletes every file the run
/// left. Plain deletion, not iceoryx2's dead-node cleanup: an agent killed while it was creating
/// a connection leaves a half-made file that the cleanup would wait for forever.
fn clean_up(ns: &RunNamespace) {
    let give_up = Instant::now() + Duration::from_secs(5);
    while ns.alive_nodes() > 0 && Instant::now() < give_up {
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = ns.remove_leftovers();
}

/// Runs the world of `plan` to its end and writes `world_report.json`.
pub fn run(plan: &WorldPlan) -> Result<(), WorldProcessError> {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGTERM,
            on_terminate as *const () as libc::sighandler_t,
        );
    }
    let ns = RunNamespace::new(&plan.run)?;
    let outcome = run_in(&ns, plan);
    // A SIGTERM also interrupts iceoryx2's waits, which then fail: either way the run is over
    // and its launcher gone, so the world removes what the run left.
    if launcher_gone(&outcome) {
        clean_up(&ns);
        return Err(WorldProcessError::Terminated);
    }
    outcome
}

fn run_in(ns: &RunNamespace, plan: &WorldPlan) -> Result<(), WorldProcessError> {
    let robots = plan.bodies.len();
    let clock = ClockSegment::inherited(robots)?;
    let node = ns.node("world")?;
    let mut ports = WorldPorts::new(&node, ns, robots, clock)?;
    let present = plan.bodies.iter().filter(|b| !b.joins_later).count();
    let connected = ports.wait_for_agents(
        present,
        Duration::from_secs_f64(plan.connect_timeout_s),
        || TERMINATE.load(Ordering::SeqCst),
    )?;
    tell_launcher("connected")?;
    let obstacles = plan
        .world
        .validate()
        .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    let trace = BufWriter::new(File::create(plan.out_dir.join("trace.csv"))?);
    let mut sim = Simulation::new(
        &plan.world,
        obstacles,
        &plan.bodies,
        trace,
        plan.trace_every,
    )?;
    sim.record_to(&plan.out_dir.join("run.mcap"), &plan.world)
        .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    if let Some(settings) = &plan.phases {
        sim.watch_phases(settings.clone());
    }
    let mut remote = RemoteRobots {
        ports,
        deadline: Duration::from_millis(plan.deadline_ms),
        pacing: (plan.clock == Clock::Realtime)
            .then(|| RealtimePacing::new(Duration::from_secs_f64(plan.world.dt))),
        awaited: vec![true; robots],
        late_before: vec![false; robots],
        late_events: Vec::new(),
        dt: plan.world.dt,
        ns: ns.clone(),
        crashed: Vec::new(),
    };
    let mut stdin = std::io::stdin().lock();
    let started = Instant::now();
    let mut faults = plan.faults.iter().peekable();
    let mut starts = plan.starts.iter().peekable();
    for tick in 0..plan.ticks {
        while let Some(f) = faults.next_if(|f| f.tick <= tick) {
            carry_out_kill(f.robot, &mut stdin)?;
            sim.stop(f.robot as usize, "kill");
        }
        while let Some(s) = starts.next_if(|s| s.tick <= tick) {
            let id = s.robot as usize;
            if carry_out_start(s.robot, &mut stdin)? {
                sim.start(id, s.entry(&plan.bodies), s.kind());
            } else {
                let t = tick as f64 * plan.world.dt;
                let e = Event::new(t, "start_failed", Some(s.robot)).with_detail(format!(
                    "the launcher could not start robot {id}'s {}",
                    s.kind()
                ));
                sim.push_event(e);
            }
        }
        sim.step(&mut remote).map_err(|e| match e {
            crate::simulation::StepError::Robots(e) => e,
            crate::simulation::StepError::Trace(e) => WorldProcessError::Io(e),
            crate::simulation::StepError::Record(e) => WorldProcessError::Config(e.to_string()),
        })?;
        for id in remote.crashed.drain(..) {
            sim.stop(id, "crashed");
        }
        if tick.is_multiple_of(plan.progress_every.max(1)) {
            tell_launcher(&format!("tick {tick}"))?;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    remote
        .ports
        .publish_tick(sim.localization(), TickHeader::FLAG_STOP)?;
    for e in remote.late_events.drain(..) {
        sim.push_event(e);
    }
    let report = ProcessReport {
        world: sim.report(),
        wall_time_s: wall,
        connect_s: connected.as_secs_f64(),
        memory: MemoryReport::own(),
        realtime: remote.pacing.as_ref().map(RealtimePacing::timing),
    };
    sim.finish()
        .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    let path = plan.out_dir.join("world_report.json");
    let text =
        serde_json::to_string(&report).map_err(|e| WorldProcessError::Config(e.to_string()))?;
    std::fs::write(path, text)?;
    Ok(())
}

/// What the world process writes for the launcher: the world's report and the process timings.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct ProcessReport {
    /// The run's measurements.
    pub world: WorldReport,
    /// Wall time of the tick loop (s).
    pub wall_time_s: f64,
    /// Wall time until every agent was connected (s).
    pub connect_s: f64,
    /// The world process's own peak resident set and its proportional set at the end of the
    /// run, if `/proc` has them.
    pub memory: Option<MemoryReport>,
    /// How closely a run on the realtime clock kept to the wall clock (`None` in lockstep).
    pub realtime: Option<RealtimeTiming>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_closed_launcher_pipe_counts_as_the_launcher_gone() {
        // The launcher's end closes before its death signal arrives: EOF on its replies and
        // EPIPE on our lines must both lead to clean-up, without waiting for SIGTERM.
        let eof = launcher_reply(&mut std::io::empty()).map(|_| ());
        assert!(launcher_gone(&eof.map_err(WorldProcessError::Io)));
        let broken = Err(WorldProcessError::Io(std::io::ErrorKind::BrokenPipe.into()));
        assert!(launcher_gone(&broken));
        assert!(!launcher_gone(&Err(WorldProcessError::FaultNotConfirmed(
            3
        ))));
        assert!(!launcher_gone(&Ok(())));
        let reply = launcher_reply(&mut "killed 3\n".as_bytes()).unwrap();
        assert_eq!(reply.trim(), "killed 3");
    }
}
