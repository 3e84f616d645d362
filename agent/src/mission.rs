//! The rules of the search-and-rescue case study (Section IV) that change how robots behave: a
//! lost follower waits until an explorer finds it, and clusters whose targets come close merge
//! into one that tracks the targets' centroid (Remark 5).

use serde::{Deserialize, Serialize};

pub use broker_free_net::target_groups::TargetGroups;

/// The mission's rules, as every robot is told them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionRules {
    /// An explorer finds a lost follower within this distance (m): its broadcast reaches the
    /// follower only that far. `None`: followers are not lost and move from the start.
    pub detection_radius: Option<f64>,
    /// Remark 5: targets closer than this (m) become one combined target, for good. `None`:
    /// clusters never merge.
    pub merge_distance: Option<f64>,
}
