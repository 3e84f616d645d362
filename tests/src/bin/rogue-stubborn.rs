//! `rogue-stubborn rID RUN < CONFIG.json`: `rogue-hang` with SIGTERM ignored, so only SIGKILL ends
//! it. The ignored disposition survives `exec`, so this program sets it and becomes `rogue-hang`
//! (found next to itself) with the same arguments and input.

fn main() -> std::process::ExitCode {
    // SAFETY: setting a signal's disposition to "ignore" installs no handler.
    unsafe {
        libc::signal(libc::SIGTERM, libc::SIG_IGN);
    }
    corral_tests::become_sibling("rogue-stubborn", "rogue-hang", &[])
}
