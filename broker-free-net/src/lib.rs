//! broker-free-net: corral's wire.
//!
//! Message types as plain `#[repr(C)]` data, the `Transport` trait with its back ends, the link
//! model applied on the receiving side (delay, jitter, loss, topology and its switching), and what
//! world and agents share of the arena: obstacle shapes, localization and the targets' merge
//! groups.

pub mod by_id;
pub mod flapping;
pub mod geometry;
pub mod graph;
pub mod iceoryx;
pub mod link;
pub mod localization;
pub mod memory;
pub mod message;
pub mod net_config;
pub mod seeded;
pub mod target_groups;
pub mod transport;
