//! `rogue-uncounted RUN < CONFIG.json`: a robot that dies, by SIGKILL, between sending its
//! control for a tick and counting it on the clock segment. It is `rogue-vanish` (found next to
//! itself) told so through the environment.

use std::os::unix::process::CommandExt;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let Some(vanish) = corral_tests::next_to_this_program("rogue-vanish") else {
        eprintln!("rogue-uncounted: cannot locate rogue-vanish");
        return ExitCode::FAILURE;
    };
    let error = Command::new(&vanish)
        .args(std::env::args_os().skip(1))
        .env("CORRAL_ROGUE_UNCOUNTED", "1")
        .exec();
    eprintln!("rogue-uncounted: starting {}: {error}", vanish.display());
    ExitCode::FAILURE
}
