//! Bad scenario files: each exits non-zero with a message that names the file and the field,
//! and never panics.

use corral_tests::{Scratch, corral};

const GOOD: &str = r#"
[run]
duration_s = 1.0

[[targets]]
position = [0.0, 0.0]

[[leaders]]
position = [1.0, 1.0]

[[followers]]
position = [2.0, 0.0]
"#;

fn check(text: &str) -> (bool, String) {
    let dir = Scratch::new("bad");
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).unwrap();
    let o = corral(&["check", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "corral panicked: {err}");
    assert!(
        o.status.success() || err.contains("scenario.toml"),
        "the message names the file: {err}"
    );
    (o.status.success(), err)
}

fn rejected(text: &str, names: &[&str]) {
    let (ok, err) = check(text);
    assert!(!ok, "accepted a bad scenario:\n{text}");
    for n in names {
        assert!(err.contains(n), "message does not name {n:?}: {err}");
    }
}

#[test]
fn a_good_scenario_passes() {
    assert!(check(GOOD).0);
}

#[test]
fn unknown_field_is_named() {
    rejected(
        &GOOD.replace("duration_s = 1.0", "duration_s = 1.0\nbogus_field = 3"),
        &["bogus_field"],
    );
}

#[test]
fn wrong_type_is_named() {
    rejected(
        &GOOD.replace("duration_s = 1.0", "duration_s = \"long\""),
        &["duration_s"],
    );
}

#[test]
fn nan_gain_is_named() {
    rejected(&format!("{GOOD}\n[agent.gains]\nq = nan\n"), &["q"]);
}

#[test]
fn eta_not_above_mu_is_rejected_naming_both() {
    rejected(
        &format!("{GOOD}\n[agent.gains]\nmu = 0.5\neta = 0.4\n"),
        &["eta", "mu", "0.5", "0.4"],
    );
    // The same gains are accepted when the scenario asks to run outside the theorems.
    let allowed =
        format!("{GOOD}\n[agent.gains]\nmu = 0.5\neta = 0.4\nallow_unproven_gains = true\n");
    assert!(check(&allowed).0);
}

#[test]
fn follower_no_leader_can_reach_is_rejected() {
    let inside_obstacle = GOOD.replace(
        "[[targets]]",
        "[world]\nobstacles = [{ kind = \"circle\", center = [2.0, 0.0], radius = 1.0 }]\n\n[[targets]]",
    );
    rejected(&inside_obstacle, &["followers[0]", "obstacles[0]"]);
    rejected(
        &GOOD.replace("position = [2.0, 0.0]", "position = [200.0, 0.0]"),
        &["followers[0]", "arena"],
    );
}

#[test]
fn impossible_network_settings_are_named() {
    rejected(
        &format!("{GOOD}\n[net.link]\nloss = {{ kind = \"bernoulli\", p = 1.5 }}\n"),
        &["p"],
    );
    rejected(
        &format!("{GOOD}\n[net]\ngraph = {{ kind = \"harary\", k = 0 }}\n"),
        &["k"],
    );
    // Three leaders: an edge list that leaves leader 2 alone, then a switch that joins it.
    let three = GOOD.replace(
        "[[followers]]",
        "[[leaders]]\nposition = [-1.0, 1.0]\n\n[[leaders]]\nposition = [0.0, -1.0]\n\n[[followers]]",
    );
    let edges = |list: &str| format!("{{ kind = \"edges\", edges = {list} }}");
    let lonely = format!("{three}\n[net]\ngraph = {}\n", edges("[[0, 1]]"));
    rejected(&lonely, &["net.graph", "leader 2"]);
    let joined = format!(
        "{lonely}\n[[net.schedule]]\nt = 0.5\ngraph = {}\n",
        edges("[[1, 2]]")
    );
    assert!(check(&joined).0, "jointly connected over the schedule");
}

#[test]
fn missing_file_is_reported() {
    let o = corral(&["check", "/nonexistent/scenario.toml"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/nonexistent/scenario.toml"), "{err}");
    // Neither a file nor a built-in name: the message lists the built-in ones.
    let o = corral(&["check", "fromation"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("fromation") && err.contains("formation, clusters"),
        "{err}"
    );
    // A directory is no scenario file; its reason is printed once.
    let o = corral(&["check", "/"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(err.matches("directory").count(), 1, "{err}");
}

#[test]
fn impossible_mission_settings_are_named() {
    let with = |section: &str| format!("{GOOD}\n{section}\n");
    rejected(
        &with("[mission]\ndetection_radius = -1.0"),
        &["mission.detection_radius"],
    );
    rejected(
        &with("[mission]\nmerge_distance = nan"),
        &["mission.merge_distance"],
    );
    rejected(
        &with("[mission]\nhome = { position = [0.0, 0.0], radius = 0.0 }"),
        &["mission.home.radius"],
    );
    rejected(
        &with("[mission]\nsnapshots = [0.5, 9.0]"),
        &["mission.snapshots"],
    );
    rejected(&with("[mission]\nbase = [0.0, 0.0]"), &["base"]);
    rejected(
        &GOOD.replace("duration_s = 1.0", "duration_s = 1.0\nstart_jitter = 2.0"),
        &["run.start_jitter"],
    );
    rejected(
        &GOOD.replace(
            "position = [0.0, 0.0]",
            "position = [0.0, 0.0]\ndepart_s = -3.0",
        ),
        &["targets[0].depart_s"],
    );
}

#[test]
fn impossible_joins_and_restarts_are_named() {
    let with = |section: &str| format!("{GOOD}\n{section}\n");
    rejected(
        &with("[[joins]]\nt = 5.0\nposition = [1.0, 0.0]"),
        &["joins[0].t"],
    );
    rejected(
        &with("[[joins]]\nt = 0.5\nposition = [100.0, 0.0]"),
        &["joins[0].position"],
    );
    // Joining as the run ends would leave a robot that never entered.
    rejected(
        &with("[[joins]]\nt = 1.0\nposition = [1.0, 0.0]"),
        &["joins[0].t"],
    );
    // A restart needs an earlier kill of the same robot.
    rejected(&with("[[restarts]]\nrobot = 1\nt = 0.5"), &["restarts[0]"]);
    rejected(
        &with("[[faults]]\nrobot = 1\nt = 0.6\n[[restarts]]\nrobot = 1\nt = 0.5"),
        &["restarts[0]"],
    );
    assert!(
        check(&with(
            "[[faults]]\nrobot = 1\nt = 0.2\n[[restarts]]\nrobot = 1\nt = 0.5"
        ))
        .0,
        "a restart after its kill is fine"
    );
    // A robot's process can start 8 times (its state board has 8 lives): 7 restarts pass,
    // the 8th is named.
    let restarts = |n: usize| {
        (0..n)
            .map(|k| {
                let t = 0.1 + 0.1 * k as f64;
                format!(
                    "[[faults]]\nrobot = 1\nt = {t}\n[[restarts]]\nrobot = 1\nt = {}",
                    t + 0.05
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(
        check(&with(&restarts(7))).0,
        "7 restarts of one robot are fine"
    );
    rejected(&with(&restarts(8)), &["restarts[7]", "at most 7 restarts"]);
}

#[test]
fn spawned_followers_no_leader_can_reach_are_rejected() {
    let spawn = |min: &str, max: &str| {
        format!("{GOOD}\n[[spawn]]\nrole = \"follower\"\ncount = 3\nmin = {min}\nmax = {max}\n")
    };
    // Outside the default arena (-10..10 on both axes).
    rejected(
        &spawn("[20.0, 20.0]", "[30.0, 30.0]"),
        &["spawn[0]", "arena"],
    );
    // Inside an obstacle that covers the whole rectangle: no redraw can get out, whatever the
    // seed, and the message says which seed placed the follower.
    let covered = spawn("[4.0, 4.0]", "[5.0, 5.0]").replace(
        "[[targets]]",
        "[world]\nobstacles = [{ kind = \"circle\", center = [4.5, 4.5], radius = 2.0 }]\n\n[[targets]]",
    );
    rejected(&covered, &["spawn[0]", "obstacles[0]", "seed"]);
    // Partly covered: a draw inside the obstacle is drawn again, so the scenario is fine.
    let partly = spawn("[0.0, 4.0]", "[9.0, 9.0]").replace(
        "[[targets]]",
        "[world]\nobstacles = [{ kind = \"circle\", center = [4.5, 6.5], radius = 2.0 }]\n\n[[targets]]",
    );
    assert!(
        check(&partly).0,
        "a spawn rectangle with room outside the obstacle is fine"
    );
    // More robots than ids and GRAPE slots can hold (and than memory would, before the check).
    rejected(
        &spawn("[0.0, 0.0]", "[1.0, 1.0]").replace("count = 3", "count = 1000000000000"),
        &["spawn", "at most"],
    );
}

#[test]
fn shapes_and_steps_that_would_break_the_geometry_are_rejected() {
    let obstacle = |shape: &str| {
        GOOD.replace(
            "[[targets]]",
            &format!("[world]\nobstacles = [{shape}]\n\n[[targets]]"),
        )
    };
    for points in ["[]", "[[1.0, 1.0]]", "[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]"] {
        rejected(
            &obstacle(&format!("{{ kind = \"polygon\", points = {points} }}")),
            &["world.obstacles"],
        );
    }
    rejected(
        &GOOD.replace("[[targets]]", "[world]\ndt = 1e20\n\n[[targets]]"),
        &["world.dt"],
    );
    // A run shorter than half a tick has no tick to run; one of more than 10⁸ ticks would
    // outgrow the observer's per-tick samples.
    for (duration, dt) in [
        ("0.004", "0.01"),
        ("1e-300", "0.01"),
        ("2e6", "0.01"),
        ("1.0", "1e-12"),
    ] {
        rejected(
            &GOOD
                .replace("duration_s = 1.0", &format!("duration_s = {duration}"))
                .replace("[[targets]]", &format!("[world]\ndt = {dt}\n\n[[targets]]")),
            &["run.duration_s", "ticks"],
        );
    }
    assert!(check(&GOOD.replace("duration_s = 1.0", "duration_s = 0.006")).0);
    // Finite numbers so far out that distances between them overflow (beyond ±1e7 m).
    rejected(
        &GOOD.replace("position = [1.0, 1.0]", "position = [1e200, 1.0]"),
        &["leaders[0].position", "1e7"],
    );
    rejected(
        &GOOD.replace(
            "[[targets]]",
            "[world]\narena = { min = [-1e300, -10.0], max = [10.0, 10.0] }\n\n[[targets]]",
        ),
        &["world.arena", "1e7"],
    );
    rejected(
        &obstacle("{ kind = \"circle\", center = [5e7, 0.0], radius = 1.0 }"),
        &["world.obstacles[0]"],
    );
    rejected(
        &GOOD.replace(
            "[[targets]]",
            "[agent]\nformation = { kind = \"polygon\", radius = 1e300 }\n\n[[targets]]",
        ),
        &["radius", "1e7"],
    );
    rejected(
        &GOOD.replace(
            "position = [0.0, 0.0]",
            "position = [0.0, 0.0]\nbehaviour = { kind = \"waypoints\", points = [[1e300, 0.0]], speed = 0.1 }",
        ),
        &["targets[0].behaviour", "points"],
    );
    // A stray field next to a static target's tag, as everywhere else.
    rejected(
        &GOOD.replace(
            "position = [0.0, 0.0]",
            "position = [0.0, 0.0]\nbehaviour = { kind = \"static\", speed = 5.0 }",
        ),
        &["speed"],
    );
    rejected(
        &GOOD.replace(
            "position = [0.0, 0.0]",
            "position = [0.0, 0.0]\nbehaviour = { kind = \"lawnmower\", min = [0.0, 0.0], max = [1.0, 1000.0], lane_spacing = 1e-6, speed = 0.1 }",
        ),
        &["targets[0].behaviour", "lanes"],
    );
}

#[test]
fn impossible_run_options_are_named() {
    // A deadline of 0 ms would leave every robot late on every tick.
    let o = corral(&[
        "run",
        "formation",
        "--deadline-ms",
        "0",
        "--out",
        "/nonexistent",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--deadline-ms") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn an_unknown_discretization_and_a_negative_hold_are_named() {
    rejected(
        &format!("{GOOD}\n[agent.gains]\ndiscretization = \"euler\"\n"),
        &["discretization", "euler"],
    );
    rejected(
        &GOOD.replace("duration_s = 1.0", "duration_s = 1.0\nsettle_hold_s = -2.0"),
        &["run.settle_hold_s"],
    );
    assert!(
        check(&format!(
            "{GOOD}\n[agent.gains]\ndiscretization = \"literal\"\n"
        ))
        .0
    );
}

#[test]
fn a_heartbeat_timeout_that_news_cannot_beat_across_the_graph_is_refused() {
    // Twelve leaders on a line (11 hops), 60 s: news from the far end is 1 + 10 (1 + 10) ticks
    // old with the default 1 s timeout's gossip every 0.1 s, more than the timeout's 100 ticks,
    // and no timeout is enough over more than 10 hops.
    let line = |duration: f64, timeout: f64| {
        format!(
            "[run]\nduration_s = {duration}\n[agent]\nheartbeat_timeout_s = {timeout}\n\
             [net]\ngraph = {{ kind = \"harary\", k = 1 }}\n[[targets]]\nposition = [0.0, 0.0]\n\
             [[spawn]]\nrole = \"leader\"\ncount = 12\nmin = [-9.0, -9.0]\nmax = [9.0, 9.0]\n"
        )
    };
    rejected(
        &line(60.0, 1.0),
        &["agent.heartbeat_timeout_s", "D = 11 hops"],
    );
    // A run no longer than the timeout never times anyone out.
    assert!(check(&line(0.9, 1.0)).0);
    // Two leaders with a 2 s delay need a timeout of at least 2 s.
    let delayed = |timeout: f64| {
        format!(
            "{}\n[[leaders]]\nposition = [-1.0, 1.0]\n[agent]\nheartbeat_timeout_s = {timeout}\n\
             [net.link]\ndelay_s = 2.0\n",
            GOOD.replace("duration_s = 1.0", "duration_s = 30.0")
        )
    };
    rejected(
        &delayed(1.5),
        &["agent.heartbeat_timeout_s", "at least 2.00 s"],
    );
    assert!(check(&delayed(2.5)).0);
}

#[test]
fn robots_that_start_inside_each_other_are_refused_naming_both() {
    let text = format!("{GOOD}\n[[leaders]]\nposition = [1.05, 1.0]\n");
    rejected(
        &text,
        &["leaders[1].position", "robots 1", "and 2", "0.050 m apart"],
    );
}

#[test]
fn partitions_that_cannot_hold_are_named() {
    // Robots 0 (target), 1 (leader), 2 (follower); ticks of 0.01 s.
    let with = |entries: &str| format!("{GOOD}\n{entries}");
    let entry = |body: &str| format!("[[net.partitions]]\n{body}\n");
    let split =
        |t: &str, until: &str, groups: &str| entry(&format!("t = {t}\n{until}groups = {groups}"));
    let cases = [
        (split("-1.0", "", "[[0, 1], [2]]"), "net.partitions[0].t"),
        (split("nan", "", "[[0, 1], [2]]"), "net.partitions[0].t"),
        (
            split("0.5", "until = 0.5\n", "[[0, 1], [2]]"),
            "net.partitions[0].until",
        ),
        (
            split("0.5", "until = 0.2\n", "[[0, 1], [2]]"),
            "net.partitions[0].until",
        ),
        (split("0.5", "", "[]"), "net.partitions[0].groups"),
        (
            split("0.5", "", "[[0, 1], []]"),
            "net.partitions[0].groups[1]",
        ),
        (
            split("0.5", "", "[[0, 3]]"),
            "net.partitions[0].groups[0][1]",
        ),
        (
            split("0.5", "", "[[0, 1], [1]]"),
            "net.partitions[0].groups[1][0]",
        ),
        (
            split("0.2", "until = 0.6\n", "[[0], [1, 2]]") + &split("0.5", "", "[[0, 1]]"),
            "net.partitions[1].t",
        ),
        (
            split("0.2", "", "[[0], [1, 2]]") + &split("0.5", "", "[[0, 1]]"),
            "net.partitions[1].t",
        ),
        (
            split("0.5", "until = 0.6\n", "[[0], [1, 2]]")
                + &split("0.2", "until = 0.3\n", "[[0, 1]]"),
            "net.partitions[1].t",
        ),
        (entry("t = 0.5\nuntill = 0.6\ngroups = [[0]]"), "untill"),
        (entry("until = 0.6\ngroups = [[0]]"), "t"),
    ];
    for (entries, field) in &cases {
        rejected(&with(entries), &[field]);
    }
    // Back to back, and one that never heals, with robot 2 in no group: accepted.
    let good = split("0.2", "until = 0.5\n", "[[0], [1, 2]]") + &split("0.5", "", "[[0, 1]]");
    assert!(check(&with(&good)).0);
}

#[test]
fn link_model_refusals_name_the_field() {
    // Robots 0 (target), 1 (leader), 2 (follower).
    let link = |body: &str| format!("{GOOD}\n[net.link]\n{body}\n");
    let entry = |body: &str| format!("{GOOD}\n[[net.link.overrides]]\n{body}\n");
    let cases = [
        (
            link("loss = { kind = \"range\", d50_m = -1.0, width_m = 1.0 }"),
            vec!["net.link.loss.d50_m", "-1"],
        ),
        (
            link("loss = { kind = \"range\", d50_m = 8.0, width_m = 0.0 }"),
            vec!["net.link.loss.width_m", "> 0"],
        ),
        (link("duplicate_p = 2.0"), vec!["net.link.duplicate_p"]),
        (
            link("capacity_per_tick = 0"),
            vec!["net.link.capacity_per_tick", ">= 1"],
        ),
        (link("capacity_per_tick = -3"), vec!["capacity_per_tick"]),
        (
            entry("to = 12\ndelay_s = 0.1"),
            vec![
                "net.link.overrides[0].to",
                "robot 12 is not in the team of 3 robots",
            ],
        ),
        (
            entry("robots = [0, 7]\ndelay_s = 0.1"),
            vec!["net.link.overrides[0].robots[1]", "robot 7"],
        ),
        (
            entry("robots = [0]\nfrom = 1\ndelay_s = 0.1"),
            vec!["net.link.overrides[0].robots", "not both"],
        ),
        (
            entry("robots = []\ndelay_s = 0.1"),
            vec!["net.link.overrides[0].robots", "selects no link"],
        ),
        (
            entry("delay_s = 0.1"),
            vec!["net.link.overrides[0]", "from, to or robots"],
        ),
        (
            entry("from = 1\nto = 1\ndelay_s = 0.1"),
            vec!["net.link.overrides[0].to", "same robot"],
        ),
        (
            entry("from = 1"),
            vec!["net.link.overrides[0]", "at least one of delay_s"],
        ),
        (
            entry("from = 1\nloss = { kind = \"bernoulli\", p = 1.5 }"),
            vec!["net.link.overrides[0].loss.p"],
        ),
        (entry("from = 1\nbogus = 2"), vec!["bogus"]),
    ];
    for (text, names) in &cases {
        rejected(text, names);
    }
    let everything = link(
        "loss = { kind = \"range\", d50_m = 8.0, width_m = 1.0 }\nduplicate_p = 0.1\n\
         capacity_per_tick = 2\n[[net.link.overrides]]\nrobots = [2]\ndelay_s = 0.1\n\
         [[net.link.overrides]]\nfrom = 0\nto = 1\nloss = { kind = \"bernoulli\", p = 0.5 }",
    );
    assert!(check(&everything).0);
}

#[test]
fn a_heartbeat_timeout_a_relayed_target_cannot_beat_is_refused() {
    // Three leaders on the complete graph, one of which hears the target, 2 s of delay on every
    // link: the relayed estimate reaches the other two 2 + 2 s after the target sent it.
    let relayed = |timeout: f64, relay: bool| {
        format!(
            "{}\n[[leaders]]\nposition = [-1.0, 1.0]\n[[leaders]]\nposition = [1.0, -1.0]\n\
             [agent]\nheartbeat_timeout_s = {timeout}\ntarget_relay = {relay}\n\
             [net]\ntarget_links = \"one\"\n[net.link]\ndelay_s = 2.0\n",
            GOOD.replace("duration_s = 1.0", "duration_s = 30.0")
        )
    };
    rejected(
        &relayed(3.0, true),
        &[
            "agent.heartbeat_timeout_s",
            "d_t + D·d = 4.00 s after the target sent it",
            "at least 4.00 s",
            "agent.target_relay = false",
        ],
    );
    assert!(check(&relayed(4.5, true)).0);
    // Without relays a leader is pinned only to what it hears, whose age counts from arrival.
    assert!(check(&relayed(3.0, false)).0);
    // Every leader hearing the target: the estimate is one link old.
    let all = relayed(3.0, true).replace("target_links = \"one\"", "target_links = \"all\"");
    assert!(check(&all).0);
}

#[test]
fn a_slow_override_between_leaders_counts_in_the_heartbeat_check() {
    // Leaders 1 and 2 (a follower is robot 3); the timeout must beat the slowest leader link.
    let slow = |from: u32, to: u32| {
        format!(
            "{}\n[[leaders]]\nposition = [-1.0, 1.0]\n[agent]\nheartbeat_timeout_s = 1.5\n\
             [[net.link.overrides]]\nfrom = {from}\nto = {to}\ndelay_s = 2.0\n",
            GOOD.replace("duration_s = 1.0", "duration_s = 30.0")
        )
    };
    rejected(
        &slow(2, 1),
        &["agent.heartbeat_timeout_s", "at least 2.00 s"],
    );
    // The same delay on a follower's link leaves the leaders' news alone.
    assert!(check(&slow(1, 3)).0);
}

#[test]
fn grape_links_of_their_own_are_checked_by_field_and_carry_the_heartbeat_check() {
    // Leaders 1 and 2 (a follower is robot 3), 30 s, a 1.5 s timeout: the timeout must beat the
    // links GRAPE's messages travel on, which carry the heartbeats and the gossip.
    let two = |link: &str| {
        format!(
            "{}\n[[leaders]]\nposition = [-1.0, 1.0]\n[agent]\nheartbeat_timeout_s = 1.5\n{link}\n",
            GOOD.replace("duration_s = 1.0", "duration_s = 30.0")
        )
    };
    let late = ["agent.heartbeat_timeout_s", "at least 2.00 s"];
    // The states 2 s late and GRAPE's messages on time: the heartbeats are on time. (Without
    // relayed targets, whose age would count from the 2 s late states: see
    // a_heartbeat_timeout_a_relayed_target_cannot_beat_is_refused.)
    let states_late = "[net.link]\ndelay_s = 2.0\n[net.link.grape]\ndelay_s = 0.0";
    let unrelayed = two(states_late).replace("[agent]\n", "[agent]\ntarget_relay = false\n");
    assert!(check(&unrelayed).0);
    rejected(
        &two(states_late),
        &["agent.heartbeat_timeout_s", "relayed target"],
    );
    // GRAPE's messages 2 s late, on every link or on one between the leaders.
    rejected(&two("[net.link.grape]\ndelay_s = 2.0"), &late);
    rejected(
        &two(
            "[net.link.grape]\ndelay_s = 0.0\n[[net.link.grape.overrides]]\nfrom = 2\nto = 1\ndelay_s = 2.0",
        ),
        &late,
    );
    // A slow state override reaches GRAPE's links unless the table sets their delay.
    let slow_state = "[[net.link.overrides]]\nfrom = 2\nto = 1\ndelay_s = 2.0\n[net.link.grape]\n";
    rejected(
        &two(&format!(
            "{slow_state}loss = {{ kind = \"bernoulli\", p = 0.1 }}"
        )),
        &late,
    );
    assert!(check(&two(&format!("{slow_state}delay_s = 0.5"))).0);
    // Each field is named by its path.
    rejected(
        &two("[net.link.grape]\ndelay_s = -1.0"),
        &["net.link.grape.delay_s: expected a finite number >= 0, got -1"],
    );
    rejected(
        &two("[[net.link.grape.overrides]]\nto = 12\ndelay_s = 0.1"),
        &["net.link.grape.overrides[0].to: robot 12 is not in the team of 4 robots"],
    );
    rejected(&two("[net.link.grape]\nbogus = 1"), &["bogus"]);
    rejected(
        &two("[net.link.grape]"),
        &["net.link.grape", "an empty table changes nothing"],
    );
}
