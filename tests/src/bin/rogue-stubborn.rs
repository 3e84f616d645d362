//! `rogue-stubborn rID RUN < CONFIG.json`: `rogue-hang` with SIGTERM ignored, so only SIGKILL ends
//! it. The ignored disposition survives `exec`, so this program sets it and becomes `rogue-hang`
//! (found next to itself) with the same arguments and input.

use std::os::unix::process::CommandExt;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let Some(hang) = corral_tests::next_to_this_program("rogue-hang") else {
        eprintln!("rogue-stubborn: cannot locate rogue-hang");
        return ExitCode::FAILURE;
    };
    // SAFETY: setting a signal's disposition to "ignore" installs no handler.
    unsafe {
        libc::signal(libc::SIGTERM, libc::SIG_IGN);
    }
    let error = Command::new(&hang).args(std::env::args_os().skip(1)).exec();
    eprintln!("rogue-stubborn: starting {}: {error}", hang.display());
    ExitCode::FAILURE
}
