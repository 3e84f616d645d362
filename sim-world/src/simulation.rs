//! The world's loop, whatever carries the robots' answers: publish localization for tick k,
//! collect every robot's control for k, record, integrate, go to k + 1.
//!
//! | clock | who answers | where |
//! | --- | --- | --- |
//! | lockstep | [`Robots::answer`] returns once every live robot answered (or its deadline passed) | in-process reference, processes |

use std::fs::File;
use std::io::{BufWriter, Write};

use broker_free_net::geometry::Obstacle;
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, Role};

use crate::config::WorldConfig;
use crate::events::Event;
use crate::motion::{BodySpec, World};
use crate::observer::{ErrorSample, Observer};
use crate::phases::{PhaseSettings, Phases};
use crate::recorder::{LiveReport, LiveView, Recorder, RecorderError, SceneInfo};
use crate::team_error::TeamErrorSpec;
use crate::tick_time::TickTime;

/// Whatever produces the robots' controls for one tick.
pub trait Robots {
    /// What can go wrong while asking.
    type Error;

    /// Fills `answers[id]` with robot `id`'s control for `loc.tick`, or `None` if it gave none.
    fn answer(
        &mut self,
        loc: &Localization,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<(), Self::Error>;
}

/// A run of the world: motion, observer, events and the trace.
pub struct Simulation<W: Write> {
    world: World,
    observer: Observer,
    events: Vec<Event>,
    answers: Vec<Option<ControlMsg>>,
    last_seen: Vec<Option<ControlMsg>>,
    trace: W,
    trace_every: u64,
    recorder: Option<Recorder<BufWriter<File>>>,
    recorded_events: usize,
    /// How times are written: every event's time is rounded to it as it comes in.
    time: TickTime,
    /// Events before this index have their times rounded.
    rounded_events: usize,
    phases: Option<Phases>,
    /// Robots whose replies were refused for a non-finite number at least once.
    refused_before: Vec<bool>,
}

/// Writes `trace.csv`'s header.
pub const TRACE_HEADER: &str = "t,robot,role,x,y,u_x,u_y,cluster\n";

impl<W: Write> Simulation<W> {
    /// A simulation of `bodies` writing every `trace_every`-th tick to `trace`, whose observer
    /// measures the team's errors as `errors` says.
    pub fn new(
        config: &WorldConfig,
        (obstacles, errors): (Vec<Obstacle>, &TeamErrorSpec),
        bodies: &[BodySpec],
        mut trace: W,
        trace_every: u64,
    ) -> Result<Self, SimulationError> {
        trace.write_all(TRACE_HEADER.as_bytes())?;
        let roles: Vec<Role> = bodies.iter().map(|b| b.role).collect();
        let solid = bodies.iter().map(|b| b.solid).collect();
        Ok(Simulation {
            world: World::new(config, bodies),
            observer: Observer::new(config, (&roles, solid), obstacles, errors)?,
            events: Vec::new(),
            answers: vec![None; bodies.len()],
            last_seen: vec![None; bodies.len()],
            refused_before: vec![false; bodies.len()],
            trace,
            trace_every: trace_every.max(1),
            recorder: None,
            recorded_events: 0,
            time: TickTime::new(config.dt),
            rounded_events: 0,
            phases: None,
        })
    }

    /// Also records the run into the MCAP file at `path`, at 10 Hz of simulated time, and
    /// serves the same channels on `live` if given.
    pub fn record_to(
        &mut self,
        path: &std::path::Path,
        config: &WorldConfig,
        live: Option<LiveView>,
    ) -> Result<(), RecorderError> {
        let file = File::create(path).map_err(RecorderError::Flush)?;
        let every = ((0.1 / config.dt).round() as u64).max(1);
        let scene = SceneInfo {
            roles: self.world.roles().to_vec(),
            obstacles: config.obstacles.clone(),
            robot_radius: config.robot_radius,
            arena: config.arena.clone(),
            dt: config.dt,
            every,
            scene_every: every,
        };
        self.recorder = Some(Recorder::create_live(BufWriter::new(file), scene, live)?);
        Ok(())
    }

    /// Also tracks the mission's phases (`formed`, `detect`, `contained`, `merge`, `home`, …).
    pub fn watch_phases(&mut self, settings: PhaseSettings) {
        self.phases = Some(Phases::new(settings, self.answers.len()));
    }

    /// Runs one tick. Errors from `robots` end the run.
    pub fn step<R: Robots>(&mut self, robots: &mut R) -> Result<(), StepError<R::Error>> {
        self.answers.iter_mut().for_each(|a| *a = None);
        robots
            .answer(self.world.localization(), &mut self.answers)
            .map_err(StepError::Robots)?;
        let t = self.world.localization().tick as f64 * self.observer.dt();
        refuse_non_finite(
            &mut self.answers,
            t,
            &mut self.refused_before,
            &mut self.events,
        );
        for (seen, a) in self.last_seen.iter_mut().zip(&self.answers) {
            if a.is_some() {
                *seen = *a;
            }
        }
        let loc = self.world.localization();
        self.observer
            .record(loc, self.world.roles(), &self.answers, &mut self.events);
        if let Some(phases) = &mut self.phases {
            let roles = self.world.roles();
            phases.record(loc, roles, &self.answers, &self.observer, &mut self.events);
        }
        let tick = loc.tick;
        if tick.is_multiple_of(self.trace_every) {
            self.write_trace().map_err(StepError::Trace)?;
        }
        self.round_event_times();
        if let (Some(recorder), Some(sample)) = (&mut self.recorder, self.observer.samples().last())
        {
            let loc = self.world.localization();
            recorder
                .record_tick(loc, &self.answers, sample)
                .map_err(StepError::Record)?;
            for e in &self.events[self.recorded_events..] {
                recorder.record_event(e).map_err(StepError::Record)?;
            }
            self.recorded_events = self.events.len();
        }
        let controls: Vec<Option<[f64; 2]>> = self
            .answers
            .iter()
            .map(|a| a.as_ref().map(|c| c.control))
            .collect();
        self.world.step(&controls, &mut self.events);
        self.round_event_times();
        Ok(())
    }

    /// Rounds the times of the events added since the last call to the decimals of dt
    /// ([`TickTime`]), before anything writes them.
    fn round_event_times(&mut self) {
        for e in &mut self.events[self.rounded_events..] {
            e.t = self.time.round(e.t);
        }
        self.rounded_events = self.events.len();
    }

    fn write_trace(&mut self) -> std::io::Result<()> {
        let loc = self.world.localization();
        let t = loc.tick as f64 * self.observer.dt();
        let decimals = self.time.decimals();
        for (id, p) in loc.positions.iter().enumerate() {
            if !self.world.is_present(id) {
                continue;
            }
            let (u, cluster) = match &self.answers[id] {
                Some(c) if !loc.stopped[id] => (c.control, c.cluster),
                _ => ([0.0; 2], -1),
            };
            writeln!(
                self.trace,
                "{t:.decimals$},{id},{},{},{},{},{},{cluster}",
                self.world.roles()[id].name(),
                p[0],
                p[1],
                u[0],
                u[1]
            )?;
        }
        Ok(())
    }

    /// Stops `robot` (killed): it stays in place as an obstacle. Records a `kind` event.
    pub fn stop(&mut self, robot: usize, kind: &str) {
        self.world.stop(robot);
        let t = self.world.localization().tick as f64 * self.observer.dt();
        self.push_event(Event::new(t, kind, Some(robot as u32)));
    }

    /// Lets `robot` move again and records a `kind` event: a joining rescuer enters the arena at
    /// `at`, a restarted one (`at = None`) goes on from where it stopped.
    pub fn start(&mut self, robot: usize, at: Option<[f64; 2]>, kind: &str) {
        self.world.start(robot, at);
        let t = self.world.localization().tick as f64 * self.observer.dt();
        self.push_event(Event::new(t, kind, Some(robot as u32)));
    }

    /// The bodies now.
    pub fn localization(&self) -> &Localization {
        self.world.localization()
    }

    /// Adds an event found outside the world (e.g. by the launcher).
    pub fn push_event(&mut self, event: Event) {
        self.events.push(event);
        self.round_event_times();
    }

    /// What the live view served so far, if the run is served live.
    pub fn live_report(&self) -> Option<LiveReport> {
        self.recorder.as_ref().and_then(Recorder::live_report)
    }

    /// What the run measured, for the summary.
    pub fn report(&self) -> WorldReport {
        let mut events = self.events.clone();
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        WorldReport {
            roles: self.world.roles().to_vec(),
            samples: self
                .observer
                .samples()
                .iter()
                .map(|s| ErrorSample {
                    t: self.time.round(s.t),
                    ..*s
                })
                .collect(),
            max_step_share: self.observer.max_step_share(),
            safety: self.observer.safety(),
            first_agreed: self.observer.first_agreed(),
            agreed_since: self.observer.agreed_since(),
            final_agreed_from: self.observer.agreed_on_now_since(),
            agreed_positions: self.observer.positions_when_agreed().map(<[_]>::to_vec),
            events,
            localization: self.world.localization().clone(),
            last_answers: self.answers.clone(),
            last_seen: self.last_seen.clone(),
        }
    }

    /// Flushes the trace and the recording; returns the trace.
    pub fn finish(mut self) -> Result<W, StepError<std::convert::Infallible>> {
        self.trace.flush().map_err(StepError::Trace)?;
        if let Some(mut recorder) = self.recorder.take() {
            for e in &self.events[self.recorded_events..] {
                recorder.record_event(e).map_err(StepError::Record)?;
            }
            recorder.finish().map_err(StepError::Record)?;
        }
        Ok(self.trace)
    }
}

/// What a run measured, as the world saw it: enough for the launcher to write the summary.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldReport {
    /// Each body's role, by id.
    pub roles: Vec<Role>,
    /// The team's errors and the control effort, per tick.
    pub samples: Vec<crate::observer::ErrorSample>,
    /// The largest share dt·g_i·w_i of one explicit step any robot's law applied.
    pub max_step_share: f64,
    /// Safety over the run.
    pub safety: crate::observer::Safety,
    /// The first tick at which all live leaders agreed on one partition.
    pub first_agreed: Option<u64>,
    /// The tick since which they agree, if they do at the end.
    pub agreed_since: Option<u64>,
    /// The first tick at which they agreed on the partition they agree on at the end.
    pub final_agreed_from: Option<u64>,
    /// Every body's position at `final_agreed_from`.
    pub agreed_positions: Option<Vec<[f64; 2]>>,
    /// Events in time order.
    pub events: Vec<Event>,
    /// The bodies at the end.
    pub localization: Localization,
    /// The answers of the last tick.
    pub last_answers: Vec<Option<ControlMsg>>,
    /// Each robot's most recent answer.
    pub last_seen: Vec<Option<ControlMsg>>,
}

/// Drops every answer with a non-finite number (a reply is a process's word: the robot is
/// held still for the tick) and records a `rejected_control` event at time `t` in
/// `events` for each robot the first time it happens (`refused_before` remembers them).
fn refuse_non_finite(
    answers: &mut [Option<ControlMsg>],
    t: f64,
    refused_before: &mut [bool],
    events: &mut Vec<Event>,
) {
    for (id, (answer, before)) in answers.iter_mut().zip(refused_before).enumerate() {
        if answer.take_if(|a| !a.is_finite()).is_some() && !std::mem::replace(before, true) {
            events.push(
                Event::new(t, "rejected_control", Some(id as u32))
                    .with_detail("a reply with a non-finite number: held still"),
            );
        }
    }
}

/// Why a simulation cannot start.
#[derive(Debug, thiserror::Error)]
pub enum SimulationError {
    /// The trace could not be started.
    #[error("trace: {0}")]
    Trace(#[from] std::io::Error),
    /// The leaders' graph cannot be compiled for the observer.
    #[error("the leaders' graph: {0}")]
    Graph(#[from] broker_free_net::graph::GraphError),
}

/// Why a tick failed.
#[derive(Debug, thiserror::Error)]
pub enum StepError<E> {
    /// The robots could not answer.
    #[error("robots: {0}")]
    Robots(E),
    /// The trace could not be written.
    #[error("trace: {0}")]
    Trace(std::io::Error),
    /// The MCAP recording failed.
    #[error("recording: {0}")]
    Record(RecorderError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reply_with_a_non_finite_number_is_dropped_and_reported_once() {
        let good = ControlMsg::idle(0, Role::Follower, 7);
        let nan_gain = ControlMsg {
            coupling: f64::NAN,
            ..ControlMsg::idle(1, Role::Follower, 7)
        };
        let inf_control = ControlMsg {
            control: [f64::INFINITY, 0.0],
            ..ControlMsg::idle(2, Role::Follower, 7)
        };
        let mut refused_before = vec![false; 3];
        let mut answers = vec![Some(good), Some(nan_gain), Some(inf_control)];
        let mut events = Vec::new();
        refuse_non_finite(&mut answers, 0.07, &mut refused_before, &mut events);
        assert_eq!(answers, vec![Some(good), None, None]);
        let robots: Vec<_> = events.iter().map(|e| (e.kind.as_str(), e.robot)).collect();
        assert_eq!(
            robots,
            [("rejected_control", Some(1)), ("rejected_control", Some(2))]
        );
        // The next tick's bad reply is dropped again, without a second event.
        let mut answers = vec![None, Some(nan_gain), None];
        refuse_non_finite(&mut answers, 0.08, &mut refused_before, &mut events);
        assert_eq!(events.len(), 2);
        assert_eq!(answers, vec![None, None, None]);
    }

    /// Robots that never answer.
    struct Silent;

    impl Robots for Silent {
        type Error = std::convert::Infallible;

        fn answer(
            &mut self,
            _: &Localization,
            _: &mut [Option<ControlMsg>],
        ) -> Result<(), Self::Error> {
            Ok(())
        }
    }

    #[test]
    fn event_and_sample_times_are_written_rounded_to_the_tick() {
        let config = WorldConfig::default();
        assert_eq!(config.dt, 0.01);
        let body = |role| BodySpec {
            role,
            position: [0.0, 0.0],
            solid: true,
            joins_later: false,
        };
        let bodies = [body(Role::Target), body(Role::Leader)];
        let errors = crate::team_error::TeamErrorSpec::default();
        let mut sim =
            Simulation::new(&config, (Vec::new(), &errors), &bodies, std::io::sink(), 1).unwrap();
        let path = std::env::temp_dir().join(format!("corral-times-{}.mcap", std::process::id()));
        sim.record_to(&path, &config, None).unwrap();
        // Tick 70 is at 70 × 0.01 = 0.7000000000000001 s in floating point, and recorded
        // (every 10th tick is).
        for _ in 0..70 {
            sim.step(&mut Silent).unwrap();
        }
        sim.stop(1, "kill");
        sim.push_event(Event::new(70.0 * 0.01, "from_outside", None));
        sim.step(&mut Silent).unwrap();
        let report = sim.report();
        let times: Vec<String> = report.events.iter().map(|e| e.t.to_string()).collect();
        assert_eq!(times, ["0.7", "0.7"]);
        assert_eq!(report.samples[70].t.to_string(), "0.7");
        sim.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let mut written = Vec::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let json: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            let topic = message.channel.topic.as_str();
            if topic == "/events" || (topic == "/localization" && json["tick"] == 70) {
                written.push((topic.to_string(), json["t"].to_string()));
            }
        }
        assert_eq!(
            written,
            [
                ("/localization".to_string(), "0.7".to_string()),
                ("/events".to_string(), "0.7".to_string()),
                ("/events".to_string(), "0.7".to_string()),
            ]
        );
    }
}
