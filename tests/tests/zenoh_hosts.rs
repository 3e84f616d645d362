//! A run split across two hosts: two network namespaces joined by a veth pair (with `tc netem`
//! delay where the kernel has netem), the world and the target in one, the other robots in the
//! other through `corral node`. Skipped, with the reason printed, where namespaces cannot be
//! made.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::Duration;

use corral_tests::netns::{ADDRESSES, TwoHosts};
use corral_tests::{Scratch, binary, eventually, exclusive, run_scenario, summary};
use serde_json::Value;

/// Where the world listens, in the first namespace.
fn world_endpoint() -> String {
    format!("tcp/{}:7447", ADDRESSES[0])
}

/// The two hosts, or `None` (with the reason printed) where they cannot be made.
fn hosts(label: &str) -> Option<TwoHosts> {
    match TwoHosts::make(label, 2) {
        Ok(hosts) => {
            match &hosts.delay {
                Ok(delay) => eprintln!("the link between the namespaces: netem {delay}"),
                Err(why) => eprintln!(
                    "tc netem is not available here ({why}): the link between the namespaces has no added delay"
                ),
            }
            Some(hosts)
        }
        Err(why) => {
            eprintln!("skipped: network namespaces cannot be made here ({why})");
            None
        }
    }
}

/// `corral run SCENARIO` over Zenoh in the first namespace, robots 1..8 remote.
fn start_world(hosts: &TwoHosts, scenario: &str, out: &Path) -> Child {
    hosts
        .command(0, &binary("corral"))
        .args(["run", scenario, "--transport", "zenoh", "--no-figures"])
        .args(["--listen", &world_endpoint(), "--remote", "1..8"])
        .args(["--deadline-ms", "5000", "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("corral run starts")
}

/// `corral node SCENARIO --robots 1..8` in the second namespace.
fn start_node(hosts: &TwoHosts, scenario: &str) -> Child {
    hosts
        .command(1, &binary("corral"))
        .args([
            "node",
            scenario,
            "--connect",
            &world_endpoint(),
            "--robots",
            "1..8",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("corral node starts")
}

fn stderr_of(child: &mut Child) -> String {
    let mut text = String::new();
    if let Some(err) = child.stderr.as_mut() {
        let _ = std::io::Read::read_to_string(err, &mut text);
    }
    text
}

/// Whether the run writing `out` has started ticking.
fn ticking(out: &Path) -> bool {
    std::fs::read_to_string(out.join("pids.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .is_some_and(|v| v["state"] == "running")
}

fn nothing_left(hosts: &TwoHosts) -> bool {
    eventually(Duration::from_secs(20), || {
        hosts.processes(0).is_empty() && hosts.processes(1).is_empty()
    })
}

#[test]
fn a_run_split_across_two_hosts_completes_with_the_reference_trace() {
    let _one = exclusive();
    let Some(hosts) = hosts("split") else { return };
    let dir = Scratch::new("hosts");
    let out = dir.join("world");
    let mut world = start_world(&hosts, "formation", &out);
    let mut node = start_node(&hosts, "formation");
    let node_status = node.wait().unwrap();
    let world_status = world.wait().unwrap();
    assert!(world_status.success(), "world: {}", stderr_of(&mut world));
    assert!(node_status.success(), "node: {}", stderr_of(&mut node));
    let s = summary(&out);
    assert_eq!(s["transport"], "zenoh");
    // The world's host started the world and the target only.
    assert_eq!(s["processes"]["spawned"], 2);
    let m = dir.join("memory");
    run_scenario("formation", "1", "memory", &[], &m);
    assert!(
        std::fs::read(out.join("trace.csv")).unwrap()
            == std::fs::read(m.join("trace.csv")).unwrap(),
        "the run across two hosts differs from the reference"
    );
    assert!(nothing_left(&hosts), "processes left in the namespaces");
}

#[test]
fn ctrl_c_on_the_worlds_host_ends_the_robots_on_the_other() {
    let _one = exclusive();
    let Some(hosts) = hosts("intw") else { return };
    let dir = Scratch::new("hosts-int");
    let out = dir.join("world");
    let mut world = start_world(&hosts, "clusters", &out);
    let mut node = start_node(&hosts, "clusters");
    assert!(
        eventually(Duration::from_secs(90), || ticking(&out)),
        "the run never started: {}",
        stderr_of(&mut world)
    );
    // SAFETY: signalling our own child (`ip netns exec` became corral).
    unsafe { libc::kill(world.id() as i32, libc::SIGINT) };
    assert!(!world.wait().unwrap().success());
    // The robots see the world's token go and end; so does their node.
    let node_status = node.wait().unwrap();
    assert!(!node_status.success(), "the node reports its robots' end");
    assert!(nothing_left(&hosts), "processes left in the namespaces");
}

#[test]
fn ctrl_c_on_the_robots_host_leaves_the_world_to_finish_without_them() {
    let _one = exclusive();
    let Some(hosts) = hosts("intn") else { return };
    let dir = Scratch::new("hosts-node");
    let out = dir.join("world");
    let mut world = start_world(&hosts, "formation", &out);
    let mut node = start_node(&hosts, "formation");
    assert!(
        eventually(Duration::from_secs(90), || ticking(&out)),
        "the run never started: {}",
        stderr_of(&mut world)
    );
    // SAFETY: signalling our own child.
    unsafe { libc::kill(node.id() as i32, libc::SIGINT) };
    assert!(!node.wait().unwrap().success());
    let status = world.wait().unwrap();
    assert!(status.success(), "world: {}", stderr_of(&mut world));
    // Every remote robot was found crashed; the world finished the run with the target.
    let s = summary(&out);
    let crashed = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "crashed")
        .count();
    assert_eq!(crashed, 8, "{}", s["events"]);
    assert!(nothing_left(&hosts), "processes left in the namespaces");
}
