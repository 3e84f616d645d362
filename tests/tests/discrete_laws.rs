//! The laws in discrete time (docs/discrete-time.md), through real processes: with the bounded
//! discretization the leaders and followers settle without a limit cycle at the actuator limit
//! and with an input that falls with the error; the literal step of the same team still chatters
//! at full speed.

use std::path::Path;

use corral_tests::{Scratch, exclusive, run_scenario};
use serde_json::Value;

/// The test's own scenario: ten leaders of one complete cluster around a static target.
fn ten_leaders() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/ten_leaders.toml");
    std::fs::read_to_string(&path).expect("tests/data/ten_leaders.toml is readable")
}

/// Writes `text` as a scenario file into `dir` and runs it through processes.
fn run_text(text: &str, dir: &Scratch) -> Value {
    let file = dir.join("scenario.toml");
    std::fs::write(&file, text).expect("the scenario can be written");
    let out = dir.join("out");
    run_scenario(
        file.to_str().expect("a UTF-8 path"),
        "1",
        "iceoryx2",
        &["--deadline-ms", "5000"],
        &out,
    )
}

fn number(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is a number: {v}"))
}

/// Input reversals per robot and second allowed once settled under the bounded step. Its
/// closed loop has no oscillating mode (every eigenvalue of one step lies in the disc of radius
/// 1/2 about 1/2), so an input can reverse only while decaying modes of different sign add up: a
/// few times per robot over a run. One reversal per robot in the 10 s window is 0.1/s; the
/// literal step's limit cycle reverses every tick, 1/dt = 100/s.
const SETTLED_REVERSALS_PER_S: f64 = 0.1;

/// The bounded step's promises on a run's summary: the formation settled (slot error below the
/// tolerance for the hold window, `formed` recorded), over the last 10 s no leader or follower at
/// the actuator limit (1 m/s in every scenario here) and at most [`SETTLED_REVERSALS_PER_S`],
/// and dt g_i w_i ≤ 1/2 at every tick of every robot.
fn assert_settles_smoothly(s: &Value, what: &str) {
    let f = &s["formation_error"];
    assert!(
        f["settling_time_s"].is_number(),
        "{what}: never settled: {f}"
    );
    assert!(
        number(&f["slot_final"], "slot_final") < number(&f["tolerance"], "tolerance"),
        "{what}: {f}"
    );
    let formed = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["kind"] == "formed");
    assert!(formed, "{what}: no formed event");
    let c = &s["control"];
    for role in ["leaders", "followers"] {
        let e = &c[role];
        if e.is_null() {
            continue;
        }
        assert!(
            number(&e["max_speed"], "max_speed") < 0.99,
            "{what} {role}: {e}"
        );
        assert_eq!(
            number(&e["saturated_share"], "saturated_share"),
            0.0,
            "{what} {role}: {e}"
        );
        let rate = number(&e["reversals_per_s"], "reversals_per_s");
        assert!(rate <= SETTLED_REVERSALS_PER_S, "{what} {role}: {e}");
    }
    let share = number(&c["max_step_share"], "max_step_share");
    assert!(share <= 0.5 + 1e-9, "{what}: dt g w reached {share}");
}

#[test]
fn ten_leaders_settle_without_a_limit_cycle_and_the_literal_step_does_not() {
    let _one = exclusive();
    let dir = Scratch::new("ten-bounded");
    let s = run_text(&ten_leaders(), &dir);
    assert_settles_smoothly(&s, "ten leaders");
    let leaders = &s["control"]["leaders"];
    // Static target: the input falls with the error, to nothing once formed.
    assert!(
        number(&leaders["mean_speed"], "mean_speed") < 1e-3,
        "{leaders}"
    );

    let dir = Scratch::new("ten-literal");
    let literal = ten_leaders().replace(
        "[agent]\n",
        "[agent]\ngains = { discretization = \"literal\" }\n",
    );
    let s = run_text(&literal, &dir);
    let leaders = &s["control"]["leaders"];
    // The limit cycle: at the actuator limit, reversing at about every tick (more than half of
    // 1/dt = 100 per second), with a step share far above what forward Euler can take (2).
    assert!(
        number(&leaders["saturated_share"], "saturated_share") > 0.5,
        "{leaders}"
    );
    assert!(
        number(&leaders["reversals_per_s"], "reversals_per_s") > 50.0,
        "{leaders}"
    );
    assert!(number(&s["control"]["max_step_share"], "max_step_share") > 2.0);
}

#[test]
fn ten_leaders_with_a_two_second_delay_settle_smoothly() {
    let _one = exclusive();
    let dir = Scratch::new("ten-delay");
    let text = ten_leaders() + "\n[net.link]\ndelay_s = 2.0\n";
    let s = run_text(&text, &dir);
    assert_settles_smoothly(&s, "ten leaders, 2 s delay");
    // Nothing is measured before the leaders agree on a partition, which the delay postpones:
    // no initial error of 0 from before the first message arrived.
    let initial = number(&s["formation_error"]["initial"], "initial");
    assert!(initial > 0.0, "{}", s["formation_error"]);
}

#[test]
fn built_in_formations_settle_smoothly_through_processes() {
    let _one = exclusive();
    for scenario in ["formation", "clusters"] {
        let dir = Scratch::new(scenario);
        let s = run_scenario(
            scenario,
            "1",
            "iceoryx2",
            &["--deadline-ms", "5000"],
            dir.path(),
        );
        assert_settles_smoothly(&s, scenario);
    }
}
