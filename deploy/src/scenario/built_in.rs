//! The scenarios that ship with corral, by name.

/// The built-in scenarios: (name, one-line description, TOML).
pub const BUILT_IN: &[(&str, &str, &str)] = &[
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
