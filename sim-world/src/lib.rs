//! corral-world: the world every robot lives in.
//!
//! Single-integrator motion with actuator saturation (eq. 1, ‖u_i‖ ≤ σ_max), static obstacles,
//! the localization published to the robots, and the observer that measures what the paper
//! promises (the team's formation and containment errors from the camera, control effort,
//! safety) and records events.

pub mod config;
pub mod effort;
pub mod events;
pub mod hull;
pub mod motion;
pub mod observer;
pub mod pacing;
pub mod phases;
pub mod plan;
pub mod process;
pub mod recorder;
pub mod simulation;
pub mod team_error;
pub mod tick_time;
