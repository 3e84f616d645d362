//! broker-free-net: corral's wire.
//!
//! Message types as plain `#[repr(C)]` data, the `Transport` trait with its back ends, the link
//! model applied on the receiving side (delay, jitter, loss, topology and its switching) and the
//! obstacle shapes that world and agents share; the lockstep clock's wake-up ([`broadcast`]) and
//! its floor ([`floor`]).

pub mod broadcast;
pub mod by_id;
pub mod floor;
pub mod geometry;
pub mod graph;
pub mod iceoryx;
pub mod link;
pub mod localization;
pub mod memory;
pub mod message;
pub mod net_config;
pub mod seeded;
pub mod transport;
