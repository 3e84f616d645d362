//! `summary.json`: what a run measured, in one file that later versions can be compared against.

use std::collections::BTreeMap;

use broker_free_net::message::{ControlMsg, NO_CLUSTER, Role};
use broker_free_net::target_groups::TargetGroups;
use corral_agent::grape::{
    ClusteringProblem, LeaderWeights, Partition, UtilityModel, aggregate_utility, is_nash_stable,
    suboptimality_bound,
};
use corral_world::effort::EffortSample;
use corral_world::events::Event;
use corral_world::observer::{ErrorSample, FollowerOutcome, follower_outcomes, settling_time};
use corral_world::pacing::RealtimeTiming;
use corral_world::recorder::LiveReport;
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
    /// Definition 1 for the final partition, with the leaders where they stood when they first
    /// agreed on it (each decides with its own distance then, Algorithm 1) and the targets'
    /// initial positions.
    pub nash_stable: bool,
    /// J of eq. (4).
    pub utility: f64,
    /// Theorem 1's lower bound on J/J* (eq. 6); null when J is not positive.
    pub suboptimality_bound: Option<f64>,
    /// Target id → its cluster's leader ids.
    pub clusters: BTreeMap<String, Vec<u32>>,
}

/// The leaders' errors as the world measured them from the camera (eq. 15 and the slot
/// error), and when they settled; null where there was no agreed partition to measure against.
#[derive(Serialize)]
pub struct FormationSummary {
    /// ‖ξ_L‖ when the leaders first agreed on a partition (m).
    pub initial: Option<f64>,
    /// ‖ξ_L‖ at the end (m).
    #[serde(rename = "final")]
    pub final_: Option<f64>,
    /// The largest ‖ξ_L‖ from the first agreement on (m).
    pub max: Option<f64>,
    /// The RMS distance of the leaders to their slots when they first agreed (m).
    pub slot_initial: Option<f64>,
    /// ... at the end (m).
    pub slot_final: Option<f64>,
    /// The first time after which the slot error stays below `tolerance` to the end, for at
    /// least `hold_s` (s).
    pub settling_time_s: Option<f64>,
    /// `run.formation_tolerance` (m).
    pub tolerance: f64,
    /// `run.settle_hold_s` (s).
    pub hold_s: f64,
}

/// The control effort of one role over the last `window_s` of the run.
#[derive(Serialize)]
pub struct EffortSummary {
    /// Mean ‖u_i‖ over the robot-ticks counted (m/s).
    pub mean_speed: f64,
    /// The largest ‖u_i‖ (m/s).
    pub max_speed: f64,
    /// Share of the robot-ticks at the actuator limit.
    pub saturated_share: f64,
    /// Input reversals (u_i(t) · u_i(t − dt) < 0) per robot and second: 1/dt for a limit
    /// cycle of period two.
    pub reversals_per_s: f64,
}

/// The control effort at the end of the run, and the discrete step's load over all of it.
#[derive(Serialize)]
pub struct ControlSummary {
    /// The final window the effort is measured over (s): the last 10 s, or the whole run if
    /// shorter.
    pub window_s: f64,
    /// The live leaders.
    pub leaders: Option<EffortSummary>,
    /// The active followers.
    pub followers: Option<EffortSummary>,
    /// The largest share dt·g_i·w_i of one explicit step any robot's law applied (at most 0.5
    /// under `agent.gains.discretization = "bounded"`).
    pub max_step_share: f64,
}

/// Where the followers ended.
#[derive(Serialize)]
pub struct ContainmentSummary {
    /// ‖ς_F‖ of eq. (23) at the end, from the camera (m); null if no follower is active.
    pub error_final: Option<f64>,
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

/// Packets on the network, over all receivers, as each robot last reported them: the link
/// model's counts, the packets refused before it and, with `[net.link.grape]`, the counts of
/// GRAPE's own links apart.
#[derive(Serialize)]
pub struct NetSummary {
    /// The robots' packets on the link model (with `[net.link.grape]`, the states alone).
    #[serde(flatten)]
    pub link: LinkTotals,
    /// Refused before the link model.
    pub rejected: Rejected,
    /// GRAPE's messages on links of their own (`[net.link.grape]`); omitted when they travel
    /// with the states.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grape: Option<LinkTotals>,
}

/// One kind of message on the link model, over all receivers. Over every receiver, and so in
/// the sums, `sent + duplicated = dropped + congested + delivered + in_flight`.
#[derive(Serialize)]
pub struct LinkTotals {
    /// Packets that reached a receiver's link model.
    pub sent: u64,
    /// Copies delivered to the agent (duplicates included).
    pub delivered: u64,
    /// Lost on the link (Bernoulli, Gilbert–Elliott or range-dependent loss).
    pub dropped: u64,
    /// Packets the link delivered twice (`net.link.duplicate_p`).
    pub duplicated: u64,
    /// Copies dropped because their link already delivered `capacity_per_tick` copies at their
    /// delivery tick.
    pub congested: u64,
    /// Copies still travelling when the receiver last reported (due after its last tick).
    pub in_flight: u64,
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
    /// Sent over a link the graph had at the send tick, between two robots that a
    /// `[[net.partitions]]` entry kept apart then (or to or from a robot in none of its groups).
    pub partitioned: u64,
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
    /// What the live view served (runs served live only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveReport>,
    /// Robots by role.
    pub robots: RoleCounts,
    /// Clustering.
    pub grape: GrapeSummary,
    /// Formation tracking.
    pub formation_error: FormationSummary,
    /// Control effort.
    pub control: ControlSummary,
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
    /// What the live view served, if the run was served live.
    pub live: Option<LiveReport>,
}

/// The GRAPE problem of a plan among the leaders `leaders` (ids), with eq. (3) weights: the
/// targets' initial positions, and the leaders' `positions` (by id) if given, else their starts.
pub fn clustering_problem(
    plan: &RunPlan,
    leaders: &[usize],
    positions: Option<&[[f64; 2]]>,
) -> ClusteringProblem {
    let at = |id: usize| positions.and_then(|p| p.get(id).copied());
    ClusteringProblem {
        leaders: (leaders.iter())
            .map(|&id| at(id).unwrap_or(plan.bodies[id].position))
            .collect(),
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
    let problem = merged_problem(plan, &live, merges, report);
    let converged_tick = report.agreed_since;
    let samples = &report.samples;
    let last = samples.last();
    let outcomes = follower_outcomes(loc, &report.roles, answers, plan.scenario.run.hull_margin);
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
        live: info.live,
        robots: RoleCounts {
            targets: p,
            leaders: team.leaders,
            followers: team.followers,
        },
        grape: GrapeSummary {
            rounds: report.final_agreed_from,
            converged_tick,
            partition_agreed: converged_tick.is_some(),
            nash_stable: is_nash_stable(&problem, &partition),
            utility: aggregate_utility(&problem, &partition),
            suboptimality_bound: suboptimality_bound(&problem, &partition),
            clusters,
        },
        formation_error: formation_summary(plan, report),
        control: control_summary(report, plan.scenario.world.dt),
        containment: ContainmentSummary {
            error_final: last.and_then(|s| s.errors.containment),
            followers_inside_hull: outcomes.iter().filter(|o| o.inside_hull).count(),
            followers_total: outcomes.len(),
            outside: outcomes
                .iter()
                .filter(|o| !o.inside_hull)
                .map(|o| o.robot)
                .collect(),
        },
        safety: report.safety,
        net: net_summary(&report.last_seen, plan.scenario.net.link.grape.is_some()),
        mission: (plan.scenario.mission != MissionSection::default())
            .then(|| mission_summary(plan, report, &outcomes, merges)),
        events: report.events.clone(),
        runtime: info.processes,
    }
}

fn formation_summary(plan: &RunPlan, report: &WorldReport) -> FormationSummary {
    let run = &plan.scenario.run;
    let samples = &report.samples;
    let first = report.first_agreed.and_then(|k| samples.get(k as usize));
    let last = samples.last();
    let from_first = &samples[report.first_agreed.map_or(samples.len(), |k| k as usize)..];
    FormationSummary {
        initial: first.and_then(|s| s.errors.formation),
        final_: last.and_then(|s| s.errors.formation),
        max: from_first
            .iter()
            .filter_map(|s| s.errors.formation)
            .reduce(f64::max),
        slot_initial: first.and_then(|s| s.errors.slot),
        slot_final: last.and_then(|s| s.errors.slot),
        settling_time_s: settling_time(
            samples.iter().map(|s| (s.t, s.errors.slot)),
            run.formation_tolerance,
            run.settle_hold_s,
        ),
        tolerance: run.formation_tolerance,
        hold_s: run.settle_hold_s,
    }
}

/// How long the final window of the control effort is (s).
const EFFORT_WINDOW_S: f64 = 10.0;

fn control_summary(report: &WorldReport, dt: f64) -> ControlSummary {
    let samples = &report.samples;
    let window = ((EFFORT_WINDOW_S / dt).round() as usize).clamp(1, samples.len().max(1));
    let last = &samples[samples.len().saturating_sub(window)..];
    let effort = |role: fn(&ErrorSample) -> &EffortSample| {
        let robot_ticks: u32 = last.iter().map(|s| role(s).robots).sum();
        (robot_ticks > 0).then(|| {
            let n = robot_ticks as f64;
            let sum = |f: fn(&EffortSample) -> f64| last.iter().map(|s| f(role(s))).sum::<f64>();
            EffortSummary {
                mean_speed: sum(|e| e.mean_speed * e.robots as f64) / n,
                max_speed: last.iter().map(|s| role(s).max_speed).fold(0.0, f64::max),
                saturated_share: sum(|e| e.saturated as f64) / n,
                reversals_per_s: sum(|e| e.reversals as f64) / (n * dt),
            }
        })
    };
    ControlSummary {
        window_s: last.len() as f64 * dt,
        leaders: effort(|s| &s.effort.leaders),
        followers: effort(|s| &s.effort.followers),
        max_step_share: report.max_step_share,
    }
}

/// The GRAPE problem the leaders solved last: with `merges` > 0, the targets merged as their
/// final positions say (Remark 5), so that Nash stability and J are judged on the merged targets.
fn merged_problem(
    plan: &RunPlan,
    leaders: &[usize],
    merges: u8,
    report: &WorldReport,
) -> ClusteringProblem {
    let loc = &report.localization;
    let mut problem = clustering_problem(plan, leaders, report.agreed_positions.as_deref());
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

/// Sums the counters every robot last reported; GRAPE's links' apart if `grape_apart`
/// (`[net.link.grape]`).
fn net_summary(last_seen: &[Option<ControlMsg>], grape_apart: bool) -> NetSummary {
    let answers = || last_seen.iter().flatten();
    let rejected = sums(answers().map(|c| c.reject_counts));
    NetSummary {
        link: link_totals(answers().map(|c| c.link_counts)),
        rejected: Rejected {
            malformed: rejected[0],
            from_the_future: rejected[1],
            no_link: rejected[2],
            partitioned: rejected[3],
        },
        grape: grape_apart.then(|| link_totals(answers().map(|c| c.grape_link_counts))),
    }
}

/// The link model's counts summed over the robots' reports, each in the order of
/// `LinkCounters::as_array`.
fn link_totals(reports: impl Iterator<Item = [u64; 6]>) -> LinkTotals {
    let [sent, delivered, dropped, duplicated, congested, in_flight] = sums(reports);
    LinkTotals {
        sent,
        delivered,
        dropped,
        duplicated,
        congested,
        in_flight,
    }
}

/// The sums, field by field, of counters as robots reported them (saturating: a reply is a
/// process's word).
fn sums<const N: usize>(reports: impl Iterator<Item = [u64; N]>) -> [u64; N] {
    reports.fold([0; N], |mut sum, counts| {
        for (total, count) in sum.iter_mut().zip(counts) {
            *total = total.saturating_add(count);
        }
        sum
    })
}
