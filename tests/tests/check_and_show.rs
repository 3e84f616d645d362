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

#[test]
fn the_readmes_scenario_runs_as_the_readme_says() {
    // README.md's "Scenario format in brief": its TOML block, and the phases it promises.
    let readme = include_str!("../../README.md");
    let section = readme
        .split("## Scenario format in brief")
        .nth(1)
        .expect("README has the section");
    let toml = section
        .split("```toml\n")
        .nth(1)
        .and_then(|s| s.split("```").next())
        .expect("the section has a TOML block");
    let dir = Scratch::new("readme");
    let path = dir.write("square.toml", toml);
    let out = dir.join("out");
    // `corral run` on it, as README says (its own seed), in memory.
    let o = corral(&[
        "run",
        path.to_str().unwrap(),
        "--transport",
        "memory",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = corral_tests::summary(&out);
    let events: Vec<(String, f64)> = (s["events"].as_array().unwrap().iter())
        .map(|e| {
            (
                e["kind"].as_str().unwrap().to_string(),
                e["t"].as_f64().unwrap(),
            )
        })
        .collect();
    let first = |kind: &str| {
        let (_, t) = (events.iter())
            .find(|(k, _)| k == kind)
            .unwrap_or_else(|| panic!("no {kind} in {events:?}"));
        *t
    };
    // As README rounds them: to a tenth of a second.
    for (kind, said) in [
        ("clustered", 0.5),
        ("contained", 4.4),
        ("formed", 4.8),
        ("kill", 12.0),
        ("reformed", 14.2),
    ] {
        let t = first(kind);
        assert!(
            (t - said).abs() <= 0.05,
            "{kind} at {t} s, README says {said} s"
        );
        assert!(section.contains(&format!("at {said} s")) || kind == "kill");
    }
    assert_eq!(s["containment"]["followers_inside_hull"], 1);
}
