//! The MCAP recording read back with the mcap reader: channels, cadence, times and the scene.

use std::collections::BTreeMap;
use std::io::{BufWriter, Cursor};

use broker_free_net::geometry::ObstacleShape;
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, NO_CLUSTER, Role};
use corral_world::config::Arena;
use corral_world::events::Event;
use corral_world::observer::ErrorSample;
use corral_world::recorder::{Recorder, RecorderError, SceneInfo};
use corral_world::team_error::TeamErrors;
use serde_json::Value;

const DT: f64 = 0.01;
const TICKS: u64 = 50;
const EVERY: u64 = 2;
const SCENE_EVERY: u64 = 10;
/// Leader 3 is killed at this tick and stays stopped.
const KILL_TICK: u64 = 30;
/// The follower stops answering at this tick.
const SILENT_TICK: u64 = 40;
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// One target (0), three leaders of its cluster (1..=3), one follower (4).
fn roles() -> Vec<Role> {
    vec![
        Role::Target,
        Role::Leader,
        Role::Leader,
        Role::Leader,
        Role::Follower,
    ]
}

fn scene_info() -> SceneInfo {
    SceneInfo {
        roles: roles(),
        obstacles: vec![
            ObstacleShape::Box {
                center: [3.0, 3.0],
                half_extents: [0.5, 1.0],
            },
            ObstacleShape::Circle {
                center: [-3.0, 2.0],
                radius: 0.75,
            },
        ],
        robot_radius: 0.05,
        arena: Arena {
            min: [-5.0, -5.0],
            max: [5.0, 5.0],
        },
        dt: DT,
        every: EVERY,
        scene_every: SCENE_EVERY,
    }
}

/// The target drifts along x; the leaders turn around it at 1 m; the follower sits near it.
fn localization(tick: u64) -> Localization {
    let k = tick as f64;
    let target = [0.02 * k, 0.0];
    let mut positions = vec![target];
    for j in 0..3 {
        let a = std::f64::consts::TAU * j as f64 / 3.0 + 0.05 * k;
        positions.push([target[0] + a.cos(), target[1] + a.sin()]);
    }
    positions.push([target[0] + 0.1, target[1]]);
    let mut stopped = vec![false; 5];
    stopped[3] = tick >= KILL_TICK;
    Localization {
        tick,
        positions,
        stopped,
    }
}

/// Each robot's latest answer, as the world keeps them: the stopped leader's last one stays, the
/// follower has none once silent. Leaders and the follower report cluster 0.
fn answers(loc: &Localization) -> Vec<Option<ControlMsg>> {
    roles()
        .into_iter()
        .enumerate()
        .map(|(id, role)| {
            let mut c = ControlMsg::idle(id as u32, role, loc.tick);
            c.cluster = if role == Role::Target { NO_CLUSTER } else { 0 };
            c.coupling = 1.0 + loc.tick as f64;
            // offered + duplicated = dropped + congested + delivered + in flight.
            c.link_counts = [loc.tick + 1, loc.tick, 0, 1, 2, 0];
            // Leader 1 alone hears GRAPE's messages on links of their own, from tick 1 on.
            if id == 1 {
                c.grape_link_counts = [
                    loc.tick,
                    loc.tick.saturating_sub(1),
                    0,
                    0,
                    0,
                    1.min(loc.tick),
                ];
            }
            (role != Role::Follower || loc.tick < SILENT_TICK).then_some(c)
        })
        .collect()
}

/// What the observer measured at `tick`: no leaders' error before the partition is agreed at
/// tick 10.
fn errors(tick: u64) -> ErrorSample {
    let agreed = tick >= 10;
    ErrorSample {
        t: tick as f64 * DT,
        errors: TeamErrors {
            formation: agreed.then_some(2.0),
            slot: agreed.then_some(0.5),
            containment: Some(0.25),
        },
        effort: Default::default(),
    }
}

/// Records the whole run with two events and returns the file's bytes.
fn record() -> Vec<u8> {
    let mut recorder = Recorder::create(Cursor::new(Vec::new()), scene_info()).unwrap();
    for tick in 0..TICKS {
        let loc = localization(tick);
        recorder
            .record_tick(&loc, &answers(&loc), &errors(tick))
            .unwrap();
        if tick == 10 {
            recorder
                .record_event(&Event::new(tick as f64 * DT, "clustered", None))
                .unwrap();
        }
        if tick == KILL_TICK {
            recorder
                .record_event(&Event::new(tick as f64 * DT, "kill", Some(3)))
                .unwrap();
        }
    }
    recorder.finish().unwrap().into_inner()
}

/// Every message as (topic, log time, parsed JSON), in file order.
fn messages(bytes: &[u8]) -> Vec<(String, u64, Value)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let json = serde_json::from_slice(&m.data)
                .unwrap_or_else(|e| panic!("{} message is not JSON: {e}", m.channel.topic));
            (m.channel.topic.clone(), m.log_time, json)
        })
        .collect()
}

fn scene_at(bytes: &[u8], tick: u64) -> Value {
    let ns = tick * 10_000_000;
    messages(bytes)
        .into_iter()
        .find(|(topic, t, _)| topic == "/scene" && t.abs_diff(ns) <= 1)
        .map(|(_, _, json)| json)
        .unwrap_or_else(|| panic!("no scene at tick {tick}"))
}

fn entity<'a>(scene: &'a Value, id: &str) -> &'a Value {
    scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == id)
        .unwrap_or_else(|| panic!("no entity {id}"))
}

fn xy(point: &Value) -> [f64; 2] {
    assert_eq!(point["z"], 0.0, "the arena is drawn in the plane z = 0");
    [point["x"].as_f64().unwrap(), point["y"].as_f64().unwrap()]
}

#[test]
fn every_channel_is_declared_with_its_schema_and_written_at_its_cadence() {
    let bytes = record();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let declared: BTreeMap<String, (String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().unwrap();
            let data: Value = serde_json::from_slice(&schema.data).unwrap();
            assert_eq!(
                data["type"], "object",
                "{} schema is a JSON object schema",
                c.topic
            );
            let names = (
                schema.name.clone(),
                schema.encoding.clone(),
                c.message_encoding.clone(),
            );
            (c.topic.clone(), names)
        })
        .collect();
    let topics: Vec<&str> = declared.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            "/controls",
            "/errors",
            "/events",
            "/link",
            "/localization",
            "/scene"
        ]
    );
    for (topic, (schema, schema_encoding, encoding)) in &declared {
        assert_eq!(schema_encoding, "jsonschema", "{topic}");
        assert_eq!(encoding, "json", "{topic}");
        if topic == "/scene" {
            assert_eq!(schema, "foxglove.SceneUpdate");
        }
    }

    let all = messages(&bytes);
    let count = |topic: &str| all.iter().filter(|(t, _, _)| t == topic).count() as u64;
    // Ticks 0..50: every 2nd for the data channels, every 10th for the scene.
    for topic in ["/localization", "/controls", "/link", "/errors"] {
        assert_eq!(count(topic), TICKS / EVERY, "{topic}");
    }
    assert_eq!(count("/scene"), TICKS / SCENE_EVERY);
    assert_eq!(count("/events"), 2);
    let stats = summary.stats.unwrap();
    assert_eq!(stats.message_count, all.len() as u64);

    assert!(
        all.windows(2).all(|w| w[0].1 <= w[1].1),
        "log times never decrease"
    );
    for (topic, log_time, json) in &all {
        if topic == "/localization" {
            let tick = json["tick"].as_u64().unwrap();
            // t = tick·dt in ns; dt = 0.01 is not exact in binary, so allow 1 ns of rounding.
            assert!(log_time.abs_diff(tick * 10_000_000) <= 1, "tick {tick}");
            assert_eq!(json["positions"].as_array().unwrap().len(), 5);
        }
    }
    let kinds: Vec<&str> = all
        .iter()
        .filter(|(t, _, _)| t == "/events")
        .map(|(_, _, json)| json["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["clustered", "kill"]);
}

#[test]
fn controls_and_links_carry_every_answering_robot() {
    let bytes = record();
    let all = messages(&bytes);
    let at = |topic: &str, tick: u64| {
        all.iter()
            .find(|(t, _, json)| t == topic && json["tick"] == tick)
            .map(|(_, _, json)| json.clone())
            .unwrap()
    };
    let ids = |json: &Value| -> Vec<u64> {
        let rows = json["robots"].as_array().unwrap();
        rows.iter().map(|r| r["id"].as_u64().unwrap()).collect()
    };
    let controls = at("/controls", 20);
    assert_eq!(ids(&controls), [0, 1, 2, 3, 4]);
    assert_eq!(controls["robots"][1]["coupling"], 21.0);
    assert_eq!(controls["robots"][1]["cluster"], 0);
    // The follower gives no answer from SILENT_TICK on.
    assert_eq!(ids(&at("/controls", 40)), [0, 1, 2, 3]);
    let link = at("/link", 40);
    assert_eq!(ids(&link), [0, 1, 2, 3]);
    assert_eq!(link["robots"][0]["offered"], 41);
    assert_eq!(link["robots"][0]["dropped"], 0);
    assert_eq!(link["robots"][0]["duplicated"], 1);
    assert_eq!(link["robots"][0]["congested"], 2);
    assert_eq!(link["robots"][0]["in_flight"], 0);
    // GRAPE's own counters only where its link model has been offered a message.
    assert!(link["robots"][0].get("grape").is_none(), "{link}");
    assert_eq!(link["robots"][1]["grape"]["offered"], 40);
    assert_eq!(link["robots"][1]["grape"]["delivered"], 39);
    assert_eq!(link["robots"][1]["grape"]["in_flight"], 1);
    assert!(at("/link", 0)["robots"][1].get("grape").is_none());
    assert!(controls["robots"][1]["gain"].is_number());
    assert!(controls["robots"][1]["weight"].is_number());
}

#[test]
fn errors_are_null_before_the_partition_is_agreed() {
    let bytes = record();
    let all = messages(&bytes);
    let at = |t: f64| {
        all.iter()
            .find(|(topic, _, json)| {
                topic == "/errors" && (json["t"].as_f64().unwrap() - t).abs() < 1e-9
            })
            .map(|(_, _, json)| json.clone())
            .unwrap()
    };
    let before = at(0.04);
    assert!(
        before["formation"].is_null() && before["slot"].is_null(),
        "{before}"
    );
    assert_eq!(before["containment"], 0.25);
    let after = at(0.2);
    assert_eq!(
        (after["formation"].as_f64(), after["slot"].as_f64()),
        (Some(2.0), Some(0.5))
    );
    assert!(
        after["effort"]["leaders"]["mean_speed"].is_number(),
        "{after}"
    );
}

#[test]
fn the_scene_draws_every_robot_the_obstacles_and_the_hull_of_live_leaders() {
    let bytes = record();
    let scene = scene_at(&bytes, 20);
    let entities = scene["entities"].as_array().unwrap();
    let spheres: usize = entities
        .iter()
        .map(|e| e["spheres"].as_array().unwrap().len())
        .sum();
    assert_eq!(spheres, 5, "one sphere per robot");
    let texts: Vec<&str> = entities
        .iter()
        .flat_map(|e| e["texts"].as_array().unwrap())
        .map(|t| t["text"].as_str().unwrap())
        .collect();
    assert_eq!(texts, ["target 0"], "one label per target");

    let loc = localization(20);
    for id in 0..5 {
        let sphere = &entity(&scene, &format!("robot/{id}"))["spheres"][0];
        assert_eq!(xy(&sphere["pose"]["position"]), loc.positions[id]);
        assert_eq!(sphere["size"]["x"], 0.1, "diameter of a 0.05 m robot");
    }

    let hull = &entity(&scene, "hull/0")["lines"][0];
    assert_eq!(hull["type"], 1, "a hull is a line loop");
    let mut corners: Vec<[f64; 2]> = hull["points"].as_array().unwrap().iter().map(xy).collect();
    corners.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut leaders = loc.positions[1..4].to_vec();
    leaders.sort_by(|a, b| a.partial_cmp(b).unwrap());
    // JSON carries f64 in shortest round-trip form, so the corners come back bit for bit.
    assert_eq!(
        corners, leaders,
        "the hull of three leaders is their triangle"
    );

    let outline = |id: &str| {
        entity(&scene, id)["lines"][0]["points"]
            .as_array()
            .unwrap()
            .len()
    };
    assert_eq!(outline("obstacle/0"), 4, "a box is outlined by its corners");
    assert!(
        outline("obstacle/1") >= 16,
        "a circle is outlined by a polygon"
    );
    assert_eq!(outline("arena"), 4);
}

#[test]
fn a_stopped_leader_leaves_its_cluster_hull_and_turns_grey() {
    let bytes = record();
    let scene = scene_at(&bytes, 40);
    let loc = localization(40);
    let hull = &entity(&scene, "hull/0")["lines"][0];
    let corners: Vec<[f64; 2]> = hull["points"].as_array().unwrap().iter().map(xy).collect();
    // Leader 3 still reports cluster 0 (its last answer) but is stopped.
    assert_eq!(corners.len(), 2, "two live leaders remain");
    assert!(!corners.contains(&loc.positions[3]));
    let color = |id: usize| entity(&scene, &format!("robot/{id}"))["spheres"][0]["color"].clone();
    let dead = color(3);
    assert_eq!(dead["r"], dead["g"]);
    assert_eq!(dead["g"], dead["b"], "a stopped robot is grey");
    assert_eq!(color(1), color(2), "leaders of one cluster share a colour");
    assert_ne!(color(1), dead);
}

#[test]
fn a_recording_to_a_file_is_a_complete_mcap() {
    let path = std::env::temp_dir().join(format!("corral-recorder-{}.mcap", std::process::id()));
    let file = std::fs::File::create(&path).unwrap();
    let mut recorder = Recorder::create(BufWriter::new(file), scene_info()).unwrap();
    for tick in 0..20 {
        let loc = localization(tick);
        recorder
            .record_tick(&loc, &answers(&loc), &errors(tick))
            .unwrap();
    }
    drop(recorder.finish().unwrap());
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert!(bytes.starts_with(MAGIC), "MCAP files open with the magic");
    assert!(bytes.ends_with(MAGIC), "and close with it");
    // Ticks 0..20: 10 ticks of four data channels and 2 scenes.
    assert_eq!(messages(&bytes).len(), 10 * 4 + 2);
}

#[test]
fn a_tick_with_the_wrong_number_of_robots_is_an_error() {
    let mut recorder = Recorder::create(Cursor::new(Vec::new()), scene_info()).unwrap();
    let mut loc = localization(0);
    let answers = answers(&loc);
    loc.positions.pop();
    let err = recorder
        .record_tick(&loc, &answers, &errors(0))
        .unwrap_err();
    assert!(matches!(
        err,
        RecorderError::TeamSize {
            expected: 5,
            got: 4,
            ..
        }
    ));
    let bad_dt = SceneInfo {
        dt: 0.0,
        ..scene_info()
    };
    assert!(matches!(
        Recorder::create(Cursor::new(Vec::new()), bad_dt),
        Err(RecorderError::InvalidDt(_))
    ));
}
