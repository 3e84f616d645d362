//! The run's recording, `run.mcap`: the robots' states and diagnostics as JSON channels, and a
//! `foxglove.SceneUpdate` channel that Foxglove draws as a moving picture of the arena.
//!
//! | topic | schema | content | cadence |
//! | --- | --- | --- | --- |
//! | `/localization` | `corral.Localization` | tick, t, positions, stopped | every `every` ticks |
//! | `/controls` | `corral.Controls` | per answering robot: u_i, ξ_i or ς_i, c_i, cluster, σ^i, τ^i, h_i, flags, the effective gain g_i and the row weight w_i | every `every` ticks |
//! | `/link` | `corral.Link` | per answering robot: link-model and rejection counters | every `every` ticks |
//! | `/errors` | `corral.Errors` | the team's errors from the camera (‖ξ_L‖, slot error, ‖ς_F‖; null where none) and the control effort of leaders and followers | every `every` ticks |
//! | `/events` | `corral.Event` | one message per [`Event`] | as recorded |
//! | `/scene` | `foxglove.SceneUpdate` | robots, target labels, obstacles, arena, cluster hulls | every `scene_every` ticks |
//!
//! Every channel is JSON with a JSON Schema. Log times are simulated time in nanoseconds and
//! never decrease; the scene lies in the plane z = 0 of frame `arena`. A run served live
//! ([`LiveView`]) logs every message on the same topic, schema and log time over the Foxglove
//! WebSocket protocol as well.

mod bridge;
mod foxglove;
mod live;
mod rows;
mod scene;
mod schema;
mod sink;

use std::io::{Seek, Write};

use broker_free_net::geometry::ObstacleShape;
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, Role};
use mcap::McapError;

use crate::config::Arena;
use crate::events::Event;
use crate::observer::ErrorSample;
use crate::tick_time::TickTime;
use foxglove::Time;
use rows::{ControlRow, LinkRow, LocalizationMsg, per_robot};
use scene::Scene;
use sink::{Sink, Topic};

pub use live::{LiveError, LiveReport, LiveView};

/// What the recorder needs to know about a run before its first tick.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneInfo {
    /// Every robot's role, indexed by robot id.
    pub roles: Vec<Role>,
    /// The static obstacles, drawn as outlines.
    pub obstacles: Vec<ObstacleShape>,
    /// Radius of every robot's body (m): the size of its sphere.
    pub robot_radius: f64,
    /// The arena, drawn as an outline.
    pub arena: Arena,
    /// Simulation step dt (s): tick k is logged at t = k·dt.
    pub dt: f64,
    /// `/localization`, `/controls` and `/link` are written every this many ticks (0 counts as 1).
    pub every: u64,
    /// `/scene` is written every this many ticks (0 counts as 1), e.g. 10 for 10 Hz at dt 0.01.
    pub scene_every: u64,
}

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The MCAP header could not be written.
    #[error("starting the recording: {0}")]
    Open(#[source] McapError),
    /// A schema or channel could not be added.
    #[error("adding channel {topic}: {source}")]
    Register {
        /// The channel's topic.
        topic: &'static str,
        /// What the MCAP writer reported.
        source: McapError,
    },
    /// A message could not be serialized to JSON.
    #[error("encoding a {topic} message: {source}")]
    Encode {
        /// The channel's topic.
        topic: &'static str,
        /// What serde_json reported.
        source: serde_json::Error,
    },
    /// A message could not be written.
    #[error("writing a {topic} message: {source}")]
    Write {
        /// The channel's topic.
        topic: &'static str,
        /// What the MCAP writer reported.
        source: McapError,
    },
    /// The summary and footer could not be written.
    #[error("finishing the recording: {0}")]
    Finish(#[source] McapError),
    /// The finished recording could not be flushed.
    #[error("flushing the recording: {0}")]
    Flush(#[source] std::io::Error),
    /// The time step is not a finite number > 0.
    #[error("dt must be a finite number > 0, got {0}")]
    InvalidDt(f64),
    /// A per-robot slice does not have one entry per robot of the team.
    #[error("{what} has {got} entries, the team has {expected} robots")]
    TeamSize {
        /// Which slice.
        what: &'static str,
        /// Robots in the team.
        expected: usize,
        /// Entries given.
        got: usize,
    },
}

/// The recording of one run into `W` (a `BufWriter<File>` for `run.mcap`; the MCAP writer seeks
/// back to patch chunk headers, hence `Seek`).
pub struct Recorder<W: Write + Seek> {
    sink: Sink<W>,
    scene: Scene,
    dt: f64,
    time: TickTime,
    every: u64,
    scene_every: u64,
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a zstd-compressed recording into `writer`: writes the header, the schemas and the
    /// channels.
    pub fn create(writer: W, scene: SceneInfo) -> Result<Self, RecorderError> {
        Self::create_live(writer, scene, None)
    }

    /// Like [`Recorder::create`], and also serves every message on `live` if given.
    pub fn create_live(
        writer: W,
        scene: SceneInfo,
        live: Option<LiveView>,
    ) -> Result<Self, RecorderError> {
        if !(scene.dt.is_finite() && scene.dt > 0.0) {
            return Err(RecorderError::InvalidDt(scene.dt));
        }
        Ok(Recorder {
            sink: Sink::open(writer, live)?,
            dt: scene.dt,
            time: TickTime::new(scene.dt),
            every: scene.every.max(1),
            scene_every: scene.scene_every.max(1),
            scene: Scene::new(scene),
        })
    }

    /// Records tick `loc.tick` at t = tick·dt (rounded to the decimals of dt, see
    /// [`TickTime`]): `answers[id]` is robot `id`'s answer (this tick's, or its latest), `None`
    /// if it has none, and `errors` what the observer measured. Writes the data channels on
    /// every `every`-th tick and the scene on every `scene_every`-th.
    pub fn record_tick(
        &mut self,
        loc: &Localization,
        answers: &[Option<ControlMsg>],
        errors: &ErrorSample,
    ) -> Result<(), RecorderError> {
        let robots = self.scene.roles.len();
        check_len("localization positions", robots, loc.positions.len())?;
        check_len("localization stopped", robots, loc.stopped.len())?;
        check_len("answers", robots, answers.len())?;
        let t = self.time.round(loc.tick as f64 * self.dt);
        let data = loc.tick.is_multiple_of(self.every);
        let scene = loc.tick.is_multiple_of(self.scene_every);
        if !(data || scene) {
            return Ok(());
        }
        let log_time = self.sink.log_time(t);
        if data {
            let localization = LocalizationMsg {
                tick: loc.tick,
                t,
                positions: &loc.positions,
                stopped: &loc.stopped,
            };
            self.sink
                .write(Topic::Localization, log_time, &localization)?;
            let controls = per_robot(loc.tick, t, answers, ControlRow::new);
            self.sink.write(Topic::Controls, log_time, &controls)?;
            let link = per_robot(loc.tick, t, answers, LinkRow::new);
            self.sink.write(Topic::Link, log_time, &link)?;
            self.sink.write(Topic::Errors, log_time, errors)?;
        }
        if scene {
            let update = self.scene.update(loc, answers, Time::from_nanos(log_time));
            self.sink.write(Topic::Scene, log_time, &update)?;
            if let Some(live) = self.sink.live() {
                live.broadcast_time(log_time);
            }
        }
        Ok(())
    }

    /// What the live view served so far, if the run is served live.
    pub fn live_report(&self) -> Option<LiveReport> {
        self.sink.live().map(LiveView::report)
    }

    /// Records `event` on `/events`, logged at its time `event.t` (or at the latest log time
    /// so far, if that is later).
    pub fn record_event(&mut self, event: &Event) -> Result<(), RecorderError> {
        let log_time = self.sink.log_time(event.t);
        self.sink.write(Topic::Events, log_time, event)
    }

    /// Writes the summary and footer, flushes and returns the writer.
    pub fn finish(self) -> Result<W, RecorderError> {
        self.sink.finish()
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), RecorderError> {
    if expected == got {
        Ok(())
    } else {
        Err(RecorderError::TeamSize {
            what,
            expected,
            got,
        })
    }
}
/// Reads a recording to its end: the number of messages, or why it cannot be read (a file cut
/// short, a corrupt chunk), for checks that a run's `run.mcap` is whole.
pub fn read_to_end(bytes: &[u8]) -> Result<usize, McapError> {
    let mut messages = 0;
    for message in mcap::MessageStream::new(bytes)? {
        message?;
        messages += 1;
    }
    Ok(messages)
}
