//! A validated scenario laid out for one run: every body, every robot's configuration, the
//! faults and starts in tick order, and the phases the world watches for.

use std::sync::Arc;

use broker_free_net::message::Role;
use broker_free_net::net_config::NetConfig;
use corral_agent::config::{AgentConfig, TargetInfo, Team};
use corral_world::motion::BodySpec;
use corral_world::phases::PhaseSettings;
use corral_world::plan::{Fault, Start};
use corral_world::team_error::TeamErrorSpec;

use super::Scenario;

/// A validated scenario laid out for one run: bodies by id and each robot's configuration.
pub struct RunPlan {
    /// The scenario's name.
    pub name: String,
    /// The scenario.
    pub scenario: Scenario,
    /// The seed of this run.
    pub seed: u64,
    /// Number of ticks to run.
    pub ticks: u64,
    /// Every body, by id.
    pub bodies: Vec<BodySpec>,
    /// The team layout.
    pub team: Arc<Team>,
    /// Each robot's controller configuration, by id.
    pub agents: Vec<AgentConfig>,
    /// The kills to carry out, in tick order.
    pub faults: Vec<Fault>,
    /// The processes to start mid-run (joins, restarts), in tick order.
    pub starts: Vec<Start>,
    /// What the world watches for as the mission's phases.
    pub phases: PhaseSettings,
    /// What the world needs to measure the team's errors from the camera.
    pub team_errors: TeamErrorSpec,
}

/// The scenario's `[net]` with a flapping graph (`net.flapping`) written out, for `leaders`
/// leaders and `seed`, as the schedule every robot and the world follow.
pub(crate) fn flapped(scenario: &Scenario, leaders: usize, seed: u64) -> NetConfig {
    let mut net = scenario.net.clone();
    if let Some(flapping) = net.flapping.take() {
        (net.graph, net.schedule) = flapping.graphs(leaders, scenario.run.duration_s, seed);
    }
    net
}

impl RunPlan {
    /// Lays out `scenario` for a run with `seed`.
    pub fn new(name: String, scenario: Scenario, seed: u64) -> RunPlan {
        let layout = scenario.layout(seed);
        let mut leaders = layout.leaders;
        let first_joiner = leaders.len();
        leaders.extend(scenario.joins.iter().map(|j| j.position));
        let followers = layout.followers;
        let team = Arc::new(Team {
            targets: scenario
                .targets
                .iter()
                .map(|t| TargetInfo {
                    position: t.position,
                    importance: t.importance,
                    formation: t.formation.clone(),
                    physical: t.physical,
                })
                .collect(),
            leaders: leaders.len(),
            followers: followers.len(),
        });
        let body = |role, position, solid| BodySpec {
            role,
            position,
            solid,
            joins_later: false,
        };
        let mut bodies: Vec<BodySpec> = scenario
            .targets
            .iter()
            .map(|t| body(Role::Target, t.position, t.physical))
            .collect();
        bodies.extend(leaders.iter().enumerate().map(|(slot, p)| BodySpec {
            joins_later: slot >= first_joiner,
            ..body(Role::Leader, *p, true)
        }));
        bodies.extend(followers.iter().map(|p| body(Role::Follower, *p, true)));
        let section = Arc::new(scenario.agent.clone());
        let start_positions = Arc::new(bodies.iter().map(|b| b.position).collect::<Vec<_>>());
        let net = Arc::new(flapped(&scenario, leaders.len(), seed));
        let obstacles = Arc::new(scenario.world.obstacles.clone());
        let agents = (0..bodies.len())
            .map(|id| {
                let slot = id.checked_sub(team.targets.len());
                let weights = slot
                    .and_then(|slot| scenario.leaders.get(slot))
                    .and_then(|l| l.grape)
                    .or_else(|| {
                        let joiner = slot?.checked_sub(first_joiner)?;
                        scenario.joins.get(joiner)?.grape
                    })
                    .unwrap_or(scenario.agent.grape);
                AgentConfig {
                    id: id as u32,
                    seed,
                    dt: scenario.world.dt,
                    actuator_limit: scenario.world.actuator_limit,
                    team: team.clone(),
                    section: section.clone(),
                    net: net.clone(),
                    obstacles: obstacles.clone(),
                    weights,
                    behaviour: scenario.targets.get(id).map(|t| t.behaviour.clone()),
                    depart_s: scenario.targets.get(id).map_or(0.0, |t| t.depart_s),
                    mission: scenario.mission.rules(),
                    start_positions: start_positions.clone(),
                }
            })
            .collect();
        let ticks = scenario.duration_ticks() as u64;
        let mut faults: Vec<Fault> = scenario
            .faults
            .iter()
            .map(|f| Fault {
                robot: f.robot,
                tick: (f.t / scenario.world.dt).round() as u64,
            })
            .collect();
        faults.sort_by_key(|f| (f.tick, f.robot));
        let tick_of = |t: f64| (t / scenario.world.dt).round() as u64;
        let p = team.targets.len();
        let mut starts: Vec<Start> = scenario
            .joins
            .iter()
            .enumerate()
            .map(|(j, e)| Start {
                robot: (p + first_joiner + j) as u32,
                tick: tick_of(e.t),
                restart: false,
            })
            .chain(scenario.restarts.iter().map(|r| Start {
                robot: r.robot,
                tick: tick_of(r.t),
                restart: true,
            }))
            .collect();
        starts.sort_by_key(|s| (s.tick, s.robot));
        let phases = PhaseSettings {
            formation_tolerance: scenario.run.formation_tolerance,
            settle_hold_s: scenario.run.settle_hold_s,
            hull_margin: scenario.run.hull_margin,
            home: scenario.mission.home.clone(),
            lost_followers: scenario.mission.detection_radius.is_some(),
        };
        let team_errors = TeamErrorSpec {
            leader_graph: net.topology(),
            sensing_range: scenario.agent.sensing_range,
            merge_distance: scenario.mission.merge_distance,
            target_links: net.target_links,
            partitions: net.partitions.clone(),
        };
        RunPlan {
            name,
            scenario,
            seed,
            ticks,
            bodies,
            team,
            agents,
            faults,
            starts,
            phases,
            team_errors,
        }
    }
}
