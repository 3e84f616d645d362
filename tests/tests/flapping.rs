//! A flapping leaders' graph (`net.flapping`) in whole runs: the same random graphs in memory
//! and through processes, a switch every period, and a period as long as the run keeping its
//! first random graph throughout.

use corral_tests::{Scratch, leftovers, run_name, run_scenario};
use serde_json::Value;

/// Five leaders around one target on a graph that switches every `period_s`.
fn scenario(dir: &Scratch, name: &str, flapping: &str) -> String {
    let text = format!(
        "[run]\nduration_s = 5.0\n[agent]\nheartbeat_timeout_s = 2.0\n{flapping}\n\
         [[targets]]\nposition = [0.0, 0.0]\n\
         [[spawn]]\nrole = \"leader\"\ncount = 5\nmin = [-6.0, -6.0]\nmax = [6.0, 6.0]\n"
    );
    dir.write(name, &text).to_str().expect("UTF-8").to_owned()
}

fn switch_times(s: &Value) -> Vec<f64> {
    (s["events"].as_array().expect("events").iter())
        .filter(|e| e["kind"] == "switch")
        .map(|e| e["t"].as_f64().expect("a time"))
        .collect()
}

#[test]
fn flapping_graphs_are_the_same_through_processes_and_a_long_period_keeps_one_random_graph() {
    let dir = Scratch::new("flapping");
    let every_second = scenario(
        &dir,
        "every-second.toml",
        "[net.flapping]\nperiod_s = 1.0\nedge_probability = 0.2",
    );
    let (p, m) = (dir.join("proc"), dir.join("mem"));
    let sp = run_scenario(
        &every_second,
        "3",
        "iceoryx2",
        &["--deadline-ms", "5000"],
        &p,
    );
    let sm = run_scenario(&every_second, "3", "memory", &[], &m);
    assert!(leftovers(&run_name(&p)).is_empty());
    let trace = |d: &std::path::Path| std::fs::read(d.join("trace.csv")).expect("trace.csv");
    assert!(
        trace(&p) == trace(&m),
        "trace.csv through processes differs from the reference"
    );
    // The run starts on a random graph and switches at every whole second after.
    assert_eq!(switch_times(&sp), [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(switch_times(&sm), switch_times(&sp));

    // A period longer than the run: no switch, and not the complete graph of `net.graph`'s
    // default either (a random tree plus 20 % of the other pairs over five leaders).
    let once = scenario(
        &dir,
        "once.toml",
        "[net.flapping]\nperiod_s = 1000.0\nedge_probability = 0.2",
    );
    let complete = scenario(&dir, "complete.toml", "");
    let (o, c) = (dir.join("once"), dir.join("complete"));
    let so = run_scenario(&once, "3", "memory", &[], &o);
    run_scenario(&complete, "3", "memory", &[], &c);
    assert!(switch_times(&so).is_empty());
    assert!(
        trace(&o) != trace(&c),
        "one random graph for the whole run must not be the complete graph"
    );
}

#[test]
fn ten_rescuers_on_a_graph_that_switches_every_ten_seconds_still_settle() {
    // rescue10 (one rescuer hears the explorer) on random connected graphs switching every
    // 10 s. Each graph alone settles in 25-47 s (the `switching` experiment, 50 seeds); a
    // leader that kept summing the states it heard before a switch from leaders no longer its
    // neighbours would hold the team where those ghosts stood (it did: no seed settled).
    let dir = Scratch::new("switching-settles");
    let shown = corral_tests::corral(&["scenarios", "--show", "rescue10"]);
    assert!(shown.status.success());
    let text = String::from_utf8(shown.stdout).expect("UTF-8")
        + "\n[net.flapping]\nperiod_s = 10.0\nedge_probability = 0.2\n";
    let text = text.replace("duration_s = 50.0", "duration_s = 90.0");
    let file = dir.write("switching.toml", &text);
    for seed in ["1", "2"] {
        let out = dir.join(seed);
        let s = run_scenario(
            file.to_str().unwrap(),
            seed,
            "memory",
            &["--no-figures"],
            &out,
        );
        assert!(
            s["formation_error"]["settling_time_s"].is_number(),
            "seed {seed}: {}",
            s["formation_error"]
        );
    }
}
