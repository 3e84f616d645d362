//! GRAPE's messages on links of their own (`[net.link.grape]`) in whole runs: with the states
//! delayed and the clustering not, the rescuers agree at once instead of after n rounds of the
//! delay; and with loss, jitter, duplicates and a capacity on both kinds, a run through
//! processes is the in-process reference's, each kind counted apart in summary.json.

use std::path::Path;

use corral_tests::{
    Scratch, assert_processes_match_the_reference, corral, link_counts, run_scenario,
};
use serde_json::Value;

/// The built-in `rescue10`, cut to `duration_s`, with `extra` appended (TOML tables).
fn rescue10(duration_s: f64, extra: &str) -> String {
    let shown = corral(&["scenarios", "--show", "rescue10"]);
    assert!(shown.status.success(), "corral scenarios --show rescue10");
    let text = String::from_utf8(shown.stdout).expect("a UTF-8 scenario");
    assert!(text.contains("duration_s = 50.0"), "{text}");
    let cut = text.replace("duration_s = 50.0", &format!("duration_s = {duration_s:?}"));
    format!("{cut}\n{extra}\n")
}

/// When the run's leaders first all held one partition (the `clustered` event), in seconds.
fn clustered_s(summary: &Value) -> f64 {
    let events = summary["events"].as_array().expect("a list of events");
    (events.iter())
        .find(|e| e["kind"] == "clustered")
        .and_then(|e| e["t"].as_f64())
        .unwrap_or_else(|| panic!("no clustered event in {}", summary["events"]))
}

#[test]
fn with_grape_undelayed_the_rescuers_agree_in_a_tenth_of_the_time_that_grape_delayed_takes() {
    // rescue10's ten rescuers with every state a second late. GRAPE's messages delayed as
    // well need about n rounds of the delay (the first agreement comes at 10 s); on links of
    // their own without the delay, a round is a tick.
    let dir = Scratch::new("grape-link-agree");
    let delayed = dir.write("delayed.toml", &rescue10(12.0, "[net.link]\ndelay_s = 1.0"));
    let split = dir.write(
        "split.toml",
        &rescue10(
            12.0,
            "[net.link]\ndelay_s = 1.0\n\n[net.link.grape]\ndelay_s = 0.0",
        ),
    );
    let run = |scenario: &Path, out: &str| {
        let scenario = scenario.to_str().expect("a UTF-8 path");
        run_scenario(scenario, "1", "memory", &["--no-figures"], &dir.join(out))
    };
    let (slow, fast) = (run(&delayed, "delayed"), run(&split, "split"));
    let (t_slow, t_fast) = (clustered_s(&slow), clustered_s(&fast));
    assert!(
        t_slow >= 5.0 && t_fast <= 0.1 * t_slow,
        "clustered at {t_fast} s with GRAPE undelayed, {t_slow} s with it delayed"
    );
    for s in [&slow, &fast] {
        assert_eq!(s["grape"]["partition_agreed"], true, "{}", s["grape"]);
    }
    // The states went through their link as before; GRAPE's messages are counted apart.
    assert!(slow["net"].get("grape").is_none(), "{}", slow["net"]);
    let grape = &fast["net"]["grape"];
    let sent = grape["sent"].as_u64().expect("net.grape.sent");
    assert!(sent > 0 && grape["dropped"] == 0, "{grape}");
    assert_eq!(fast["net"]["sent"], slow["net"]["sent"], "the states alike");
}

#[test]
fn with_loss_and_jitter_on_both_kinds_processes_write_the_reference_trace_and_count_each_kind() {
    // tests/data/lossy_radio.toml (range loss, a bad radio, a slow one-way link, duplicates, a
    // capacity), cut to 3 s, with GRAPE's messages on links of their own: less delay, jitter
    // of another shape, bursts of loss, more duplicates, and one slow GRAPE link of their own.
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/lossy_radio.toml");
    let text = std::fs::read_to_string(data).expect("the lossy radio scenario");
    assert!(text.contains("duration_s = 10.0"));
    let grape = "\n[net.link.grape]\ndelay_s = 0.01\n\
                 jitter = { kind = \"normal\", std_s = 0.01 }\n\
                 loss = { kind = \"gilbert_elliott\", p_good_to_bad = 0.1, p_bad_to_good = 0.4 }\n\
                 duplicate_p = 0.3\n\n\
                 [[net.link.grape.overrides]]\nfrom = 5\nto = 6\ndelay_s = 0.1\n";
    let dir = Scratch::new("grape-link-proc");
    let scenario = dir.write(
        "split.toml",
        &(text.replace("duration_s = 10.0", "duration_s = 3.0") + grape),
    );
    let scenario = scenario.to_str().expect("a UTF-8 path");
    let (p, m) = (dir.join("processes"), dir.join("memory"));
    let deadline = ["--deadline-ms", "5000", "--no-figures"];
    let sp = run_scenario(scenario, "1", "iceoryx2", &deadline, &p);
    let sm = run_scenario(scenario, "1", "memory", &["--no-figures"], &m);
    assert_processes_match_the_reference(&p, &m);
    for kind in [&sp["net"], &sp["net"]["grape"]] {
        // Every message offered is lost or let through, once or twice, and each copy is
        // congested, delivered or still travelling.
        let [sent, delivered, dropped, duplicated, congested, in_flight] = link_counts(kind);
        assert_eq!(
            sent + duplicated,
            dropped + congested + delivered + in_flight,
            "{kind}"
        );
        assert!(dropped > 0 && duplicated > 0 && congested > 0, "{kind}");
    }
    assert_eq!(
        link_counts(&sp["net"]),
        link_counts(&sm["net"]),
        "the states' counts"
    );
    assert_eq!(
        link_counts(&sp["net"]["grape"]),
        link_counts(&sm["net"]["grape"]),
        "GRAPE's counts"
    );
    // Only leaders hear GRAPE's messages: fewer of them than states.
    assert!(link_counts(&sp["net"]["grape"])[0] < link_counts(&sp["net"])[0]);
    assert_eq!(sp["net"]["rejected"]["malformed"], 0);
}
