//! `corral grape` on the original GRAPE demo's three deployments (Jang et al. 2018, Fig. 7;
//! `deploy/data/grape-demo/`): under the demo's reward, Algorithm 1 ends with every leader
//! agreeing on a Nash-stable partition (Definition 1) of all 320 agents whose Theorem 1 bound
//! (eq. 6) is a ratio in (0, 1]; malformed instances are refused with the field named.

use std::path::PathBuf;

use corral::grape_cmd::{GrapeArgs, UtilityChoice, run};
use serde_json::Value;

fn demo_path(name: &str) -> PathBuf {
    [env!("CARGO_MANIFEST_DIR"), "data", "grape-demo", name]
        .iter()
        .collect()
}

fn read_json(path: &PathBuf) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("the demo file is JSON")
}

fn args(instance: PathBuf) -> GrapeArgs {
    GrapeArgs {
        instance,
        utility: UtilityChoice::GrapeLog,
        seed: 2018,
        max_rounds: None,
    }
}

#[test]
fn grape_log_on_the_demo_deployments_agrees_on_a_nash_stable_partition() {
    println!(
        "| instance | rounds (ours / demo) | max evolution number (ours / demo) | coalition sizes (ours / demo) | J (ours / demo) | bound (ours / demo) |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for name in ["circle", "skewed", "square"] {
        let path = demo_path(&format!("{name}.json"));
        let demo = read_json(&path);
        let theirs = &demo["result"];
        let ours = run(&args(path)).expect("the demo instance is valid");
        let n = demo["agents"].as_array().expect("agents").len();
        assert_eq!(n, 320);
        assert_eq!(ours["agreed"], true, "{name}: the leaders did not agree");
        assert_eq!(
            ours["nash_stable"], true,
            "{name}: the partition is not Nash stable"
        );
        let sizes: Vec<u64> = ours["coalition_sizes"]
            .as_array()
            .expect("sizes")
            .iter()
            .map(|s| s.as_u64().expect("a size"))
            .collect();
        let voids = ours["partition"]
            .as_array()
            .expect("partition")
            .iter()
            .filter(|&e| e == -1)
            .count();
        // With the demo's reward every agent is in a cluster or the void task; the demo's own
        // partitions have no void agent, and at these demands none is expected here either.
        assert_eq!(voids, 0, "{name}: agents in the void task");
        assert_eq!(sizes.iter().sum::<u64>(), n as u64);
        let bound = ours["suboptimality_bound"].as_f64().expect("J > 0");
        assert!(bound > 0.0 && bound <= 1.0, "{name}: bound {bound}");
        let j = ours["global_utility"].as_f64().expect("J");
        println!(
            "| {name} | {} / {} | {} / {} | {:?} / {} | {j:.0} / {:.0} | {bound:.4} / {:.4} |",
            ours["rounds"],
            theirs["rounds"],
            ours["max_evolution_number"],
            theirs["max_evolution_number"],
            sizes,
            theirs["coalition_sizes"],
            theirs["global_utility"].as_f64().expect("J"),
            theirs["min_guaranteed_suboptimality_bound"]
                .as_f64()
                .expect("bound"),
        );
    }
}

/// Writes `value` to a file of its own under the test's temporary directory.
fn write_instance(name: &str, value: &Value) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("grape_cmd_{name}.json"));
    std::fs::write(&path, value.to_string()).expect("writable temporary directory");
    path
}

fn error_of(name: &str, edit: impl FnOnce(&mut Value)) -> String {
    let mut instance = read_json(&demo_path("circle.json"));
    edit(&mut instance);
    let path = write_instance(name, &instance);
    let err = run(&args(path.clone())).expect_err("a malformed instance is refused");
    let message = format!("{err:#}");
    assert!(
        message.contains(&path.display().to_string()),
        "the message names the file: {message}"
    );
    message
}

#[test]
fn malformed_instances_are_refused_with_the_field_named() {
    let out_of_range = error_of("edge_out_of_range", |v| {
        v["adjacency"]["edges"][3] = serde_json::json!([5, 320]);
    });
    assert!(
        out_of_range.contains("adjacency.edges[3]") && out_of_range.contains("320"),
        "{out_of_range}"
    );
    let self_loop = error_of("self_loop", |v| {
        v["adjacency"]["edges"][0] = serde_json::json!([7, 7]);
    });
    assert!(self_loop.contains("adjacency.edges[0]"), "{self_loop}");
    let missing = error_of("missing_demand", |v| {
        v["tasks"][2]
            .as_object_mut()
            .expect("a task object")
            .remove("demand");
    });
    assert!(missing.contains("missing field `demand`"), "{missing}");
    let zero = error_of("zero_demand", |v| v["tasks"][1]["demand"] = 0.0.into());
    assert!(zero.contains("tasks[1].demand"), "{zero}");
    let count = error_of("wrong_count", |v| v["n_agents"] = 319.into());
    assert!(count.contains("n_agents"), "{count}");
    // Agent 319's edges removed: it hears nobody, so the others can never agree with it.
    let cut_off = error_of("disconnected", |v| {
        let edges = v["adjacency"]["edges"]
            .as_array_mut()
            .expect("an edge list");
        edges.retain(|e| !e.as_array().expect("a pair").contains(&319.into()));
    });
    assert!(
        cut_off.contains("adjacency.edges") && cut_off.contains("agent 319"),
        "{cut_off}"
    );
    let far = error_of("distance_overflows", |v| v["agents"][4][0] = 1e308.into());
    assert!(
        far.contains("agents[4]") && far.contains("tasks[0]"),
        "{far}"
    );
}
