//! `rogue-quit rID RUN < CONFIG.json`: a robot whose process ends on its own, with an error, at its
//! first tick, without any fault in the scenario. It is `rogue-hang` (found next to itself) told so
//! through the environment.

use std::os::unix::process::CommandExt;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let Some(hang) = corral_tests::next_to_this_program("rogue-hang") else {
        eprintln!("rogue-quit: cannot locate rogue-hang");
        return ExitCode::FAILURE;
    };
    let error = Command::new(&hang)
        .args(std::env::args_os().skip(1))
        .env("CORRAL_ROGUE_QUIT", "1")
        .exec();
    eprintln!("rogue-quit: starting {}: {error}", hang.display());
    ExitCode::FAILURE
}
