//! broker-free-net: corral's wire.
//!
//! Message types as plain `#[repr(C)]` data, the `Transport` trait with its back ends, the link
//! model applied on the receiving side (delay, jitter, loss, topology and its switching, partitions), what
//! world and agents share of the arena (obstacle shapes, localization, the targets' merge
//! groups), and the lockstep clock's wake-up ([`broadcast`]) and its floor ([`floor`]).

pub mod broadcast;
pub mod by_id;
pub mod flapping;
pub mod floor;
pub mod geometry;
pub mod graph;
pub mod iceoryx;
pub mod link;
pub mod localization;
pub mod memory;
pub mod message;
pub mod net_config;
pub mod partition;
pub mod run_name;
pub mod seeded;
pub mod target_groups;
pub mod tick;
pub mod transport;
pub mod zenoh;
