//! `corral stress`: every built-in profile holds its invariants on two seeds through processes
//! (the crowd on 60 robots), a split that never heals is reported as a failure naming its seed
//! and the command that reruns it, and a rogue's packets are all rejected and counted.

use std::path::Path;

use corral_tests::{Scratch, corral, exclusive};
use serde_json::Value;

/// `corral stress ARGS… --out OUT`; returns whether it succeeded, its stdout and stderr.
fn stress(args: &[&str], out: &Path) -> (bool, String, String) {
    let out_arg = out.to_str().expect("a UTF-8 path");
    let mut all = vec!["stress"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", out_arg]);
    let o = corral(&all);
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn report(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("stress.json")).expect("stress.json exists");
    serde_json::from_str(&text).expect("stress.json is JSON")
}

/// Runs `profile` on seeds 1 and 2 (`extra` added) and asserts that both passed every
/// invariant, as stress.json, the table and the exit status say.
fn passes(profile: &str, extra: &[&str]) {
    let _one = exclusive();
    let dir = Scratch::new(&format!("stress-{profile}"));
    let out = dir.join("out");
    let args = [&[profile, "--seeds", "1..2", "--jobs", "2"][..], extra].concat();
    let (ok, stdout, stderr) = stress(&args, &out);
    let r = report(&out);
    assert!(ok, "{profile}: {stdout}\n{stderr}\n{r:#}");
    assert_eq!(
        (r["passed"].as_u64(), r["failed"].as_u64()),
        (Some(2), Some(0))
    );
    for seed in r["seeds"].as_array().expect("seeds") {
        for name in ["agreement", "formation", "safety", "cleanup"] {
            let v = &seed["invariants"][name];
            assert_eq!(
                v["passed"], true,
                "{profile} seed {}: {name}: {v}",
                seed["seed"]
            );
        }
        let (recovery, bound) = (
            seed["recovery_s"].as_f64().expect("a recovery time"),
            seed["recovery_bound_s"].as_f64().expect("a bound"),
        );
        assert!(recovery <= bound, "{profile}: {recovery} > {bound}");
    }
    assert!(stdout.contains("2 of 2 seeds passed"), "{stdout}");
    assert!(out.join("stress.png").exists());
    assert!(
        !out.join("runs").join("seed-1").exists(),
        "a passed seed's run is removed"
    );
}

#[test]
fn a_split_that_heals_is_recovered_from() {
    passes("partition", &[]);
}

#[test]
fn bursts_of_loss_are_survived() {
    passes("bursty", &[]);
}

#[test]
fn a_flapping_graph_is_survived() {
    passes("flapping", &[]);
}

#[test]
fn leaders_dying_coming_back_and_joining_are_survived() {
    passes("churn", &[]);
}

#[test]
fn a_radio_that_fades_with_distance_and_a_bad_radio_are_survived() {
    passes("radio", &[]);
}

#[test]
fn a_crowd_with_loss_is_survived() {
    passes("crowd", &["--robots", "60"]);
}

#[test]
fn everything_at_once_is_survived() {
    passes("everything", &[]);
}

#[test]
fn a_rogue_is_rejected_and_counted_and_the_team_does_not_notice() {
    let _one = exclusive();
    let dir = Scratch::new("stress-rogue");
    let out = dir.join("out");
    let (ok, stdout, stderr) = stress(&["rogue", "--seeds", "1..2", "--keep-runs"], &out);
    assert!(ok, "{stdout}\n{stderr}\n{:#}", report(&out));
    for seed in [1, 2] {
        let run = out.join("runs").join(format!("seed-{seed}"));
        let text = std::fs::read_to_string(run.join("summary.json")).expect("kept");
        let s: Value = serde_json::from_str(&text).expect("JSON");
        let rejected = &s["net"]["rejected"];
        // Every flood packet breaks one rule: most are malformed, the well-formed ones are
        // stamped with the last possible tick and come from the future.
        assert!(rejected["malformed"].as_u64() > Some(0), "{}", s["net"]);
        assert!(
            rejected["from_the_future"].as_u64() > Some(0),
            "{}",
            s["net"]
        );
        // The rogue is the one process the launcher killed.
        assert_eq!(s["processes"]["killed"], 1, "{}", s["processes"]);
    }
}

#[test]
fn a_split_that_never_heals_fails_naming_the_seed_and_how_to_rerun_it() {
    let _one = exclusive();
    let dir = Scratch::new("stress-forever");
    let profile = dir.write(
        "forever.toml",
        "description = \"a split that never heals\"\nbase = \"clusters\"\nsettle_s = 15.0\n\
         [split]\nt = 5.0\n",
    );
    let out = dir.join("out");
    let (ok, stdout, stderr) = stress(&[profile.to_str().unwrap(), "--seeds", "3"], &out);
    assert!(!ok, "a team split for good cannot recover: {stdout}");
    let r = report(&out);
    assert_eq!(
        (r["passed"].as_u64(), r["failed"].as_u64()),
        (Some(0), Some(1))
    );
    let agreement = &r["seeds"][0]["invariants"]["agreement"];
    assert_eq!(agreement["passed"], false);
    assert!(
        agreement["detail"]
            .as_str()
            .unwrap()
            .contains("never heals"),
        "{agreement}"
    );
    assert!(stderr.contains("seed 3 failed (agreement"), "{stderr}");
    assert!(
        stderr.contains("rerun: corral stress") && stderr.contains("--seeds 3..3"),
        "{stderr}"
    );
    // The failed seed's run is kept for a look.
    assert!(out.join("runs/seed-3/summary.json").exists());
}
