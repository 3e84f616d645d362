//! The `reference` rows: the in-process reference's tick loop on a generated team of n robots,
//! whose scenario the process rows run too.

use std::time::Instant;

use anyhow::Context;
use broker_free_net::graph::GraphSpec;
use broker_free_net::message::Role;
use broker_free_net::net_config::NetConfig;
use corral_agent::config::AgentSection;
use corral_agent::formation::FormationShape;
use corral_agent::target_motion::TargetBehaviour;
use corral_world::config::{Arena, WorldConfig};
use corral_world::simulation::Simulation;

use super::BenchRow;
use crate::input_error::InputError;
use crate::reference::InProcessTeam;
use crate::scenario::{MissionSection, RunPlan, RunSection, Scenario, SpawnEntry, TargetEntry};

/// The sizes of the `reference` benchmark: (robots, ticks, ticks with `--quick`), the ticks
/// sized to take one to three seconds on a shared two-core machine. `--quick` skips 10,000
/// robots, whose set-up alone takes tens of seconds and several GiB.
const REFERENCE_SIZES: [(usize, u64, Option<u64>); 4] = [
    (10, 150_000, Some(15_000)),
    (100, 5_000, Some(500)),
    (1_000, 200, Some(20)),
    (10_000, 4, None),
];

/// Robots per square metre of arena in the `reference` benchmark (one per 4 m²), so every robot
/// has about the same number of others within its avoidance and sensing ranges at every N.
const DENSITY: f64 = 0.25;

/// The `reference` benchmark's team for `n` robots: about n/100 targets (at least one) on a
/// grid, about 20% leaders (at least 3) and the rest followers, placed uniformly at random in a
/// square arena of n / `DENSITY` m², for `ticks` ticks of dt = 0.01 s with avoidance on.
///
/// The leaders' graph is the Harary graph H_{2,L} (a ring): connected, as GRAPE needs, with
/// two neighbours per leader at every N, so a leader's messaging cost does not grow with N. A
/// 5 m disk graph at this density would give about 4 neighbours on average, too few for the
/// graph to be connected, and costs every leader a range query per tick. Formations are
/// polygons of radius 5 m (about 20 leaders per target at every N). The heartbeat timeout is
/// 30 s, longer than any benchmark run, so no leader is declared gone by the gossip of Remark 7
/// (on a ring of L leaders it spans L/2 hops).
pub fn reference_scenario(n: usize, ticks: u64) -> Result<Scenario, InputError> {
    let targets = (n / 100).max(1);
    let leaders = (n / 5).max(3);
    let followers = n
        .checked_sub(targets + leaders)
        .ok_or(InputError::Invalid {
            file: "bench".into(),
            field: "n".into(),
            message: format!("{n} robots are fewer than {targets} targets and {leaders} leaders"),
        })?;
    let half = 0.5 * (n as f64 / DENSITY).sqrt();
    let columns = (targets as f64).sqrt().ceil() as usize;
    let spacing = 2.0 * half / columns as f64;
    let world = WorldConfig {
        arena: Arena {
            min: [-half; 2],
            max: [half; 2],
        },
        ..WorldConfig::default()
    };
    let agent = AgentSection {
        formation: FormationShape::Polygon {
            radius: 5.0,
            phase: 0.0,
            rotation_rate: 0.0,
            radius_rate: 0.0,
        },
        // No leader falls silent in the bench, and news crosses its sparse ring of leaders
        // (diameter n/10) slower than any timeout could allow (`corral check` refuses such a
        // timeout for runs longer than it): the timeout outlasts the run.
        heartbeat_timeout_s: (ticks as f64 * world.dt).max(30.0),
        ..AgentSection::default()
    };
    let cell = |i: usize| -half + spacing * (i as f64 + 0.5);
    let spawn = |role, count| SpawnEntry {
        role,
        count,
        min: [-half; 2],
        max: [half; 2],
    };
    let scenario = Scenario {
        run: RunSection {
            duration_s: ticks as f64 * world.dt,
            seed: 1,
            formation_tolerance: 0.05,
            settle_hold_s: 1.0,
            hull_margin: 0.02,
            trace_every: 100,
            start_jitter: 0.0,
        },
        world,
        net: NetConfig {
            graph: GraphSpec::Harary { k: 2 },
            ..NetConfig::default()
        },
        agent,
        targets: (0..targets)
            .map(|t| TargetEntry {
                position: [cell(t % columns), cell(t / columns)],
                importance: 100.0,
                behaviour: TargetBehaviour::Static {},
                formation: None,
                physical: false,
                depart_s: 0.0,
            })
            .collect(),
        leaders: Vec::new(),
        followers: Vec::new(),
        spawn: vec![
            spawn(Role::Leader, leaders),
            spawn(Role::Follower, followers),
        ],
        faults: Vec::new(),
        mission: MissionSection::default(),
        joins: Vec::new(),
        restarts: Vec::new(),
    };
    scenario.validate("bench")?;
    Ok(scenario)
}

/// Runs the in-process reference with `n` robots for `ticks` ticks, the trace going to
/// [`std::io::sink`], and times the tick loop alone.
pub fn reference_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let started = Instant::now();
    let scenario = reference_scenario(n, ticks)?;
    let plan = RunPlan::new(format!("bench-{n}"), scenario, 1);
    let world = &plan.scenario.world;
    let mut sim = Simulation::new(
        world,
        (world.validate()?, &plan.team_errors),
        &plan.bodies,
        std::io::sink(),
        plan.scenario.run.trace_every,
    )?;
    let mut team = InProcessTeam::new(&plan)?;
    let startup_s = started.elapsed().as_secs_f64();
    let started = Instant::now();
    for _ in 0..plan.ticks {
        sim.step(&mut team)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let started = Instant::now();
    drop(team);
    sim.finish()?;
    let shutdown_s = started.elapsed().as_secs_f64();
    let ticks_per_s = plan.ticks as f64 / wall_s;
    Ok(BenchRow {
        kind: "reference".into(),
        n,
        ticks_per_s: Some(ticks_per_s),
        robot_steps_per_s: Some(n as f64 * ticks_per_s),
        real_time_factor: Some(ticks_per_s * world.dt),
        wall_s: Some(wall_s),
        ticks: Some(plan.ticks),
        leaders: Some(plan.team.leaders),
        targets: Some(plan.team.targets.len()),
        startup_s: Some(startup_s),
        shutdown_s: Some(shutdown_s),
        ..BenchRow::default()
    })
}

/// The `reference` rows: every size of `REFERENCE_SIZES`, with its quick tick count if `quick`.
pub fn reference_rows(quick: bool) -> anyhow::Result<Vec<BenchRow>> {
    REFERENCE_SIZES
        .iter()
        .filter_map(|&(n, ticks, quick_ticks)| {
            let ticks = if quick { quick_ticks? } else { ticks };
            Some(
                reference_row(n, ticks).with_context(|| format!("reference benchmark, {n} robots")),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_reference_run_gives_positive_finite_rates() {
        let row = reference_row(10, 5).expect("the benchmark scenario is valid");
        assert_eq!((row.n, row.ticks, row.targets), (10, Some(5), Some(1)));
        for v in [
            row.ticks_per_s,
            row.robot_steps_per_s,
            row.real_time_factor,
            row.wall_s,
        ] {
            assert!(v.is_some_and(|v| v.is_finite() && v > 0.0), "{row:?}");
        }
        let json = serde_json::to_value(&row).expect("serializable");
        assert!(json.get("rounds").is_none(), "unset fields are left out");
    }
}
