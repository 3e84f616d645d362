//! Whole runs over Zenoh on loopback: one `corral-world` and one `corral-zenoh-agent` per robot, each a
//! Zenoh peer over TCP, checked against the in-process reference and for what they leave behind.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use corral_tests::{
    Scratch, binary, corral, eventually, exclusive, processes_mentioning, run_name, run_scenario,
    summary,
};
use serde_json::Value;

/// A lockstep deadline long enough that no live robot misses it on a loaded machine: the
/// determinism claims are about the clock, not about how fast the machine is.
const PATIENT_DEADLINE_MS: &str = "5000";

fn trace(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("trace.csv")).expect("trace.csv exists")
}

/// Built-in scenario `text` (run for `from` s) written into `dir` as NAME.toml to run for
/// `seconds` s instead; returns its path. Over Zenoh a lockstep tick costs about a
/// millisecond of wall time, so the runs here last as long as their phases need: in the
/// reference `formation` settles at 6.4 s and `clusters` (seed 2) at 11.9 s.
fn shortened(dir: &Scratch, name: &str, text: &str, (from, seconds): (f64, f64)) -> String {
    let was = format!("duration_s = {from:.1}");
    assert!(text.contains(&was), "{name} no longer runs for {from} s");
    let path = dir.write(
        &format!("{name}.toml"),
        &text.replace(&was, &format!("duration_s = {seconds:.1}")),
    );
    path.to_str().expect("a UTF-8 path").to_string()
}

const FORMATION: &str = include_str!("../../deploy/scenarios/formation.toml");
const CLUSTERS: &str = include_str!("../../deploy/scenarios/clusters.toml");

fn robots(s: &Value) -> u64 {
    ["targets", "leaders", "followers"]
        .iter()
        .map(|k| s["robots"][k].as_u64().expect("a count"))
        .sum()
}

#[test]
fn formation_and_clusters_over_zenoh_write_the_reference_trace() {
    let _one = exclusive();
    let files = Scratch::new("zenoh-scenarios");
    for (name, text, seed, seconds) in [
        ("formation", FORMATION, "1", (40.0, 12.0)),
        ("clusters", CLUSTERS, "2", (60.0, 15.0)),
    ] {
        let scenario = shortened(&files, name, text, seconds);
        let scenario = scenario.as_str();
        let (z, m) = (Scratch::new("zenoh"), Scratch::new("zenoh-mem"));
        let extra = ["--deadline-ms", PATIENT_DEADLINE_MS];
        let sz = run_scenario(scenario, seed, "zenoh", &extra, z.path());
        let sm = run_scenario(scenario, seed, "memory", &[], m.path());
        assert!(
            sm["formation_error"]["settling_time_s"].is_number(),
            "{scenario}: the run ends before the team settles"
        );
        assert_eq!(sz["transport"], "zenoh");
        assert!(
            trace(z.path()) == trace(m.path()),
            "{scenario}: trace.csv over Zenoh differs from the reference"
        );
        for key in ["sent", "delivered", "dropped"] {
            assert_eq!(
                sz["net"][key], sm["net"][key],
                "{scenario}: net.{key} differs"
            );
        }
        assert_eq!(sz["net"]["rejected"]["malformed"], 0);
        let n = robots(&sz);
        assert_eq!(sz["processes"]["spawned"].as_u64(), Some(n + 1));
        assert_eq!(sz["processes"]["exited_clean"].as_u64(), Some(n + 1));
        assert!(processes_mentioning(&run_name(z.path())).is_empty());
    }
}

#[test]
fn a_robot_killed_over_zenoh_is_survived_as_in_the_reference() {
    let _one = exclusive();
    let dir = Scratch::new("zenoh-kill");
    // Settled at 6.4 s, robot 3 killed at 8 s; in the reference the others agree again at
    // 9.0 s and are back in formation at 10.0 s.
    let short = shortened(&dir, "formation", FORMATION, (40.0, 16.0));
    let text = std::fs::read_to_string(&short).unwrap();
    let path = dir.write(
        "formation_fault.toml",
        &format!("{text}\n[[faults]]\nrobot = 3\nt = 8.0\n"),
    );
    let (z, m) = (dir.join("zenoh"), dir.join("memory"));
    let extra = ["--deadline-ms", PATIENT_DEADLINE_MS];
    let path = path.to_str().unwrap();
    let s = run_scenario(path, "1", "zenoh", &extra, &z);
    run_scenario(path, "1", "memory", &[], &m);
    assert_eq!(s["processes"]["killed"], 1);
    let not_clean = &s["processes"]["not_clean"];
    assert_eq!(not_clean.as_array().map(Vec::len), Some(1), "{not_clean}");
    assert_eq!(not_clean[0]["process"], "robot 3");
    assert_eq!(
        not_clean[0]["ending"],
        "signal 9 (SIGKILL): killed for the scenario's fault"
    );
    assert!(
        s["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["kind"] == "reformed"),
        "the survivors never re-formed: {}",
        s["events"]
    );
    // The survivors agree without the dead leader and keep both followers contained.
    let members = s["grape"]["clusters"]["0"].as_array().unwrap();
    assert_eq!(members.len(), 5, "{}", s["grape"]);
    assert!(!members.contains(&Value::from(3)));
    assert_eq!(s["containment"]["followers_inside_hull"], 2);
    assert!(
        trace(&z) == trace(&m),
        "the fault run over Zenoh differs from the reference"
    );
}

#[test]
fn a_robot_that_dies_on_its_own_over_zenoh_is_found_crashed_and_the_run_goes_on() {
    let _one = exclusive();
    let dir = Scratch::new("zenoh-crash");
    let out = dir.join("out");
    let scenario = shortened(&dir, "formation", FORMATION, (40.0, 15.0));
    let mut child = Command::new(binary("corral"))
        .args(["run", &scenario, "--transport", "zenoh", "--no-figures"])
        .args(["--deadline-ms", "500", "--out", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Robot 5's process (`corral-zenoh-agent r5 RUN`), once the run is ticking.
    let pids = || out.join("pids.json");
    let victim = || -> Option<i32> {
        let text = std::fs::read_to_string(pids()).ok()?;
        let v: Value = serde_json::from_str(&text).ok()?;
        (v["state"] == "running").then_some(())?;
        v["robots"]["5"].as_i64().map(|p| p as i32)
    };
    assert!(
        eventually(Duration::from_secs(60), || victim().is_some()),
        "the run never started ticking"
    );
    let pid = victim().unwrap();
    // Over Zenoh a robot is `corral-zenoh-agent` (`corral-agent` links iceoryx2 alone).
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    let program = cmdline.split(|&b| b == 0).next().unwrap_or_default();
    assert!(
        program.ends_with(b"corral-zenoh-agent"),
        "robot 5 runs {}",
        String::from_utf8_lossy(program)
    );
    // SAFETY: signalling a process of our own run.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    let s = summary(&out);
    let crashed: Vec<&Value> = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "crashed")
        .collect();
    assert_eq!(crashed.len(), 1, "{}", s["events"]);
    assert_eq!(crashed[0]["robot"], 5);
    // The other five leaders re-form and the followers stay contained.
    let members = s["grape"]["clusters"]["0"].as_array().unwrap();
    assert_eq!(members.len(), 5, "{}", s["grape"]);
    assert_eq!(s["containment"]["followers_inside_hull"], 2);
    assert!(processes_mentioning(&run_name(&out)).is_empty());
}

#[test]
fn interrupting_a_run_over_zenoh_leaves_no_process() {
    let _one = exclusive();
    let dir = Scratch::new("zenoh-int");
    let mut child = Command::new(binary("corral"))
        .args(["run", "clusters", "--transport", "zenoh", "--out"])
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pids = dir.join("pids.json");
    let running = || {
        std::fs::read_to_string(&pids)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .is_some_and(|v| v["state"] == "running")
    };
    assert!(
        eventually(Duration::from_secs(60), running),
        "the run never started ticking"
    );
    let run = run_name(dir.path());
    assert!(!processes_mentioning(&run).is_empty());
    // Ctrl-C.
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().unwrap();
    assert!(!status.success(), "an interrupted run reports failure");
    assert!(
        eventually(Duration::from_secs(20), || processes_mentioning(&run)
            .is_empty()),
        "left behind: {:?}",
        processes_mentioning(&run)
    );
    // A scenario with a wrong field fails before anything starts.
    let bad = dir.write("bad.toml", "[world]\nnonsense = 1\n");
    let o = corral(&["run", bad.to_str().unwrap(), "--transport", "zenoh"]);
    assert!(!o.status.success());
}

/// Makes, in `dir`, a CA `NAME-ca` and a host certificate `NAME` signed by it with `openssl`,
/// and the TLS configuration `NAME.toml` that presents the certificate and trusts `trust`'s
/// CA. Returns `None` where `openssl` cannot be run.
fn certificate(dir: &Scratch, name: &str, trust: &str) -> Option<std::path::PathBuf> {
    let openssl = |args: &[&str]| {
        Command::new("openssl")
            .args(args)
            .current_dir(dir.path())
            .output()
            .ok()
            .filter(|o| o.status.success())
    };
    let ca = format!("{name}-ca");
    let subject = |cn: &str| format!("/CN={cn}");
    openssl(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "1",
        "-subj",
        &subject(&ca),
        "-keyout",
        &format!("{ca}.key"),
        "-out",
        &format!("{ca}.pem"),
    ])?;
    openssl(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        &subject(name),
        "-keyout",
        &format!("{name}.key"),
        "-out",
        &format!("{name}.csr"),
    ])?;
    dir.write(
        "ext.cnf",
        "subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\n",
    );
    openssl(&[
        "x509",
        "-req",
        "-days",
        "1",
        "-in",
        &format!("{name}.csr"),
        "-CA",
        &format!("{ca}.pem"),
        "-CAkey",
        &format!("{ca}.key"),
        "-CAcreateserial",
        "-extfile",
        "ext.cnf",
        "-out",
        &format!("{name}.pem"),
    ])?;
    Some(dir.write(
        &format!("{name}.toml"),
        &format!(
            "ca = \"{trust}-ca.pem\"\ncertificate = \"{name}.pem\"\nprivate_key = \"{name}.key\"\n"
        ),
    ))
}

#[test]
fn a_peer_without_the_fleets_certificate_is_refused_and_the_run_goes_on() {
    let _one = exclusive();
    let dir = Scratch::new("zenoh-tls");
    let (Some(fleet), Some(stranger)) = (
        certificate(&dir, "fleet", "fleet"),
        certificate(&dir, "stranger", "fleet"),
    ) else {
        eprintln!("skipped: openssl cannot make certificates here");
        return;
    };
    // A short formation whose robot 8 joins from "another host": the world waits for it, and
    // meanwhile strangers knock.
    let scenario = shortened(&dir, "short", FORMATION, (40.0, 0.3));
    let scenario = scenario.as_str();
    // QUIC runs over UDP: a free UDP port.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .unwrap()
        .port();
    let endpoint = format!("quic/127.0.0.1:{port}");
    let out = dir.join("out");
    let mut world = Command::new(binary("corral"))
        .args([
            "run",
            scenario,
            "--transport",
            "zenoh",
            "--no-figures",
            "--remote",
            "8",
        ])
        .args(["--listen", &endpoint, "--deadline-ms", PATIENT_DEADLINE_MS])
        .arg("--tls-config")
        .arg(&fleet)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let node = |tls: Option<&Path>, endpoint: &str| {
        let mut cmd = Command::new(binary("corral"));
        cmd.args(["node", scenario, "--connect", endpoint, "--robots", "8"])
            .args(["--join-timeout-s", "2"]);
        if let Some(tls) = tls {
            cmd.arg("--tls-config").arg(tls);
        }
        cmd.output().unwrap()
    };
    // A certificate the fleet's CA did not sign, and no TLS at all: neither session opens.
    let plain = format!("tcp/127.0.0.1:{port}");
    for (who, o) in [
        ("a stranger's certificate", node(Some(&stranger), &endpoint)),
        ("plain TCP", node(None, &plain)),
    ] {
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{who} joined the run");
        assert!(err.contains("cannot reach the world"), "{who}: {err}");
    }
    // The fleet's own host joins, and the run completes.
    let joined = node(Some(&fleet), &endpoint);
    assert!(
        joined.status.success(),
        "{}",
        String::from_utf8_lossy(&joined.stderr)
    );
    let status = world.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(world.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    let s = summary(&out);
    assert_eq!(s["ticks"], 30);
    assert_eq!(s["processes"]["spawned"], 9, "world and robots 0..7");
    assert_eq!(s["processes"]["exited_clean"], 9, "{}", s["processes"]);
    let crashed = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "crashed");
    assert_eq!(crashed.count(), 0, "{}", s["events"]);
}
