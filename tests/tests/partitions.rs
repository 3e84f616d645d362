//! A network partition (`[[net.partitions]]`) in whole runs: the team of tests/data/
//! split_halves.toml is cut into two halves from 5 s to 15 s and then heals; in memory and
//! through processes alike.

use std::path::Path;

use corral_tests::{
    Scratch, TraceRow, assert_processes_match_the_reference, exclusive, run_scenario, trace_rows,
};
use serde_json::Value;

/// The scenario: targets 0, 1 (14 m apart); leaders 2–4 beside target 0 and 5–7 beside
/// target 1; followers 8, 9; groups [[0, 2, 3, 4, 8], [1, 5, 6, 7, 9]] over [5 s, 15 s).
fn scenario() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/split_halves.toml");
    path.to_str().expect("a UTF-8 path").to_owned()
}

const SPLIT_S: f64 = 5.0;
const HEAL_S: f64 = 15.0;

/// The times of the run's events of `kind`.
fn times(s: &Value, kind: &str) -> Vec<f64> {
    (s["events"].as_array().expect("events").iter())
        .filter(|e| e["kind"] == kind)
        .map(|e| e["t"].as_f64().expect("an event time"))
        .collect()
}

/// The leaders' clusters of one half at each trace sample within [from, to).
fn clusters_of(rows: &[TraceRow], leaders: [u32; 3], from: f64, to: f64) -> Vec<(f64, Vec<i32>)> {
    let mut samples: Vec<(f64, Vec<i32>)> = Vec::new();
    for r in rows
        .iter()
        .filter(|r| (from..to).contains(&r.t) && leaders.contains(&r.robot))
    {
        match samples.last_mut() {
            Some((t, clusters)) if *t == r.t => clusters.push(r.cluster),
            _ => samples.push((r.t, vec![r.cluster])),
        }
    }
    samples
}

#[test]
fn a_split_team_reclusters_on_each_side_and_re_forms_one_partition_after_the_heal() {
    let _one = exclusive();
    let (p, m) = (Scratch::new("split-proc"), Scratch::new("split-mem"));
    let sp = run_scenario(
        &scenario(),
        "1",
        "iceoryx2",
        &["--deadline-ms", "5000"],
        p.path(),
    );
    let sm = run_scenario(&scenario(), "1", "memory", &[], m.path());
    assert_processes_match_the_reference(p.path(), m.path());
    // The cut is judged at the send tick on links the graph has: the same in both transports
    // (unlike `no_link`, which counts packets from peers just subscribed to, see
    // process_runs.rs).
    let cut = |s: &Value| s["net"]["rejected"]["partitioned"].clone();
    assert_eq!(cut(&sp), cut(&sm));
    for s in [&sp, &sm] {
        // One split and one heal, at the ticks of 5 s and 15 s (event times are rounded to
        // the decimals of dt, so they compare exactly).
        assert_eq!(times(s, "split"), [SPLIT_S]);
        assert_eq!(times(s, "heal"), [HEAL_S]);
        // Every packet the graph carries across the halves is cut for the 1000 ticks of the
        // split: at least the 18 directed links among the leaders (a complete graph, 3 × 3 each
        // way) and the 6 from a target to the other half's leaders (`target_links = "all"`),
        // every tick; more when a robot comes within a follower's 3 m sensing range across
        // the cut.
        let partitioned = s["net"]["rejected"]["partitioned"]
            .as_u64()
            .expect("a count");
        assert!(partitioned >= 24 * 1000, "{}", s["net"]);
        // The leaders of the two halves hold different partitions throughout the split: no
        // agreement from the split to the heal, and the first after the heal within 0.1 s.
        let clustered = times(s, "clustered");
        assert!(
            !clustered.iter().any(|&t| (SPLIT_S..HEAL_S).contains(&t)),
            "{clustered:?}"
        );
        let again = clustered
            .iter()
            .find(|&&t| t >= HEAL_S)
            .expect("agreement after the heal");
        assert!(*again < HEAL_S + 0.1, "agreed again at {again} s");
        // Formed before the split, not during it (`reformed`, armed by the split, waits for a
        // partition all leaders agree on), and `formed` once more after the heal.
        let formed = times(s, "formed");
        assert_eq!(formed.len(), 2, "{formed:?}");
        assert!(formed[0] < SPLIT_S && formed[1] >= *again, "{formed:?}");
        assert!(times(s, "reformed").is_empty());
        // ... the partition from before the split: each half's leaders on their own target,
        // the one Nash-stable partition of this layout (see the scenario).
        assert_eq!(s["grape"]["partition_agreed"], true);
        assert_eq!(s["grape"]["nash_stable"], true);
        let clusters = &s["grape"]["clusters"];
        assert_eq!(clusters["0"], serde_json::json!([2, 3, 4]), "{clusters}");
        assert_eq!(clusters["1"], serde_json::json!([5, 6, 7]), "{clusters}");
        assert_eq!(s["containment"]["followers_inside_hull"], 2);
        assert_eq!(s["safety"]["collisions"], 0);
    }
    let rows = trace_rows(m.path());
    // Each half takes the other's leaders for gone after the 1 s heartbeat timeout and
    // re-clusters among the three it hears (Remark 7): the target it no longer shares a leader
    // with is worth 100/1 − 14 ≈ 86 to one of them against 100/3 − 1 ≈ 32 for staying, and
    // once one has moved a second gains nothing (100/2 − 14 < 100/2 − 1). So from 1.5 s into the
    // split to its end each half holds two leaders on its own target and one on the other's.
    let own = [([2, 3, 4], 0), ([5, 6, 7], 1)];
    for (leaders, home) in own {
        let samples = clusters_of(&rows, leaders, SPLIT_S + 1.5, HEAL_S);
        assert!(
            samples.len() > 50,
            "trace samples in the split: {}",
            samples.len()
        );
        for (t, clusters) in samples {
            let at_home = clusters.iter().filter(|&&k| k == home).count();
            let away = clusters.iter().filter(|&&k| k == 1 - home).count();
            assert_eq!(
                (at_home, away),
                (2, 1),
                "leaders {leaders:?} at {t} s: {clusters:?}"
            );
        }
    }
}
