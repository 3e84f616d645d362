//! Scenario files: the TOML an experimenter writes, parsed into typed sections with defaults
//! and checked before anything starts.
//!
//! A scenario is the sections of the crates side by side — `[world]` (corral-world),
//! `[net]` (broker-free-net), `[agent]` (corral-agent) — plus `[run]` and the team:
//! `[[targets]]`, `[[leaders]]`, `[[followers]]` and `[[spawn]]` groups placed at random.
//! Unknown fields are errors, and every error names the file, the field and what was expected.

mod built_in;
mod feasibility;
mod placement;
mod plan;
mod sections;
mod validate;

use std::path::Path;

pub use built_in::{BUILT_IN, text as built_in_text};
pub(crate) use feasibility::{NewsTiming, components_among, final_leader_graph, final_leader_hops};
pub use plan::RunPlan;
pub(crate) use plan::flapped;
pub use sections::{
    FaultEntry, FollowerEntry, JoinEntry, LeaderEntry, MissionSection, RestartEntry, RunSection,
    Scenario, SpawnEntry, TargetEntry,
};

use crate::catalog;
use crate::input_error::InputError;

/// Reads a scenario from a path or a built-in name. Returns (name, scenario).
pub fn load(spec: &str) -> Result<(String, Scenario), InputError> {
    let source = catalog::read(BUILT_IN, spec, "scenario")?;
    parse(&source.text, &source.label).map(|s| (source.name, s))
}

/// Reads the scenario `spec` (a path or a built-in name) and lays it out for a run with `seed`,
/// or with its own `run.seed`: every check, the seeded ones included
/// ([`Scenario::check_layout`]), passes before the plan exists.
pub fn plan_run(spec: &str, seed: Option<u64>) -> Result<RunPlan, InputError> {
    let (name, scenario) = load(spec)?;
    let seed = seed.unwrap_or(scenario.run.seed);
    scenario.check_layout(&catalog::label(BUILT_IN, spec, "scenario"), seed)?;
    Ok(RunPlan::new(name, scenario, seed))
}

/// The base scenario's text and how errors name it: a built-in's, or a file's relative to the
/// directory `dir` of the file that names it (`file`, an experiment or a stress profile).
pub fn base_text(base: &str, dir: &Path, file: &str) -> Result<(String, String), InputError> {
    if let Some(text) = catalog::find(BUILT_IN, base) {
        return Ok((text.to_string(), format!("built-in scenario '{base}'")));
    }
    let path = dir.join(base);
    let text = std::fs::read_to_string(&path).map_err(|e| InputError::Invalid {
        file: file.into(),
        field: "base".into(),
        message: format!(
            "{}: neither a built-in scenario nor a readable file ({e})",
            path.display()
        ),
    })?;
    Ok((text, path.display().to_string()))
}

/// Parses and validates scenario text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Scenario, InputError> {
    let scenario: Scenario = toml::from_str(text).map_err(|e| InputError::Parse {
        file: file.into(),
        message: e.to_string(),
    })?;
    scenario.validate(file)?;
    Ok(scenario)
}

/// The largest team a scenario may describe: robot ids and GRAPE's leader slots (16 bits, one
/// value reserved for "no target") must fit.
pub const MAX_ROBOTS: usize = u16::MAX as usize;

/// The most ticks a run may have. The observer keeps 120 bytes of errors and effort per tick for
/// the summary and the plots (`corral_world::observer::ErrorSample`; 2·10⁷ ticks: 2.4 GB, 2.3
/// days at dt = 10 ms), and with dt ≤ 10 s a tick's simulated time in nanoseconds, the
/// recording's log time, stays below 10¹⁸, inside a u64.
pub const MAX_TICKS: u64 = 20_000_000;

#[cfg(test)]
mod tests {
    #[test]
    fn max_ticks_bounds_what_the_observer_keeps() {
        let sample = std::mem::size_of::<corral_world::observer::ErrorSample>();
        assert_eq!(sample, 120, "update MAX_TICKS' memory figure");
        assert!(super::MAX_TICKS as usize * sample <= 2_400_000_000);
    }
}
