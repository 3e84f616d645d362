//! The live view: `corral run --live` serves the recording's channels over the Foxglove
//! WebSocket protocol, a client sees the scene as it happens, and no client — slow, vanished or
//! absent — changes or holds up the run.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::process::{Child, ChildStderr, Command, Stdio};
use std::time::{Duration, Instant};

use corral_tests::{
    Scratch, binary, corral, exclusive, leftovers, run_name, run_scenario, summary,
};
use foxglove::ws_protocol::JsonMessage;
use foxglove::ws_protocol::client::{Subscribe, Subscription};
use foxglove::ws_protocol::server::ServerMessage;
use serde_json::Value;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// The subprotocol Foxglove's clients offer (advertisements carry their schemas inline).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// The same protocol's first name, all that `@foxglove/ws-protocol` 0.8 and older Lichtblick
/// releases offer.
const FIRST_NAME: &str = "foxglove.websocket.v1";
/// Every channel of run.mcap, which the live view serves too.
const TOPICS: [&str; 6] = [
    "/localization",
    "/controls",
    "/link",
    "/errors",
    "/events",
    "/scene",
];

/// A `corral … --live` in flight, killed with its process group if the test fails before it
/// ends.
struct LiveRun {
    child: Option<Child>,
    url: String,
}

impl LiveRun {
    /// Starts `corral run SCENARIO --live 127.0.0.1:0 EXTRA…` into `out` and reads the address
    /// it serves on from its standard error.
    fn start(scenario: &str, out: &Scratch, extra: &[&str]) -> LiveRun {
        let out = out.path().to_str().expect("UTF-8");
        let mut args = vec!["run", scenario, "--no-figures", "--live", "127.0.0.1:0"];
        args.extend_from_slice(&["--out", out]);
        args.extend_from_slice(extra);
        LiveRun::spawn(&args)
    }

    /// Starts `corral ARGS…` and reads the address it serves on from its standard error.
    fn spawn(args: &[&str]) -> LiveRun {
        let mut child = Command::new(binary("corral"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("corral starts");
        let stderr = child.stderr.take().expect("piped");
        let mut run = LiveRun {
            child: Some(child),
            url: String::new(),
        };
        run.url = served_url(stderr);
        run
    }

    /// Waits for the run to end and asserts that it succeeded.
    fn finish(mut self, limit: Duration) {
        let mut child = self.child.take().expect("running");
        let start = Instant::now();
        loop {
            if let Some(status) = child.try_wait().expect("wait") {
                assert!(status.success(), "corral run --live failed: {status}");
                return;
            }
            if start.elapsed() > limit {
                end_group(&mut child);
                panic!("corral run --live still running after {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for LiveRun {
    fn drop(&mut self) {
        if let Some(child) = &mut self.child {
            end_group(child);
        }
    }
}

/// SIGTERM to the run's process group (the launcher cleans up its run), then reaps it.
fn end_group(child: &mut Child) {
    // SAFETY: signalling the process group of a child this test started.
    unsafe { libc::kill(-(child.id() as i32), libc::SIGTERM) };
    let _ = child.wait();
}

/// The `ws://…` URL of the launcher's `serving the run live on URL` line; the rest of its
/// standard error is drained on a thread so that the launcher never blocks on it.
fn served_url(stderr: ChildStderr) -> String {
    let mut lines = BufReader::new(stderr).lines();
    let url = lines
        .by_ref()
        .map_while(Result::ok)
        .find_map(|l| {
            let rest = l.split_once("live on ")?.1;
            Some(rest.split_whitespace().next()?.to_string())
        })
        .expect("corral run --live prints where it serves");
    std::thread::spawn(move || lines.for_each(drop));
    url
}

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

/// Connects to `url` offering Foxglove's subprotocol, and checks that the server chose it.
fn connect(url: &str) -> Client {
    connect_offering(url, SUBPROTOCOL)
}

/// Connects to `url` offering subprotocol `name` alone, and checks that the server chose it.
fn connect_offering(url: &str, name: &str) -> Client {
    try_connect_offering(url, name).expect("the live view accepts")
}

/// [`connect`], or why it could not.
fn try_connect(url: &str) -> tungstenite::Result<Client> {
    try_connect_offering(url, SUBPROTOCOL)
}

/// [`connect_offering`], or why it could not. Reads time out after two minutes, so that a
/// run that never ends fails the test rather than hangs it.
fn try_connect_offering(url: &str, name: &str) -> tungstenite::Result<Client> {
    let mut request = url.into_client_request()?;
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", name.parse().unwrap());
    let (client, response) = tungstenite::connect(request)?;
    assert_eq!(
        response.headers()["Sec-WebSocket-Protocol"],
        name,
        "the server speaks the subprotocol offered"
    );
    let MaybeTlsStream::Plain(stream) = client.get_ref() else {
        unreachable!("ws:// is plain TCP")
    };
    stream.set_read_timeout(Some(Duration::from_secs(120)))?;
    Ok(client)
}

/// One advertised channel: its id and schema name.
struct Advertised {
    id: u64,
    schema_name: String,
    encoding: String,
    schema: Value,
}

/// Reads the server's greeting (serverInfo, then the advertisements) until every topic of the
/// recording is advertised; returns the server's name and the channels by topic.
fn greeting(client: &mut Client) -> (String, HashMap<String, Advertised>) {
    let mut name = None;
    let mut channels = HashMap::new();
    while name.is_none() || TOPICS.iter().any(|t| !channels.contains_key(*t)) {
        let Message::Text(text) = client.read().expect("the greeting arrives") else {
            continue;
        };
        match ServerMessage::parse_json(&text).expect("a Foxglove server message") {
            ServerMessage::ServerInfo(info) => name = Some(info.name),
            ServerMessage::Advertise(ad) => {
                for c in ad.channels {
                    channels.insert(
                        c.topic.to_string(),
                        Advertised {
                            id: c.id,
                            schema_name: c.schema_name.to_string(),
                            encoding: c.encoding.to_string(),
                            schema: serde_json::from_str(&c.schema).expect("a JSON Schema"),
                        },
                    );
                }
            }
            _ => {}
        }
    }
    (name.expect("serverInfo"), channels)
}

/// Subscribes to `channels` with subscription ids 1, 2, …
fn subscribe(client: &mut Client, channels: &[u64]) {
    let subscriptions = channels
        .iter()
        .zip(1..)
        .map(|(&channel, id)| Subscription::new(id, channel));
    let text = Subscribe::new(subscriptions).to_string();
    client.send(Message::text(text)).expect("subscribing");
}

/// The next data message of subscription `id`: its log time and JSON payload.
fn next_message(client: &mut Client, id: u32) -> (u64, Value) {
    loop {
        let Message::Binary(bytes) = client.read().expect("data arrives") else {
            continue;
        };
        if let ServerMessage::MessageData(m) = ServerMessage::parse_binary(&bytes).expect("binary")
            && m.subscription_id == id
        {
            let payload = serde_json::from_slice(&m.data).expect("a JSON message");
            return (m.log_time, payload);
        }
    }
}

/// Every data message of subscription `id` until the server ends the connection (or a read
/// times out): their log times and JSON payloads.
fn messages_until_closed(client: &mut Client, id: u32) -> Vec<(u64, Value)> {
    let mut got = Vec::new();
    loop {
        match client.read() {
            Ok(Message::Binary(bytes)) => {
                if let ServerMessage::MessageData(m) =
                    ServerMessage::parse_binary(&bytes).expect("binary")
                    && m.subscription_id == id
                {
                    let payload = serde_json::from_slice(&m.data).expect("a JSON message");
                    got.push((m.log_time, payload));
                }
            }
            Ok(_) => {}
            Err(_) => return got,
        }
    }
}

/// Every message of a run's `run.mcap`, and those on `/events`: their log times and JSON.
fn recorded(dir: &Scratch) -> (usize, Vec<(u64, Value)>) {
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let mut total = 0;
    let mut events = Vec::new();
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let message = message.expect("a readable message");
        total += 1;
        if message.channel.topic == "/events" {
            let payload = serde_json::from_slice(&message.data).expect("a JSON event");
            events.push((message.log_time, payload));
        }
    }
    (total, events)
}

/// Every panel of the layout that `deploy/` ships is placed, and every topic and field its
/// panels show is one the live view advertises, with that field in the topic's schema.
fn the_layout_shows_what_is_served(channels: &HashMap<String, Advertised>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/foxglove/corral-layout.json"
    );
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("the layout"))
        .expect("the layout is JSON");
    let mut placed = Vec::new();
    let mut tree = vec![&layout["layout"]];
    while let Some(node) = tree.pop() {
        match node {
            Value::String(panel) => placed.push(panel.clone()),
            _ => tree.extend([&node["first"], &node["second"]]),
        }
    }
    let panels = layout["configById"].as_object().expect("panels");
    placed.sort();
    let mut configured: Vec<String> = panels.keys().cloned().collect();
    configured.sort();
    assert_eq!(
        placed, configured,
        "every configured panel is placed, and only those"
    );
    let mut shown = Vec::new();
    for config in panels.values() {
        if let Some(topic) = config["topicPath"].as_str() {
            shown.push((topic.to_string(), None));
        }
        for (topic, _) in config["topics"].as_object().into_iter().flatten() {
            shown.push((topic.clone(), None));
        }
        for p in config["paths"].as_array().into_iter().flatten() {
            let (topic, field) = p["value"]
                .as_str()
                .expect("a path")
                .split_once('.')
                .unwrap();
            shown.push((topic.to_string(), Some(field.to_string())));
        }
    }
    assert!(shown.len() >= 5, "{shown:?}");
    for (topic, field) in shown {
        let channel = channels
            .get(&topic)
            .unwrap_or_else(|| panic!("{topic} is not served"));
        if let Some(field) = field {
            assert!(
                channel.schema["properties"].get(&field).is_some(),
                "{topic} has no field {field}"
            );
        }
    }
}

fn robot_entities(update: &Value) -> usize {
    update["entities"]
        .as_array()
        .expect("a SceneUpdate has entities")
        .iter()
        .filter(|e| e["id"].as_str().is_some_and(|id| id.starts_with("robot/")))
        .count()
}

fn trace(dir: &Scratch) -> Vec<u8> {
    std::fs::read(dir.join("trace.csv")).expect("trace.csv")
}

/// A client sees what run.mcap holds, as it happens: the server's info, every channel with
/// its schema, and on `/scene` a `foxglove.SceneUpdate` with one entity per robot at 10 Hz of
/// simulated time. Paced at 8 simulated seconds per wall second, the 40 s run lasts at least
/// 5 s, and is still the reference run.
#[test]
fn a_client_sees_every_channel_and_the_scene_of_each_robot() {
    let _one = exclusive();
    let reference = Scratch::new("live-reference");
    run_scenario("formation", "3", "memory", &[], reference.path());
    let out = Scratch::new("live-watched");
    let started = Instant::now();
    let run = LiveRun::start("formation", &out, &["--seed", "3", "--pace", "8"]);
    let mut client = connect(&run.url);
    let (name, channels) = greeting(&mut client);
    assert_eq!(name, "corral");
    for topic in TOPICS {
        assert_eq!(channels[topic].encoding, "json", "{topic}");
    }
    assert_eq!(channels["/scene"].schema_name, "foxglove.SceneUpdate");
    assert_eq!(channels["/controls"].schema_name, "corral.Controls");
    the_layout_shows_what_is_served(&channels);
    subscribe(&mut client, &[channels["/scene"].id]);
    let mut times = Vec::new();
    for _ in 0..5 {
        let (log_time, update) = next_message(&mut client, 1);
        assert_eq!(robot_entities(&update), 9, "one entity per robot: {update}");
        times.push(log_time);
    }
    for pair in times.windows(2) {
        assert_eq!(pair[1] - pair[0], 100_000_000, "10 Hz of simulated time");
    }
    drop(client);
    run.finish(Duration::from_secs(120));
    let wall = started.elapsed().as_secs_f64();
    assert!(wall >= 40.0 / 8.0, "paced at 8x, the run took {wall:.2} s");
    assert!(
        trace(&out) == trace(&reference),
        "the live run is the reference run"
    );
    let live = &summary(out.path())["live"];
    assert_eq!(live["connections"], 1, "{live}");
    assert!(live["messages_served"].as_u64().unwrap() >= 5, "{live}");
    assert!(leftovers(&run_name(out.path())).is_empty());
}

/// Foxglove's JS client `@foxglove/ws-protocol` 0.8, older Lichtblick releases and the tools
/// built on that client offer only the protocol's first name, `foxglove.websocket.v1`, which the
/// SDK does not negotiate. The world's listener renames it on the way in and out: such a client
/// is answered in the name it offered, greeted, sent every channel with its schema inline, and
/// served the scene.
#[test]
fn a_client_offering_only_the_first_name_of_the_protocol_is_served() {
    let _one = exclusive();
    let out = Scratch::new("live-first-name");
    let run = LiveRun::start("formation", &out, &["--seed", "3", "--pace", "8"]);
    let mut client = connect_offering(&run.url, FIRST_NAME);
    let (name, channels) = greeting(&mut client);
    assert_eq!(name, "corral");
    assert_eq!(channels.len(), TOPICS.len(), "every channel, once");
    for topic in TOPICS {
        assert_eq!(channels[topic].encoding, "json", "{topic}");
        assert!(
            channels[topic].schema.is_object(),
            "{topic}'s schema inline"
        );
    }
    assert_eq!(channels["/scene"].schema_name, "foxglove.SceneUpdate");
    subscribe(&mut client, &[channels["/scene"].id]);
    for _ in 0..3 {
        let (_, update) = next_message(&mut client, 1);
        assert_eq!(robot_entities(&update), 9, "one entity per robot: {update}");
    }
    drop(client);
    run.finish(Duration::from_secs(120));
    let live = &summary(out.path())["live"];
    assert_eq!(live["connections"], 1, "{live}");
    assert!(leftovers(&run_name(out.path())).is_empty());
}

/// A client that subscribes to `/events` after the run's first events is sent those first, to
/// it alone, then the others as they happen: it gets every event of run.mcap once, in order,
/// like a client there from the start, which sees none of them twice. The late client connects
/// once the early one has been sent an event. The summary counts what was sent again, and the
/// run is the reference's.
#[test]
fn a_client_that_subscribes_late_is_sent_the_events_so_far_alone() {
    let _one = exclusive();
    let reference = Scratch::new("live-late-reference");
    run_scenario("formation", "3", "memory", &[], reference.path());
    let out = Scratch::new("live-late");
    let run = LiveRun::start("formation", &out, &["--seed", "3", "--pace", "4"]);
    let mut early = connect(&run.url);
    let (_, channels) = greeting(&mut early);
    subscribe(&mut early, &[channels["/events"].id]);
    let first = next_message(&mut early, 1);
    let rest = std::thread::spawn(move || messages_until_closed(&mut early, 1));

    let mut late = connect_offering(&run.url, FIRST_NAME);
    let (_, channels) = greeting(&mut late);
    subscribe(&mut late, &[channels["/events"].id]);
    let late_got = messages_until_closed(&mut late, 1);
    let mut early_got = vec![first];
    early_got.extend(rest.join().expect("the early client reads to the end"));
    run.finish(Duration::from_secs(120));

    let (total, events) = recorded(&out);
    assert!(
        events.len() >= 2,
        "formation has several events: {events:?}"
    );
    assert!(
        early_got == events,
        "the early client got every event once, in order: {early_got:?} against {events:?}"
    );
    assert!(
        late_got == events,
        "the late client got the earlier events, then the others, each once: {late_got:?} against {events:?}"
    );
    let live = &summary(out.path())["live"];
    assert_eq!(live["connections"], 2, "{live}");
    assert_eq!(live["subscriptions"], 2, "{live}");
    let logged =
        live["messages_served"].as_u64().unwrap() + live["messages_unwatched"].as_u64().unwrap();
    let sent_again = logged - total as u64;
    assert!(
        (1..=2 * events.len() as u64).contains(&sent_again),
        "every message of run.mcap logged once, and the late client's earlier events counted: {live}, {total} recorded"
    );
    eprintln!(
        "late client: {} events, {sent_again} sent again on subscribing; {live}",
        events.len()
    );
    assert!(
        trace(&out) == trace(&reference),
        "the live run is the reference run"
    );
    assert!(leftovers(&run_name(out.path())).is_empty());
}

/// Shrinks the receive buffer of `client`'s socket, so that a client that never reads fills
/// the server's outbox after a few messages rather than after megabytes.
fn shrink_receive_buffer(client: &Client) {
    let MaybeTlsStream::Plain(stream) = client.get_ref() else {
        unreachable!("ws:// is plain TCP")
    };
    let size: libc::c_int = 4096;
    // SAFETY: setting an option on a socket this test owns, from a value that outlives the call.
    let rc = unsafe {
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&size as *const libc::c_int).cast(),
            size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(rc, 0, "SO_RCVBUF");
}

/// A client that subscribes to every channel and then never reads: the 6,512 messages of the
/// rescue mission (1,300 scenes, 5,200 data messages) are more than its 4 KiB receive buffer,
/// the kernel's send buffer and the server's 1024-message outbox hold, so the outbox fills and
/// drops (the client is drained after the run, and what arrived printed). The world
/// must not wait for it: the run ends within 1.5× (+ 3 s: the 1 s the end of a run lingers for
/// its clients, and the start-up of 13 processes on 2 cores) of the same live run without a
/// client, run just before, and its trace is the reference's. A world that waited for that
/// client would never end.
#[test]
fn a_client_that_never_reads_neither_slows_nor_changes_the_run() {
    let _one = exclusive();
    let unpaced = ["--seed", "1", "--pace", "1000000"];
    let reference = Scratch::new("live-stalled-reference");
    run_scenario("rescue", "1", "memory", &[], reference.path());

    let alone = Scratch::new("live-alone");
    let started = Instant::now();
    LiveRun::start("rescue", &alone, &unpaced).finish(Duration::from_secs(120));
    let wall_alone = started.elapsed().as_secs_f64();

    let stalled = Scratch::new("live-stalled");
    let started = Instant::now();
    let run = LiveRun::start("rescue", &stalled, &unpaced);
    let mut client = connect(&run.url);
    shrink_receive_buffer(&client);
    let (_, channels) = greeting(&mut client);
    let ids: Vec<u64> = TOPICS.iter().map(|t| channels[*t].id).collect();
    subscribe(&mut client, &ids);
    run.finish(Duration::from_secs(120));
    let wall_stalled = started.elapsed().as_secs_f64();

    assert!(
        wall_stalled <= 1.5 * wall_alone + 3.0,
        "a client that never reads held the run up: {wall_stalled:.2} s against {wall_alone:.2} s alone"
    );
    assert!(trace(&stalled) == trace(&reference), "the run changed");
    assert!(trace(&alone) == trace(&reference), "the run changed");
    let live = &summary(stalled.path())["live"];
    // Not read to its end: the world has exited, but its last bytes and its FIN wait behind
    // the client's zero window, and the kernel's window probes back off to tens of seconds.
    eprintln!("stalled client: {wall_stalled:.2} s against {wall_alone:.2} s alone; {live}");
    drop(client);
    assert!(
        live["messages_served"].as_u64().expect("counted") > 6000,
        "the stalled client was not subscribed to every channel all along: {live}"
    );
}

/// Every bad `--live` or `--pace` is refused before anything starts, naming the flag.
#[test]
fn bad_live_and_pace_values_are_refused_naming_the_flag() {
    let out = Scratch::new("live-bad");
    let out = out.path().to_str().expect("UTF-8");
    let cases: [(&[&str], &str); 7] = [
        (&["--live", "localhost"], "--live"),
        (&["--live", "127.0.0.1:99999"], "--live"),
        (&["--pace", "0"], "--pace"),
        (&["--pace", "-2"], "--pace"),
        (&["--pace", "fast"], "--pace"),
        (&["--pace", "2", "--clock", "realtime"], "--pace"),
        (&["--live", "--transport", "memory"], "--live"),
    ];
    for (args, flag) in cases {
        let mut all = vec!["run", "formation", "--out", out, "--no-figures"];
        all.extend_from_slice(args);
        let o = corral(&all);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

/// An address already taken is a clear error, and the run leaves nothing behind.
#[test]
fn a_taken_address_is_a_clear_error() {
    let _one = exclusive();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    let addr = taken.local_addr().expect("bound").to_string();
    let out = Scratch::new("live-taken");
    let o = corral(&[
        "run",
        "formation",
        "--no-figures",
        "--out",
        out.path().to_str().expect("UTF-8"),
        "--live",
        &addr,
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a taken address was accepted");
    assert!(stderr.contains(&addr), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(leftovers(&run_name(out.path())).is_empty());
}

/// A free port on loopback: bound by the system, then let go for the sweep to bind.
fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    listener.local_addr().expect("bound").port()
}

/// `corral experiment --live ADDR --live-trial 2` serves that trial, paced, when its turn
/// comes, and the sweep's results are whole.
#[test]
fn a_sweep_serves_its_chosen_trial_live() {
    let _one = exclusive();
    let dir = Scratch::new("live-sweep");
    let file = dir.write(
        "sweep.toml",
        r#"description = "two gains on the hexagon"
base = "formation"
trials = 2
metric = "formation_error_final"
[set]
"run.duration_s" = 10.0
[[axis]]
name = "Q/R"
variants = [
  { label = "0.01", set = { "agent.gains.q" = 0.001 } },
  { label = "0.2", set = { "agent.gains.q" = 0.02 } },
]
"#,
    );
    let addr = format!("127.0.0.1:{}", free_port());
    let out = dir.join("out");
    let run = LiveRun::spawn(&[
        "experiment",
        file.to_str().expect("UTF-8"),
        "--out",
        out.to_str().expect("UTF-8"),
        "--jobs",
        "1",
        "--live",
        &addr,
        "--live-trial",
        "2",
        "--pace",
        "4",
    ]);
    assert_eq!(run.url, format!("ws://{addr}"));
    let mut client = None;
    let connected = corral_tests::eventually(Duration::from_secs(120), || {
        client = try_connect(&run.url).ok();
        client.is_some()
    });
    assert!(connected, "the chosen trial was never served");
    let mut client = client.expect("connected");
    let (_, channels) = greeting(&mut client);
    subscribe(&mut client, &[channels["/scene"].id]);
    let (_, update) = next_message(&mut client, 1);
    assert_eq!(robot_entities(&update), 9);
    drop(client);
    run.finish(Duration::from_secs(300));
    let trials = std::fs::read_to_string(out.join("trials.csv")).expect("trials.csv");
    let rows: Vec<&str> = trials.lines().skip(1).collect();
    assert_eq!(rows.len(), 4, "{trials}");
    assert!(rows.iter().all(|r| r.contains(",ok,")), "{trials}");
}
