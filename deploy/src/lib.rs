//! corral's launcher as a library: scenarios, runs, summaries, benchmarks. The `corral` binary
//! only parses arguments and calls into these modules.

pub mod bench;
pub mod catalog;
pub mod check;
pub mod experiment;
pub mod figures;
pub mod fleet;
pub mod grape_cmd;
pub mod input_error;
pub mod live;
pub mod processes;
pub mod progress;
pub mod reference;
pub mod rogue;
pub mod run;
pub mod scenario;
pub mod stress;
pub mod summary;
pub mod trials;
