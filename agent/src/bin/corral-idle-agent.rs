//! `corral-idle-agent rID RUN < CONFIG.json`: a robot's place in a run without the robot, answering
//! every tick with a zero control; `corral bench` runs it for every robot to time a run's skeleton
//! (its `idle` rows).

fn main() -> std::process::ExitCode {
    corral_agent::process::agent_main("corral-idle-agent", corral_agent::process::run_idle)
}
