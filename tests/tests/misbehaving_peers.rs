//! Runs through processes with a peer that misbehaves: a stranger flooding every robot with
//! malformed packets, a robot that never answers, one that also ignores SIGTERM, and robots that
//! die at the lockstep clock's worst moments. The team's
//! behaviour must not change where the bad peer cannot reach it, the run must always complete,
//! and nothing of the run — no process, no shared-memory file — may outlive it.

use std::path::Path;
use std::time::{Duration, Instant};

use broker_free_net::iceoryx::RunNamespace;
use corral_tests::{Scratch, binary, clock_holders, corral, summary};
use serde_json::Value;

/// The built-in `formation` scenario: 1 target (id 0), 6 leaders (ids 1..=6), 2 followers (7, 8).
const FORMATION: &str = include_str!("../../deploy/scenarios/formation.toml");
/// A follower of `formation`, the robot the hanging programs stand in for.
const FOLLOWER: u32 = 8;

/// Writes `formation` shortened to `duration_s` into `dir` and returns its path.
fn short_formation(dir: &Scratch, duration_s: f64) -> String {
    let text = FORMATION.replace(
        "duration_s = 40.0",
        &format!("duration_s = {duration_s:.1}"),
    );
    assert_ne!(
        text, FORMATION,
        "formation.toml no longer sets duration_s = 40.0"
    );
    let path = dir.join("formation.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// Runs `scenario` through processes into `out` with seed 1 and `extra` options; panics with
/// corral's message if it fails.
fn run(scenario: &str, out: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "run",
        scenario,
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "1",
    ];
    args.extend_from_slice(extra);
    let o = corral(&args);
    assert!(
        o.status.success(),
        "corral {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

fn count(v: &Value, path: &[&str]) -> u64 {
    path.iter()
        .fold(v, |v, k| &v[*k])
        .as_u64()
        .unwrap_or_else(|| panic!("{path:?} is a count in {v}"))
}

/// Asserts that no process and no shared-memory file of the run in `out` is left: no process
/// whose arguments name the run (agents, intruders) or a path in `out` (the launcher, the world),
/// and no file with the run's prefix in `/dev/shm` or under iceoryx2's root.
fn assert_nothing_left(out: &Path) {
    let plan: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("world_plan.json")).unwrap())
            .unwrap();
    let run = plan["run"].as_str().expect("world_plan.json names the run");
    let dir = out.to_str().unwrap();
    let inside = format!("{dir}/");
    let mut alive = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let is_pid = entry.file_name().to_string_lossy().parse::<u32>().is_ok();
        // A process that ended meanwhile has no command line to read.
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmdline
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        if is_pid
            && args
                .iter()
                .any(|a| a == run || a == dir || a.starts_with(&inside))
        {
            alive.push(args.join(" "));
        }
    }
    assert!(
        alive.is_empty(),
        "processes of run {run} outlived it: {alive:?}"
    );
    let prefix = format!("corral_{run}.");
    let shm: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(&prefix))
        .collect();
    assert!(shm.is_empty(), "run {run} left files in /dev/shm: {shm:?}");
    let leftovers = RunNamespace::new(run).unwrap().leftover_files();
    assert!(leftovers.is_empty(), "run {run} left files: {leftovers:?}");
    let holders = clock_holders(run);
    assert!(
        holders.is_empty(),
        "processes {holders:?} still hold run {run}'s clock segment"
    );
}

#[test]
fn malformed_packets_are_rejected_and_change_nothing() {
    let dir = Scratch::new("flood");
    // 1000 ticks: long enough for the flood to be under way for most of the run.
    let scenario = short_formation(&dir, 10.0);
    let (clean_out, flooded_out) = (dir.join("clean"), dir.join("flooded"));
    let flood = binary("corral-rogue");
    // A deadline no live robot misses on a loaded machine: the comparison is about the packets,
    // not about how fast the machine is.
    let patient = ["--deadline-ms", "5000"];
    let clean = run(&scenario, &clean_out, &patient);
    let flooded = run(
        &scenario,
        &flooded_out,
        &[&patient[..], &["--extra-program", flood.to_str().unwrap()]].concat(),
    );
    let trace = |out: &Path| std::fs::read(out.join("trace.csv")).unwrap();
    assert!(
        trace(&clean_out) == trace(&flooded_out),
        "the flood changed trace.csv"
    );
    for key in [
        "grape",
        "formation_error",
        "containment",
        "safety",
        "events",
    ] {
        assert_eq!(clean[key], flooded[key], "the flood changed {key}");
    }
    for key in ["sent", "delivered", "dropped"] {
        assert_eq!(clean["net"][key], flooded["net"][key], "net.{key} changed");
    }
    // `net.rejected.no_link` is not compared: whether a packet from a peer that just came into
    // range arrives at all depends on when the receiver's subscription was made, and none of
    // them reaches an agent (process_runs.rs compares traces and the link model's counts).
    let rejected = |s: &Value, key| count(s, &["net", "rejected", key]);
    assert_eq!(rejected(&clean, "malformed"), 0);
    assert_eq!(rejected(&clean, "from_the_future"), 0);
    // Every flood packet but one kind is malformed; that one is well formed but from the future.
    assert!(rejected(&flooded, "malformed") > 0, "{}", flooded["net"]);
    assert!(
        rejected(&flooded, "from_the_future") > 0,
        "{}",
        flooded["net"]
    );
    // The world and 9 agents exit cleanly; the flood is the one process the launcher kills.
    assert_eq!(clean["processes"]["spawned"], 10);
    assert_eq!(clean["processes"]["exited_clean"], 10);
    assert_eq!(clean["processes"]["killed"], 0);
    assert_eq!(flooded["processes"]["spawned"], 11);
    assert_eq!(flooded["processes"]["exited_clean"], 10);
    assert_eq!(flooded["processes"]["killed"], 1);
    assert_nothing_left(&clean_out);
    assert_nothing_left(&flooded_out);
}

/// Runs `duration_s` of `formation` with `robot` replaced by `program` and a tick deadline of
/// `deadline_ms`. Returns the summary, the wall time of the whole `corral` command and the trace.
fn run_with_rogue(
    dir: &Scratch,
    robot: u32,
    program: &str,
    duration_s: f64,
    deadline_ms: &str,
) -> (Value, Duration, String) {
    let scenario = short_formation(dir, duration_s);
    let out = dir.join("out");
    let program = format!("{robot}={}", binary(program).display());
    let started = Instant::now();
    let s = run(
        &scenario,
        &out,
        &["--agent-program", &program, "--deadline-ms", deadline_ms],
    );
    let wall = started.elapsed();
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    (s, wall, trace)
}

/// Runs 2 s of `formation` (200 ticks) with robot [`FOLLOWER`] replaced by `program` and a 20 ms
/// deadline.
fn run_with_hanging_follower(dir: &Scratch, program: &str) -> (Value, Duration, String) {
    run_with_rogue(dir, FOLLOWER, program, 2.0, "20")
}

/// Asserts that robot `robot` is the one child of the run that did not exit cleanly, and
/// that the summary says it ended as `ending` (exactly: no reason of the launcher's where none
/// is given).
fn assert_ended(s: &Value, robot: u32, ending: &str) {
    let not_clean = s["processes"]["not_clean"].as_array().expect("a list");
    assert_eq!(not_clean.len(), 1, "{}", s["processes"]);
    assert_eq!(not_clean[0]["process"], format!("robot {robot}"));
    let said = not_clean[0]["ending"].as_str().expect("words");
    let exact = !ending.contains(':');
    assert!(
        if exact {
            said == ending
        } else {
            said.starts_with(ending)
        },
        "robot {robot} ended as {said:?}, expected {ending:?}"
    );
}

/// Asserts that the run went its full length, that [`FOLLOWER`] was reported late and never
/// moved, and that the rest of the team did.
fn assert_follower_held_still(s: &Value, trace: &str) {
    assert_eq!(count(s, &["ticks"]), 200, "the run ended early");
    let missed: Vec<&Value> = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deadline_missed" && e["robot"] == FOLLOWER)
        .collect();
    assert_eq!(
        missed.len(),
        1,
        "one deadline_missed for robot {FOLLOWER}: {}",
        s["events"]
    );
    // t, robot, role, x, y, u_x, u_y, cluster
    let rows: Vec<(&str, u32, &str, [f64; 5])> = trace
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            (f[0], f[1].parse().unwrap(), f[2], [3, 4, 5, 6, 7].map(num))
        })
        .collect();
    let of =
        |id: u32| -> Vec<[f64; 5]> { rows.iter().filter(|r| r.1 == id).map(|r| r.3).collect() };
    let times: std::collections::BTreeSet<&str> = rows.iter().map(|r| r.0).collect();
    let follower = of(FOLLOWER);
    assert_eq!(
        follower.len(),
        times.len(),
        "robot {FOLLOWER} missing from some rows"
    );
    assert!(
        rows.iter()
            .filter(|r| r.1 == FOLLOWER)
            .all(|r| r.2 == "follower")
    );
    let start = &follower[0][..2];
    assert!(
        follower.iter().all(|r| &r[..2] == start),
        "robot {FOLLOWER} moved from {start:?}"
    );
    // Its trace shows no control and no cluster: the world never got an answer.
    assert!(follower.iter().all(|r| r[2..] == [0.0, 0.0, -1.0]));
    // The team went on without it: leader 1 (1 m/s, ~5 m from the target) moved.
    let leader = of(1);
    assert!(
        leader.iter().any(|r| r[..2] != leader[0][..2]),
        "leader 1 never moved while robot {FOLLOWER} hung"
    );
}

#[test]
fn a_hung_agent_is_held_still_and_the_run_completes() {
    let dir = Scratch::new("hang");
    let (s, _, trace) = run_with_hanging_follower(&dir, "rogue-hang");
    assert_follower_held_still(&s, &trace);
    // It never sends its first answer, which the world waits for up to the connect timeout
    // (30 s + 0.05 s a robot: 30.5 s) once; the 199 ticks after it are held to the 20 ms
    // deadline (4 s at most). A world that waited that long at every tick would take 100 min.
    let wall = s["wall_time_s"].as_f64().unwrap();
    assert!(
        (30.5..30.5 + 15.0).contains(&wall),
        "the run loop took {wall} s"
    );
    // SIGTERM ends the hung robot: nobody needs SIGKILL, and it alone did not exit cleanly.
    assert_eq!(s["processes"]["spawned"], 10);
    assert_eq!(s["processes"]["exited_clean"], 9);
    assert_eq!(s["processes"]["killed"], 0);
    assert_ended(&s, FOLLOWER, "signal 15 (SIGTERM): terminated at shutdown");
    assert_nothing_left(&dir.join("out"));
}

#[test]
fn on_the_realtime_clock_a_hung_agent_counts_as_missing_every_tick() {
    let dir = Scratch::new("hang-realtime");
    let scenario = short_formation(&dir, 2.0);
    let out = dir.join("out");
    let program = format!("{FOLLOWER}={}", binary("rogue-hang").display());
    let s = run(
        &scenario,
        &out,
        &["--agent-program", &program, "--clock", "realtime"],
    );
    assert_eq!(count(&s, &["ticks"]), 200, "the run ended early");
    // Every live robot-tick is counted once: 9 robots, none stopped, 200 ticks.
    let answers: Vec<u64> = ["answers_on_time", "answers_late", "answers_missing"]
        .iter()
        .map(|k| count(&s, &["realtime", k]))
        .collect();
    assert_eq!(answers.iter().sum::<u64>(), 9 * 200, "{}", s["realtime"]);
    // The hung follower never answers: at least its 200 robot-ticks are missing. The realtime
    // clock never waits for it, so there is no deadline to miss.
    assert!(answers[2] >= 200, "{}", s["realtime"]);
    assert!(
        !s["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["kind"] == "deadline_missed"),
        "{}",
        s["events"]
    );
    assert_eq!(s["processes"]["spawned"], 10);
    assert_nothing_left(&out);
}

#[test]
fn an_agent_ignoring_sigterm_is_killed_at_shutdown() {
    let dir = Scratch::new("stubborn");
    let (s, wall, trace) = run_with_hanging_follower(&dir, "rogue-stubborn");
    assert_follower_held_still(&s, &trace);
    // The 30.5 s waited for its first answer, 199 more ticks of at most 20 ms each and the
    // launcher's 3 s SIGTERM/SIGKILL escalation, with a wide margin for a loaded machine; a
    // launcher that waited for the robot would never end.
    assert!(wall < Duration::from_secs(90), "the run took {wall:?}");
    assert_eq!(s["processes"]["spawned"], 10);
    assert_eq!(s["processes"]["exited_clean"], 9);
    assert_eq!(s["processes"]["killed"], 1);
    assert_ended(&s, FOLLOWER, "signal 9 (SIGKILL): killed at shutdown");
    assert_nothing_left(&dir.join("out"));
}

#[test]
fn an_agent_whose_process_dies_on_its_own_becomes_a_stopped_body_and_is_clustered_out() {
    let dir = Scratch::new("crash");
    let out = dir.join("out");
    // Leader 3 connects and ends at its first tick. With a 2 s deadline, a world that kept
    // waiting for it would need 400 ticks × 2 s; one that notices the process is gone waits
    // once and then runs at full speed (the bound leaves a wide margin for a loaded machine).
    let (s, wall, _) = run_with_rogue(&dir, 3, "rogue-quit", 4.0, "2000");
    assert!(wall < Duration::from_secs(60), "the run took {wall:?}");
    assert_eq!(count(&s, &["ticks"]), 400, "the run ended early");
    let events = s["events"].as_array().unwrap();
    let crashed: Vec<&Value> = events.iter().filter(|e| e["kind"] == "crashed").collect();
    assert_eq!(crashed.len(), 1, "{events:?}");
    assert_eq!(crashed[0]["robot"], 3);
    // Noticed at tick 0, when it missed its deadline: a stopped body from tick 1 on.
    assert_eq!(crashed[0]["t"], 0.01);
    // Nobody tells the survivors: they find out by gossip within the 1 s heartbeat timeout and
    // re-cluster without it.
    let members = s["grape"]["clusters"]["0"].as_array().unwrap();
    assert_eq!(members.len(), 5, "{}", s["grape"]);
    assert!(!members.contains(&Value::from(3)));
    assert_eq!(s["processes"]["spawned"], 10);
    assert_eq!(s["processes"]["exited_clean"], 9);
    // It ended by itself, with its error: the launcher's kill after the crash found it gone.
    assert_ended(&s, 3, "exit code 1");
    assert_nothing_left(&out);
}

/// The tick at which `rogue-vanish` and `rogue-uncounted` die (their `VANISH_TICK`).
const VANISH_TICK: usize = 50;
/// Their speed along x until then (m/s, their `SPEED`).
const VANISH_SPEED: f64 = 0.5;

/// Runs 2 s of `formation` (200 ticks) with [`FOLLOWER`] replaced by `program` (which dies at
/// [`VANISH_TICK`]) and a 1 s deadline; returns the summary, the run loop's wall time and the
/// follower's controls by tick from the trace.
fn run_with_vanishing_follower(dir: &Scratch, program: &str) -> (Value, Duration, Vec<f64>) {
    let (s, _, trace) = run_with_rogue(dir, FOLLOWER, program, 2.0, "1000");
    let controls: Vec<f64> = trace
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[1] == FOLLOWER.to_string()).then(|| f[5].parse().unwrap())
        })
        .collect();
    let wall = Duration::from_secs_f64(s["wall_time_s"].as_f64().unwrap());
    (s, wall, controls)
}

/// The kinds of the events about [`FOLLOWER`], sorted.
fn follower_events(s: &Value) -> Vec<String> {
    let mut kinds: Vec<String> = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["robot"] == FOLLOWER)
        .map(|e| e["kind"].as_str().unwrap().to_string())
        .collect();
    kinds.sort();
    kinds
}

#[test]
fn a_robot_killed_while_everyone_waits_on_the_clock_costs_one_deadline() {
    // Robot 8 dies once every other robot has counted its answer to tick 50: the world and
    // the eight others sleep on the clock's futex words. The world must wake at the deadline
    // (1 s), find it gone, stop its body and go on at full speed: one deadline in all, not one
    // per tick (200 s), nor the agents' 60 s of patience with a silent world.
    let dir = Scratch::new("vanish");
    let (s, wall, controls) = run_with_vanishing_follower(&dir, "rogue-vanish");
    assert_eq!(count(&s, &["ticks"]), 200, "the run ended early");
    assert_eq!(follower_events(&s), ["crashed", "deadline_missed"]);
    // The other 199 ticks of nine robots take well under a second here; 10 s leaves room for
    // a loaded machine while a second deadline (or a world that does not wake) exceeds it.
    let deadline = Duration::from_secs(1);
    assert!(
        wall >= deadline && wall < deadline + Duration::from_secs(10),
        "the run loop took {wall:?}"
    );
    // It answered every tick before the one it died at, and nothing after.
    assert!(controls[..VANISH_TICK].iter().all(|&u| u == VANISH_SPEED));
    assert!(controls[VANISH_TICK..].iter().all(|&u| u == 0.0));
    assert_eq!(s["processes"]["spawned"], 10);
    assert_eq!(s["processes"]["exited_clean"], 9);
    assert_ended(&s, FOLLOWER, "signal 9 (SIGKILL)");
    assert_nothing_left(&dir.join("out"));
}

#[test]
fn a_robot_killed_between_its_answer_and_its_count_is_answered_at_the_deadline() {
    // Robot 8 sends its control for tick 50 and dies before counting it: the count of tick 50
    // never completes, so the world sleeps until the deadline, and then finds the control and
    // applies it; tick 51 costs a deadline again (no answer at all) and stops the body.
    let dir = Scratch::new("uncounted");
    let (s, wall, controls) = run_with_vanishing_follower(&dir, "rogue-uncounted");
    assert_eq!(count(&s, &["ticks"]), 200, "the run ended early");
    assert!(
        controls[..=VANISH_TICK].iter().all(|&u| u == VANISH_SPEED),
        "the uncounted answer to tick {VANISH_TICK} was not applied: {:?}",
        &controls[VANISH_TICK - 2..VANISH_TICK + 3]
    );
    assert!(controls[VANISH_TICK + 1..].iter().all(|&u| u == 0.0));
    assert_eq!(follower_events(&s), ["crashed", "deadline_missed"]);
    // Two deadlines (1 s each), with the margin of the test above.
    let deadline = Duration::from_secs(1);
    assert!(
        wall >= 2 * deadline && wall < 2 * deadline + Duration::from_secs(10),
        "the run loop took {wall:?}"
    );
    assert_eq!(s["processes"]["spawned"], 10);
    assert_eq!(s["processes"]["exited_clean"], 9);
    assert_ended(&s, FOLLOWER, "signal 9 (SIGKILL)");
    assert_nothing_left(&dir.join("out"));
}
