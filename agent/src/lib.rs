//! corral-agent: one robot of a corral team.
//!
//! The paper's algorithms as pure functions and state machines without I/O (GRAPE clustering,
//! formation shapes, the CFT and containment laws, DAPF avoidance, target motion), and the
//! agent's per-tick step that combines them. The same code runs inside a robot's own process and
//! inside the in-process reference.

pub mod agent;
pub mod avoidance;
pub mod config;
pub mod delay_weight;
pub mod discrete;
pub mod formation;
pub mod gains;
pub mod grape;
pub mod heard;
pub mod laws;
pub mod liveness;
pub mod mission;
pub mod process;
pub mod reception;
pub mod runner;
pub mod target_estimate;
pub mod target_motion;
