//! Scenario files: the TOML an experimenter writes, parsed into typed sections with defaults
//! and checked before anything starts.
//!
//! A scenario is the sections of the crates side by side — `[world]` (corral-world),
//! `[net]` (broker-free-net), `[agent]` (corral-agent) — plus `[run]` and the team:
//! `[[targets]]`, `[[leaders]]`, `[[followers]]` and `[[spawn]]` groups placed at random.
//! Unknown fields are errors, and every error names the file, the field and what was expected.

use std::path::Path;
use std::sync::Arc;

use broker_free_net::geometry::{MAX_COORDINATE, Obstacle, within_reach};
use broker_free_net::iceoryx::board::LIVES;
use broker_free_net::message::Role;
use broker_free_net::net_config::NetConfig;
use broker_free_net::seeded::{Purpose, unit};
use corral_agent::config::{AgentConfig, AgentSection, GrapeWeights, TargetInfo, Team};
use corral_agent::formation::FormationShape;
use corral_agent::mission::MissionRules;
use corral_agent::target_motion::TargetBehaviour;
use corral_world::config::WorldConfig;
use corral_world::motion::BodySpec;
use corral_world::phases::{HomeRegion, PhaseSettings};
use corral_world::plan::{Fault, Start};
use corral_world::team_error::TeamErrorSpec;
use serde::Deserialize;

use crate::input_error::InputError;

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

/// The built-in scenarios: (name, one-line description, TOML).
pub const BUILT_IN: &[(&str, &str, &str)] = &[
    (
        "rescue",
        "Fig. 13: 2 explorers, 7 rescuers in two clusters, 3 lost robots, merge and return to base",
        include_str!("../scenarios/rescue.toml"),
    ),
    (
        "rescue5",
        "Fig. 7: 5 rescuers, 1 explorer, 1 lost robot, 2 rescuers killed at 40 s",
        include_str!("../scenarios/rescue5.toml"),
    ),
    (
        "reinforced",
        "rescue5, then a killed rescuer restarts and a new one joins: back to a pentagon",
        include_str!("../scenarios/reinforced.toml"),
    ),
    (
        "formation",
        "Fig. 5: 1 target, 6 leaders in a hexagon, 2 followers contained",
        include_str!("../scenarios/formation.toml"),
    ),
    (
        "clusters",
        "3 targets of different importance, 15 leaders, 5 followers, a box obstacle",
        include_str!("../scenarios/clusters.toml"),
    ),
    (
        "grape320",
        "Fig. 3: 320 leaders cluster around 5 targets (clustering only)",
        include_str!("../scenarios/grape320.toml"),
    ),
    (
        "impaired",
        "formation with 0.5 s delay, jitter, 20% loss and a switch to a ring",
        include_str!("../scenarios/impaired.toml"),
    ),
];

/// How many draws a start position gets before the last one is kept (see
/// [`Scenario::jittered`] and `[[spawn]]`).
const PLACEMENT_ATTEMPTS: u64 = 64;

/// How errors name the scenario `spec` (a path or a built-in name).
fn scenario_label(spec: &str) -> String {
    if BUILT_IN.iter().any(|(n, _, _)| *n == spec) {
        format!("built-in scenario '{spec}'")
    } else {
        spec.to_string()
    }
}

/// Reads a scenario from a path or a built-in name. Returns (name, scenario).
pub fn load(spec: &str) -> Result<(String, Scenario), InputError> {
    let file = scenario_label(spec);
    if let Some((name, _, text)) = BUILT_IN.iter().find(|(n, _, _)| *n == spec) {
        return parse(text, &file).map(|s| (name.to_string(), s));
    }
    let path = Path::new(spec);
    let text = std::fs::read_to_string(path).map_err(|reason| {
        if reason.kind() == std::io::ErrorKind::NotFound {
            InputError::UnknownScenario {
                spec: spec.to_string(),
                built_in: BUILT_IN
                    .iter()
                    .map(|(name, _, _)| *name)
                    .collect::<Vec<_>>()
                    .join(", "),
            }
        } else {
            InputError::Read {
                file: file.clone(),
                reason,
            }
        }
    })?;
    let name = path
        .file_stem()
        .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
    parse(&text, &file).map(|s| (name, s))
}

/// Reads the scenario `spec` (a path or a built-in name) and lays it out for a run with `seed`,
/// or with its own `run.seed`: every check, the seeded ones included
/// ([`Scenario::check_layout`]), passes before the plan exists.
pub fn plan_run(spec: &str, seed: Option<u64>) -> Result<RunPlan, InputError> {
    let (name, scenario) = load(spec)?;
    let seed = seed.unwrap_or(scenario.run.seed);
    scenario.check_layout(&scenario_label(spec), seed)?;
    Ok(RunPlan::new(name, scenario, seed))
}

/// Parses and validates scenario text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Scenario, InputError> {
    let scenario: Scenario = toml::from_str(text).map_err(|e| InputError::Parse {
        file: file.into(),
        message: e.to_string(),
    })?;
    scenario.validate(file)?;
    Ok(scenario)
}

fn invalid(file: &str, field: impl Into<String>, message: impl Into<String>) -> InputError {
    InputError::Invalid {
        file: file.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// `v` as written in a message: in scientific notation when plain digits would run to dozens.
fn readable(v: f64) -> String {
    if v == 0.0 || (1e-6..1e15).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// Checks that `p` (the field `field`) is a point within reach of the origin.
fn point_in_range(file: &str, field: String, p: [f64; 2]) -> Result<(), InputError> {
    if within_reach(&p) {
        Ok(())
    } else {
        Err(invalid(
            file,
            field,
            format!("expected coordinates within ±{MAX_COORDINATE:e} m, got {p:?}"),
        ))
    }
}

/// The largest team a scenario may describe: robot ids and GRAPE's leader slots (16 bits, one
/// value reserved for "no target") must fit.
pub const MAX_ROBOTS: usize = u16::MAX as usize;

/// The most ticks a run may have. The observer keeps 24 bytes of formation and containment
/// error per tick for the summary and the plots (10⁸ ticks: 2.4 GB, 11.6 days at dt = 10 ms),
/// and with dt ≤ 10 s a tick's simulated time in nanoseconds, the recording's log time, stays
/// below 10¹⁸, inside a u64.
pub const MAX_TICKS: u64 = 100_000_000;

impl Scenario {
    /// How many ticks of `world.dt` the run's duration rounds to (validated to be 1 to
    /// [`MAX_TICKS`]).
    fn duration_ticks(&self) -> f64 {
        (self.run.duration_s / self.world.dt).round()
    }

    /// Checks every section and the team as a whole.
    pub fn validate(&self, file: &str) -> Result<(), InputError> {
        // First, before anything is laid out: how many robots there are.
        let listed = self.targets.len() + self.leaders.len() + self.followers.len();
        let robots = (self.spawn.iter().map(|s| s.count))
            .try_fold(listed + self.joins.len(), usize::checked_add)
            .filter(|&n| n <= MAX_ROBOTS);
        if robots.is_none() {
            return Err(invalid(
                file,
                "spawn",
                format!(
                    "expected at most {MAX_ROBOTS} robots in all, counting every spawn[].count"
                ),
            ));
        }
        let r = &self.run;
        if !(r.duration_s.is_finite() && r.duration_s > 0.0) {
            return Err(invalid(
                file,
                "run.duration_s",
                format!("expected a finite number > 0, got {}", r.duration_s),
            ));
        }
        if !(r.formation_tolerance.is_finite() && r.formation_tolerance > 0.0) {
            return Err(invalid(
                file,
                "run.formation_tolerance",
                format!("expected > 0, got {}", r.formation_tolerance),
            ));
        }
        if !(r.settle_hold_s.is_finite() && (0.0..=r.duration_s).contains(&r.settle_hold_s)) {
            return Err(invalid(
                file,
                "run.settle_hold_s",
                format!(
                    "expected a time in [0, run.duration_s = {}] s, got {}",
                    r.duration_s, r.settle_hold_s
                ),
            ));
        }
        if !(r.hull_margin.is_finite() && r.hull_margin >= 0.0) {
            return Err(invalid(
                file,
                "run.hull_margin",
                format!("expected >= 0, got {}", r.hull_margin),
            ));
        }
        if r.trace_every == 0 {
            return Err(invalid(file, "run.trace_every", "expected >= 1, got 0"));
        }
        if !(r.start_jitter.is_finite() && (0.0..=0.5).contains(&r.start_jitter)) {
            return Err(invalid(
                file,
                "run.start_jitter",
                format!("expected a fraction in [0, 0.5], got {}", r.start_jitter),
            ));
        }
        self.mission.validate(file, r.duration_s)?;
        let obstacles = self.world.validate().map_err(|e| {
            invalid(
                file,
                e.field.clone(),
                format!("expected {}, got {}", e.expected, e.got),
            )
        })?;
        let ticks = self.duration_ticks();
        if !(1.0..=MAX_TICKS as f64).contains(&ticks) {
            return Err(invalid(
                file,
                "run.duration_s",
                format!(
                    "expected 1 to {MAX_TICKS} ticks of world.dt = {} s, got {} s ({} ticks)",
                    readable(self.world.dt),
                    readable(r.duration_s),
                    readable(ticks)
                ),
            ));
        }
        let a = &self.agent;
        a.gains
            .validate()
            .map_err(|e| invalid(file, "agent.gains", e.to_string()))?;
        a.avoidance
            .validate()
            .map_err(|e| invalid(file, "agent.avoidance", e.to_string()))?;
        a.formation
            .validate()
            .map_err(|e| invalid(file, "agent.formation", e.to_string()))?;
        check_weights(file, "agent.grape", &a.grape)?;
        for (field, v) in [
            ("agent.sensing_range", a.sensing_range),
            ("agent.heartbeat_timeout_s", a.heartbeat_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    file,
                    field,
                    format!("expected a finite number > 0, got {v}"),
                ));
            }
        }
        self.net
            .link
            .validate()
            .map_err(|e| invalid(file, "net.link", e.to_string()))?;
        if self.targets.is_empty() {
            return Err(invalid(
                file,
                "targets",
                "expected at least one [[targets]] entry",
            ));
        }
        if self.targets.len() >= u16::MAX as usize {
            return Err(invalid(file, "targets", "too many targets"));
        }
        for (i, t) in self.targets.iter().enumerate() {
            point_in_range(file, format!("targets[{i}].position"), t.position)?;
            if !(t.importance.is_finite() && t.importance > 0.0) {
                return Err(invalid(
                    file,
                    format!("targets[{i}].importance"),
                    format!("expected > 0, got {}", t.importance),
                ));
            }
            if !(t.depart_s.is_finite() && t.depart_s >= 0.0) {
                return Err(invalid(
                    file,
                    format!("targets[{i}].depart_s"),
                    format!("expected a finite time >= 0, got {}", t.depart_s),
                ));
            }
            t.behaviour
                .validate(a.gains.target_speed_bound)
                .map_err(|e| invalid(file, format!("targets[{i}].behaviour"), e.to_string()))?;
            if let Some(f) = &t.formation {
                f.validate()
                    .map_err(|e| invalid(file, format!("targets[{i}].formation"), e.to_string()))?;
            }
        }
        for (i, l) in self.leaders.iter().enumerate() {
            point_in_range(file, format!("leaders[{i}].position"), l.position)?;
            if let Some(w) = &l.grape {
                check_weights(file, &format!("leaders[{i}].grape"), w)?;
            }
        }
        for (i, s) in self.spawn.iter().enumerate() {
            point_in_range(file, format!("spawn[{i}].min"), s.min)?;
            point_in_range(file, format!("spawn[{i}].max"), s.max)?;
            if s.role == Role::Target {
                return Err(invalid(
                    file,
                    format!("spawn[{i}].role"),
                    "expected \"leader\" or \"follower\"",
                ));
            }
            if s.min[0] > s.max[0] || s.min[1] > s.max[1] {
                return Err(invalid(
                    file,
                    format!("spawn[{i}]"),
                    "expected min <= max on both axes",
                ));
            }
            let a = &self.world.arena;
            if (0..2).any(|k| s.min[k] < a.min[k] || s.max[k] > a.max[k]) {
                return Err(invalid(
                    file,
                    format!("spawn[{i}]"),
                    format!(
                        "expected a rectangle inside world.arena {:?}..{:?}, got {:?}..{:?}",
                        a.min, a.max, s.min, s.max
                    ),
                ));
            }
        }
        let leaders = self.leader_positions(0).len();
        if leaders == 0 {
            return Err(invalid(file, "leaders", "expected at least one leader"));
        }
        let schedule = self
            .net
            .topology()
            .compile(leaders + self.joins.len(), self.world.dt)
            .map_err(|e| invalid(file, "net.graph", e.to_string()))?;
        if let Some(leader) = schedule.unreachable_node() {
            return Err(invalid(
                file,
                "net.graph",
                format!(
                    "expected edges that connect every leader, alone or together with those of \
                     net.schedule (GRAPE agrees on one partition only over a connected graph): \
                     no path joins leader {leader} to leader 0"
                ),
            ));
        }
        for (i, f) in self.followers.iter().enumerate() {
            point_in_range(file, format!("followers[{i}].position"), f.position)?;
            check_reachable(
                file,
                &format!("followers[{i}]"),
                f.position,
                &obstacles,
                &self.world,
            )?;
        }
        for (i, j) in self.joins.iter().enumerate() {
            // A robot must join before the run ends: one that never enters has no position.
            if !(j.t.is_finite() && (0.0..r.duration_s).contains(&j.t)) {
                let got = format!("expected a time in [0, {}) s, got {}", r.duration_s, j.t);
                return Err(invalid(file, format!("joins[{i}].t"), got));
            }
            point_in_range(file, format!("joins[{i}].position"), j.position)?;
            check_reachable(
                file,
                &format!("joins[{i}]"),
                j.position,
                &obstacles,
                &self.world,
            )?;
            if let Some(w) = &j.grape {
                check_weights(file, &format!("joins[{i}].grape"), w)?;
            }
        }
        let robots =
            self.targets.len() + leaders + self.joins.len() + self.follower_positions(0).len();
        for (i, s) in self.restarts.iter().enumerate() {
            let killed_before = self.faults.iter().any(|f| f.robot == s.robot && f.t < s.t);
            if !killed_before {
                let got = format!(
                    "expected a robot killed by an earlier [[faults]] entry, got robot {} at {} s",
                    s.robot, s.t
                );
                return Err(invalid(file, format!("restarts[{i}]"), got));
            }
            if !(s.t.is_finite() && s.t <= r.duration_s) {
                let got = format!("expected a time in [0, {}] s, got {}", r.duration_s, s.t);
                return Err(invalid(file, format!("restarts[{i}].t"), got));
            }
            let starts = 1 + self.restarts[..=i]
                .iter()
                .filter(|o| o.robot == s.robot)
                .count();
            if starts > LIVES {
                let got = format!(
                    "expected at most {} restarts of one robot, got a restart number {} of robot {}",
                    LIVES - 1,
                    starts - 1,
                    s.robot
                );
                return Err(invalid(file, format!("restarts[{i}]"), got));
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            if f.robot as usize >= robots {
                let got = format!("expected a robot id below {robots}, got {}", f.robot);
                return Err(invalid(file, format!("faults[{i}].robot"), got));
            }
            if !(f.t.is_finite() && (0.0..=r.duration_s).contains(&f.t)) {
                let got = format!("expected a time in [0, {}] s, got {}", r.duration_s, f.t);
                return Err(invalid(file, format!("faults[{i}].t"), got));
            }
        }
        Ok(())
    }

    /// Whether a robot may start at `p`: inside the arena and more than a robot diameter from
    /// every obstacle.
    fn is_clear_start(&self, p: [f64; 2], obstacles: &[Obstacle]) -> bool {
        let a = &self.world.arena;
        (0..2).all(|i| (a.min[i]..=a.max[i]).contains(&p[i]))
            && obstacles
                .iter()
                .all(|o| o.signed_distance(p) > 2.0 * self.world.robot_radius)
    }

    /// The robots of `role` placed by `[[spawn]]` for `seed`, each with the index of its entry:
    /// uniform in the entry's rectangle, a draw that is not a clear start
    /// ([`Scenario::is_clear_start`]) drawn again, up to [`PLACEMENT_ATTEMPTS`] times (then the
    /// last draw is kept, and [`Scenario::check_layout`] rejects it if no leader can reach it).
    fn spawned_by_entry(
        &self,
        role: Role,
        seed: u64,
        obstacles: &[Obstacle],
    ) -> Vec<(usize, [f64; 2])> {
        let mut out = Vec::new();
        for (g, s) in self
            .spawn
            .iter()
            .enumerate()
            .filter(|(_, s)| s.role == role)
        {
            for i in 0..s.count as u64 {
                // The first attempt keeps the keys of a placement without redraws.
                let place = |attempt: u64| {
                    let purpose = Purpose::Placement as u64;
                    let draw = |axis: u64| match attempt {
                        0 => unit(&[seed, purpose, g as u64, i, axis]),
                        _ => unit(&[seed, purpose, g as u64, i, axis, attempt]),
                    };
                    [
                        s.min[0] + (s.max[0] - s.min[0]) * draw(0),
                        s.min[1] + (s.max[1] - s.min[1]) * draw(1),
                    ]
                };
                let p = (0..PLACEMENT_ATTEMPTS)
                    .map(place)
                    .find(|&p| self.is_clear_start(p, obstacles))
                    .unwrap_or_else(|| place(PLACEMENT_ATTEMPTS - 1));
                out.push((g, p));
            }
        }
        out
    }

    fn spawned(&self, role: Role, seed: u64) -> Vec<[f64; 2]> {
        let obstacles = self.world.validate().unwrap_or_default();
        let by_entry = self.spawned_by_entry(role, seed, &obstacles);
        by_entry.into_iter().map(|(_, p)| p).collect()
    }

    /// The part of validation that depends on the run's seed: every follower that `[[spawn]]`
    /// places for `seed` must be reachable by a leader (the `[[followers]]` entries are checked
    /// by [`Scenario::validate`]).
    pub fn check_layout(&self, file: &str, seed: u64) -> Result<(), InputError> {
        let obstacles = self
            .world
            .validate()
            .map_err(|e| invalid(file, "world", e.to_string()))?;
        for (g, p) in self.spawned_by_entry(Role::Follower, seed, &obstacles) {
            check_reachable(file, &format!("spawn[{g}]"), p, &obstacles, &self.world).map_err(
                |e| match e {
                    InputError::Invalid {
                        file,
                        field,
                        message,
                    } => invalid(&file, field, format!("{message} (placed with seed {seed})")),
                    other => other,
                },
            )?;
        }
        Ok(())
    }

    /// Every leader's initial position: the `[[leaders]]` entries, then the spawned ones.
    pub fn leader_positions(&self, seed: u64) -> Vec<[f64; 2]> {
        let mut v: Vec<[f64; 2]> = self.leaders.iter().map(|l| l.position).collect();
        v.extend(self.spawned(Role::Leader, seed));
        v
    }

    /// Every follower's initial position: the `[[followers]]` entries, then the spawned ones.
    /// `starts` moved by up to `run.start_jitter` of the arena's extent on each axis, drawn from
    /// `seed`; a draw that is not a clear start ([`Scenario::is_clear_start`]) is drawn again (up
    /// to [`PLACEMENT_ATTEMPTS`] times, then the start is kept).
    pub fn jittered(&self, starts: Vec<[f64; 2]>, seed: u64) -> Vec<[f64; 2]> {
        let j = self.run.start_jitter;
        if j == 0.0 {
            return starts;
        }
        let obstacles = self.world.validate().unwrap_or_default();
        let a = &self.world.arena;
        let extent = [a.max[0] - a.min[0], a.max[1] - a.min[1]];
        let clear = |p: [f64; 2]| self.is_clear_start(p, &obstacles);
        let purpose = Purpose::StartJitter as u64;
        let moved = |(i, p): (usize, [f64; 2])| {
            (0..PLACEMENT_ATTEMPTS)
                .map(|attempt| {
                    let d = |axis: u64| {
                        (2.0 * unit(&[seed, purpose, i as u64, attempt, axis]) - 1.0) * j
                    };
                    [p[0] + d(0) * extent[0], p[1] + d(1) * extent[1]]
                })
                .find(|&q| clear(q))
                .unwrap_or(p)
        };
        starts.into_iter().enumerate().map(moved).collect()
    }

    pub fn follower_positions(&self, seed: u64) -> Vec<[f64; 2]> {
        let mut v: Vec<[f64; 2]> = self.followers.iter().map(|f| f.position).collect();
        v.extend(self.spawned(Role::Follower, seed));
        v
    }
}

impl MissionSection {
    fn validate(&self, file: &str, duration_s: f64) -> Result<(), InputError> {
        let positive = |field: &str, v: Option<f64>| match v {
            Some(v) if !(v.is_finite() && v > 0.0) => Err(invalid(
                file,
                format!("mission.{field}"),
                format!("expected a finite distance > 0, got {v}"),
            )),
            _ => Ok(()),
        };
        positive("detection_radius", self.detection_radius)?;
        positive("merge_distance", self.merge_distance)?;
        if let Some(h) = &self.home {
            point_in_range(file, "mission.home.position".into(), h.position)?;
            positive("home.radius", Some(h.radius))?;
        }
        if let Some(t) = self
            .snapshots
            .iter()
            .find(|t| !(t.is_finite() && (0.0..=duration_s).contains(*t)))
        {
            return Err(invalid(
                file,
                "mission.snapshots",
                format!("expected times in [0, {duration_s}] s, got {t}"),
            ));
        }
        Ok(())
    }

    /// What the robots are told of the mission.
    pub fn rules(&self) -> MissionRules {
        MissionRules {
            detection_radius: self.detection_radius,
            merge_distance: self.merge_distance,
        }
    }
}

fn check_weights(file: &str, field: &str, w: &GrapeWeights) -> Result<(), InputError> {
    for (name, v) in [("w_r", w.w_r), ("w_d", w.w_d)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                file,
                format!("{field}.{name}"),
                format!("expected a finite number > 0, got {v}"),
            ));
        }
    }
    Ok(())
}

/// A follower no leader can ever reach: outside the arena or inside an obstacle.
fn check_reachable(
    file: &str,
    field: &str,
    p: [f64; 2],
    obstacles: &[Obstacle],
    world: &WorldConfig,
) -> Result<(), InputError> {
    let a = &world.arena;
    if p[0] < a.min[0] || p[0] > a.max[0] || p[1] < a.min[1] || p[1] > a.max[1] {
        return Err(invalid(
            file,
            format!("{field}.position"),
            format!(
                "no leader can ever reach a follower at {p:?}: it is outside the arena {:?}..{:?}",
                a.min, a.max
            ),
        ));
    }
    if let Some(k) = obstacles
        .iter()
        .position(|o| o.signed_distance(p) < world.robot_radius)
    {
        return Err(invalid(
            file,
            format!("{field}.position"),
            format!(
                "no leader can ever reach a follower at {p:?}: it lies inside world.obstacles[{k}]"
            ),
        ));
    }
    Ok(())
}

/// A validated scenario laid out for one run: bodies by id and each robot's configuration.
pub struct RunPlan {
    /// The scenario's name.
    pub name: String,
    /// The scenario.
    pub scenario: Scenario,
    /// The seed of this run.
    pub seed: u64,
    /// Number of ticks to run.
    pub ticks: u64,
    /// Every body, by id.
    pub bodies: Vec<BodySpec>,
    /// The team layout.
    pub team: Arc<Team>,
    /// Each robot's controller configuration, by id.
    pub agents: Vec<AgentConfig>,
    /// The kills to carry out, in tick order.
    pub faults: Vec<Fault>,
    /// The processes to start mid-run (joins, restarts), in tick order.
    pub starts: Vec<Start>,
    /// What the world watches for as the mission's phases.
    pub phases: PhaseSettings,
    /// What the world needs to measure the team's errors from the camera.
    pub team_errors: TeamErrorSpec,
}

impl RunPlan {
    /// Lays out `scenario` for a run with `seed`.
    pub fn new(name: String, scenario: Scenario, seed: u64) -> RunPlan {
        let mut leaders = scenario.jittered(scenario.leader_positions(seed), seed);
        let first_joiner = leaders.len();
        leaders.extend(scenario.joins.iter().map(|j| j.position));
        let followers = scenario.follower_positions(seed);
        let team = Arc::new(Team {
            targets: scenario
                .targets
                .iter()
                .map(|t| TargetInfo {
                    position: t.position,
                    importance: t.importance,
                    formation: t.formation.clone(),
                    physical: t.physical,
                })
                .collect(),
            leaders: leaders.len(),
            followers: followers.len(),
        });
        let body = |role, position, solid| BodySpec {
            role,
            position,
            solid,
            joins_later: false,
        };
        let mut bodies: Vec<BodySpec> = scenario
            .targets
            .iter()
            .map(|t| body(Role::Target, t.position, t.physical))
            .collect();
        bodies.extend(leaders.iter().enumerate().map(|(slot, p)| BodySpec {
            joins_later: slot >= first_joiner,
            ..body(Role::Leader, *p, true)
        }));
        bodies.extend(followers.iter().map(|p| body(Role::Follower, *p, true)));
        let section = Arc::new(scenario.agent.clone());
        let start_positions = Arc::new(bodies.iter().map(|b| b.position).collect::<Vec<_>>());
        let net = Arc::new(scenario.net.clone());
        let obstacles = Arc::new(scenario.world.obstacles.clone());
        let agents = (0..bodies.len())
            .map(|id| {
                let slot = id.checked_sub(team.targets.len());
                let weights = slot
                    .and_then(|slot| scenario.leaders.get(slot))
                    .and_then(|l| l.grape)
                    .or_else(|| {
                        let joiner = slot?.checked_sub(first_joiner)?;
                        scenario.joins.get(joiner)?.grape
                    })
                    .unwrap_or(scenario.agent.grape);
                AgentConfig {
                    id: id as u32,
                    seed,
                    dt: scenario.world.dt,
                    actuator_limit: scenario.world.actuator_limit,
                    team: team.clone(),
                    section: section.clone(),
                    net: net.clone(),
                    obstacles: obstacles.clone(),
                    weights,
                    behaviour: scenario.targets.get(id).map(|t| t.behaviour.clone()),
                    depart_s: scenario.targets.get(id).map_or(0.0, |t| t.depart_s),
                    mission: scenario.mission.rules(),
                    start_positions: start_positions.clone(),
                }
            })
            .collect();
        let ticks = scenario.duration_ticks() as u64;
        let mut faults: Vec<Fault> = scenario
            .faults
            .iter()
            .map(|f| Fault {
                robot: f.robot,
                tick: (f.t / scenario.world.dt).round() as u64,
            })
            .collect();
        faults.sort_by_key(|f| (f.tick, f.robot));
        let tick_of = |t: f64| (t / scenario.world.dt).round() as u64;
        let p = team.targets.len();
        let mut starts: Vec<Start> = scenario
            .joins
            .iter()
            .enumerate()
            .map(|(j, e)| Start {
                robot: (p + first_joiner + j) as u32,
                tick: tick_of(e.t),
                restart: false,
            })
            .chain(scenario.restarts.iter().map(|r| Start {
                robot: r.robot,
                tick: tick_of(r.t),
                restart: true,
            }))
            .collect();
        starts.sort_by_key(|s| (s.tick, s.robot));
        let phases = PhaseSettings {
            formation_tolerance: scenario.run.formation_tolerance,
            settle_hold_s: scenario.run.settle_hold_s,
            hull_margin: scenario.run.hull_margin,
            home: scenario.mission.home.clone(),
            lost_followers: scenario.mission.detection_radius.is_some(),
        };
        let team_errors = TeamErrorSpec {
            leader_graph: scenario.net.topology(),
            sensing_range: scenario.agent.sensing_range,
            merge_distance: scenario.mission.merge_distance,
        };
        RunPlan {
            name,
            scenario,
            seed,
            ticks,
            bodies,
            team,
            agents,
            faults,
            starts,
            phases,
            team_errors,
        }
    }
}
