//! `corral check SCENARIO`: what a scenario that passed every check describes, in a few lines,
//! so that a user sees what corral understood before running it:
//!
//! ```text
//! impaired: ok (seed 3)
//!   robots    9: 1 target, 6 leaders, 2 followers
//!   time      40 s = 4000 ticks of dt = 0.01 s
//!   graph     { kind = "harary", k = 3 } among the 6 leaders, then { kind = "ring" } from 10 s
//!   link      delay 0.5 s, jitter { kind = "uniform", half_width_s = 0.05 }, loss { kind = "bernoulli", p = 0.2 }
//!   events    no faults, no joins, no restarts
//! ```
//!
//! Graphs, jitter and loss are written as the scenario's own TOML would write them.

use broker_free_net::graph::GraphSpec;
use broker_free_net::link::GrapeLinkConfig;
use serde::Serialize;

use crate::scenario::RunPlan;

/// `value` as an inline TOML table as a scenario writes it, `kind` first (`{ kind = "harary",
/// k = 3 }`), or its debug form if TOML cannot hold it.
fn inline(value: &(impl Serialize + std::fmt::Debug)) -> String {
    let Ok(toml::Value::Table(table)) = toml::Value::try_from(value) else {
        return format!("{value:?}");
    };
    let kind = table.get("kind").into_iter().map(|v| ("kind", v));
    let rest = table.iter().filter(|(k, _)| *k != "kind");
    let fields: Vec<String> = kind
        .chain(rest.map(|(k, v)| (k.as_str(), v)))
        .map(|(k, v)| format!("{k} = {v}"))
        .collect();
    format!("{{ {} }}", fields.join(", "))
}

/// Edge lists longer than this are shown by their length.
const EDGES_SHOWN: usize = 8;

/// A graph as [`inline`] writes it, a long edge list by its length.
fn graph(spec: &GraphSpec) -> String {
    match spec {
        GraphSpec::Edges { edges } if edges.len() > EDGES_SHOWN => {
            format!("{{ kind = \"edges\", edges = [{} edges] }}", edges.len())
        }
        _ => inline(spec),
    }
}

/// `n` and the noun, plural unless `n` is 1: `1 target`, `6 leaders`.
fn count(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// `what` of a list of (robot, time) entries: `no faults`, or `faults: robot 2 at 40 s, …`.
fn timed(what: &str, entries: impl Iterator<Item = (u32, f64)>) -> String {
    let listed: Vec<String> = entries
        .map(|(robot, t)| format!("robot {robot} at {t} s"))
        .collect();
    if listed.is_empty() {
        format!("no {what}")
    } else {
        format!("{what}: {}", listed.join(", "))
    }
}

/// What `plan` describes, one line per part (robots, time, graph, link, events), after a first
/// line naming it.
pub fn describe(plan: &RunPlan) -> String {
    let s = &plan.scenario;
    let team = &plan.team;
    let joining = s.joins.len();
    let starting_leaders = team.leaders - joining;
    let mut robots = format!(
        "{}: {}, {}, {}",
        team.robots(),
        count(team.targets.len(), "target", "targets"),
        count(team.leaders, "leader", "leaders"),
        count(team.followers, "follower", "followers"),
    );
    if joining > 0 {
        let verb = if joining == 1 { "joins" } else { "join" };
        robots += &format!(" ({joining} of the leaders {verb} later)");
    }
    let mut graph = format!(
        "{} among the {}",
        graph(&s.net.graph),
        count(team.leaders, "leader", "leaders")
    );
    for switch in &s.net.schedule {
        graph += &format!(", then {} from {} s", self::graph(&switch.graph), switch.t);
    }
    if let Some(f) = &s.net.flapping {
        let until = f.until_s.map_or(String::new(), |u| format!(" until {u} s"));
        graph += &format!(
            ", flapping every {} s{until} among random connected graphs (each other pair with p = {})",
            f.period_s, f.edge_probability
        );
    }
    for p in &s.net.partitions {
        let until = p
            .until
            .map_or("never healing".to_string(), |u| format!("until {u} s"));
        let groups: Vec<String> = p.groups.iter().map(|g| format!("{g:?}")).collect();
        graph += &format!(
            "; split into {} from {} s, {until}",
            groups.join(" | "),
            p.t
        );
    }
    let link = &s.net.link;
    let mut link_line = format!(
        "delay {} s, jitter {}, loss {}",
        link.delay_s,
        inline(&link.jitter),
        inline(&link.loss)
    );
    if link.duplicate_p > 0.0 {
        link_line += &format!(", duplicates {}", link.duplicate_p);
    }
    if let Some(capacity) = link.capacity_per_tick {
        link_line += &format!(", at most {capacity} per link and tick");
    }
    if !link.overrides.is_empty() {
        link_line += &format!(
            ", {} for some links",
            count(link.overrides.len(), "override", "overrides")
        );
    }
    if let Some(grape) = &link.grape {
        link_line += "; GRAPE's messages on links of their own";
        let fields = GrapeLinkConfig {
            overrides: Vec::new(),
            ..grape.clone()
        };
        if fields != GrapeLinkConfig::default() {
            link_line += &format!(" with {}", inline(&fields));
        }
        if !grape.overrides.is_empty() {
            link_line += &format!(
                ", {} for some of them",
                count(grape.overrides.len(), "override", "overrides")
            );
        }
    }
    // The first placed leader is the first id after the targets.
    let first_joiner = (team.targets.len() + starting_leaders) as u32;
    let events = [
        timed("faults", s.faults.iter().map(|f| (f.robot, f.t))),
        timed(
            "joins",
            s.joins
                .iter()
                .enumerate()
                .map(|(j, e)| (first_joiner + j as u32, e.t)),
        ),
        timed("restarts", s.restarts.iter().map(|r| (r.robot, r.t))),
    ];
    let lines = [
        format!("{}: ok (seed {})", plan.name, plan.seed),
        format!("  robots    {robots}"),
        format!(
            "  time      {} s = {} ticks of dt = {} s",
            s.run.duration_s, plan.ticks, s.world.dt
        ),
        format!("  graph     {graph}"),
        format!("  link      {link_line}"),
        format!("  events    {}", events.join("; ")),
    ];
    lines.join("\n") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::plan_run;
    use broker_free_net::link::{LinkOverride, Loss};

    fn described(name: &str) -> String {
        describe(&plan_run(name, None).expect("a valid built-in"))
    }

    #[test]
    fn check_tells_the_team_the_time_the_graph_the_link_and_the_events() {
        let formation = described("formation");
        assert!(
            formation.starts_with("formation: ok (seed 1)\n"),
            "{formation}"
        );
        assert!(formation.contains("robots    9: 1 target, 6 leaders, 2 followers\n"));
        assert!(formation.contains("time      40 s = 4000 ticks of dt = 0.01 s\n"));
        assert!(formation.contains("graph     { kind = \"complete\" } among the 6 leaders\n"));
        assert!(formation.contains(
            "link      delay 0 s, jitter { kind = \"none\" }, loss { kind = \"none\" }\n"
        ));
        assert!(formation.contains("events    no faults; no joins; no restarts\n"));
        assert_eq!(formation.lines().count(), 6);

        let split = plan_run(
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../tests/data/split_halves.toml"
            ),
            None,
        )
        .expect("the partition test's scenario");
        assert!(
            describe(&split)
                .contains("; split into [0, 2, 3, 4, 8] | [1, 5, 6, 7, 9] from 5 s, until 15 s\n"),
            "{}",
            describe(&split)
        );

        let impaired = described("impaired");
        assert!(impaired.contains(
            "graph     { kind = \"harary\", k = 3 } among the 6 leaders, then { kind = \"ring\" } from 10 s\n"
        ), "{impaired}");
        assert!(impaired.contains("delay 0.5 s, jitter { kind = \"uniform\", half_width_s = 0.05 }, loss { kind = \"bernoulli\", p = 0.2 }"), "{impaired}");

        // GRAPE's links of their own: the fields the table gives, and its overrides.
        let mut split = plan_run("formation", None).expect("a valid built-in");
        split.scenario.net.link.grape = Some(GrapeLinkConfig {
            delay_s: Some(0.0),
            loss: Some(Loss::Bernoulli { p: 0.1 }),
            overrides: vec![LinkOverride {
                robots: Some(vec![2]),
                delay_s: Some(0.5),
                ..LinkOverride::default()
            }],
            ..GrapeLinkConfig::default()
        });
        let text = describe(&split);
        assert!(
            text.contains(
                "loss { kind = \"none\" }; GRAPE's messages on links of their own with \
                 { delay_s = 0.0, loss = { kind = \"bernoulli\", p = 0.1 } }, 1 override for \
                 some of them\n"
            ),
            "{text}"
        );
        assert!(!formation.contains("GRAPE"), "{formation}");

        let edges = |n: usize| GraphSpec::Edges {
            edges: (0..n).map(|i| [i, i + 1]).collect(),
        };
        assert_eq!(
            graph(&edges(2)),
            "{ kind = \"edges\", edges = [[0, 1], [1, 2]] }"
        );
        assert_eq!(
            graph(&edges(40)),
            "{ kind = \"edges\", edges = [40 edges] }"
        );

        let reinforced = plan_run("reinforced", None).unwrap();
        let text = describe(&reinforced);
        let s = &reinforced.scenario;
        let fault = &s.faults[0];
        assert!(
            text.contains(&format!("faults: robot {} at {} s", fault.robot, fault.t)),
            "{text}"
        );
        let restart = &s.restarts[0];
        assert!(text.contains(&format!(
            "restarts: robot {} at {} s",
            restart.robot, restart.t
        )));
        // The joining rescuer takes the first id after the targets and the other leaders.
        let joiner = reinforced.team.targets.len() + reinforced.team.leaders - 1;
        assert!(text.contains(&format!("joins: robot {joiner} at {} s", s.joins[0].t)));
        assert!(text.contains("(1 of the leaders joins later)"), "{text}");
        assert!(reinforced.bodies[joiner].joins_later);
    }
}
