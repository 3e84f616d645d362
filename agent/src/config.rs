//! What a robot's controller is told when it starts: the shared `[agent]` section of a scenario,
//! the team it belongs to, and its own part (role, GRAPE weights, a target's behaviour).

use std::sync::Arc;

use broker_free_net::geometry::ObstacleShape;
use broker_free_net::message::{RobotId, Role};
use broker_free_net::net_config::NetConfig;
use serde::{Deserialize, Serialize};

use crate::avoidance::AvoidanceParams;
use crate::formation::FormationShape;
use crate::gains::Gains;
use crate::grape::LeaderWeights;
use crate::mission::MissionRules;
use crate::target_motion::TargetBehaviour;

/// GRAPE's weights of eq. (3) for one leader: w_r^i scales the shared reward, w_d^i the distance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrapeWeights {
    /// w_r^i > 0: weight of the target's importance shared among the cluster.
    #[serde(default = "one")]
    pub w_r: f64,
    /// w_d^i > 0: weight of the distance to the target (per metre).
    #[serde(default = "one")]
    pub w_d: f64,
}

fn one() -> f64 {
    1.0
}

impl From<GrapeWeights> for LeaderWeights {
    fn from(w: GrapeWeights) -> LeaderWeights {
        LeaderWeights {
            reward: w.w_r,
            distance: w.w_d,
        }
    }
}

impl Default for GrapeWeights {
    fn default() -> Self {
        GrapeWeights { w_r: 1.0, w_d: 1.0 }
    }
}

/// `[agent]`: the controller settings every robot of the run shares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSection {
    /// `[agent.gains]`: Q, R, μ, η, σ, c(0) of eqs. (18) and (24).
    #[serde(default)]
    pub gains: Gains,
    /// `[agent.avoidance]`: θ_c, d_c, θ_o, d_o of eqs. (27)–(30).
    #[serde(default)]
    pub avoidance: AvoidanceParams,
    /// `[agent.formation]`: the default formation of every cluster (a target may override it).
    #[serde(default = "default_formation")]
    pub formation: FormationShape,
    /// `[agent.grape]`: default GRAPE weights (a leader may override them).
    #[serde(default)]
    pub grape: GrapeWeights,
    /// Sensing radius (m): a follower hears leaders and followers within it (Assumption 4).
    #[serde(default = "default_sensing_range")]
    pub sensing_range: f64,
    /// A leader decides that a neighbour is gone after hearing nothing from it for this long (s).
    #[serde(default = "default_heartbeat_timeout")]
    pub heartbeat_timeout_s: f64,
    /// Leaders cluster but do not move (as in Fig. 3). Default false.
    #[serde(default)]
    pub clustering_only: bool,
    /// Every leader's state carries the freshest estimate it has of its cluster's target, so a
    /// leader that does not hear the target is pinned to what its neighbours relay; estimates
    /// age from the target's own send tick and count until the heartbeat timeout
    /// (`crate::target_estimate`). Default true; false: a leader is pinned only to a target it
    /// hears (a_ik of eq. 15 as `net.target_links` says), the paper's structure.
    #[serde(default = "yes")]
    pub target_relay: bool,
    /// With `target_relay`, a leader puts its target where the estimate's velocity has taken
    /// it since the target sent it, rather than where it was then.
    #[serde(default)]
    pub extrapolate_target: bool,
}

fn default_formation() -> FormationShape {
    FormationShape::Polygon {
        radius: 1.0,
        phase: 0.0,
        rotation_rate: 0.0,
        radius_rate: 0.0,
    }
}
fn default_sensing_range() -> f64 {
    3.0
}
fn default_heartbeat_timeout() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

impl Default for AgentSection {
    fn default() -> Self {
        AgentSection {
            gains: Gains::default(),
            avoidance: AvoidanceParams::default(),
            formation: default_formation(),
            grape: GrapeWeights::default(),
            sensing_range: default_sensing_range(),
            heartbeat_timeout_s: default_heartbeat_timeout(),
            clustering_only: false,
            target_relay: true,
            extrapolate_target: false,
        }
    }
}

/// A target as the leaders are told about it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetInfo {
    /// Where it starts (m).
    pub position: [f64; 2],
    /// r_k: its importance in eq. (3).
    pub importance: f64,
    /// The formation its cluster takes, if not the default one.
    pub formation: Option<FormationShape>,
    /// Whether it is a robot with a body that others avoid (an explorer), not a virtual point.
    pub physical: bool,
}

/// The team: who is who. Ids are laid out as in the paper: targets `0..p`, then the leader slots,
/// then the followers, so a role and a leader's GRAPE slot follow from the id alone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Team {
    /// The targets, id `k` is `targets[k]`.
    pub targets: Vec<TargetInfo>,
    /// Number of leader slots (ids `p..p + leaders`).
    pub leaders: usize,
    /// Number of followers (the ids after the leaders).
    pub followers: usize,
}

impl Team {
    /// Number of robots of every role.
    pub fn robots(&self) -> usize {
        self.targets.len() + self.leaders + self.followers
    }

    /// The role of robot `id`, if it belongs to the team.
    pub fn role_of(&self, id: RobotId) -> Option<Role> {
        let id = id as usize;
        let p = self.targets.len();
        if id < p {
            Some(Role::Target)
        } else if id < p + self.leaders {
            Some(Role::Leader)
        } else if id < self.robots() {
            Some(Role::Follower)
        } else {
            None
        }
    }

    /// The GRAPE slot (index into the partition) of leader `id`.
    pub fn leader_slot(&self, id: RobotId) -> Option<usize> {
        (self.role_of(id) == Some(Role::Leader)).then(|| id as usize - self.targets.len())
    }

    /// The id of the leader in GRAPE slot `slot`.
    pub fn leader_id(&self, slot: usize) -> RobotId {
        (self.targets.len() + slot) as RobotId
    }

    /// The formation of target `k`'s cluster.
    pub fn formation_of<'a>(&'a self, k: usize, default: &'a FormationShape) -> &'a FormationShape {
        self.targets
            .get(k)
            .and_then(|t| t.formation.as_ref())
            .unwrap_or(default)
    }
}

/// Everything one robot's controller is given at start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    /// This robot's id.
    pub id: RobotId,
    /// The run's seed: every random draw is derived from it.
    pub seed: u64,
    /// The world's time step (s).
    pub dt: f64,
    /// The actuator limit σ_max (m/s): the agent saturates its own control to it.
    pub actuator_limit: f64,
    /// Who is who.
    pub team: Arc<Team>,
    /// The shared controller settings.
    pub section: Arc<AgentSection>,
    /// The network: graph, its schedule and the link model.
    pub net: Arc<NetConfig>,
    /// The static obstacles, known to every robot (DAPF, eq. 28).
    pub obstacles: Arc<Vec<ObstacleShape>>,
    /// This leader's GRAPE weights.
    pub weights: GrapeWeights,
    /// A target's motion.
    pub behaviour: Option<TargetBehaviour>,
    /// A target holds still until this time (s), then follows its behaviour.
    pub depart_s: f64,
    /// The search-and-rescue rules: lost followers, merging clusters.
    pub mission: MissionRules,
    /// Every body's position at t = 0, by id: what the camera shows before the first tick, so
    /// a robot subscribes to the peers near it before anyone publishes.
    pub start_positions: Arc<Vec<[f64; 2]>>,
}

/// Robot `id` of a team of 1 target, 2 leaders and 3 followers (ids 0, 1–2, 3–5) with `start`
/// positions and default settings: the smallest team with every role, for unit tests.
#[cfg(test)]
pub(crate) fn small_team_config(id: RobotId, start: &[[f64; 2]]) -> AgentConfig {
    let target = TargetInfo {
        position: start[0],
        importance: 1.0,
        formation: None,
        physical: false,
    };
    AgentConfig {
        id,
        seed: 1,
        dt: 0.01,
        actuator_limit: 1.0,
        team: Arc::new(Team {
            targets: vec![target],
            leaders: 2,
            followers: 3,
        }),
        section: Arc::new(AgentSection::default()),
        net: Arc::default(),
        obstacles: Arc::default(),
        weights: GrapeWeights { w_r: 1.0, w_d: 1.0 },
        behaviour: None,
        depart_s: 0.0,
        mission: MissionRules::default(),
        start_positions: Arc::new(start.to_vec()),
    }
}
