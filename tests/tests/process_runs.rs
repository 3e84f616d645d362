//! Whole runs through real processes: one `corral-world` and one `corral-agent` per robot over
//! iceoryx2, checked against the in-process reference and for what they leave behind.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use corral_tests::{
    Scratch, binary, clock_holders, corral, eventually, exclusive, leftovers, mapped_clock_segment,
    processes_mentioning, run_name, run_scenario, summary,
};
use serde_json::Value;

/// A lockstep deadline long enough that no live robot misses it on a loaded machine: the
/// determinism claims are about the clock, not about how fast the machine is.
const PATIENT_DEADLINE_MS: &str = "5000";

fn run(scenario: &str, seed: &str, transport: &str, dir: &Scratch) -> Value {
    let extra: &[&str] = if transport == "iceoryx2" {
        &["--deadline-ms", PATIENT_DEADLINE_MS]
    } else {
        &[]
    };
    run_scenario(scenario, seed, transport, extra, dir.path())
}

fn trace(dir: &Scratch) -> Vec<u8> {
    std::fs::read(dir.join("trace.csv")).expect("trace.csv exists")
}

/// Processes whose parent is `pid`.
fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&p| {
            let stat = std::fs::read_to_string(format!("/proc/{p}/stat")).unwrap_or_default();
            // Field 4 (after the command in parentheses) is the parent pid.
            let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
            after
                .split_whitespace()
                .nth(1)
                .and_then(|s| s.parse::<u32>().ok())
                == Some(pid)
        })
        .collect()
}

/// The robot-ticks a realtime record counts: answered on time, late or missing.
fn answers_counted(timing: &Value) -> u64 {
    ["answers_on_time", "answers_late", "answers_missing"]
        .iter()
        .map(|k| timing[k].as_u64().expect("a count"))
        .sum()
}

#[test]
fn processes_reproduce_the_reference_trace_exactly() {
    let _one = exclusive();
    for (scenario, seed) in [("formation", "1"), ("clusters", "2"), ("impaired", "3")] {
        let (p, m) = (Scratch::new("det-proc"), Scratch::new("det-mem"));
        let sp = run(scenario, seed, "iceoryx2", &p);
        let sm = run(scenario, seed, "memory", &m);
        assert_eq!(sp["transport"], "iceoryx2");
        assert!(
            trace(&p) == trace(&m),
            "{scenario}: trace.csv through processes differs from the reference"
        );
        // What reached the link model is the same. Packets refused for want of a link at send
        // time are not: whether one arrives at all depends on when a receiver that just came
        // into range finished subscribing, and none of them ever reaches an agent.
        for key in ["sent", "delivered", "dropped"] {
            assert_eq!(
                sp["net"][key], sm["net"][key],
                "{scenario}: net.{key} differs"
            );
        }
        assert_eq!(sp["net"]["rejected"]["malformed"], 0);
        let n = sp["robots"]["targets"].as_u64().unwrap()
            + sp["robots"]["leaders"].as_u64().unwrap()
            + sp["robots"]["followers"].as_u64().unwrap();
        assert_eq!(sp["processes"]["spawned"].as_u64(), Some(n + 1));
        assert_eq!(sp["processes"]["exited_clean"].as_u64(), Some(n + 1));
        assert_eq!(sp["processes"]["not_clean"], serde_json::json!([]));
        assert!(leftovers(&run_name(p.path())).is_empty());
        assert!(clock_holders(&run_name(p.path())).is_empty());
    }
}

#[test]
fn a_run_has_one_process_per_robot_plus_the_world_and_leaves_nothing() {
    let _one = exclusive();
    let dir = Scratch::new("count");
    let mut child = Command::new(binary("corral"))
        .args(["run", "clusters", "--out", dir.path().to_str().unwrap()])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // clusters: 3 targets + 15 leaders + 5 followers = 23 robots.
    let mut most = 0;
    let saw_all = eventually(Duration::from_secs(60), || {
        most = most.max(children_of(child.id()).len());
        most == 24 || child.try_wait().unwrap().is_some()
    });
    let status = child.wait().unwrap();
    assert!(status.success());
    assert!(
        saw_all && most == 24,
        "expected 24 processes (23 robots + world), saw at most {most}"
    );
    // Each agent reports its own peak resident set: one per robot, and an agent of 23 robots
    // stays within a few MiB (the 8 MiB budget of the performance targets, with room).
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    let rss: Vec<u64> = summary["agent_peak_rss_kib"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(rss.len(), 23);
    assert!(
        rss.iter().all(|&k| (1024..16 * 1024).contains(&k)),
        "{rss:?}"
    );
    // ... and its proportional set as it ends, never more than its resident set, and with the
    // program's code and the C library shared by 24 processes, well below it: summed over the
    // run, less than half of the agents' resident sets summed.
    let pss: Vec<u64> = summary["agent_pss_kib"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().expect("every agent ended cleanly and reported"))
        .collect();
    assert_eq!(pss.len(), 23);
    assert!(
        pss.iter().zip(&rss).all(|(&p, &r)| 0 < p && p <= r),
        "{pss:?} {rss:?}"
    );
    assert!(
        2 * pss.iter().sum::<u64>() < rss.iter().sum::<u64>(),
        "{pss:?} {rss:?}"
    );
    let world = summary["world_pss_kib"].as_u64().unwrap();
    assert!(0 < world && world <= summary["world_peak_rss_kib"].as_u64().unwrap());
    assert!(
        leftovers(&run_name(dir.path())).is_empty(),
        "{:?}",
        leftovers(&run_name(dir.path()))
    );
    let holders = clock_holders(&run_name(dir.path()));
    assert!(holders.is_empty(), "{holders:?} hold the clock segment");
}

#[test]
fn killing_corral_mid_run_leaves_no_process_and_no_shared_memory() {
    let _one = exclusive();
    let dir = Scratch::new("sigkill");
    let mut child = Command::new(binary("corral"))
        .args(["run", "clusters", "--out", dir.path().to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    assert!(
        eventually(Duration::from_secs(60), || children_of(pid).len() == 24),
        "the run never had all its processes up"
    );
    let run = run_name(dir.path());
    assert!(!leftovers(&run).is_empty(), "a live run has shared memory");
    // The launcher and its 24 children hold the run's clock segment.
    assert_eq!(clock_holders(&run).len(), 25, "{:?}", clock_holders(&run));
    let orphans = children_of(pid);
    child.kill().unwrap();
    child.wait().unwrap();
    let gone = eventually(Duration::from_secs(20), || {
        orphans
            .iter()
            .all(|p| !Path::new(&format!("/proc/{p}")).exists())
            && leftovers(&run).is_empty()
            && clock_holders(&run).is_empty()
    });
    assert!(
        gone,
        "left behind: processes {:?}, files {:?}, holders of the clock {:?}",
        orphans
            .iter()
            .filter(|p| Path::new(&format!("/proc/{p}")).exists())
            .collect::<Vec<_>>(),
        leftovers(&run),
        clock_holders(&run)
    );
    assert!(processes_mentioning(&run).is_empty());
}

#[test]
fn an_interrupt_while_the_world_waits_for_the_launcher_ends_the_run_at_once_and_leaves_nothing() {
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::process::ExitStatusExt;
    let _one = exclusive();
    let dir = Scratch::new("interrupt-waiting");
    // Robot 6 of `reinforced` joins at 58 s: the world asks the launcher to start it and waits
    // for the answer, which the launcher gives once the robot says it is ready (up to the
    // connect timeout, 30 s). This program never does: it marks that it was started and sleeps.
    let mark = dir.join("joiner-started");
    let joiner = dir.join("never-ready.sh");
    std::fs::write(
        &joiner,
        "#!/bin/sh\ntouch \"$CORRAL_TEST_MARK\"\nexec sleep 600\n",
    )
    .unwrap();
    std::fs::set_permissions(&joiner, std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut child = Command::new(binary("corral"))
        .args(["run", "reinforced", "--out", dir.path().to_str().unwrap()])
        .arg(format!("--agent-program=6={}", joiner.display()))
        .env("CORRAL_TEST_MARK", &mark)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let waiting = eventually(Duration::from_secs(120), || mark.exists());
    let children = children_of(child.id());
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert!(waiting, "the joining robot was never started");
    let run = run_name(dir.path());
    // The launcher exits on its own once its children are gone (128 + SIGTERM), not by the
    // alarm of its grace (SIGALRM): the world, its answer never coming, read the end of its
    // pipe and cleaned up at once.
    assert_eq!(
        (status.code(), status.signal()),
        (Some(128 + libc::SIGTERM), None),
        "the interrupted launcher did not end by itself"
    );
    // It waited for its children, so nothing is left the moment it has ended.
    let alive: Vec<_> = children
        .iter()
        .filter(|p| Path::new(&format!("/proc/{p}")).exists())
        .collect();
    assert!(
        alive.is_empty(),
        "processes {alive:?} outlived the launcher"
    );
    assert!(leftovers(&run).is_empty(), "{:?}", leftovers(&run));
    assert!(clock_holders(&run).is_empty(), "{:?}", clock_holders(&run));
}

#[test]
fn two_runs_at_once_keep_their_clocks_apart_and_give_the_same_results_as_alone() {
    let _one = exclusive();
    let (a, b) = (Scratch::new("pair-a"), Scratch::new("pair-b"));
    let start = |dir: &Scratch, seed: &str| {
        Command::new(binary("corral"))
            .args([
                "run",
                "impaired",
                "--seed",
                seed,
                "--deadline-ms",
                PATIENT_DEADLINE_MS,
            ])
            .args(["--out", dir.path().to_str().unwrap()])
            .stdout(Stdio::null())
            .spawn()
            .unwrap()
    };
    let (mut ca, mut cb) = (start(&a, "11"), start(&b, "12"));
    // impaired: 1 target + 6 leaders + 2 followers, and the world. While both runs are up,
    // each run's processes map its own clock segment, and the two segments differ.
    let segments = |launcher: u32| -> Vec<Option<(u64, String)>> {
        children_of(launcher)
            .into_iter()
            .map(mapped_clock_segment)
            .collect()
    };
    let mapped = |launcher: u32| {
        let s = segments(launcher);
        s.len() == 10 && s.iter().all(Option::is_some)
    };
    assert!(
        eventually(Duration::from_secs(60), || mapped(ca.id())
            && mapped(cb.id())),
        "the runs never had all their processes on their clocks: {:?} {:?}",
        segments(ca.id()),
        segments(cb.id())
    );
    let (sa, sb) = (segments(ca.id()), segments(cb.id()));
    let (run_a, run_b) = (run_name(a.path()), run_name(b.path()));
    for (segments, run) in [(&sa, &run_a), (&sb, &run_b)] {
        let first = segments[0].clone();
        assert!(segments.iter().all(|s| *s == first), "{segments:?}");
        assert_eq!(first.map(|(_, of)| of).as_deref(), Some(run.as_str()));
    }
    assert_ne!(sa[0].as_ref().map(|s| s.0), sb[0].as_ref().map(|s| s.0));
    assert!(ca.wait().unwrap().success() && cb.wait().unwrap().success());
    let (ra, rb) = (Scratch::new("alone-a"), Scratch::new("alone-b"));
    run("impaired", "11", "memory", &ra);
    run("impaired", "12", "memory", &rb);
    assert!(
        trace(&a) == trace(&ra),
        "seed 11 run beside another differs from alone"
    );
    assert!(
        trace(&b) == trace(&rb),
        "seed 12 run beside another differs from alone"
    );
    assert!(trace(&a) != trace(&b), "different seeds must differ");
}

#[test]
fn a_killed_leaders_cluster_reclusters_and_reforms_as_a_smaller_polygon() {
    let _one = exclusive();
    let dir = Scratch::new("fault");
    let scenario = format!(
        "{}\n[[faults]]\nrobot = 3\nt = 15.0\n",
        include_str!("../../deploy/scenarios/formation.toml")
    );
    let path = dir.join("formation_fault.toml");
    std::fs::write(&path, scenario).unwrap();
    let out = dir.join("out");
    let o = corral(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--deadline-ms",
        PATIENT_DEADLINE_MS,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    let events = s["events"].as_array().unwrap();
    let kill = events
        .iter()
        .find(|e| e["kind"] == "kill")
        .expect("the kill is recorded");
    assert_eq!(kill["robot"], 3);
    assert!((kill["t"].as_f64().unwrap() - 15.0).abs() < 0.011);
    // The survivors agree on a partition without the dead leader: 5 leaders in cluster 0.
    let members = s["grape"]["clusters"]["0"].as_array().unwrap();
    assert_eq!(members.len(), 5, "{}", s["grape"]);
    assert!(!members.contains(&Value::from(3)));
    let reclustered = events
        .iter()
        .filter(|e| e["kind"] == "clustered")
        .any(|e| e["t"].as_f64().unwrap() > 15.0);
    assert!(reclustered, "no re-clustering after the kill: {events:?}");
    // ... and reach the pentagon: the slot error settles below the scenario's tolerance after
    // the kill.
    let settled = s["formation_error"]["settling_time_s"]
        .as_f64()
        .expect("formation settles again");
    assert!(
        settled > 15.0,
        "settling must come after the kill, got {settled}"
    );
    assert_eq!(s["processes"]["killed"], 1);
    assert_eq!(s["containment"]["followers_inside_hull"], 2);
    // The killed robot could not report its memory; every other one did.
    let pss = s["agent_pss_kib"].as_array().unwrap();
    for (id, kib) in pss.iter().enumerate() {
        assert_eq!(kib.is_null(), id == 3, "robot {id}: {kib}");
    }
    // The reference reproduces the run, kill included.
    let m = Scratch::new("fault-mem");
    let om = corral(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        m.path().to_str().unwrap(),
        "--transport",
        "memory",
    ]);
    assert!(om.status.success());
    assert!(
        std::fs::read(out.join("trace.csv")).unwrap() == trace(&m),
        "the fault run differs from the reference"
    );
}

#[test]
fn the_recording_has_every_channel_with_monotone_timestamps() {
    let _one = exclusive();
    let dir = Scratch::new("mcap");
    let s = run("formation", "1", "iceoryx2", &dir);
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap exists");
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut last = 0u64;
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let message = message.expect("a readable message");
        assert!(message.log_time >= last, "log times must not decrease");
        last = message.log_time;
        *counts.entry(message.channel.topic.clone()).or_default() += 1;
        if message.channel.topic == "/scene" {
            assert_eq!(
                message.channel.schema.as_ref().unwrap().name,
                "foxglove.SceneUpdate"
            );
        }
    }
    // 40 s at 10 Hz: 400 samples of each periodic channel; one message per event.
    let ticks = s["ticks"].as_u64().unwrap();
    for topic in ["/localization", "/controls", "/link", "/scene"] {
        assert_eq!(
            counts.get(topic).copied(),
            Some((ticks / 10) as usize),
            "{topic}: {counts:?}"
        );
    }
    assert_eq!(
        counts.get("/events").copied().unwrap_or(0),
        s["events"].as_array().unwrap().len()
    );
}

#[test]
fn the_realtime_clock_runs_on_the_wall_clock_and_still_forms() {
    let _one = exclusive();
    let dir = Scratch::new("realtime");
    let scenario = include_str!("../../deploy/scenarios/formation.toml")
        .replace("duration_s = 40.0", "duration_s = 15.0");
    let path = dir.write("formation15.toml", &scenario);
    let out = dir.join("out");
    let started = Instant::now();
    let o = corral(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--clock",
        "realtime",
    ]);
    let wall = started.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["clock"], "realtime");
    // 1,500 ticks of 10 ms paced by the wall clock: the loop cannot be faster than 15 s.
    assert!(
        s["wall_time_s"].as_f64().unwrap() >= 15.0 - 0.05,
        "{}",
        s["wall_time_s"]
    );
    // The clock's record counts every robot-tick of the 9 live robots once, and a world that
    // is late is late against its schedule, never early.
    let timing = &s["realtime"];
    assert_eq!(answers_counted(timing), 9 * 1_500, "{timing}");
    let (mean, max) = (
        timing["mean_lag_s"].as_f64().unwrap(),
        timing["max_lag_s"].as_f64().unwrap(),
    );
    assert!(0.0 <= mean && mean <= max, "{timing}");
    // Every tick counted behind was published a period (10 ms) or more after its time, so the
    // lags of the 1,500 ticks add up to at least that.
    let behind = timing["ticks_behind"].as_u64().unwrap() as f64;
    assert!(behind * 0.01 <= mean * 1_500.0 + 1e-9, "{timing}");
    // The line corral prints says it too.
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(printed.contains("% of answers on time"), "{printed}");
    assert!(wall < 60.0, "the run took {wall} s");
    // Agents act on the newest data they have; the hexagon still forms within tolerance.
    assert!(
        s["formation_error"]["settling_time_s"].is_number(),
        "{}",
        s["formation_error"]
    );
    assert!(leftovers(&run_name(&out)).is_empty());
}

/// Runs `corral bench` with `args` and its output in `dir`; returns the rows of its bench.json.
fn bench(dir: &Scratch, args: &[&str]) -> Vec<Value> {
    let out = dir.path().to_str().expect("a UTF-8 temp path");
    let mut all = vec!["bench", "--out", out];
    all.extend_from_slice(args);
    let o = corral(&all);
    assert!(
        o.status.success(),
        "corral bench failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(dir.join("bench.json")).expect("bench.json exists");
    serde_json::from_str(&text).expect("bench.json is JSON")
}

#[test]
fn the_process_benchmark_times_idle_agents_beside_the_robots_the_barrier_and_the_floor() {
    let _one = exclusive();
    let dir = Scratch::new("bench-idle");
    let rows = bench(&dir, &["--quick", "--kinds", "processes", "--sizes", "4"]);
    let kinds: Vec<&str> = rows.iter().filter_map(|r| r["kind"].as_str()).collect();
    assert_eq!(
        kinds,
        ["reference", "processes", "idle", "barrier", "floor"]
    );
    let ticks = rows[0]["ticks"].as_u64().expect("a tick count");
    for row in &rows {
        assert_eq!(
            (row["n"].as_u64(), row["ticks"].as_u64()),
            (Some(4), Some(ticks))
        );
        let rate = row["ticks_per_s"].as_f64().expect("a rate");
        assert!(rate.is_finite() && rate > 0.0, "{row}");
    }
    for kind in ["processes", "idle"] {
        let row = &rows[kinds.iter().position(|&k| k == kind).expect("listed")];
        for base in ["vs_barrier", "vs_floor"] {
            let ratio = row[base]
                .as_f64()
                .expect("a ratio to the barrier and the floor");
            assert!(ratio.is_finite() && ratio > 0.0, "{row}");
        }
        // The run's memory is there: every process reported its proportional set (what they
        // are is checked in the test of a run's processes above).
        let pss = row["run_pss_kib"].as_u64().expect("every process reported");
        assert!(pss > 0, "{row}");
    }
    // The idle run went through every tick with one idle process per robot, each ending
    // cleanly, and heard nothing: no robot of it ran a controller, which would publish its
    // state every tick (as the robots of the processes run did).
    let idle = summary(&dir.join("idle-4"));
    let robots = summary(&dir.join("processes-4"));
    for s in [&idle, &robots] {
        assert_eq!(s["ticks"].as_u64(), Some(ticks));
        assert_eq!(
            s["processes"]["spawned"].as_u64(),
            Some(5),
            "4 robots and the world"
        );
        assert_eq!(s["processes"]["exited_clean"].as_u64(), Some(5));
    }
    assert_eq!(idle["net"]["sent"].as_u64(), Some(0));
    assert!(robots["net"]["sent"].as_u64() > Some(0));
    // Lockstep keeps no realtime record, in the summary or in the rows.
    assert!(robots.get("realtime").is_none(), "{}", robots["realtime"]);
    assert!(rows.iter().all(|r| r.get("realtime").is_none()));
    assert!(
        !idle["events"]
            .as_array()
            .expect("events")
            .iter()
            .any(|e| e["kind"] == "deadline_missed"),
        "an idle agent answers every tick in time"
    );
}

#[test]
fn the_realtime_benchmark_is_paced_by_the_wall_clock_and_counts_every_answer() {
    let _one = exclusive();
    let dir = Scratch::new("bench-realtime");
    let rows = bench(
        &dir,
        &["--kinds", "realtime", "--sizes", "4", "--ticks", "150"],
    );
    assert_eq!(rows.len(), 1, "{rows:?}");
    let row = &rows[0];
    assert_eq!(row["kind"], "realtime");
    assert_eq!(
        (row["n"].as_u64(), row["ticks"].as_u64()),
        (Some(4), Some(150))
    );
    // 150 ticks of dt = 10 ms on the wall clock: the run cannot take less than 1.5 s, so it
    // cannot run faster than real time.
    let wall = row["wall_s"].as_f64().expect("a wall time");
    assert!(wall >= 1.5 - 0.01, "{row}");
    assert!(
        row["real_time_factor"].as_f64().unwrap() <= 1.0 + 0.01,
        "{row}"
    );
    // Every robot-tick of the 4 robots is counted once, as on time, late or missing.
    let timing = &row["realtime"];
    assert_eq!(answers_counted(timing), 4 * 150, "{timing}");
    let run = summary(&dir.join("realtime-4"));
    assert_eq!(run["clock"], "realtime");
    assert_eq!(&run["realtime"], timing);
    assert!(leftovers(&run_name(&dir.join("realtime-4"))).is_empty());
}

/// What an interrupted `corral bench` left.
struct Interrupted {
    status: std::process::ExitStatus,
    /// From the signal to the bench's exit.
    took: Duration,
    stderr: String,
    /// The row's peers still alive afterwards.
    peers_alive: Vec<u32>,
    /// Files of the bench's runs left in shared memory.
    files_left: Vec<String>,
}

/// Runs `corral bench` at 4 robots and sends it `signal` once its 4 children are the peers of
/// the bare row they name as `peer_word` (`barrier-peer`, `floor-peer`) and, if `with_files`,
/// the row's files are there. The bench itself is the world of those rows: no world process is
/// there to clean up after an interrupt. Only the bare rows run (`--kinds bare`: the barrier,
/// then the floor); 150,000 ticks keep each up for seconds.
fn interrupt_bench_in(peer_word: &str, with_files: bool, signal: libc::c_int) -> Interrupted {
    let dir = Scratch::new("bench-interrupt");
    let mut child = Command::new(binary("corral"))
        .args(["bench", "--out", dir.path().to_str().unwrap()])
        .args(["--kinds", "bare", "--sizes", "4", "--ticks", "150000"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let files = format!("corral_r{pid:x}-");
    let row_up = eventually(Duration::from_secs(300), || {
        let (peers, row_peers) = (children_of(pid), processes_mentioning(peer_word));
        peers.len() == 4
            && peers.iter().all(|p| row_peers.contains(p))
            && (!with_files || !corral_tests::shared_memory_files_starting(&files).is_empty())
    });
    let peers = children_of(pid);
    unsafe { libc::kill(pid as i32, signal) };
    let interrupted = Instant::now();
    let ended = eventually(Duration::from_secs(30), || {
        child.try_wait().unwrap().is_some()
    });
    let took = interrupted.elapsed();
    if !ended {
        let _ = child.kill();
    }
    let status = child.wait().unwrap();
    let stderr = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert!(row_up, "the {peer_word} row's 4 peers never ran: {stderr}");
    Interrupted {
        status,
        took,
        stderr,
        peers_alive: peers
            .into_iter()
            .filter(|p| Path::new(&format!("/proc/{p}")).exists())
            .collect(),
        files_left: corral_tests::shared_memory_files_starting(&files),
    }
}

/// Asserts that an interrupted bench ended by itself with 128 + `signal`, within 5 s, and left
/// no peer and no file.
fn assert_ended_at_once_leaving_nothing(i: &Interrupted, signal: libc::c_int) {
    use std::os::unix::process::ExitStatusExt;
    // Before the bare rows took the signals over, the bench sat out the grace of an
    // interrupted run (10 s) waiting for peers that waited on it, died of SIGALRM and left the
    // barrier row's files.
    assert_eq!(
        (i.status.code(), i.status.signal()),
        (Some(128 + signal), None),
        "{}",
        i.stderr
    );
    assert!(
        i.took < Duration::from_secs(5),
        "the bench took {:?} to end",
        i.took
    );
    assert!(
        i.peers_alive.is_empty(),
        "peers {:?} outlived the bench",
        i.peers_alive
    );
    assert!(i.files_left.is_empty(), "{:?}", i.files_left);
}

#[test]
fn an_interrupted_bench_stops_the_barriers_peers_at_once_and_removes_its_shared_memory() {
    let _one = exclusive();
    let interrupted = interrupt_bench_in("barrier-peer", true, libc::SIGINT);
    assert_ended_at_once_leaving_nothing(&interrupted, libc::SIGINT);
    assert!(
        interrupted.stderr.contains("shared memory removed"),
        "{}",
        interrupted.stderr
    );
}

#[test]
fn a_bench_terminated_in_its_floor_row_stops_the_rows_peers_at_once() {
    let _one = exclusive();
    let interrupted = interrupt_bench_in("floor-peer", false, libc::SIGTERM);
    assert_ended_at_once_leaving_nothing(&interrupted, libc::SIGTERM);
}

#[test]
fn a_run_that_fails_leaves_no_process_no_clock_and_no_shared_memory() {
    let _one = exclusive();
    let dir = Scratch::new("failing");
    // The world cannot create trace.csv where a directory stands: it fails right after every
    // robot connected, with all processes of the run up and on the clock.
    std::fs::create_dir_all(dir.join("trace.csv")).unwrap();
    let out = dir.path().to_str().unwrap();
    let o = corral(&["run", "formation", "--out", out]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("the world process failed"),
        "the run should fail in its world: {err}"
    );
    let run = run_name(dir.path());
    assert!(
        eventually(Duration::from_secs(20), || processes_mentioning(&run)
            .is_empty()),
        "processes of the failed run are left: {:?}",
        processes_mentioning(&run)
    );
    assert!(leftovers(&run).is_empty(), "{:?}", leftovers(&run));
    let holders = clock_holders(&run);
    assert!(
        holders.is_empty(),
        "{holders:?} hold the failed run's clock"
    );
}

#[test]
fn a_thousand_robots_start_and_finish() {
    let _one = exclusive();
    let dir = Scratch::new("thousand");
    // 10 targets, 200 leaders and 790 followers spread over 64 m × 64 m (one robot per 4 m²,
    // as in the bench), for 20 ticks: start-up, a few lockstep ticks and shut-down of 1,001
    // processes.
    let mut text = String::from(
        "[run]\nduration_s = 0.2\n\n[world]\narena = { min = [-32.0, -32.0], max = [32.0, 32.0] }\n\n",
    );
    for i in 0..10 {
        let (x, y) = (
            -24.0 + 12.0 * (i % 5) as f64,
            if i < 5 { -12.0 } else { 12.0 },
        );
        text += &format!("[[targets]]\nposition = [{x:.1}, {y:.1}]\n");
    }
    for (role, count) in [("leader", 200), ("follower", 790)] {
        text += &format!(
            "[[spawn]]\nrole = \"{role}\"\ncount = {count}\nmin = [-30.0, -30.0]\nmax = [30.0, 30.0]\n"
        );
    }
    let scenario = dir.join("thousand.toml");
    std::fs::write(&scenario, text).unwrap();
    let out = dir.join("out");
    let s = run_scenario(
        scenario.to_str().unwrap(),
        "1",
        "iceoryx2",
        &["--deadline-ms", PATIENT_DEADLINE_MS],
        &out,
    );
    assert_eq!(s["ticks"].as_u64(), Some(20));
    assert_eq!(s["processes"]["spawned"].as_u64(), Some(1_001));
    assert_eq!(s["processes"]["exited_clean"].as_u64(), Some(1_001));
    assert_eq!(s["processes"]["not_clean"], serde_json::json!([]));
    let events = s["events"].as_array().unwrap();
    assert!(
        !events.iter().any(|e| e["kind"] == "deadline_missed"),
        "every robot answered every tick: {events:?}"
    );
    let run = run_name(&out);
    assert!(leftovers(&run).is_empty(), "{:?}", leftovers(&run));
    assert!(clock_holders(&run).is_empty());
}

#[test]
fn a_robots_first_tick_is_waited_for_even_past_the_deadline() {
    let _one = exclusive();
    // A robot's first tick opens its iceoryx2 connections to every peer it hears. With the
    // crowd cut to 100 leaders (150 robots) and a 1 ms deadline, 14 robots missed tick 0 when
    // the world held the first tick to the deadline too; held still there, a robot makes the
    // run depend on the machine's speed. Later ticks may still miss the 1 ms: only the first
    // tick is waited for.
    let dir = Scratch::new("first-tick");
    let text = include_str!("../../deploy/scenarios/crowd.toml")
        .replace("count = 450", "count = 100")
        .replace("duration_s = 60.0", "duration_s = 0.3");
    let scenario = dir.join("crowd.toml");
    std::fs::write(&scenario, text).unwrap();
    let (out, reference) = (dir.join("out"), dir.join("reference"));
    let s = run_scenario(
        scenario.to_str().unwrap(),
        "1",
        "iceoryx2",
        &["--deadline-ms", "1", "--no-figures"],
        &out,
    );
    assert_eq!(s["ticks"].as_u64(), Some(30), "the run ended early");
    let events = s["events"].as_array().expect("events");
    let at_start: Vec<&Value> = events
        .iter()
        .filter(|e| e["kind"] == "deadline_missed" && e["t"] == 0.0)
        .collect();
    assert!(at_start.is_empty(), "held still at tick 0: {at_start:?}");
    // Every robot's control at tick 0 is the reference's.
    run_scenario(
        scenario.to_str().unwrap(),
        "1",
        "memory",
        &["--no-figures"],
        &reference,
    );
    let first_rows = |dir: &std::path::Path| -> Vec<String> {
        let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
        (trace.lines())
            .filter(|l| l.starts_with("0.00,"))
            .map(String::from)
            .collect()
    };
    let rows = first_rows(&out);
    assert_eq!(rows.len(), 160, "tick 0's rows (10 targets, 150 robots)");
    assert_eq!(rows, first_rows(&reference));
    assert_eq!(s["processes"]["exited_clean"].as_u64(), Some(161));
    let run = run_name(&out);
    assert!(leftovers(&run).is_empty(), "{:?}", leftovers(&run));
}
