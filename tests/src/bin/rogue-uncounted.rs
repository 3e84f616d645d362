//! `rogue-uncounted RUN < CONFIG.json`: a robot that dies, by SIGKILL, between sending its
//! control for a tick and counting it on the clock segment. It is `rogue-vanish` (found next to
//! itself) told so through the environment.

fn main() -> std::process::ExitCode {
    corral_tests::become_sibling(
        "rogue-uncounted",
        "rogue-vanish",
        &[("CORRAL_ROGUE_UNCOUNTED", "1")],
    )
}
