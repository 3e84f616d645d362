//! The team under delay with its default law (docs/delay.md): leaders relay the target's state
//! and weight their neighbours by the age of their states. A team that the paper's law leaves
//! creeping settles, and a run of it through processes is the in-process reference's under loss,
//! jitter, switching and a partition.

use std::path::Path;

use corral_tests::{Scratch, assert_processes_match_the_reference, run_scenario};
use serde_json::Value;

/// The paper's law: no relays, unit weights, as keys of a scenario's `[agent]` section (one
/// without an `[agent.gains]` table of its own).
const PAPERS_LAW: &str = "target_relay = false\ngains = { delay_aware = false }\n";

/// `text` with the paper's law put into its `[agent]` section.
fn with_papers_law(text: &str) -> String {
    text.replacen("[agent]\n", &format!("[agent]\n{PAPERS_LAW}"), 1)
}

fn settling(s: &Value) -> Option<f64> {
    s["formation_error"]["settling_time_s"].as_f64()
}

fn slot_final(s: &Value) -> f64 {
    s["formation_error"]["slot_final"]
        .as_f64()
        .expect("a final slot error")
}

/// Twelve leaders on a ring around a still target that one of them hears, 2 s of delay on every
/// link, GRAPE's messages included.
fn ring(duration_s: f64) -> String {
    format!(
        "[run]\nduration_s = {duration_s}\n\
         [world]\narena = {{ min = [-15.0, -15.0], max = [15.0, 15.0] }}\n\
         [net]\ngraph = {{ kind = \"ring\" }}\ntarget_links = \"one\"\nlink = {{ delay_s = 2.0 }}\n\
         [agent]\nheartbeat_timeout_s = 30.0\nformation = {{ kind = \"polygon\", radius = 2.0 }}\n\
         [[targets]]\nposition = [0.0, 0.0]\n\
         [[spawn]]\nrole = \"leader\"\ncount = 12\nmin = [-12.0, -12.0]\nmax = [12.0, 12.0]\n"
    )
}

#[test]
fn twelve_leaders_on_a_ring_pinned_through_one_settle_under_two_seconds_of_delay() {
    // The paper's law creeps: on the ring the explorer's position reaches the far side only
    // through five delayed hops of averaging (docs/delay.md). Relayed and weighted, every leader
    // is pinned within 2 + 6 × 2 s and its error decays at 0.35 /s at least from then on.
    let dir = Scratch::new("delay-ring");
    let robust = dir.write("ring.toml", &ring(120.0));
    let paper = dir.write("ring-paper.toml", &with_papers_law(&ring(120.0)));
    let run = |path: &Path, out: &str| {
        let scenario = path.to_str().expect("a UTF-8 path");
        run_scenario(scenario, "1", "memory", &["--no-figures"], &dir.join(out))
    };
    let (robust, paper) = (run(&robust, "robust"), run(&paper, "paper"));
    let settled = settling(&robust).expect("the default law settles");
    assert!(settled < 60.0, "settled at {settled} s");
    assert!(slot_final(&robust) < 1e-3, "{}", robust["formation_error"]);
    // The paper's law has not settled after twice as long, with most of a metre left.
    assert_eq!(settling(&paper), None, "{}", paper["formation_error"]);
    assert!(slot_final(&paper) > 0.5, "{}", paper["formation_error"]);
    for s in [&robust, &paper] {
        assert_eq!(s["safety"]["collisions"], 0);
    }
}

#[test]
fn relayed_and_weighted_runs_are_the_same_through_processes_under_loss_jitter_switching_and_a_split()
 {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/relayed_delay.toml");
    let scenario = data.to_str().expect("a UTF-8 path");
    let (p, m) = (Scratch::new("relay-proc"), Scratch::new("relay-mem"));
    let through = ["--deadline-ms", "5000", "--no-figures"];
    let sp = run_scenario(scenario, "2", "iceoryx2", &through, p.path());
    let sm = run_scenario(scenario, "2", "memory", &["--no-figures"], m.path());
    assert_processes_match_the_reference(p.path(), m.path());
    assert_eq!(sp["net"]["delivered"], sm["net"]["delivered"]);
    // The relays and the weights acted: the same seed under the paper's law is another run,
    // one that has not settled.
    let dir = Scratch::new("relay-paper");
    let text = std::fs::read_to_string(&data).expect("the scenario");
    let paper = dir.write("paper.toml", &with_papers_law(&text));
    let out = dir.join("run");
    let sq = run_scenario(
        paper.to_str().unwrap(),
        "2",
        "memory",
        &["--no-figures"],
        &out,
    );
    let traces = [m.join("trace.csv"), out.join("trace.csv")].map(std::fs::read);
    assert_ne!(traces[0].as_ref().ok(), traces[1].as_ref().ok());
    assert!(settling(&sm).is_some(), "{}", sm["formation_error"]);
    assert_eq!(settling(&sq), None, "{}", sq["formation_error"]);
    assert_eq!(sm["safety"]["collisions"], 0);
}
