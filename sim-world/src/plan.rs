//! What the launcher hands the world process: its section of the scenario, the bodies, the clock
//! and the faults to carry out.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::config::WorldConfig;
use crate::motion::BodySpec;

/// How the world's clock advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Tick k + 1 starts once every live robot answered tick k (or its deadline passed): delays
    /// count in simulated time and a run is deterministic for its seed.
    Lockstep,
    /// The world ticks on the wall clock at 1/dt and uses the newest answer of each robot.
    Realtime,
}

impl Clock {
    /// The clock's name as in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

/// A robot to SIGKILL at a tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// The robot.
    pub robot: u32,
    /// Before this tick is published.
    pub tick: u64,
}

/// A robot's process to start mid-run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// The robot.
    pub robot: u32,
    /// Before this tick is published.
    pub tick: u64,
    /// A joining rescuer enters at its body's start position; a restarted robot (killed
    /// before) goes on from where it stopped.
    pub restart: bool,
}

impl Start {
    /// Where the robot enters the arena: a joining rescuer at its body's start position, a
    /// restarted one nowhere new (`None`: it goes on from where it stopped).
    pub fn entry(&self, bodies: &[BodySpec]) -> Option<[f64; 2]> {
        if self.restart {
            return None;
        }
        bodies.get(self.robot as usize).map(|b| b.position)
    }

    /// The event it is recorded as: `join` or `restart`.
    pub fn kind(&self) -> &'static str {
        if self.restart { "restart" } else { "join" }
    }
}

/// Everything the world process needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldPlan {
    /// The run's name (its iceoryx2 namespace).
    pub run: String,
    /// `[world]`.
    pub world: WorldConfig,
    /// Every body, by id.
    pub bodies: Vec<BodySpec>,
    /// Ticks to run.
    pub ticks: u64,
    /// Every n-th tick goes to trace.csv.
    pub trace_every: u64,
    /// The clock.
    pub clock: Clock,
    /// Lockstep: how long to wait for a robot's answer before it counts as stopped for the tick.
    /// Realtime: how long a robot may stay silent before the world checks that its process is
    /// still there.
    pub deadline_ms: u64,
    /// How long to wait for every agent to connect (s).
    pub connect_timeout_s: f64,
    /// Kills to carry out, in tick order.
    pub faults: Vec<Fault>,
    /// Processes to start mid-run (joins, restarts), in tick order.
    pub starts: Vec<Start>,
    /// Every n-th tick the world tells the launcher how far it is (`tick K` on stdout).
    pub progress_every: u64,
    /// The mission's phases to watch for, if any.
    pub phases: Option<crate::phases::PhaseSettings>,
    /// What the observer needs to measure the team's errors from the camera.
    pub team_errors: crate::team_error::TeamErrorSpec,
    /// Where trace.csv, run.mcap and world_report.json go.
    pub out_dir: PathBuf,
    /// Serve the recording's channels live on this address (Foxglove WebSocket), if given.
    pub live: Option<std::net::SocketAddr>,
    /// Lockstep: hold each tick to this many simulated seconds per wall second, if given.
    pub pace: Option<f64>,
    /// Run the tick over Zenoh (the world listens; robots connect), instead of iceoryx2 and the
    /// inherited clock segment.
    #[serde(default)]
    pub zenoh: Option<ZenohPlan>,
}

/// The world's part of a run over Zenoh.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ZenohPlan {
    /// The world's session: where it listens.
    pub session: broker_free_net::zenoh::session::SessionOptions,
    /// What the world answers a host that joins the run with (its robots check it first).
    pub manifest: String,
}
