//! A run leaves no file behind: not after a clean exit, and not after a process was killed.

mod iceoryx_common;

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use broker_free_net::broadcast::{ClockSegment, create_segment};
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::clock::{AgentPorts, WorldPorts};
use broker_free_net::iceoryx::peer::{PeerLinks, PeerSizing};
use iceoryx_common::TestRun;

const SIZING: PeerSizing = PeerSizing {
    partition_len: 3,
    max_subscribers: 4,
    max_readers: 4,
    wide_boards: 0,
    extra_readers: 0,
    max_publishers: 4,
};
/// Set in the child process: the run it joins before it is killed.
const CHILD_RUN: &str = "CORRAL_ICEORYX_KILLED_CHILD_RUN";
const KILLED_TEST: &str = "killed_nodes_are_cleaned_up";
/// What the child prints once its node and ports exist.
const READY: &str = "child-ready";

/// The per-node directories (`<root>/nodes/<node id>/`) that hold some of `files`.
fn node_dirs(ns: &RunNamespace, files: &[PathBuf]) -> BTreeSet<PathBuf> {
    let nodes = Path::new(ns.config().global.root_path().as_str()).join("nodes");
    files
        .iter()
        .filter_map(|f| f.parent())
        .filter(|dir| dir.parent() == Some(nodes.as_path()))
        .map(Path::to_path_buf)
        .collect()
}

#[test]
fn clean_exit_leaves_only_what_remove_leftovers_takes() {
    let run = TestRun::new("clean");
    let ns = &run.ns;
    let alive = {
        let world_node = ns.node("world").unwrap();
        let agent_node = ns.node("agent-0").unwrap();
        let _world = WorldPorts::new(&world_node, ns, 1, run.clock(1)).unwrap();
        let _agent = AgentPorts::new(&agent_node, ns, 0, 1, run.clock(1)).unwrap();
        let _links = PeerLinks::new(&agent_node, ns, 0, &[0], 0..0, SIZING).unwrap();
        ns.leftover_files()
    };
    // Shared memory, service configs, node monitors and the two nodes' own directories.
    assert!(alive.iter().any(|f| f.starts_with("/dev/shm")));
    assert!(
        alive
            .iter()
            .any(|f| f.to_string_lossy().ends_with(".service"))
    );
    assert!(
        alive
            .iter()
            .any(|f| f.to_string_lossy().ends_with(".node_monitor"))
    );
    assert_eq!(node_dirs(ns, &alive).len(), 2);

    // iceoryx2 removes everything of its nodes on drop but the prefix's management segment.
    let left = ns.leftover_files();
    assert_eq!(left.len(), 1, "{left:?}");
    assert!(left[0].starts_with("/dev/shm") && left[0].to_string_lossy().ends_with(".global_mgmt"));
    assert_eq!(ns.remove_leftovers().unwrap(), 1);
    run.finish();
}

/// Runs this test again as a child process that joins run `ns` with a node and ports, and
/// SIGKILLs it once it is ready: it dies without cleaning up.
fn killed_child(ns: &RunNamespace) {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", KILLED_TEST, "--nocapture", "--test-threads=1"])
        .env(CHILD_RUN, ns.run())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let ready = stdout
        .lines()
        .map_while(Result::ok)
        .any(|line| line.contains(READY));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(ready, "the child failed before it was ready");
}

#[test]
fn killed_nodes_are_cleaned_up() {
    if let Ok(name) = std::env::var(CHILD_RUN) {
        let ns = RunNamespace::new(&name).unwrap();
        let node = ns.node("agent-0").unwrap();
        // A segment of its own: nothing in the parent waits on it.
        let fd = create_segment(&name, 1).unwrap();
        let clock = ClockSegment::map(fd.as_fd(), 1).unwrap();
        let _agent = AgentPorts::new(&node, &ns, 0, 1, clock).unwrap();
        let _links = PeerLinks::new(&node, &ns, 0, &[1], 0..0, SIZING).unwrap();
        println!("{READY}");
        // Blocks until the parent kills this process; should the parent vanish instead, leave
        // without dropping anything.
        let _ = std::io::stdin().read_line(&mut String::new());
        std::process::exit(1);
    }

    // The launcher's clean-up pass finds the dead node and removes what it left.
    let cleaned = TestRun::new("killed");
    killed_child(&cleaned.ns);
    let left = cleaned.ns.leftover_files();
    assert_eq!(node_dirs(&cleaned.ns, &left).len(), 1, "{left:?}");
    assert_eq!(cleaned.ns.cleanup_dead_nodes(), 1);
    assert_eq!(cleaned.ns.cleanup_dead_nodes(), 0);
    let left = cleaned.ns.leftover_files();
    assert_eq!(left.len(), 1, "{left:?}");
    assert!(left[0].to_string_lossy().ends_with(".global_mgmt"));
    cleaned.finish();

    // Without the pass, removing the leftovers takes the dead node's files and directory too.
    let swept = TestRun::new("swept");
    killed_child(&swept.ns);
    let dirs = node_dirs(&swept.ns, &swept.ns.leftover_files());
    assert_eq!(dirs.len(), 1);
    assert!(swept.ns.remove_leftovers().unwrap() > 1);
    assert!(dirs.iter().all(|dir| !dir.exists()));
    swept.finish();
}
