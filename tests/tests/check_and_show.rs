//! `corral check` says what it checked, and `corral scenarios --show NAME` prints a built-in
//! scenario's TOML, which a user can save and start from: it checks as the built-in does.

use corral_tests::{Scratch, corral};

fn stdout(args: &[&str]) -> String {
    let o = corral(args);
    assert!(
        o.status.success(),
        "corral {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("UTF-8 output")
}

#[test]
fn check_prints_the_team_the_ticks_the_graph_the_link_and_the_events() {
    let text = stdout(&["check", "impaired"]);
    for expected in [
        "impaired: ok (seed 3)",
        "robots    9: 1 target, 6 leaders, 2 followers",
        "time      40 s = 4000 ticks of dt = 0.01 s",
        "graph     { kind = \"harary\", k = 3 } among the 6 leaders, then { kind = \"ring\" } from 10 s",
        "loss { kind = \"bernoulli\", p = 0.2 }",
        "events    no faults; no joins; no restarts",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in:\n{text}");
    }
    let text = stdout(&["check", "rescue5"]);
    assert!(
        text.contains("robots    7: 1 target, 5 leaders, 1 follower\n"),
        "{text}"
    );
    assert!(text.contains("faults: robot "), "{text}");
}

#[test]
fn every_built_in_shown_checks_as_the_built_in_and_an_unknown_name_is_refused() {
    let dir = Scratch::new("show");
    let list = stdout(&["scenarios"]);
    let names: Vec<&str> = list
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(names.len() >= 7 && names.contains(&"rescue"), "{list}");
    for name in names {
        let shown = stdout(&["scenarios", "--show", name]);
        let path = dir.write(&format!("{name}.toml"), &shown);
        assert_eq!(
            stdout(&["check", path.to_str().unwrap()]),
            stdout(&["check", name]),
            "{name}: the shown TOML describes another scenario"
        );
    }
    let o = corral(&["scenarios", "--show", "resuce"]);
    assert!(!o.status.success());
    let error = String::from_utf8_lossy(&o.stderr);
    assert!(
        error.contains("resuce: not a built-in scenario (one of: rescue, "),
        "{error}"
    );
}
