//! The world as its own process: robots answer over iceoryx2 and are woken through the run's
//! clock segment (inherited from the launcher, see [`broker_free_net::broadcast`]) or, when the
//! plan says so, over Zenoh ([`broker_free_net::zenoh`]); faults are carried out by the
//! launcher, and the run's report is written for the launcher to summarize.
//!
//! The fault protocol runs over the world's standard streams: before publishing a tick at which
//! a robot must die, the world writes `kill <id>` to stdout and waits for `killed <id>` on stdin,
//! so the kill lands between two ticks whatever the machine's timing. A start (a join or a
//! restart) is asked for the same way (`start <id>`, answered `started <id>` or `failed <id>`).
//!
//! A robot whose process ended without a fault (it crashed, or a user killed it) is found by
//! both clocks on one path: a robot that gave no answer within the deadline (lockstep: this
//! tick's; realtime: for the deadline's worth of ticks) is looked up among the run's live
//! iceoryx2 nodes (Zenoh: ready tokens), and if it is gone its body stops, a `crashed` event is recorded and
//! the world tells the launcher `crashed <id>` (no answer), which reaps it.

use std::fs::File;
use std::io::{BufRead, BufWriter, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use broker_free_net::broadcast::{ClockError, ClockSegment};
use broker_free_net::iceoryx::clock::WorldPorts;
use broker_free_net::iceoryx::{IceoryxError, RunNamespace};
use broker_free_net::localization::Localization;
use broker_free_net::memory::MemoryReport;
use broker_free_net::message::{ControlMsg, RobotId};
use broker_free_net::tick::{TickHeader, WorldEnd};
use broker_free_net::zenoh::clock::ZenohWorld;
use broker_free_net::zenoh::keys::RunKeys;
use broker_free_net::zenoh::{self as wire_zenoh, ZenohError};

use crate::events::Event;
use crate::pacing::{LockstepPace, RealtimePacing, RealtimeTiming};
use crate::plan::{Clock, WorldPlan, ZenohPlan};
use crate::recorder::{LiveReport, LiveView};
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
    /// Zenoh failed.
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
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

/// How the robots' answers are gathered: the clock's own state.
enum Gathering {
    /// Wait for every live robot's answer to this tick, up to a deadline.
    Lockstep {
        deadline: Duration,
        /// Whether each robot is awaited this tick (not stopped).
        awaited: Vec<bool>,
        /// The robots whose next answer is their first since they (re)started; see
        /// [`FirstAnswers`].
        first: FirstAnswers,
        /// Robots that missed a deadline before (one `deadline_missed` event each).
        late_before: Vec<bool>,
        /// The `deadline_missed` events, added to the run's at its end.
        late_events: Vec<Event>,
    },
    /// Tick on the wall clock and take whatever arrived.
    Realtime {
        pacing: RealtimePacing,
        hearing: Hearing,
    },
}

/// On the realtime clock: how long each robot has been silent, to tell one whose process may
/// have ended (the lockstep clock learns that from a missed deadline).
struct Hearing {
    /// Per robot, the newest tick it answered, or the last tick it was stopped at (a robot that
    /// starts or restarts is silent from then).
    heard: Vec<u64>,
    /// A robot silent for more ticks than this is late: the lockstep deadline in ticks.
    late_after: u64,
    /// The first tick at which late robots are looked at again: at most once per
    /// `late_after` ticks, since asking which processes are alive lists every node of the run.
    next_check: u64,
}

impl Hearing {
    /// For `robots` robots, late after `deadline` of silence at `dt` of wall time per tick.
    fn new(robots: usize, deadline: Duration, dt: f64) -> Hearing {
        Hearing {
            heard: vec![0; robots],
            late_after: ((deadline.as_secs_f64() / dt).ceil() as u64).max(1),
            next_check: 0,
        }
    }

    /// Notes this tick's `answers` (indexed by robot) and returns the live robots silent for
    /// longer than `late_after` ticks, ascending, if it is time to look at them (else none).
    fn late(&mut self, loc: &Localization, answers: &[Option<ControlMsg>]) -> Vec<RobotId> {
        for (id, heard) in self.heard.iter_mut().enumerate() {
            if loc.stopped.get(id).copied().unwrap_or(true) {
                *heard = loc.tick;
            } else if let Some(a) = answers.get(id).copied().flatten() {
                *heard = (*heard).max(a.tick);
            }
        }
        if loc.tick < self.next_check {
            return Vec::new();
        }
        let late: Vec<RobotId> = (0..self.heard.len())
            .filter(|&id| {
                let live = !loc.stopped.get(id).copied().unwrap_or(true);
                live && loc.tick.saturating_sub(self.heard[id]) > self.late_after
            })
            .map(|id| id as RobotId)
            .collect();
        if !late.is_empty() {
            self.next_check = loc.tick + self.late_after;
        }
        late
    }
}

/// On the lockstep clock, a robot's first tick since it started costs more than the others:
/// iceoryx2 connects a subscriber to a publisher (and a publisher to its subscribers) at the
/// first receive and send, so that tick opens every connection to the peers the robot hears
/// (in `crowd`, 450 leaders hearing 50 to 90 leaders each, tick 0 took 150 to 270 of them past a
/// 200 ms deadline). A robot held still for it would make the run depend on the machine's speed,
/// so a first answer is waited for up to the connect timeout, in slices of the deadline, and no
/// longer for a robot whose process has ended.
struct FirstAnswers {
    /// Per robot, whether its next awaited answer is its first since it (re)started.
    pending: Vec<bool>,
    /// How long a first answer may take.
    patience: Duration,
    /// The answers of one slice (indexed by robot), and the robots it waits for.
    slice: Vec<Option<ControlMsg>>,
    waiting: Vec<bool>,
}

impl FirstAnswers {
    fn new(robots: usize, patience: Duration) -> Self {
        FirstAnswers {
            pending: vec![true; robots],
            patience,
            slice: vec![None; robots],
            waiting: vec![false; robots],
        }
    }

    /// After the tick's first collection, whose `late` robots are given: keeps collecting the
    /// answers of the late robots as long as one of them owes its first answer and its process
    /// is alive, within the patience from `start`. Answers go into `answers`; `late` is left
    /// with the robots still missing. Every robot awaited this tick has had its first answer
    /// after it, and every stopped robot owes one again.
    fn wait_for_first_answers<C: WorldEnd>(
        &mut self,
        ports: &mut C,
        (tick, awaited, deadline, start): (u64, &[bool], Duration, Instant),
        late: &mut Vec<RobotId>,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<(), C::Error> {
        let until = start + self.patience;
        loop {
            let owing = late.iter().any(|&id| self.pending[id as usize]);
            let now = Instant::now();
            if !owing || now >= until {
                break;
            }
            let ended = ports.ended(late);
            self.waiting.fill(false);
            for &id in late.iter() {
                self.waiting[id as usize] = !ended.contains(&id);
            }
            if !late
                .iter()
                .any(|&id| self.pending[id as usize] && self.waiting[id as usize])
            {
                break;
            }
            ports.collect(
                tick,
                &self.waiting,
                (now + deadline).min(until),
                &mut self.slice,
            )?;
            for (id, answer) in self.slice.iter_mut().enumerate() {
                if let Some(a) = answer.take() {
                    answers[id] = Some(a);
                }
            }
            late.retain(|id| answers[*id as usize].is_none());
        }
        for (pending, &a) in self.pending.iter_mut().zip(awaited) {
            *pending = !a;
        }
        Ok(())
    }
}

/// The robots as the world process sees them: the world's end of the tick.
struct RemoteRobots<C> {
    ports: C,
    gathering: Gathering,
    dt: f64,
    /// Robots found late whose process has ended on its own (not a scenario's fault).
    crashed: Vec<usize>,
}

impl<C: WorldEnd> RemoteRobots<C> {
    /// Of the `late` robots (no answer within the deadline), those whose process has ended on
    /// its own answer no tick again: they are noted as crashed, to become stopped bodies instead
    /// of costing the deadline every tick. Both clocks come here.
    fn note_crashed(&mut self, late: &[RobotId]) {
        let ended = self.ports.ended(late);
        self.crashed.extend(ended.into_iter().map(|id| id as usize));
    }

    /// The `deadline_missed` events of the lockstep clock (none on the realtime clock).
    fn take_late_events(&mut self) -> Vec<Event> {
        match &mut self.gathering {
            Gathering::Lockstep { late_events, .. } => std::mem::take(late_events),
            Gathering::Realtime { .. } => Vec::new(),
        }
    }

    /// How closely a realtime run kept to the wall clock (`None` in lockstep).
    fn realtime_timing(&self) -> Option<RealtimeTiming> {
        match &self.gathering {
            Gathering::Lockstep { .. } => None,
            Gathering::Realtime { pacing, .. } => Some(pacing.timing()),
        }
    }
}

impl<C: WorldEnd> Robots for RemoteRobots<C>
where
    WorldProcessError: From<C::Error>,
{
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
        let late = match &mut self.gathering {
            Gathering::Lockstep {
                deadline,
                awaited,
                first,
                late_before,
                late_events,
            } => {
                for (a, stopped) in awaited.iter_mut().zip(&loc.stopped) {
                    *a = !stopped;
                }
                let start = Instant::now();
                let mut collected =
                    self.ports
                        .collect(loc.tick, awaited, start + *deadline, answers)?;
                first.wait_for_first_answers(
                    &mut self.ports,
                    (loc.tick, awaited, *deadline, start),
                    &mut collected.late,
                    answers,
                )?;
                for &id in &collected.late {
                    let id = id as usize;
                    if !late_before[id] {
                        late_before[id] = true;
                        let t = loc.tick as f64 * self.dt;
                        let e = Event::new(t, "deadline_missed", Some(id as u32))
                            .with_detail("no answer within the tick deadline: held still");
                        late_events.push(e);
                    }
                }
                collected.late
            }
            Gathering::Realtime { pacing, hearing } => {
                pacing.published(Instant::now());
                pacing.wait_for_next();
                self.ports.collect_available(answers)?;
                for (a, stopped) in answers.iter_mut().zip(&loc.stopped) {
                    if *stopped {
                        *a = None;
                    }
                }
                pacing.count_answers(loc, answers);
                hearing.late(loc, answers)
            }
        };
        self.note_crashed(&late);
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
    if let Some(zenoh) = &plan.zenoh {
        let outcome = run_over_zenoh(plan, zenoh);
        return if launcher_gone(&outcome) {
            Err(WorldProcessError::Terminated)
        } else {
            outcome
        };
    }
    let ns = RunNamespace::new(&plan.run)?;
    let outcome = run_over_iceoryx(&ns, plan);
    // A SIGTERM also interrupts iceoryx2's waits, which then fail: either way the run is over
    // and its launcher gone, so the world removes what the run left.
    if launcher_gone(&outcome) {
        clean_up(&ns);
        return Err(WorldProcessError::Terminated);
    }
    outcome
}

/// The live view, served before the robots connect so that a viewer can be there from the
/// first tick.
fn start_live(plan: &WorldPlan) -> Result<Option<LiveView>, WorldProcessError> {
    let live = plan
        .live
        .map(LiveView::start)
        .transpose()
        .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    if let Some(live) = &live {
        tell_launcher(&format!("live {}", live.url()))?;
    }
    Ok(live)
}

fn run_over_iceoryx(ns: &RunNamespace, plan: &WorldPlan) -> Result<(), WorldProcessError> {
    let live = start_live(plan)?;
    let clock = ClockSegment::inherited(plan.bodies.len())?;
    let node = ns.node("world")?;
    let ports = WorldPorts::new(&node, ns, plan.bodies.len(), clock)?;
    run_with(ports, plan, live)
}

/// The world over Zenoh: it listens where `zenoh` says, and the robots connect there.
fn run_over_zenoh(plan: &WorldPlan, zenoh: &ZenohPlan) -> Result<(), WorldProcessError> {
    let live = start_live(plan)?;
    let keys = RunKeys::new(&plan.run)?;
    let session = wire_zenoh::session::open(&zenoh.session)?;
    let manifest = zenoh.manifest.clone().into_bytes();
    let ports = ZenohWorld::new(&session, &keys, plan.bodies.len(), manifest)?;
    run_with(ports, plan, live)
}

/// Runs the world of `plan` over `ports` to its end, serving it on `live` if given.
fn run_with<C: WorldEnd>(
    mut ports: C,
    plan: &WorldPlan,
    live: Option<LiveView>,
) -> Result<(), WorldProcessError>
where
    WorldProcessError: From<C::Error>,
{
    let robots = plan.bodies.len();
    let present = plan.bodies.iter().filter(|b| !b.joins_later).count();
    let connected = ports.wait_for_agents(
        present,
        Duration::from_secs_f64(plan.connect_timeout_s),
        &|| TERMINATE.load(Ordering::SeqCst),
    )?;
    tell_launcher("connected")?;
    let obstacles = plan
        .world
        .validate()
        .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    let trace = BufWriter::new(File::create(plan.out_dir.join("trace.csv"))?);
    let mut sim = Simulation::new(
        &plan.world,
        (obstacles, &plan.team_errors),
        &plan.bodies,
        trace,
        plan.trace_every,
    )
    .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    sim.record_to(&plan.out_dir.join("run.mcap"), &plan.world, live)
        .map_err(|e| WorldProcessError::Config(e.to_string()))?;
    if let Some(settings) = &plan.phases {
        sim.watch_phases(settings.clone());
    }
    let deadline = Duration::from_millis(plan.deadline_ms);
    let gathering = match plan.clock {
        Clock::Lockstep => Gathering::Lockstep {
            deadline,
            awaited: vec![true; robots],
            first: FirstAnswers::new(robots, Duration::from_secs_f64(plan.connect_timeout_s)),
            late_before: vec![false; robots],
            late_events: Vec::new(),
        },
        Clock::Realtime => Gathering::Realtime {
            pacing: RealtimePacing::new(Duration::from_secs_f64(plan.world.dt)),
            hearing: Hearing::new(robots, deadline, plan.world.dt),
        },
    };
    let mut remote = RemoteRobots {
        ports,
        gathering,
        dt: plan.world.dt,
        crashed: Vec::new(),
    };
    let mut pace = match (plan.pace, plan.clock) {
        (None, _) => None,
        (Some(pace), Clock::Lockstep) => Some(LockstepPace::new(plan.world.dt, pace)),
        (Some(_), Clock::Realtime) => {
            return Err(WorldProcessError::Config(
                "the realtime clock keeps its own pace".into(),
            ));
        }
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
            tell_launcher(&format!("crashed {id}"))?;
        }
        if tick.is_multiple_of(plan.progress_every.max(1)) {
            tell_launcher(&format!("tick {tick}"))?;
        }
        if let Some(pace) = &mut pace {
            pace.wait_after_tick();
        }
    }
    let wall = started.elapsed().as_secs_f64();
    remote
        .ports
        .publish_tick(sim.localization(), TickHeader::FLAG_STOP)?;
    remote.ports.close();
    for e in remote.take_late_events() {
        sim.push_event(e);
    }
    let report = ProcessReport {
        world: sim.report(),
        wall_time_s: wall,
        connect_s: connected.as_secs_f64(),
        memory: MemoryReport::own(),
        realtime: remote.realtime_timing(),
        live: sim.live_report(),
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
    /// What the live view served (`None` unless the run was served live).
    pub live: Option<LiveReport>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn localization(tick: u64, stopped: Vec<bool>) -> Localization {
        Localization {
            tick,
            positions: vec![[0.0; 2]; stopped.len()],
            stopped,
        }
    }

    fn answer(robot: u32, tick: u64) -> Option<ControlMsg> {
        Some(ControlMsg::idle(
            robot,
            broker_free_net::message::Role::Leader,
            tick,
        ))
    }

    #[test]
    fn on_the_realtime_clock_a_robot_silent_past_the_deadline_is_late_and_looked_at_once_per_deadline()
     {
        // 50 ms at dt = 10 ms: late after 5 ticks of silence.
        let mut hearing = Hearing::new(3, Duration::from_millis(50), 0.01);
        assert_eq!(hearing.late_after, 5);
        // Robot 0 answers every tick, robot 1 stops answering after tick 2, robot 2 is
        // stopped (killed by a fault, or not joined yet) and never answers.
        let mut late_at = Vec::new();
        for tick in 0..20 {
            let answers = [
                answer(0, tick),
                (tick <= 2).then(|| answer(1, tick)).flatten(),
                None,
            ];
            let late = hearing.late(&localization(tick, vec![false, false, true]), &answers);
            if !late.is_empty() {
                assert_eq!(late, [1], "tick {tick}");
                late_at.push(tick);
            }
        }
        // Silent since tick 2: more than 5 ticks at tick 8, then again once per 5 ticks.
        assert_eq!(late_at, [8, 13, 18]);
        // A robot that starts (was stopped until tick 19) gets a whole deadline from then.
        let mut hearing = Hearing::new(1, Duration::from_millis(50), 0.01);
        for tick in 0..20 {
            assert!(
                hearing
                    .late(&localization(tick, vec![true]), &[None])
                    .is_empty()
            );
        }
        let late: Vec<u64> = (20..30)
            .filter(|&tick| {
                !hearing
                    .late(&localization(tick, vec![false]), &[None])
                    .is_empty()
            })
            .collect();
        assert_eq!(late, [25]);
    }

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
