//! What a stressed team must still do, checked from a run's own outputs once it has ended:
//!
//! 1. `agreement`: the live leaders agree on one Nash-stable partition (Definition 1), reached
//!    within the recovery bound after the last disturbance ([`recovery_bound_s`]);
//! 2. `formation`: the slot error is below the formation tolerance and every follower lies in
//!    its cluster's hull;
//! 3. `safety`: no collision and no obstacle entered;
//! 4. `cleanup`: the run ended well, its summary is whole, its recording reads to its end, and
//!    no process and no shared-memory file of it is left.

use std::collections::BTreeMap;
use std::path::Path;

use broker_free_net::iceoryx::RunNamespace;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::generate::{Disturbances, live_leaders_at_end};

use crate::scenario::{NewsTiming, Scenario};

/// The invariants' names, in the order they are checked and printed.
pub const NAMES: [&str; 4] = ["agreement", "formation", "safety", "cleanup"];

/// The loss rate above which the bound stops growing with it: beyond, a hop's expected time
/// 1/(1 − p) says little, and such a channel is judged by the other invariants.
const LOSS_CAP: f64 = 0.95;

/// The fields every summary.json has (a run through processes also has `processes`).
const SUMMARY_FIELDS: [&str; 9] = [
    "scenario",
    "seed",
    "ticks",
    "grape",
    "formation_error",
    "containment",
    "safety",
    "net",
    "events",
];

/// One invariant's verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// Whether it holds.
    pub passed: bool,
    /// What was measured, in words.
    pub detail: String,
}

impl Verdict {
    fn new(passed: bool, detail: impl Into<String>) -> Verdict {
        Verdict {
            passed,
            detail: detail.into(),
        }
    }
}

/// What is known of one seed's run before looking at its outputs.
pub struct RunFacts<'a> {
    /// The scenario as run.
    pub scenario: &'a Scenario,
    /// Its disturbances.
    pub disturbances: Disturbances,
    /// The diameter of the leaders' graph in force at the end, if known.
    pub final_hops: Option<usize>,
    /// The live leaders' connected components (robot ids) in the graph in force at the end,
    /// when it cuts them apart (empty when they are connected, or the graph is not known).
    pub cut_apart: Vec<Vec<u32>>,
    /// Why the run itself failed, if it did (`corral run`'s exit or a timeout).
    pub failure: Option<String>,
    /// Whether it ran through processes (which record run.mcap and count their processes);
    /// the in-process reference does neither.
    pub through_processes: bool,
}

/// The recovery bound of a run (s): the time after the last disturbance within which the
/// survivors must agree again,
///
/// B = (T + d + (D − 1)(d + g)) + m · D · (d + w)  (in ticks, times dt),
///
/// with T the heartbeat timeout, d the largest link delay, g the gossip period (Remark 7 and
/// `corral check`'s bound on news), n the leaders alive at the end, D the diameter of the
/// leaders' graph in force then (n − 1 if unknown), and w the longest expected wait of a link
/// between leaders (overrides applied) for a packet that gets through
/// ([`broker_free_net::link::Loss::expected_wait_ticks`]); d and w are those of the links that
/// carry GRAPE's messages (with `[net.link.grape]`, GRAPE's own). The first term is the time for every
/// survivor to learn of a loss (a leader dead, or cut off by a split): counted only if the
/// scenario has faults or splits, otherwise only the news' travel d + (D − 1)(d + g). The
/// second is GRAPE's m iterations, each one the winning partition's trip across D hops:
/// re-clustering after a disturbance takes at most m = n ("the number of iterations required
/// ... to converge into a new Nash stable partition is at most the number of the total
/// robots", Sec. III of the paper); clustering from scratch (no disturbance but a steady
/// channel) "within polynomial time O(|V_L|² d_G)" (the paper on GRAPE), m = n².
pub fn recovery_bound_s(facts: &RunFacts, loss_rate: f64) -> f64 {
    let s = facts.scenario;
    let news: NewsTiming = s.news_timing();
    let n = live_leaders_at_end(s).len();
    let hops = facts.final_hops.unwrap_or(n.saturating_sub(1)).max(1);
    let losses = !s.faults.is_empty() || !s.net.partitions.is_empty();
    let learn = if losses { news.timeout } else { 0.0 } + news.age(hops);
    let wait = (s.leader_links().iter())
        .map(|link| link.loss.expected_wait_ticks(loss_rate, LOSS_CAP))
        .fold(0.0, f64::max);
    let hop = news.delay + wait;
    let iterations = if facts.disturbances.last_s > 0.0 {
        n
    } else {
        n * n
    };
    let regroup = iterations as f64 * hops as f64 * hop;
    (learn + regroup) * s.world.dt
}

/// The outcome of one seed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SeedOutcome {
    /// Its seed.
    pub seed: u64,
    /// Whether every invariant held.
    pub passed: bool,
    /// Each invariant's verdict, by name.
    pub invariants: BTreeMap<String, Verdict>,
    /// From the last disturbance to the partition agreed at the end (s); null if none is.
    pub recovery_s: Option<f64>,
    /// The bound it is held to (s).
    pub recovery_bound_s: f64,
    /// The last disturbance (s).
    pub last_disturbance_s: f64,
}

/// Checks the invariants of the run in `dir`.
pub fn check(dir: &Path, seed: u64, facts: &RunFacts) -> SeedOutcome {
    let summary: Option<Value> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let empty = Value::Null;
    let s = summary.as_ref().unwrap_or(&empty);
    let number = |v: &Value| v.as_f64();
    // The loss GRAPE's messages met: on their own links with `[net.link.grape]`.
    let net = match &s["net"]["grape"] {
        Value::Object(_) => &s["net"]["grape"],
        _ => &s["net"],
    };
    let sent = number(&net["sent"]).unwrap_or(0.0);
    let loss_rate = if sent > 0.0 {
        number(&net["dropped"]).unwrap_or(0.0) / sent
    } else {
        0.0
    };
    let bound = recovery_bound_s(facts, loss_rate);
    let dt = facts.scenario.world.dt;
    let last = facts.disturbances.last_s;
    let agreed_at = s["grape"]["converged_tick"].as_u64().map(|k| k as f64 * dt);
    let recovery = agreed_at.map(|t| (t - last).max(0.0));
    let mut invariants = BTreeMap::new();
    invariants.insert(
        "agreement".to_string(),
        agreement(s, facts, recovery, bound, loss_rate),
    );
    invariants.insert("formation".to_string(), formation(s));
    invariants.insert("safety".to_string(), safety(s));
    invariants.insert("cleanup".to_string(), cleanup(dir, summary.as_ref(), facts));
    SeedOutcome {
        seed,
        passed: invariants.values().all(|v| v.passed),
        invariants,
        recovery_s: recovery,
        recovery_bound_s: bound,
        last_disturbance_s: last,
    }
}

fn agreement(
    s: &Value,
    facts: &RunFacts,
    recovery: Option<f64>,
    bound: f64,
    loss_rate: f64,
) -> Verdict {
    if facts.disturbances.endless {
        return Verdict::new(
            false,
            "a disturbance lasts to the end of the run (a split that never heals, or a graph \
             that flaps to the end): the team cannot recover from it",
        );
    }
    let grape = &s["grape"];
    let Some(recovery) = recovery.filter(|_| grape["partition_agreed"] == true) else {
        let cut = if facts.cut_apart.is_empty() {
            String::new()
        } else {
            let parts: Vec<String> = (facts.cut_apart.iter()).map(|c| format!("{c:?}")).collect();
            format!(
                ": the graph in force at the end cuts them into {} (a leader's only neighbours \
                 are dead), and no agreement is promised across a cut",
                parts.join(" | ")
            )
        };
        return Verdict::new(
            false,
            format!("the live leaders do not agree on a partition at the end{cut}"),
        );
    };
    let stable = grape["nash_stable"] == true;
    let within = recovery <= bound + 1e-9;
    let detail = format!(
        "{} partition agreed {recovery:.2} s after the last disturbance at {:.2} s (bound {bound:.2} s \
         at a measured loss of {:.1} %)",
        if stable {
            "a Nash-stable"
        } else {
            "a partition that is not Nash-stable, a"
        },
        facts.disturbances.last_s,
        100.0 * loss_rate
    );
    Verdict::new(stable && within, detail)
}

fn formation(s: &Value) -> Verdict {
    let f = &s["formation_error"];
    let (slot, tolerance) = (f["slot_final"].as_f64(), f["tolerance"].as_f64());
    let outside: Vec<String> = (s["containment"]["outside"].as_array())
        .map(|a| a.iter().map(|v| v.to_string()).collect())
        .unwrap_or_default();
    let Some((slot, tolerance)) = slot.zip(tolerance) else {
        return Verdict::new(false, "no slot error at the end: the leaders do not agree");
    };
    let formed = slot < tolerance;
    let contained = outside.is_empty();
    let hull = if contained {
        "every follower inside its cluster's hull".to_string()
    } else {
        format!(
            "followers {} outside their cluster's hull",
            outside.join(", ")
        )
    };
    Verdict::new(
        formed && contained,
        format!("slot error {slot:.3e} m at the end (tolerance {tolerance} m); {hull}"),
    )
}

fn safety(s: &Value) -> Verdict {
    let safety = &s["safety"];
    let (collisions, entries) = (
        safety["collisions"].as_u64(),
        safety["obstacle_penetrations"].as_u64(),
    );
    let Some((collisions, entries)) = collisions.zip(entries) else {
        return Verdict::new(false, "summary.json has no safety counts");
    };
    Verdict::new(
        collisions == 0 && entries == 0,
        format!(
            "{collisions} collisions, {entries} obstacle entries, closest robots {:.3} m apart",
            safety["min_robot_distance"].as_f64().unwrap_or(f64::NAN)
        ),
    )
}

fn cleanup(dir: &Path, summary: Option<&Value>, facts: &RunFacts) -> Verdict {
    let mut wrong = Vec::new();
    if let Some(why) = &facts.failure {
        wrong.push(format!("the run failed: {why}"));
    }
    match summary {
        None => wrong.push("summary.json is missing or not JSON".into()),
        Some(s) => {
            let processes = facts.through_processes.then_some("processes");
            let missing: Vec<&str> = (SUMMARY_FIELDS.into_iter().chain(processes))
                .filter(|f| s.get(f).is_none())
                .collect();
            if !missing.is_empty() {
                wrong.push(format!("summary.json lacks {}", missing.join(", ")));
            }
            let ticks = (facts.scenario.run.duration_s / facts.scenario.world.dt).round() as u64;
            if s["ticks"].as_u64() != Some(ticks) {
                wrong.push(format!(
                    "summary.json counts {} ticks of {ticks}",
                    s["ticks"]
                ));
            }
        }
    }
    let messages = facts.through_processes.then(|| {
        std::fs::read(dir.join("run.mcap"))
            .map_err(|e| e.to_string())
            .and_then(|bytes| {
                corral_world::recorder::read_to_end(&bytes).map_err(|e| e.to_string())
            })
    });
    if let Some(Err(e)) = &messages {
        wrong.push(format!("run.mcap does not read to its end: {e}"));
    }
    if let Some(run) = run_name(dir) {
        let processes = processes_of(&run, dir);
        if !processes.is_empty() {
            wrong.push(format!("processes {processes:?} of run {run} are left"));
        }
        let files = RunNamespace::new(&run).map_or_else(|_| Vec::new(), |ns| ns.leftover_files());
        if !files.is_empty() {
            wrong.push(format!(
                "{} shared-memory files of run {run} are left",
                files.len()
            ));
        }
    }
    let passed = wrong.is_empty();
    let detail = if passed {
        let recording = match messages {
            Some(Ok(n)) => format!("run.mcap read to its end ({n} messages); "),
            _ => String::new(),
        };
        format!("ended cleanly; summary.json whole; {recording}nothing left")
    } else {
        wrong.join("; ")
    };
    Verdict::new(passed, detail)
}

/// The name of the run in `dir` (through processes), from its `world_plan.json`.
fn run_name(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("world_plan.json")).ok()?;
    let plan: Value = serde_json::from_str(&text).ok()?;
    plan["run"].as_str().map(str::to_string)
}

/// Processes whose command line names run `run` (its agents carry it as an argument) or a
/// path in its directory `dir` (the launcher and the world).
fn processes_of(run: &str, dir: &Path) -> Vec<u32> {
    let dir = dir.to_string_lossy().into_owned();
    let pids = broker_free_net::iceoryx::process_ids().into_iter();
    pids.filter(|pid| {
        let bytes = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        bytes.split(|&b| b == 0).any(|arg| {
            arg == run.as_bytes() || String::from_utf8_lossy(arg).starts_with(dir.as_str())
        })
    })
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stress::{generate, profile};

    fn bound(scenario: &Scenario, loss_rate: f64) -> f64 {
        let facts = RunFacts {
            scenario,
            disturbances: Disturbances::of(scenario),
            final_hops: Some(2),
            cut_apart: Vec::new(),
            failure: None,
            through_processes: true,
        };
        recovery_bound_s(&facts, loss_rate)
    }

    #[test]
    fn a_lossier_link_between_leaders_widens_the_recovery_bound() {
        // `radio`: range loss on every link, measured at 10 % (w = 1/9 tick), and robot 3's
        // links at 50 % Bernoulli (w = 1 tick): the bound takes the worse.
        let p = profile::load("radio").unwrap();
        let radio = generate::for_seed(&p, 1, None).unwrap().scenario;
        let mut plain = radio.clone();
        plain.net.link.overrides.clear();
        let (with, without) = (bound(&radio, 0.1), bound(&plain, 0.1));
        // B = m·D·(d + w)·dt with m = n² = 225 from scratch, D = 2, d = 1 tick: the regroup
        // term grows by 225 · 2 · (1 − 1/9) ticks = 4 s.
        assert!(
            (with - without - 4.0).abs() < 1e-6,
            "{with} against {without}"
        );
    }
}
