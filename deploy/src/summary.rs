//! `summary.json`: what a run measured, in one file that later versions can be compared against.

use std::collections::BTreeMap;

use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, NO_CLUSTER, Role};
use corral_agent::grape::{
    ClusteringProblem, LeaderWeights, Partition, UtilityModel, aggregate_utility, is_nash_stable,
    suboptimality_bound,
};
use corral_agent::mission::TargetGroups;
use corral_world::events::Event;
use corral_world::observer::{FollowerOutcome, follower_outcomes, settling_time};
use corral_world::pacing::RealtimeTiming;
use corral_world::simulation::WorldReport;
use serde::Serialize;

use crate::processes::ProcessStats;
use crate::scenario::{MissionSection, RunPlan};

/// Robots by role.
#[derive(Serialize)]
pub struct RoleCounts {
    /// Targets.
    pub targets: usize,
    /// Leaders.
    pub leaders: usize,
    /// Followers.
    pub followers: usize,
}

/// GRAPE's outcome as the observer saw it.
#[derive(Serialize)]
pub struct GrapeSummary {
    /// Ticks (one consensus round each) until all leaders first agreed on the final partition.
    pub rounds: Option<u64>,
    /// The tick from which the leaders agree, if they do at the end.
    pub converged_tick: Option<u64>,
    /// Whether all live leaders hold the same partition at the end.
    pub partition_agreed: bool,
    /// Definition 1 for the final partition, with the leaders' and targets' initial positions.
    pub nash_stable: bool,
    /// J of eq. (4).
    pub utility: f64,
    /// Theorem 1's lower bound on J/J* (eq. 6); null when J is not positive.
    pub suboptimality_bound: Option<f64>,
    /// Target id → its cluster's leader ids.
    pub clusters: BTreeMap<String, Vec<u32>>,
}

/// ‖ξ_L(t)‖ at the start and end, and when it settled.
#[derive(Serialize)]
pub struct FormationSummary {
    /// When the leaders first agreed on a partition (before that a leader without a cluster
    /// has no ξ_i).
    pub initial: f64,
    /// At the end.
    #[serde(rename = "final")]
    pub final_: f64,
    /// The first time after which ‖ξ_L‖ stays below `run.formation_tolerance`, if it does.
    pub settling_time_s: Option<f64>,
    /// The tolerance used.
    pub tolerance: f64,
}

/// Where the followers ended.
#[derive(Serialize)]
pub struct ContainmentSummary {
    /// ‖ς_F‖ at the end.
    pub error_final: f64,
    /// Followers inside the convex hull of their cluster's live leaders.
    pub followers_inside_hull: usize,
    /// All followers.
    pub followers_total: usize,
    /// Followers outside any cluster's hull at the end (none, or stranded).
    pub outside: Vec<u32>,
}

/// The search-and-rescue mission's outcome (scenarios with a `[mission]`).
#[derive(Serialize)]
pub struct MissionSummary {
    /// Lost robots found by an explorer (`detect`), by id.
    pub found: Vec<u32>,
    /// Lost robots inside their cluster's hull at the end.
    pub contained_at_end: Vec<u32>,
    /// Robots (found ones, if they were lost) outside every hull whose cluster has no live
    /// rescuer at the end: nobody is left to guide them.
    pub stranded: Vec<u32>,
    /// Target merges all live leaders know of at the end (Remark 5).
    pub merges: u8,
    /// When everyone rescued reached the base (`home`), if they did.
    pub home_s: Option<f64>,
}

/// Packets on the network, over all receivers.
#[derive(Serialize)]
pub struct NetSummary {
    /// Packets that reached a receiver's link model.
    pub sent: u64,
    /// Delivered to the agent.
    pub delivered: u64,
    /// Lost on the link (Bernoulli or Gilbert–Elliott).
    pub dropped: u64,
    /// Refused before the link model.
    pub rejected: Rejected,
}

/// Packets refused before the link model, over all receivers.
#[derive(Serialize)]
pub struct Rejected {
    /// Malformed: out-of-range id, NaN, a partition of the wrong length, a wrong role.
    pub malformed: u64,
    /// Stamped with a tick that had not happened yet.
    pub from_the_future: u64,
    /// Sent over a link the graph did not have at the send tick.
    pub no_link: u64,
}

/// The whole `summary.json`.
#[derive(Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// `memory` or `iceoryx2`.
    pub transport: String,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// Tick length (s).
    pub dt: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Wall time of the run loop (s).
    pub wall_time_s: f64,
    /// How closely a run on the realtime clock kept to the wall clock (realtime runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeTiming>,
    /// Robots by role.
    pub robots: RoleCounts,
    /// Clustering.
    pub grape: GrapeSummary,
    /// Formation tracking.
    pub formation_error: FormationSummary,
    /// Containment.
    pub containment: ContainmentSummary,
    /// Safety.
    pub safety: corral_world::observer::Safety,
    /// Network counters.
    pub net: NetSummary,
    /// The mission's outcome, if the scenario has a `[mission]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionSummary>,
    /// Events in time order.
    pub events: Vec<Event>,
    /// Processes, their peak memory and start-up/shut-down times (runs through processes).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub runtime: Option<ProcessStats>,
}

/// How a run was carried.
pub struct RunInfo {
    /// `memory` or `iceoryx2`.
    pub transport: &'static str,
    /// `lockstep` or `realtime`.
    pub clock: &'static str,
    /// Wall time of the run loop (s).
    pub wall_time_s: f64,
    /// The realtime clock's record of the run, if it ran on that clock.
    pub realtime: Option<RealtimeTiming>,
    /// The processes of a run through processes.
    pub processes: Option<ProcessStats>,
}

/// The GRAPE problem of a plan among the leaders `leaders` (ids): their and the targets' initial
/// positions, eq. (3) weights.
pub fn clustering_problem(plan: &RunPlan, leaders: &[usize]) -> ClusteringProblem {
    ClusteringProblem {
        leaders: leaders.iter().map(|&id| plan.bodies[id].position).collect(),
        targets: plan.team.targets.iter().map(|t| t.position).collect(),
        importance: plan.team.targets.iter().map(|t| t.importance).collect(),
        utility: UtilityModel::Eq3 {
            weights: leaders
                .iter()
                .map(|&id| LeaderWeights::from(plan.agents[id].weights))
                .collect(),
        },
    }
}

/// Builds the summary of a finished run from what the world reported.
pub fn summarize(plan: &RunPlan, report: &WorldReport, info: RunInfo) -> Summary {
    let loc = &report.localization;
    let answers = &report.last_answers;
    let team = &plan.team;
    let p = team.targets.len();
    // Killed leaders are out of the game: Nash stability and J are judged among the survivors.
    let live: Vec<usize> = (p..p + team.leaders)
        .filter(|&id| !loc.stopped[id])
        .collect();
    let mut partition = Partition::new(live.len());
    let mut clusters: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for (slot, &id) in live.iter().enumerate() {
        let cluster = answers[id].as_ref().map_or(NO_CLUSTER, |c| c.cluster);
        // A reply is a process's word: a cluster that names no target counts as none.
        if (0..p as i32).contains(&cluster) {
            partition.move_to(slot, Some(cluster as usize));
            clusters
                .entry(cluster.to_string())
                .or_default()
                .push(id as u32);
        }
    }
    let merges = live
        .iter()
        .filter_map(|&id| answers[id].as_ref().map(|c| c.merges))
        .min()
        .unwrap_or(0);
    let problem = merged_problem(plan, &live, merges, loc);
    let converged_tick = report.agreed_since;
    let samples = &report.samples;
    let last = samples.last();
    let outcomes = follower_outcomes(loc, &report.roles, answers, plan.scenario.run.hull_margin);
    let tolerance = plan.scenario.run.formation_tolerance;
    Summary {
        scenario: plan.name.clone(),
        seed: plan.seed,
        transport: info.transport.into(),
        clock: info.clock.into(),
        dt: plan.scenario.world.dt,
        ticks: samples.len() as u64,
        sim_time_s: samples.len() as f64 * plan.scenario.world.dt,
        wall_time_s: info.wall_time_s,
        realtime: info.realtime,
        robots: RoleCounts {
            targets: p,
            leaders: team.leaders,
            followers: team.followers,
        },
        grape: GrapeSummary {
            rounds: converged_tick,
            converged_tick,
            partition_agreed: converged_tick.is_some(),
            nash_stable: is_nash_stable(&problem, &partition),
            utility: aggregate_utility(&problem, &partition),
            suboptimality_bound: suboptimality_bound(&problem, &partition),
            clusters,
        },
        formation_error: FormationSummary {
            initial: report
                .first_agreed
                .and_then(|k| samples.get(k as usize))
                .map_or(0.0, |s| s.formation),
            final_: last.map_or(0.0, |s| s.formation),
            settling_time_s: settling_time(samples.iter().map(|s| (s.t, s.formation)), tolerance),
            tolerance,
        },
        containment: ContainmentSummary {
            error_final: last.map_or(0.0, |s| s.containment),
            followers_inside_hull: outcomes.iter().filter(|o| o.inside_hull).count(),
            followers_total: outcomes.len(),
            outside: outcomes
                .iter()
                .filter(|o| !o.inside_hull)
                .map(|o| o.robot)
                .collect(),
        },
        safety: report.safety,
        net: net_summary(&report.last_seen),
        mission: (plan.scenario.mission != MissionSection::default())
            .then(|| mission_summary(plan, report, &outcomes, merges)),
        events: report.events.clone(),
        runtime: info.processes,
    }
}

/// The GRAPE problem the leaders solved last: with `merges` > 0, the targets merged as their
/// final positions say (Remark 5), so that Nash stability and J are judged on the merged targets.
fn merged_problem(
    plan: &RunPlan,
    leaders: &[usize],
    merges: u8,
    loc: &Localization,
) -> ClusteringProblem {
    let mut problem = clustering_problem(plan, leaders);
    if let (true, Some(distance)) = (merges > 0, plan.scenario.mission.merge_distance) {
        let mut groups = TargetGroups::new(problem.targets.len());
        let at_end: Vec<Option<[f64; 2]>> = (0..problem.targets.len())
            .map(|k| Some(loc.positions[k]))
            .collect();
        groups.observe(&at_end, distance);
        (problem.targets, problem.importance) =
            groups.clustering_targets(&problem.targets, &problem.importance);
    }
    problem
}

fn mission_summary(
    plan: &RunPlan,
    report: &WorldReport,
    outcomes: &[FollowerOutcome],
    merges: u8,
) -> MissionSummary {
    let loc = &report.localization;
    let answers = &report.last_answers;
    let live_leader_in = |k: u32| {
        (0..report.roles.len()).any(|i| {
            report.roles[i] == Role::Leader
                && !loc.stopped[i]
                && answers[i].as_ref().is_some_and(|c| c.cluster == k as i32)
        })
    };
    let found: Vec<u32> = report
        .events
        .iter()
        .filter(|e| e.kind == "detect")
        .filter_map(|e| e.robot)
        .collect();
    // A lost robot nobody found yet is not stranded: it is still lost (it is not in `found`).
    let lost = plan.scenario.mission.detection_radius.is_some();
    let sought = |o: &&FollowerOutcome| !lost || found.contains(&o.robot);
    let stranded = outcomes
        .iter()
        .filter(sought)
        .filter(|o| !o.inside_hull && !o.cluster.is_some_and(live_leader_in))
        .map(|o| o.robot)
        .collect();
    MissionSummary {
        found,
        contained_at_end: outcomes
            .iter()
            .filter(|o| o.inside_hull)
            .map(|o| o.robot)
            .collect(),
        stranded,
        merges,
        home_s: report.events.iter().find(|e| e.kind == "home").map(|e| e.t),
    }
}

/// Sums the counters every robot last reported.
fn net_summary(last_seen: &[Option<ControlMsg>]) -> NetSummary {
    let (mut link, mut rejected) = ([0u64; 3], [0u64; 3]);
    for c in last_seen.iter().flatten() {
        for i in 0..3 {
            link[i] = link[i].saturating_add(c.link_counts[i]);
            rejected[i] = rejected[i].saturating_add(c.reject_counts[i]);
        }
    }
    NetSummary {
        sent: link[0],
        delivered: link[1],
        dropped: link[2],
        rejected: Rejected {
            malformed: rejected[0],
            from_the_future: rejected[1],
            no_link: rejected[2],
        },
    }
}
