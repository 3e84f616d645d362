//! `rogue-quit rID RUN < CONFIG.json`: a robot whose process ends on its own, with an error, at its
//! first tick, without any fault in the scenario. It is `rogue-hang` (found next to itself) told so
//! through the environment.

fn main() -> std::process::ExitCode {
    corral_tests::become_sibling("rogue-quit", "rogue-hang", &[("CORRAL_ROGUE_QUIT", "1")])
}
