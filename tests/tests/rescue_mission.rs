//! The search-and-rescue case study of Section IV through real processes: `rescue5` (Fig. 7)
//! and `rescue` (Fig. 13), their phases in order, the lost robots inside the rescuers' hull at
//! the end, no collision, regular polygons after a kill and after a merge, for seeds that move
//! the rescuers' starts by up to 10% of the arena, and a kill that strands a lost robot. Every
//! run of the tests covers seeds 1-4; seeds 5-20 are one flag away:
//! `cargo test --workspace --profile ci -- --ignored`.

use std::f64::consts::TAU;
use std::path::Path;

use corral_tests::{
    Scratch, TraceRow, corral, leftovers, run_name, run_scenario, summary, trace_rows,
};
use serde_json::Value;

/// A lockstep deadline no live robot misses on a loaded machine, so every seed's run is the
/// one its seed defines (as in the other process tests).
const PATIENT: &[&str] = &["--deadline-ms", "5000"];

/// rescue5's phases: cluster, pentagon, find and contain the lost robot, two rescuers killed,
/// triangle, home.
const RESCUE5_PHASES: &[&str] = &[
    "clustered",
    "formed",
    "detect",
    "contained",
    "kill",
    "reformed",
    "home",
];

/// rescue's phases: two clusters formed, lost robots found and contained, the clusters merge,
/// the heptagon forms, home.
const RESCUE_PHASES: &[&str] = &[
    "clustered",
    "formed",
    "detect",
    "contained",
    "merge",
    "formed",
    "home",
];

/// The formation radius of both built-in rescue scenarios (`agent.formation.radius`).
const RADIUS: f64 = 1.3;

/// How far a survivor may sit from its vertex of the regular polygon at the end: at rest the only
/// perturbations are the robust term's chattering (μ·dt = 5 mm per tick) and the bodies held
/// inside the hull, which stay beyond d_c; 5 cm is over eight times the largest deviation
/// measured (5.9 mm over the 40 seeded runs of rescue and rescue5), and well below the 0.2 m
/// formation tolerance of the scenarios.
const VERTEX_TOLERANCE: f64 = 0.05;

/// Asserts that `want` occurs in `events` in this order (other events may come in between).
fn assert_phases_in_order(s: &Value, want: &[&str]) {
    let events = s["events"].as_array().expect("events");
    let kinds: Vec<&str> = events.iter().filter_map(|e| e["kind"].as_str()).collect();
    let mut next = want.iter().peekable();
    let mut last_t = 0.0;
    for e in events {
        if next.peek().is_some_and(|k| e["kind"] == **k) {
            next.next();
            let t = e["t"].as_f64().expect("an event time");
            assert!(t >= last_t, "events out of time order: {kinds:?}");
            last_t = t;
        }
    }
    assert!(
        next.peek().is_none(),
        "seed {}: expected the phases {want:?} in order, got {kinds:?}",
        s["seed"]
    );
}

/// The rows of the last traced tick.
fn final_rows(rows: &[TraceRow]) -> Vec<&TraceRow> {
    let t = rows.last().expect("a trace").t;
    rows.iter().filter(|r| r.t == t).collect()
}

/// The robots of events of `kind`.
fn robots_of(s: &Value, kind: &str) -> Vec<u32> {
    s["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter(|e| e["kind"] == kind)
        .filter_map(|e| e["robot"].as_u64().map(|r| r as u32))
        .collect()
}

/// The robots killed and not restarted.
fn killed(s: &Value) -> Vec<u32> {
    let restarted = robots_of(s, "restart");
    let mut dead = robots_of(s, "kill");
    dead.retain(|r| !restarted.contains(r));
    dead
}

/// Asserts that the live leaders at the end stand on a regular `n`-gon of radius [`RADIUS`]
/// around the targets' centroid: each within [`VERTEX_TOLERANCE`] of the radius and every angular
/// gap within the same arc length of 2π/n.
fn assert_regular_polygon(dir: &Path, s: &Value, n: usize) {
    let rows = trace_rows(dir);
    let last = final_rows(&rows);
    let dead = killed(s);
    let targets: Vec<[f64; 2]> = last
        .iter()
        .filter(|r| r.role == "target")
        .map(|r| r.position)
        .collect();
    let c = [
        targets.iter().map(|p| p[0]).sum::<f64>() / targets.len() as f64,
        targets.iter().map(|p| p[1]).sum::<f64>() / targets.len() as f64,
    ];
    let leaders: Vec<[f64; 2]> = last
        .iter()
        .filter(|r| r.role == "leader" && !dead.contains(&r.robot))
        .map(|r| [r.position[0] - c[0], r.position[1] - c[1]])
        .collect();
    assert_eq!(leaders.len(), n, "seed {}: survivors", s["seed"]);
    let mut angles: Vec<f64> = leaders.iter().map(|p| p[1].atan2(p[0])).collect();
    angles.sort_by(f64::total_cmp);
    for p in &leaders {
        let r = p[0].hypot(p[1]);
        assert!(
            (r - RADIUS).abs() < VERTEX_TOLERANCE,
            "seed {}: a vertex at radius {r:.3}, expected {RADIUS}",
            s["seed"]
        );
    }
    for i in 0..n {
        let gap = (angles[(i + 1) % n] - angles[i]).rem_euclid(TAU);
        let off = (gap - TAU / n as f64).abs() * RADIUS;
        assert!(
            off < VERTEX_TOLERANCE,
            "seed {}: angular gap {gap:.4} rad, expected {:.4}",
            s["seed"],
            TAU / n as f64
        );
    }
}

/// What every rescue run must show: its phases in order, every lost robot inside its cluster's
/// hull at the end and none stranded, no collision, no obstacle entered, nothing left behind.
fn assert_mission_accomplished(dir: &Path, s: &Value, phases: &[&str]) {
    assert_eq!(s["transport"], "iceoryx2");
    assert_phases_in_order(s, phases);
    let lost = s["robots"]["followers"].as_u64().expect("followers");
    assert_eq!(
        s["containment"]["followers_inside_hull"].as_u64(),
        Some(lost),
        "seed {}: {}",
        s["seed"],
        s["containment"]
    );
    assert_eq!(
        s["mission"]["contained_at_end"].as_array().map(Vec::len),
        Some(lost as usize)
    );
    assert_eq!(s["mission"]["stranded"], Value::Array(Vec::new()));
    assert_eq!(s["safety"]["collisions"], 0, "seed {}", s["seed"]);
    assert_eq!(
        s["safety"]["obstacle_penetrations"], 0,
        "seed {}",
        s["seed"]
    );
    assert!(leftovers(&run_name(dir)).is_empty());
}

fn rescue5_holds(seed: u64) {
    let dir = Scratch::new("rescue5");
    let s = run_scenario(
        "rescue5",
        &seed.to_string(),
        "iceoryx2",
        PATIENT,
        dir.path(),
    );
    assert_mission_accomplished(dir.path(), &s, RESCUE5_PHASES);
    let mut dead = killed(&s);
    dead.sort_unstable();
    assert_eq!(dead, vec![2, 4]);
    assert_eq!(s["processes"]["killed"], 2);
    // The survivors re-cluster into one triangle that still holds the lost robot.
    let survivors = s["grape"]["clusters"]["0"].as_array().expect("cluster 0");
    assert_eq!(survivors, &[Value::from(1), Value::from(3), Value::from(5)]);
    assert_eq!(s["grape"]["nash_stable"], true);
    assert_regular_polygon(dir.path(), &s, 3);
}

fn rescue_holds(seed: u64) {
    let dir = Scratch::new("rescue");
    let s = run_scenario("rescue", &seed.to_string(), "iceoryx2", PATIENT, dir.path());
    assert_mission_accomplished(dir.path(), &s, RESCUE_PHASES);
    // First two clusters by position and importance: a triangle around explorer 0 (importance
    // 30) and a square around explorer 1 (importance 40), as traced when they first formed.
    let formed = s["events"]
        .as_array()
        .expect("events")
        .iter()
        .find(|e| e["kind"] == "formed")
        .and_then(|e| e["t"].as_f64())
        .expect("a formed event");
    let rows = trace_rows(dir.path());
    let at = rows
        .iter()
        .map(|r| r.t)
        .min_by(|a, b| (a - formed).abs().total_cmp(&(b - formed).abs()))
        .expect("rows");
    let size = |k: i32| {
        rows.iter()
            .filter(|r| r.t == at && r.role == "leader" && r.cluster == k)
            .count()
    };
    assert_eq!(
        (size(0), size(1)),
        (3, 4),
        "seed {seed}: clusters when formed"
    );
    // Then one heptagon around both explorers' centroid.
    assert_eq!(s["mission"]["merges"], 1);
    let merged = s["grape"]["clusters"]["0"].as_array().expect("cluster 0");
    assert_eq!(merged.len(), 7);
    assert_eq!(s["grape"]["nash_stable"], true);
    assert_regular_polygon(dir.path(), &s, 7);
}

#[test]
fn rescue5_reaches_the_pentagon_loses_two_rescuers_and_brings_the_lost_robot_home() {
    (1..=4).for_each(rescue5_holds);
}

#[test]
fn the_default_run_is_rescue_and_draws_its_figures() {
    let dir = Scratch::new("default");
    let out = dir.path().to_str().expect("a UTF-8 path");
    let o = corral(&["run", "--out", out, "--deadline-ms", "5000"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(dir.path());
    assert_eq!(s["scenario"], "rescue");
    assert_mission_accomplished(dir.path(), &s, RESCUE_PHASES);
    // `corral plot` redraws the figures from the run directory alone.
    for png in ["snapshots.png", "errors.png"] {
        std::fs::remove_file(dir.join(png)).expect("the run drew its figures");
    }
    let o = corral(&["plot", out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for png in ["snapshots.png", "errors.png"] {
        let bytes = std::fs::read(dir.join(png)).expect("plot redrew the figure");
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{png} is a PNG");
    }
}

#[test]
#[ignore = "seeds 5-20 of twenty: run with -- --ignored"]
fn rescue5_holds_for_twenty_seeds() {
    (5..=20).for_each(rescue5_holds);
}

#[test]
fn rescue_clusters_forms_merges_and_brings_three_lost_robots_home() {
    (1..=4).for_each(rescue_holds);
}

#[test]
#[ignore = "seeds 5-20 of twenty: run with -- --ignored"]
fn rescue_holds_for_twenty_seeds() {
    (5..=20).for_each(rescue_holds);
}

#[test]
fn a_restart_and_a_join_grow_the_triangle_back_to_a_pentagon_as_in_the_reference() {
    let dir = Scratch::new("reinforced");
    let s = run_scenario("reinforced", "1", "iceoryx2", PATIENT, dir.path());
    assert_mission_accomplished(
        dir.path(),
        &s,
        &[
            "formed",
            "contained",
            "kill",
            "reformed",
            "restart",
            "join",
            "formed",
            "home",
        ],
    );
    assert_eq!(robots_of(&s, "restart"), vec![2]);
    assert_eq!(robots_of(&s, "join"), vec![6]);
    // Every robot's process once (the joining rescuer's at its join), the restarted rescuer's a
    // second time, and the world.
    assert_eq!(s["processes"]["killed"], 2);
    let robots = 8;
    assert_eq!(s["processes"]["spawned"], robots + 1 + 1);
    let cluster: Vec<u64> = s["grape"]["clusters"]["0"]
        .as_array()
        .expect("cluster 0")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert_eq!(cluster, vec![1, 2, 3, 5, 6]);
    assert_regular_polygon(dir.path(), &s, 5);
    // Starting processes mid-run is as deterministic as the rest: the reference agrees.
    let reference = Scratch::new("reinforced-mem");
    run_scenario("reinforced", "1", "memory", &[], reference.path());
    let trace = |d: &Scratch| std::fs::read(d.join("trace.csv")).expect("trace.csv");
    assert!(
        trace(&dir) == trace(&reference),
        "joins and restarts differ from the reference"
    );
}

#[test]
fn killing_every_rescuer_strands_the_lost_robot_and_the_run_still_ends_cleanly() {
    let dir = Scratch::new("stranded");
    let base = include_str!("../../deploy/scenarios/rescue5.toml");
    let faults_at = base.find("[[faults]]").expect("rescue5 has faults");
    let mut text = base[..faults_at].to_string();
    for robot in 1..=5 {
        text += &format!("[[faults]]\nrobot = {robot}\nt = 30.0\n");
    }
    let path = dir.join("stranded.toml");
    std::fs::write(&path, text).expect("scenario written");
    let out = dir.join("out");
    let s = run_scenario(
        path.to_str().expect("UTF-8"),
        "1",
        "iceoryx2",
        PATIENT,
        &out,
    );
    assert_eq!(s["processes"]["killed"], 5);
    assert_eq!(s["mission"]["found"], Value::from(vec![6]));
    assert_eq!(s["mission"]["stranded"], Value::from(vec![6]));
    assert_eq!(s["mission"]["home_s"], Value::Null);
    let kinds: Vec<&str> = s["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter_map(|e| e["kind"].as_str())
        .collect();
    assert!(!kinds.contains(&"home"), "{kinds:?}");
    assert!(leftovers(&run_name(&out)).is_empty());
}

#[test]
fn a_lost_robot_nobody_finds_stays_put_and_is_reported_as_not_found() {
    let dir = Scratch::new("unfound");
    // The explorer never leaves its start, 2.9 m from the lost robot: beyond the 2 m reach.
    let text = include_str!("../../deploy/scenarios/rescue5.toml")
        .replace("depart_s = 18.0", "depart_s = 1000.0");
    let path = dir.write("unfound.toml", &text);
    let out = dir.join("out");
    let s = run_scenario(path.to_str().expect("UTF-8"), "1", "memory", &[], &out);
    assert_eq!(s["mission"]["found"], Value::Array(Vec::new()));
    assert_eq!(s["mission"]["stranded"], Value::Array(Vec::new()));
    assert_eq!(s["mission"]["home_s"], Value::Null);
    // It never moved: its last traced position is its start.
    let rows = trace_rows(&out);
    let lost: Vec<&TraceRow> = rows.iter().filter(|r| r.role == "follower").collect();
    let (first, last) = (lost.first().expect("rows"), lost.last().expect("rows"));
    assert_eq!(first.position, last.position);
}
