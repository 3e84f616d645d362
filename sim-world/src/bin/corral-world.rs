//! `corral-world PLAN.json`: the world process of a run, started by `corral run`.

use std::process::ExitCode;

use corral_world::plan::WorldPlan;

fn main() -> ExitCode {
    broker_free_net::iceoryx::quiet_logs();
    broker_free_net::zenoh::session::logs_from_env();
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: corral-world PLAN.json");
        return ExitCode::from(2);
    };
    let plan: WorldPlan = match std::fs::read_to_string(&path)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(plan) => plan,
        Err(e) => {
            eprintln!("corral-world: {path}: {e}");
            return ExitCode::from(2);
        }
    };
    match corral_world::process::run(&plan) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("corral-world: {e}");
            ExitCode::FAILURE
        }
    }
}
