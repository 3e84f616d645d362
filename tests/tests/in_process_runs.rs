//! Whole runs of the built-in scenarios through the in-process reference (`--transport memory`),
//! checked against what the paper promises.

use corral_tests::{Scratch, run_scenario};
use serde_json::Value;

fn run(scenario: &str, seed: &str, dir: &Scratch) -> Value {
    run_scenario(scenario, seed, "memory", &[], dir.path())
}

fn f(v: &Value, path: &[&str]) -> f64 {
    path.iter()
        .fold(v, |v, k| &v[*k])
        .as_f64()
        .unwrap_or_else(|| panic!("{path:?} is a number in {v}"))
}

#[test]
fn formation_scenario_forms_a_hexagon_and_contains_both_followers() {
    let dir = Scratch::new("formation");
    let s = run("formation", "1", &dir);
    assert_eq!(s["transport"], "memory");
    assert_eq!(s["robots"]["leaders"], 6);
    // Settled: the slot error stays below the scenario's tolerance (5 cm RMS) from some time on
    // (Theorem 2); the bounded step converges to the slots without chatter.
    assert!(
        s["formation_error"]["settling_time_s"].is_number(),
        "never settled: {}",
        s["formation_error"]
    );
    assert!(f(&s, &["formation_error", "slot_final"]) < f(&s, &["formation_error", "tolerance"]));
    assert!(
        f(&s, &["formation_error", "initial"]) > 1.0,
        "the run must start far from the formation"
    );
    // Theorem 3: both followers inside the hexagon.
    assert_eq!(s["containment"]["followers_inside_hull"], 2);
    assert_eq!(s["containment"]["followers_total"], 2);
    assert_eq!(s["safety"]["collisions"], 0);
    assert_eq!(s["grape"]["partition_agreed"], true);
}

#[test]
fn clusters_scenario_splits_by_importance_and_contains_every_follower() {
    let dir = Scratch::new("clusters");
    let s = run("clusters", "2", &dir);
    let g = &s["grape"];
    assert_eq!(g["partition_agreed"], true);
    assert_eq!(g["nash_stable"], true, "{g}");
    let clusters = g["clusters"].as_object().unwrap();
    assert_eq!(clusters.len(), 3, "every target gets a cluster: {g}");
    let size = |k: &str| clusters[k].as_array().unwrap().len();
    // Eq. (3): with importances 100 : 200 : 300 the most important target gets the most leaders.
    assert!(size("2") > size("0"), "{g}");
    let bound = f(&s, &["grape", "suboptimality_bound"]);
    assert!(
        bound > 0.0 && bound <= 1.0,
        "Theorem 1's bound is a ratio in (0, 1]: {bound}"
    );
    assert!(
        s["formation_error"]["settling_time_s"].is_number(),
        "{}",
        s["formation_error"]
    );
    assert_eq!(
        s["containment"]["followers_inside_hull"], s["containment"]["followers_total"],
        "{}",
        s["containment"]
    );
    assert_eq!(s["safety"]["collisions"], 0);
    assert_eq!(s["safety"]["obstacle_penetrations"], 0);
}

#[test]
fn grape320_reaches_one_nash_stable_partition() {
    let dir = Scratch::new("grape320");
    let s = run("grape320", "4", &dir);
    let g = &s["grape"];
    assert_eq!(s["robots"]["leaders"], 320);
    assert_eq!(g["partition_agreed"], true, "{g}");
    assert_eq!(g["nash_stable"], true, "{g}");
    let assigned: usize = g["clusters"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_array().unwrap().len())
        .sum();
    assert_eq!(assigned, 320);
    assert!(g["rounds"].as_u64().unwrap() > 0);
}

#[test]
fn same_seed_gives_an_identical_trace_and_another_seed_other_drops() {
    let (a, b, c) = (
        Scratch::new("det-a"),
        Scratch::new("det-b"),
        Scratch::new("det-c"),
    );
    let sa = run("impaired", "7", &a);
    let sb = run("impaired", "7", &b);
    let sc = run("impaired", "8", &c);
    let trace = |d: &Scratch| std::fs::read(d.join("trace.csv")).unwrap();
    assert!(trace(&a) == trace(&b), "same seed, different trace.csv");
    assert_eq!(sa["net"], sb["net"]);
    assert_ne!(
        sa["net"]["dropped"], sc["net"]["dropped"],
        "another seed must drop other packets"
    );
    // 20% Bernoulli loss: the measured rate is inside the 99% binomial interval.
    let (sent, dropped) = (f(&sa, &["net", "sent"]), f(&sa, &["net", "dropped"]));
    let half = 2.576 * (0.2 * 0.8 / sent).sqrt();
    assert!(
        (dropped / sent - 0.2).abs() < half,
        "loss rate {} outside 0.2 ± {half}",
        dropped / sent
    );
    // The impaired formation still settles within its tolerance (Fig. 8: delays under 2 s).
    assert!(
        sa["formation_error"]["settling_time_s"].is_number(),
        "{}",
        sa["formation_error"]
    );
}

#[test]
fn trace_times_tell_every_tick_of_a_fine_step_apart() {
    let dir = Scratch::new("fine-dt");
    let scenario = dir.write(
        "fine.toml",
        "[run]\nduration_s = 0.1\n[world]\ndt = 0.005\n\
         [[targets]]\nposition = [0.0, 0.0]\n[[leaders]]\nposition = [1.0, 0.0]\n",
    );
    let target_times = |every: u64| {
        let out = dir.join(&format!("every-{every}"));
        let every = every.to_string();
        let extra = ["--trace-every", every.as_str(), "--no-figures"];
        run_scenario(scenario.to_str().unwrap(), "1", "memory", &extra, &out);
        let text = std::fs::read_to_string(out.join("trace.csv")).unwrap();
        text.lines()
            .skip(1)
            .filter(|l| l.split(',').nth(1) == Some("0"))
            .map(|l| l.split(',').next().unwrap().to_string())
            .collect::<Vec<String>>()
    };
    // 0.1 s of 5 ms ticks: every tick's time written exactly, with the three decimals of dt.
    let every_tick = target_times(1);
    let expected: Vec<String> = (0..every_tick.len())
        .map(|k| format!("{:.3}", k as f64 * 0.005))
        .collect();
    assert!(every_tick.len() >= 20, "{} rows", every_tick.len());
    assert_eq!(every_tick, expected);
    // `--trace-every 4` keeps every fourth of those rows.
    let every_fourth: Vec<String> = every_tick.iter().step_by(4).cloned().collect();
    assert_eq!(target_times(4), every_fourth);
}
