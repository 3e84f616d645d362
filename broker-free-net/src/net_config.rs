//! The network's section of a scenario, `[net]`: the leaders' communication graph, its switching
//! schedule, its partitions and the link model.

use serde::{Deserialize, Serialize};

use crate::flapping::Flapping;
use crate::graph::{GraphSchedule, GraphSpec, Switch};
use crate::link::LinkConfig;
use crate::partition::Partition;

/// `[net]`: who can hear whom and how well.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// The graph among the leaders at t = 0 (node i is the i-th leader). Targets are heard as
    /// `target_links` says; followers hear leaders and followers within the sensing range.
    /// Default complete.
    #[serde(default)]
    pub graph: GraphSpec,
    /// `[[net.schedule]]`: `{ t, graph }` entries that switch the leaders' graph at time t (s).
    #[serde(default)]
    pub schedule: Vec<Switch>,
    /// `[net.link]`: delay, jitter and loss on every link.
    #[serde(default)]
    pub link: LinkConfig,
    /// `[net.flapping]`: the leaders' graph switches every period among random connected
    /// graphs (instead of `schedule`); the launcher writes them out as the schedule.
    #[serde(default)]
    pub flapping: Option<Flapping>,
    /// `[[net.partitions]]`: `{ t, until, groups }` entries that cut every link between robots
    /// of different groups from t until `until` (s); see [`crate::partition`].
    #[serde(default)]
    pub partitions: Vec<Partition>,
    /// Which leaders hear each target (a_ik of eq. 15): `"all"` (default) or `"one"`.
    #[serde(default)]
    pub target_links: TargetLinks,
}

/// Which leaders hear the targets: a_ik of eq. (15).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetLinks {
    /// Every leader hears every target (the default).
    #[default]
    All,
    /// Target k is heard by one leader, the one in slot k mod the number of leader slots, as in
    /// the paper's case study ("the virtual target transmits its own relative location to one
    /// of the rescuers"); the others are pinned to the estimates their neighbours relay
    /// (`agent.target_relay`) or, without relays, follow it through the leaders' graph
    /// (Assumption 3: the target is the root of its cluster's graph), where a cluster that does
    /// not hold that leader has no root. Merged targets (Remark 5) are followed through the ones
    /// a leader knows.
    One,
}

impl TargetLinks {
    /// Whether the leader in `slot` of `leaders` slots hears target `target`.
    pub fn hears(self, target: usize, slot: usize, leaders: usize) -> bool {
        match self {
            TargetLinks::All => true,
            TargetLinks::One => leaders > 0 && slot == target % leaders,
        }
    }
}

impl NetConfig {
    /// The leaders' graph and its switches, ready to compile.
    pub fn topology(&self) -> GraphSchedule {
        GraphSchedule {
            graph: self.graph.clone(),
            schedule: self.schedule.clone(),
        }
    }
}
