//! The scenario file's sections as typed structs, with their defaults: what an experimenter
//! writes in TOML. Each field's doc comment is also its documentation.

use broker_free_net::message::Role;
use broker_free_net::net_config::NetConfig;
use corral_agent::config::{AgentSection, GrapeWeights};
use corral_agent::formation::FormationShape;
use corral_agent::mission::MissionRules;
use corral_agent::target_motion::TargetBehaviour;
use corral_world::config::WorldConfig;
use corral_world::phases::HomeRegion;
use serde::Deserialize;

/// `[run]`: how long, which seed, and the observer's tolerances.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Default seed (the command line's `--seed` overrides it).
    #[serde(default)]
    pub seed: u64,
    /// The leaders count as formed once their slot error (the RMS distance of each live leader
    /// to its formation slot around its target, measured by the world) has stayed below this
    /// for `settle_hold_s`; the settling time is the first time after which it stays below to
    /// the end, for at least as long (m). Default 0.05.
    #[serde(default = "default_tolerance")]
    pub formation_tolerance: f64,
    /// How long the slot error must stay below `formation_tolerance` to count as formed or
    /// settled (s). Default 1.
    #[serde(default = "default_settle_hold")]
    pub settle_hold_s: f64,
    /// A follower within this distance of its leaders' hull counts as inside it (m). Default 0.02.
    #[serde(default = "default_hull_margin")]
    pub hull_margin: f64,
    /// Write every n-th tick to trace.csv. Default 1.
    #[serde(default = "default_trace_every")]
    pub trace_every: u64,
    /// Moves every leader's start by up to this fraction of the arena's extent on each axis,
    /// drawn from the seed (the trials of Section IV vary the rescuers' starts). Default 0.
    #[serde(default)]
    pub start_jitter: f64,
}

fn default_tolerance() -> f64 {
    0.05
}
fn default_settle_hold() -> f64 {
    1.0
}
fn default_hull_margin() -> f64 {
    0.02
}
fn default_trace_every() -> u64 {
    1
}

/// One `[[targets]]` entry.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetEntry {
    /// Initial position (m).
    pub position: [f64; 2],
    /// r_k > 0: importance in eq. (3). Default 1.
    #[serde(default = "one")]
    pub importance: f64,
    /// How it moves. Default static.
    #[serde(default = "static_behaviour")]
    pub behaviour: TargetBehaviour,
    /// The formation of its cluster, if not `[agent.formation]`.
    #[serde(default)]
    pub formation: Option<FormationShape>,
    /// A physical target (an explorer robot) has a body that robots avoid and that counts in
    /// the safety metrics; a virtual one (the default) is a point robots may pass through.
    #[serde(default)]
    pub physical: bool,
    /// It holds still until this time (s), then follows its behaviour. Default 0.
    #[serde(default)]
    pub depart_s: f64,
}

/// `[mission]`: the search-and-rescue case study of Section IV.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSection {
    /// Followers are lost robots that hold still until an explorer (a target) comes within
    /// this distance (m). Unset: followers move from the start.
    pub detection_radius: Option<f64>,
    /// Remark 5: targets closer than this (m) merge, and so do their clusters. Unset: never.
    pub merge_distance: Option<f64>,
    /// The base the rescue returns to: `{ position = [x, y], radius = r }`.
    pub home: Option<HomeRegion>,
    /// Times (s) of the trajectory snapshots drawn in snapshots.png. Default: six, evenly spread.
    #[serde(default)]
    pub snapshots: Vec<f64>,
}

fn one() -> f64 {
    1.0
}
fn static_behaviour() -> TargetBehaviour {
    TargetBehaviour::Static {}
}

/// One `[[leaders]]` entry.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderEntry {
    /// Initial position (m).
    pub position: [f64; 2],
    /// This leader's GRAPE weights, if not `[agent.grape]`.
    #[serde(default)]
    pub grape: Option<GrapeWeights>,
}

/// One `[[followers]]` entry.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerEntry {
    /// Initial position (m).
    pub position: [f64; 2],
}

/// One `[[spawn]]` group: `count` robots of `role` placed uniformly in a rectangle, drawn from the
/// run's seed.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpawnEntry {
    /// `leader` or `follower`.
    pub role: Role,
    /// How many.
    pub count: usize,
    /// Lower-left corner of the rectangle (m).
    pub min: [f64; 2],
    /// Upper-right corner of the rectangle (m).
    pub max: [f64; 2],
}

/// One `[[faults]]` entry: SIGKILL a robot's process at a simulated time. The robot stays in
/// the arena as a stopped body.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEntry {
    /// The robot's id (targets first, then leaders, then followers).
    pub robot: u32,
    /// When (s).
    pub t: f64,
}

/// One `[[joins]]` entry: a new rescuer (a leader) whose process starts at a simulated time.
/// Joining rescuers take the leader ids after the scenario's other leaders, in file order.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JoinEntry {
    /// When it starts (s).
    pub t: f64,
    /// Where it enters the arena (m).
    pub position: [f64; 2],
    /// Its GRAPE weights, if not `[agent.grape]`.
    #[serde(default)]
    pub grape: Option<GrapeWeights>,
}

/// One `[[restarts]]` entry: start a killed robot's process again, under its old id and with
/// fresh state, at a simulated time after its fault.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartEntry {
    /// The robot's id.
    pub robot: u32,
    /// When (s).
    pub t: f64,
}

/// A whole scenario file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// `[run]`.
    pub run: RunSection,
    /// `[world]`.
    #[serde(default)]
    pub world: WorldConfig,
    /// `[net]`.
    #[serde(default)]
    pub net: NetConfig,
    /// `[agent]`.
    #[serde(default)]
    pub agent: AgentSection,
    /// `[[targets]]`.
    #[serde(default)]
    pub targets: Vec<TargetEntry>,
    /// `[[leaders]]`.
    #[serde(default)]
    pub leaders: Vec<LeaderEntry>,
    /// `[[followers]]`.
    #[serde(default)]
    pub followers: Vec<FollowerEntry>,
    /// `[[spawn]]`.
    #[serde(default)]
    pub spawn: Vec<SpawnEntry>,
    /// `[[faults]]`.
    #[serde(default)]
    pub faults: Vec<FaultEntry>,
    /// `[mission]`.
    #[serde(default)]
    pub mission: MissionSection,
    /// `[[joins]]`.
    #[serde(default)]
    pub joins: Vec<JoinEntry>,
    /// `[[restarts]]`.
    #[serde(default)]
    pub restarts: Vec<RestartEntry>,
}

impl MissionSection {
    /// What the robots are told of the mission.
    pub fn rules(&self) -> MissionRules {
        MissionRules {
            detection_radius: self.detection_radius,
            merge_distance: self.merge_distance,
        }
    }
}
