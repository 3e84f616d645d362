//! The network's section of a scenario, `[net]`: the leaders' communication graph, its switching
//! schedule and the link model.

use serde::{Deserialize, Serialize};

use crate::graph::{GraphSchedule, GraphSpec, Switch};
use crate::link::LinkConfig;

/// `[net]`: who can hear whom and how well.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// The graph among the leaders at t = 0 (node i is the i-th leader). Targets are heard by every
    /// leader; followers hear leaders and followers within the sensing range. Default complete.
    #[serde(default)]
    pub graph: GraphSpec,
    /// `[[net.schedule]]`: `{ t, graph }` entries that switch the leaders' graph at time t (s).
    #[serde(default)]
    pub schedule: Vec<Switch>,
    /// `[net.link]`: delay, jitter and loss on every link.
    #[serde(default)]
    pub link: LinkConfig,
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
