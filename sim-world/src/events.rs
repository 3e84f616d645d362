//! What happened during a run, in simulated time: the summary's `events` list.

use serde::{Deserialize, Serialize};

/// One event of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Simulated time (s).
    pub t: f64,
    /// What happened: `clustered`, `formed`, `contained`, `rejected_control`, `kill`, …
    pub kind: String,
    /// The robot concerned, if one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot: Option<u32>,
    /// Free-form detail.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

impl Event {
    /// An event of `kind` at `t` about `robot`.
    pub fn new(t: f64, kind: &str, robot: Option<u32>) -> Event {
        Event {
            t,
            kind: kind.to_string(),
            robot,
            detail: None,
        }
    }

    /// The same event with `detail` attached.
    pub fn with_detail(mut self, detail: impl Into<String>) -> Event {
        self.detail = Some(detail.into());
        self
    }
}
