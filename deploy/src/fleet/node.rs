//! `corral node SCENARIO --connect ENDPOINT --robots IDS`: this host's robots of a run whose world
//! runs on another host (`corral run … --transport zenoh --listen ENDPOINT --remote IDS`).
//!
//! The node asks the world which run it serves and checks the world's manifest against its own
//! plan of the scenario (same scenario, same seed, and the robots are ones the world waits
//! for), then starts one agent process per robot, each a Zenoh peer, and ends when they all
//! have: at the run's end, or when the world is gone (the agents notice its token vanish).
//! Ctrl-C (or SIGTERM) kills this host's robots, which the run then counts as crashed.

use std::collections::BTreeSet;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use broker_free_net::zenoh::clock::find_run;
use broker_free_net::zenoh::session::{self, Endpoint, SessionOptions};
use corral_agent::process::robot_arg;
use corral_agent::process::zenoh::ZENOH_VAR;

use super::ids::{self, format_ids};
use super::manifest::Manifest;
use super::{any_port, check_endpoint, tls};
use crate::processes::{on_interrupt_signals, sibling, spawn};
use crate::scenario::plan_run;

/// `corral node`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct NodeArgs {
    /// Scenario file or built-in name: the world's (the node refuses another).
    pub scenario: String,
    /// The world's endpoint: what its `corral run` was given as --listen.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Endpoint,
    /// The robots to run on this host, e.g. 3,5,7..9: robots the world's --remote names.
    #[arg(long, value_name = "IDS", value_parser = ids::parse_ids)]
    pub robots: BTreeSet<u32>,
    /// Seed (default: the scenario's `run.seed`): the world's.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Where this host's robots listen for their peers (default: this host's address towards
    /// the world, on free ports).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<Endpoint>,
    /// Mutual TLS with the certificates FILE names (the world must use the same CA).
    #[arg(long, value_name = "FILE")]
    pub tls_config: Option<PathBuf>,
    /// How long to wait for the world to answer (s): a node may start before its world.
    #[arg(long, default_value_t = 120.0, value_name = "S", value_parser = super::positive_seconds)]
    pub join_timeout_s: f64,
}

/// The process group of this host's robots, for the signal handler (0: none yet).
static ROBOTS_GROUP: AtomicI32 = AtomicI32::new(0);

/// SIGINT or SIGTERM: kill this host's robots and exit.
extern "C" fn on_interrupt(signal: libc::c_int) {
    let group = ROBOTS_GROUP.load(Ordering::SeqCst);
    // SAFETY: kill and _exit are async-signal-safe.
    unsafe {
        if group > 0 {
            libc::kill(-group, libc::SIGKILL);
        }
        libc::_exit(128 + signal);
    }
}

/// Runs `corral node`: returns once every robot it started has ended; fails if one did not end
/// cleanly.
pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    let plan = plan_run(&args.scenario, args.seed)?;
    ids::check_in_run(&args.robots, plan.agents.len()).map_err(anyhow::Error::msg)?;
    let tls = args.tls_config.as_deref().map(tls::load).transpose()?;
    check_endpoint(&args.connect, &tls)?;
    let listen = match &args.listen {
        Some(endpoint) => {
            check_endpoint(endpoint, &tls)?;
            any_port(endpoint)?
        }
        None => towards(&args.connect)?,
    };
    let robots = SessionOptions {
        listen: vec![listen],
        connect: vec![args.connect.clone()],
        tls,
    };
    let patience = Duration::from_secs_f64(args.join_timeout_s);
    let (run, manifest) = ask_world(&robots, patience)?;
    manifest.check(&plan)?;
    if let Some(id) = args.robots.iter().find(|id| !manifest.remote.contains(id)) {
        bail!(
            "robot {id} is not one the world waits for: its --remote is {}",
            format_ids(&manifest.remote)
        );
    }
    on_interrupt_signals(on_interrupt);
    let agent_bin = sibling("corral-zenoh-agent")?;
    let session = serde_json::to_string(&robots)?;
    let mut children = Vec::new();
    for &id in &args.robots {
        let config = &plan.agents[id as usize];
        let mut cmd = Command::new(&agent_bin);
        cmd.arg(robot_arg(id))
            .arg(&run)
            .env(ZENOH_VAR, &session)
            .stdin(Stdio::piped())
            .stdout(Stdio::null());
        let group = ROBOTS_GROUP.load(Ordering::SeqCst);
        let (mut child, pid) = spawn(cmd, group, libc::SIGKILL, None)?;
        if group == 0 {
            ROBOTS_GROUP.store(pid, Ordering::SeqCst);
        }
        if let Some(mut stdin) = child.stdin.take() {
            // A robot that exits before reading its configuration shows up when it is reaped.
            let _ = stdin.write_all(&serde_json::to_vec(config)?);
        }
        children.push((id, child));
    }
    eprintln!(
        "corral node: robots {} of run {run} ({} seed {}) started",
        format_ids(&args.robots),
        plan.name,
        plan.seed
    );
    let mut failed = Vec::new();
    for (id, mut child) in children {
        let status = child.wait().context("waiting for a robot")?;
        if !status.success() {
            failed.push(format!("robot {id}: {status}"));
        }
    }
    ROBOTS_GROUP.store(0, Ordering::SeqCst);
    if !failed.is_empty() {
        bail!("not every robot ended cleanly: {}", failed.join("; "));
    }
    eprintln!("corral node: run {run} is over");
    Ok(())
}

/// The run the world at `robots.connect` serves and its manifest, asked over a session of its
/// own (no listener) until the world answers or `patience` passed.
fn ask_world(robots: &SessionOptions, patience: Duration) -> anyhow::Result<(String, Manifest)> {
    let started = Instant::now();
    let asking = SessionOptions {
        listen: Vec::new(),
        ..robots.clone()
    };
    let world = &robots.connect[0];
    let session = loop {
        match session::open(&asking) {
            Ok(session) => break session,
            Err(e) if started.elapsed() >= patience => {
                bail!("cannot reach the world at {world}: {e}")
            }
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    };
    let found = find_run(&session, patience.saturating_sub(started.elapsed()));
    session::close(&session);
    let (run, manifest) = found.with_context(|| format!("asking the world at {world}"))?;
    let manifest = serde_json::from_slice(&manifest)
        .with_context(|| format!("the manifest of run {run} at {world}"))?;
    Ok((run, manifest))
}

/// A listening endpoint on this host's address towards `world` (the source address the kernel
/// picks for it; no packet is sent), on a free port.
fn towards(world: &str) -> anyhow::Result<Endpoint> {
    let (proto, address) = world
        .split_once('/')
        .with_context(|| format!("{world:?} is not an endpoint"))?;
    let target: std::net::SocketAddr = address
        .parse()
        .with_context(|| format!("{world:?}: expected an IP address and a port"))?;
    let probe = std::net::UdpSocket::bind(if target.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    })
    .and_then(|s| s.connect(target).map(|()| s))
    .and_then(|s| s.local_addr())
    .with_context(|| format!("finding this host's address towards {world}"))?;
    Ok(match probe.ip() {
        std::net::IpAddr::V4(ip) => format!("{proto}/{ip}:0"),
        std::net::IpAddr::V6(ip) => format!("{proto}/[{ip}]:0"),
    })
}
