//! The scenarios that ship with corral, by name.

use crate::catalog::{self, BuiltIn};
use crate::input_error::InputError;

/// The built-in scenarios: (name, one-line description, TOML).
pub const BUILT_IN: &[BuiltIn] = &[
    (
        "rescue",
        "Fig. 13: 2 explorers, 7 rescuers in two clusters, 3 lost robots, merge and return to base",
        include_str!("../../scenarios/rescue.toml"),
    ),
    (
        "rescue5",
        "Fig. 7: 5 rescuers, 1 explorer, 1 lost robot, 2 rescuers killed at 40 s",
        include_str!("../../scenarios/rescue5.toml"),
    ),
    (
        "rescue10",
        "Section IV with 10 rescuers around a still explorer: the base of Figs. 8-10",
        include_str!("../../scenarios/rescue10.toml"),
    ),
    (
        "reinforced",
        "rescue5, then a killed rescuer restarts and a new one joins: back to a pentagon",
        include_str!("../../scenarios/reinforced.toml"),
    ),
    (
        "formation",
        "Fig. 5: 1 target, 6 leaders in a hexagon, 2 followers contained",
        include_str!("../../scenarios/formation.toml"),
    ),
    (
        "clusters",
        "3 targets of different importance, 15 leaders, 5 followers, a box obstacle",
        include_str!("../../scenarios/clusters.toml"),
    ),
    (
        "stress",
        "clusters with importances 200 : 250 : 300: the team of the stress profiles",
        include_str!("../../scenarios/stress.toml"),
    ),
    (
        "crowd",
        "450 leaders and 50 followers around 10 targets: the stress profile crowd's team",
        include_str!("../../scenarios/crowd.toml"),
    ),
    (
        "grape320",
        "Fig. 3: 320 leaders cluster around 5 targets (clustering only)",
        include_str!("../../scenarios/grape320.toml"),
    ),
    (
        "impaired",
        "formation with 0.5 s delay, jitter, 20% loss and a switch to a ring",
        include_str!("../../scenarios/impaired.toml"),
    ),
];

/// The TOML of built-in scenario `name` (`corral scenarios --show NAME`), to start one's own
/// from.
pub fn text(name: &str) -> Result<&'static str, InputError> {
    catalog::find(BUILT_IN, name).ok_or_else(|| InputError::UnknownBuiltIn {
        name: name.to_string(),
        built_in: catalog::names(BUILT_IN),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::parse;

    #[test]
    fn every_built_in_shown_parses_back_and_an_unknown_name_is_named() {
        for (name, _, _) in BUILT_IN {
            let shown = text(name).expect("a built-in");
            parse(shown, name).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let error = text("resuce").expect_err("no such built-in").to_string();
        assert!(
            error.starts_with("resuce: not a built-in scenario"),
            "{error}"
        );
        assert!(error.contains("rescue, rescue5"), "{error}");
    }
}
