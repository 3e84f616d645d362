//! `corral bench`: how fast the runtime steps robots and how fast GRAPE converges, as a table
//! and as `bench.json` (a list of [`BenchRow`]s, one kind of measurement per function).
//!
//! | kind | what is timed |
//! | --- | --- |
//! | `reference` | the tick loop of the in-process reference (world + every agent over the in-memory transport) |
//! | `grape` | Algorithm 1 in synchronous rounds ([`run_synchronous`]) until agreement |
//! | `processes` | the lockstep run through one process per robot ([`run_through_processes`]) |
//! | `idle` | the same run with every robot's process answering a zero control (`corral-idle-agent`): the run's skeleton |
//! | `barrier` | the bare iceoryx2 lockstep barrier ([`barrier_world`]): events one by one, with one process per peer |
//! | `floor` | the broadcast wake-up alone ([`floor_world`]): one futex wake per tick, with one process per peer and no work |
//! | `realtime` | the `processes` team on the realtime clock: whether the robots' answers keep up with ticks of dt of wall time |
//!
//! The `processes` sizes also get `reference`, `idle`, `barrier` and `floor` rows of the same
//! scenario and tick count; the `processes` rows carry their per-tick cost relative to the
//! barrier, the floor and the reference, the `idle` rows theirs relative to the barrier and the
//! floor, the `barrier` rows theirs relative to the floor.

use std::os::fd::{AsFd, BorrowedFd};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::Context;
use broker_free_net::broadcast::{ClockSegment, create_segment};
use broker_free_net::floor::floor_world;
use broker_free_net::graph::GraphSpec;
use broker_free_net::iceoryx::RunNamespace;
use broker_free_net::iceoryx::barrier::barrier_world;
use broker_free_net::message::Role;
use broker_free_net::net_config::NetConfig;
use broker_free_net::seeded::{Purpose, unit};
use corral_agent::config::AgentSection;
use corral_agent::formation::FormationShape;
use corral_agent::grape::{ClusteringProblem, LeaderWeights, UtilityModel, run_synchronous};
use corral_agent::target_motion::TargetBehaviour;
use corral_world::config::{Arena, WorldConfig};
use corral_world::pacing::RealtimeTiming;
use corral_world::plan::Clock;
use corral_world::simulation::Simulation;
use serde::Serialize;

use crate::grape_cmd::default_max_rounds;
use crate::input_error::InputError;
use crate::processes::{AgentOverride, Intruders, ProcessOptions, sibling, spawn, unique_run_name};
use crate::reference::InProcessTeam;
use crate::run::run_through_processes;
use crate::scenario::{MissionSection, RunPlan, RunSection, Scenario, SpawnEntry, TargetEntry};

/// `corral bench`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Fewer ticks per size and smaller GRAPE instances (a smoke run).
    #[arg(long)]
    pub quick: bool,
    /// Directory to write bench.json into.
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// Which kinds of rows to measure (`processes` also measures its `reference`, `idle`,
    /// `barrier` and `floor` rows of the same sizes).
    #[arg(long, value_delimiter = ',', default_values_t = BenchKind::ALL)]
    pub kinds: Vec<BenchKind>,
    /// Team sizes of the `processes` and `realtime` rows, instead of 10, 50, 100, 200 and 500
    /// (the first two with `--quick`): 4 (a target and three leaders) to 2,000 robots.
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u64).range(4..=2_000))]
    pub sizes: Option<Vec<u64>>,
    /// Ticks of every `processes` row and of its `reference`, `idle`, `barrier` and `floor` rows, instead
    /// of about 200,000 robot-ticks per size (20,000 with `--quick`), and of every `realtime`
    /// row, instead of 1,000 (200 with `--quick`): 1 to 10,000,000.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub ticks: Option<u64>,
}

/// A group of rows of `corral bench`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchKind {
    /// Lockstep runs through processes beside the in-process reference, idle agents, the bare
    /// barrier and the floor.
    Processes,
    /// The in-process reference alone, up to 10,000 robots.
    Reference,
    /// GRAPE clustering alone.
    Grape,
    /// The `processes` team on the realtime clock: the share of answers that keep up.
    Realtime,
}

impl BenchKind {
    const ALL: [BenchKind; 4] = [
        BenchKind::Processes,
        BenchKind::Realtime,
        BenchKind::Reference,
        BenchKind::Grape,
    ];
}

/// The name on the command line (clap's, so that it is spelled in one place).
impl std::fmt::Display for BenchKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match clap::ValueEnum::to_possible_value(self) {
            Some(value) => f.write_str(value.get_name()),
            None => Ok(()),
        }
    }
}

/// One measurement. Fields that do not apply to a kind are left out of the JSON.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BenchRow {
    /// What was measured: `reference`, `grape`, ….
    pub kind: String,
    /// Robots in the run (targets, leaders and followers); for `grape`, leaders.
    pub n: usize,
    /// World ticks per second of wall time; for `grape`, synchronous rounds per second.
    pub ticks_per_s: Option<f64>,
    /// `n` × `ticks_per_s`: robot controller steps (for `grape`, leader rounds) per second.
    pub robot_steps_per_s: Option<f64>,
    /// Simulated seconds per wall second: `ticks_per_s` × dt.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub real_time_factor: Option<f64>,
    /// Wall time of the timed loop (s), set-up excluded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    /// Ticks run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks: Option<u64>,
    /// GRAPE rounds until agreement (or the round limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rounds: Option<usize>,
    /// Leaders among the `n` robots.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leaders: Option<usize>,
    /// Targets.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub targets: Option<usize>,
    /// Peak resident set of the largest agent process (KiB).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agent_peak_rss_kib: Option<u64>,
    /// Peak resident set of the world process (KiB).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world_peak_rss_kib: Option<u64>,
    /// The memory the run took: the proportional sets of the world and every agent process as
    /// they ended, summed (KiB); shared pages count once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_pss_kib: Option<u64>,
    /// Set-up before the first tick (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub startup_s: Option<f64>,
    /// Tear-down after the last tick (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shutdown_s: Option<f64>,
    /// Wall time per tick of this row over that of the `barrier` row of the same `n`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_barrier: Option<f64>,
    /// Wall time per tick of this row over that of the `floor` row of the same `n`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_floor: Option<f64>,
    /// Wall time per tick of this row over that of the `reference` row of the same `n` and ticks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_reference: Option<f64>,
    /// A `realtime` row's record of how closely the run kept to the wall clock.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeTiming>,
}

/// The sizes of the `reference` benchmark: (robots, ticks, ticks with `--quick`), the ticks
/// sized to take one to three seconds on a shared two-core machine. `--quick` skips 10,000
/// robots, whose set-up alone takes tens of seconds and several GiB.
const REFERENCE_SIZES: [(usize, u64, Option<u64>); 4] = [
    (10, 150_000, Some(15_000)),
    (100, 5_000, Some(500)),
    (1_000, 200, Some(20)),
    (10_000, 4, None),
];

/// Robots per square metre of arena in the `reference` benchmark (one per 4 m²), so every robot
/// has about the same number of others within its avoidance and sensing ranges at every N.
const DENSITY: f64 = 0.25;

/// The `reference` benchmark's team for `n` robots: about n/100 targets (at least one) on a
/// grid, about 20% leaders (at least 3) and the rest followers, placed uniformly at random in a
/// square arena of n / `DENSITY` m², for `ticks` ticks of dt = 0.01 s with avoidance on.
///
/// The leaders' graph is the Harary graph H_{2,L} (a ring): connected, as GRAPE needs, with
/// two neighbours per leader at every N, so a leader's messaging cost does not grow with N. A
/// 5 m disk graph at this density would give about 4 neighbours on average, too few for the
/// graph to be connected, and costs every leader a range query per tick. Formations are
/// polygons of radius 5 m (about 20 leaders per target at every N). The heartbeat timeout is
/// 30 s, longer than any benchmark run, so no leader is declared gone by the gossip of Remark 7
/// (on a ring of L leaders it spans L/2 hops).
pub fn reference_scenario(n: usize, ticks: u64) -> Result<Scenario, InputError> {
    let targets = (n / 100).max(1);
    let leaders = (n / 5).max(3);
    let followers = n
        .checked_sub(targets + leaders)
        .ok_or(InputError::Invalid {
            file: "bench".into(),
            field: "n".into(),
            message: format!("{n} robots are fewer than {targets} targets and {leaders} leaders"),
        })?;
    let half = 0.5 * (n as f64 / DENSITY).sqrt();
    let columns = (targets as f64).sqrt().ceil() as usize;
    let spacing = 2.0 * half / columns as f64;
    let world = WorldConfig {
        arena: Arena {
            min: [-half; 2],
            max: [half; 2],
        },
        ..WorldConfig::default()
    };
    let agent = AgentSection {
        formation: FormationShape::Polygon {
            radius: 5.0,
            phase: 0.0,
            rotation_rate: 0.0,
            radius_rate: 0.0,
        },
        heartbeat_timeout_s: 30.0,
        ..AgentSection::default()
    };
    let cell = |i: usize| -half + spacing * (i as f64 + 0.5);
    let spawn = |role, count| SpawnEntry {
        role,
        count,
        min: [-half; 2],
        max: [half; 2],
    };
    let scenario = Scenario {
        run: RunSection {
            duration_s: ticks as f64 * world.dt,
            seed: 1,
            formation_tolerance: 0.05,
            hull_margin: 0.02,
            trace_every: 100,
            start_jitter: 0.0,
        },
        world,
        net: NetConfig {
            graph: GraphSpec::Harary { k: 2 },
            ..NetConfig::default()
        },
        agent,
        targets: (0..targets)
            .map(|t| TargetEntry {
                position: [cell(t % columns), cell(t / columns)],
                importance: 100.0,
                behaviour: TargetBehaviour::Static {},
                formation: None,
                physical: false,
                depart_s: 0.0,
            })
            .collect(),
        leaders: Vec::new(),
        followers: Vec::new(),
        spawn: vec![
            spawn(Role::Leader, leaders),
            spawn(Role::Follower, followers),
        ],
        faults: Vec::new(),
        mission: MissionSection::default(),
        joins: Vec::new(),
        restarts: Vec::new(),
    };
    scenario.validate("bench")?;
    Ok(scenario)
}

/// Runs the in-process reference with `n` robots for `ticks` ticks, the trace going to
/// [`std::io::sink`], and times the tick loop alone.
pub fn reference_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let started = Instant::now();
    let scenario = reference_scenario(n, ticks)?;
    let plan = RunPlan::new(format!("bench-{n}"), scenario, 1);
    let world = &plan.scenario.world;
    let mut sim = Simulation::new(
        world,
        world.validate()?,
        &plan.bodies,
        std::io::sink(),
        plan.scenario.run.trace_every,
    )?;
    let mut team = InProcessTeam::new(&plan)?;
    let startup_s = started.elapsed().as_secs_f64();
    let started = Instant::now();
    for _ in 0..plan.ticks {
        sim.step(&mut team)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let started = Instant::now();
    drop(team);
    sim.finish()?;
    let shutdown_s = started.elapsed().as_secs_f64();
    let ticks_per_s = plan.ticks as f64 / wall_s;
    Ok(BenchRow {
        kind: "reference".into(),
        n,
        ticks_per_s: Some(ticks_per_s),
        robot_steps_per_s: Some(n as f64 * ticks_per_s),
        real_time_factor: Some(ticks_per_s * world.dt),
        wall_s: Some(wall_s),
        ticks: Some(plan.ticks),
        leaders: Some(plan.team.leaders),
        targets: Some(plan.team.targets.len()),
        startup_s: Some(startup_s),
        shutdown_s: Some(shutdown_s),
        ..BenchRow::default()
    })
}

/// The `reference` rows: every size of `REFERENCE_SIZES`, with its quick tick count if `quick`.
pub fn reference_rows(quick: bool) -> anyhow::Result<Vec<BenchRow>> {
    REFERENCE_SIZES
        .iter()
        .filter_map(|&(n, ticks, quick_ticks)| {
            let ticks = if quick { quick_ticks? } else { ticks };
            Some(
                reference_row(n, ticks).with_context(|| format!("reference benchmark, {n} robots")),
            )
        })
        .collect()
}

/// The sizes of the `processes` and `barrier` benchmarks (the first two with `--quick`).
const PROCESS_SIZES: [usize; 5] = [10, 50, 100, 200, 500];

/// Ticks of a `processes` or `barrier` run of `n` robots: a lockstep tick through processes
/// costs about 10 µs of wall time per robot on two shared cores, so 200,000 robot-ticks take
/// about two seconds (a tenth of that with `quick`).
fn process_ticks(n: usize, quick: bool) -> u64 {
    let (floor, robot_ticks) = if quick { (100, 20_000) } else { (200, 200_000) };
    (robot_ticks / n.max(1) as u64).max(floor)
}

/// Runs [`reference_scenario`] of `n` robots for `ticks` ticks through processes (lockstep,
/// 5 s deadline), its outputs in `out`, of which only summary.json is kept.
pub fn processes_row(n: usize, ticks: u64, out: &Path) -> anyhow::Result<BenchRow> {
    process_run_row(
        "processes",
        n,
        ticks,
        out,
        &Intruders::default(),
        Clock::Lockstep,
    )
}

/// Runs [`reference_scenario`] of `n` robots for `ticks` ticks through processes on the
/// realtime clock: the world ticks every dt of wall time whether or not the robots have
/// answered, and the row's [`RealtimeTiming`] says how many answers kept up.
pub fn realtime_row(n: usize, ticks: u64, out: &Path) -> anyhow::Result<BenchRow> {
    process_run_row(
        "realtime",
        n,
        ticks,
        out,
        &Intruders::default(),
        Clock::Realtime,
    )
}

/// Like [`processes_row`], with every robot's process replaced by `corral-idle-agent`, which
/// answers each tick with a zero control: the run's skeleton (world, localization, recording,
/// replies) without what the robots hear and compute.
pub fn idle_row(n: usize, ticks: u64, out: &Path) -> anyhow::Result<BenchRow> {
    let program = sibling("corral-idle-agent")?;
    let intruders = Intruders {
        overrides: (0..n as u32)
            .map(|robot| AgentOverride {
                robot,
                program: program.clone(),
            })
            .collect(),
        extra: Vec::new(),
    };
    process_run_row("idle", n, ticks, out, &intruders, Clock::Lockstep)
}

/// A row of kind `kind` timing a run of [`reference_scenario`] through processes on `clock`
/// (lockstep with a 5 s deadline).
fn process_run_row(
    kind: &str,
    n: usize,
    ticks: u64,
    out: &Path,
    intruders: &Intruders,
    clock: Clock,
) -> anyhow::Result<BenchRow> {
    let plan = RunPlan::new(format!("bench-{n}"), reference_scenario(n, ticks)?, 1);
    let options = ProcessOptions {
        clock,
        deadline_ms: 5000,
    };
    let summary = run_through_processes(&plan, out, options, intruders)?;
    for bulky in ["trace.csv", "run.mcap"] {
        match std::fs::remove_file(out.join(bulky)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| format!("removing {bulky} in {}", out.display()));
            }
            _ => {}
        }
    }
    let ticks_per_s = summary.ticks as f64 / summary.wall_time_s;
    let runtime = summary.runtime.as_ref();
    Ok(BenchRow {
        kind: kind.into(),
        n,
        ticks_per_s: Some(ticks_per_s),
        robot_steps_per_s: Some(n as f64 * ticks_per_s),
        real_time_factor: Some(ticks_per_s * summary.dt),
        wall_s: Some(summary.wall_time_s),
        ticks: Some(summary.ticks),
        leaders: Some(plan.team.leaders),
        targets: Some(plan.team.targets.len()),
        agent_peak_rss_kib: runtime.and_then(|r| r.agent_peak_rss_kib.iter().copied().max()),
        world_peak_rss_kib: runtime.map(|r| r.world_peak_rss_kib),
        run_pss_kib: runtime.and_then(|r| {
            let agents: Option<u64> = r.agent_pss_kib.iter().copied().sum();
            Some(agents? + r.world_pss_kib?)
        }),
        startup_s: runtime.map(|r| r.startup_s),
        shutdown_s: runtime.map(|r| r.shutdown_s),
        realtime: summary.realtime,
        ..BenchRow::default()
    })
}

/// The peer processes of a barrier or floor run, in one process group; killed if still running
/// when dropped.
struct BenchPeers {
    children: Vec<std::process::Child>,
    group: i32,
}

impl BenchPeers {
    /// Starts `n` peers, peer `id` with the arguments `args(id)` (`barrier-peer …` or
    /// `floor-peer …`) and the run's `clock` segment if it has one, before this process touches
    /// the run's iceoryx2 files. The peers run this very binary (`/proc/self/exe`), even if its
    /// file was replaced by a rebuild since it started.
    fn start(
        n: usize,
        args: impl Fn(usize) -> Vec<String>,
        clock: Option<BorrowedFd<'_>>,
    ) -> anyhow::Result<Self> {
        let exe = Path::new("/proc/self/exe");
        let mut peers = BenchPeers {
            children: Vec::with_capacity(n),
            group: 0,
        };
        for id in 0..n {
            let mut cmd = Command::new(exe);
            cmd.args(args(id))
                .stdin(Stdio::null())
                .stdout(Stdio::null());
            let (child, pid) = spawn(cmd, peers.group, libc::SIGKILL, clock)?;
            if peers.group == 0 {
                peers.group = pid;
            }
            peers.children.push(child);
        }
        Ok(peers)
    }

    /// Waits for every peer to exit (they do at the world's last tick); fails if one failed.
    fn join(mut self) -> anyhow::Result<()> {
        let mut failed = 0;
        for mut child in std::mem::take(&mut self.children) {
            if !child.wait().context("waiting for a bench peer")?.success() {
                failed += 1;
            }
        }
        anyhow::ensure!(failed == 0, "{failed} bench peers failed");
        Ok(())
    }

    /// Ends the run of the world's `outcome`: on success waits for every peer, on failure kills
    /// them; returns the first failure.
    fn end<T>(self, outcome: anyhow::Result<T>) -> anyhow::Result<T> {
        match outcome {
            Ok(stats) => self.join().map(|()| stats),
            Err(e) => {
                drop(self);
                Err(e)
            }
        }
    }
}

impl Drop for BenchPeers {
    fn drop(&mut self) {
        if self.group > 0 && !self.children.is_empty() {
            // SAFETY: signalling our own children's process group.
            unsafe { libc::kill(-self.group, libc::SIGKILL) };
        }
        for child in &mut self.children {
            let _ = child.wait();
        }
    }
}

/// Runs the bare iceoryx2 barrier with `n` peer processes for `ticks` ticks, then removes the
/// run's shared memory.
pub fn barrier_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let run = unique_run_name();
    let args = |id: usize| {
        let args = ["barrier-peer", &run, &id.to_string(), &n.to_string()];
        args.map(String::from).to_vec()
    };
    let peers = BenchPeers::start(n, args, None)?;
    let ns = RunNamespace::new(&run)?;
    let stats = peers.end(barrier_world(&ns, n, ticks).map_err(anyhow::Error::from));
    ns.remove_leftovers()
        .context("removing the barrier's shared memory")?;
    let stats = stats?;
    Ok(bare_row(
        "barrier",
        n,
        ticks,
        stats.ticks_per_s,
        stats.startup_s,
    ))
}

/// Runs the broadcast wake-up alone ([`floor_world`]) with `n` peer processes for `ticks`
/// ticks: the floor of a lockstep tick through processes on this machine.
pub fn floor_row(n: usize, ticks: u64) -> anyhow::Result<BenchRow> {
    let clock = create_segment(&unique_run_name(), n).context("creating the floor's clock")?;
    let args = |_| {
        ["floor-peer", &n.to_string(), &ticks.to_string()]
            .map(String::from)
            .to_vec()
    };
    let peers = BenchPeers::start(n, args, Some(clock.as_fd()))?;
    let world = ClockSegment::map(clock.as_fd(), n)?;
    let stats = peers.end(floor_world(&world, n, ticks).map_err(anyhow::Error::from))?;
    Ok(bare_row(
        "floor",
        n,
        ticks,
        stats.ticks_per_s,
        stats.startup_s,
    ))
}

/// The row of a bare lockstep (`barrier` or `floor`) of `n` peers that ran `ticks` ticks.
fn bare_row(kind: &str, n: usize, ticks: u64, ticks_per_s: f64, startup_s: f64) -> BenchRow {
    BenchRow {
        kind: kind.into(),
        n,
        ticks_per_s: Some(ticks_per_s),
        robot_steps_per_s: Some(n as f64 * ticks_per_s),
        wall_s: Some(ticks as f64 / ticks_per_s),
        ticks: Some(ticks),
        startup_s: Some(startup_s),
        ..BenchRow::default()
    }
}

/// Wall time per tick of `row` over that of `base`: `base`'s ticks/s over `row`'s.
fn per_tick_ratio(row: &BenchRow, base: &BenchRow) -> Option<f64> {
    Some(base.ticks_per_s? / row.ticks_per_s?)
}

/// For every size of `sizes` (by default `PROCESS_SIZES`, the first two with `quick`): a
/// `reference`, a `processes`, an `idle`, a `barrier` and a `floor` row of the same tick count
/// (`ticks`, or [`process_ticks`] of the size), the `processes` row with its ratios to the
/// reference, the barrier and the floor, the `idle` and `barrier` rows with theirs to the floor
/// (and the `idle` row to the barrier). Process runs write into `out`/processes-`n` and `out`/idle-`n`.
pub fn process_rows(
    quick: bool,
    sizes: Option<&[u64]>,
    ticks: Option<u64>,
    out: &Path,
) -> anyhow::Result<Vec<BenchRow>> {
    let sizes = process_sizes(quick, sizes);
    let mut rows = Vec::with_capacity(5 * sizes.len());
    for n in sizes {
        let ticks = ticks.unwrap_or_else(|| process_ticks(n, quick));
        let reference =
            reference_row(n, ticks).with_context(|| format!("reference benchmark, {n} robots"))?;
        let mut processes = processes_row(n, ticks, &out.join(format!("processes-{n}")))
            .with_context(|| format!("process benchmark, {n} robots"))?;
        let mut idle = idle_row(n, ticks, &out.join(format!("idle-{n}")))
            .with_context(|| format!("idle-agent benchmark, {n} robots"))?;
        let mut barrier =
            barrier_row(n, ticks).with_context(|| format!("barrier benchmark, {n} robots"))?;
        let floor = floor_row(n, ticks).with_context(|| format!("floor benchmark, {n} robots"))?;
        for row in [&mut processes, &mut idle] {
            row.vs_barrier = per_tick_ratio(row, &barrier);
            row.vs_floor = per_tick_ratio(row, &floor);
        }
        processes.vs_reference = per_tick_ratio(&processes, &reference);
        barrier.vs_floor = per_tick_ratio(&barrier, &floor);
        rows.extend([reference, processes, idle, barrier, floor]);
    }
    Ok(rows)
}

/// The team sizes of the rows through processes: `sizes`, or `PROCESS_SIZES` (the first two
/// with `quick`).
fn process_sizes(quick: bool, sizes: Option<&[u64]>) -> Vec<usize> {
    match sizes {
        Some(sizes) => sizes.iter().map(|&n| n as usize).collect(),
        None if quick => PROCESS_SIZES[..2].to_vec(),
        None => PROCESS_SIZES.to_vec(),
    }
}

/// Ticks of a `realtime` row without `--ticks`: 10 s of wall time at dt = 10 ms (2 s with
/// `quick`), whatever the size, since the realtime clock takes dt per tick at every N.
fn realtime_ticks(quick: bool) -> u64 {
    if quick { 200 } else { 1_000 }
}

/// A `realtime` row for every size of the process rows (see [`process_sizes`]), each of `ticks`
/// ticks or [`realtime_ticks`]; runs write into `out`/realtime-`n`.
pub fn realtime_rows(
    quick: bool,
    sizes: Option<&[u64]>,
    ticks: Option<u64>,
    out: &Path,
) -> anyhow::Result<Vec<BenchRow>> {
    let ticks = ticks.unwrap_or_else(|| realtime_ticks(quick));
    process_sizes(quick, sizes)
        .into_iter()
        .map(|n| {
            realtime_row(n, ticks, &out.join(format!("realtime-{n}")))
                .with_context(|| format!("realtime benchmark, {n} robots"))
        })
        .collect()
}

/// A GRAPE instance after the recipe of the original demo, scaled to `n` leaders and `m`
/// targets: leaders uniform in a square of side 600 m · √(n/320), targets uniform in one of side
/// 1000 m · √(n/320), importances r_k uniform in [r̄, 2r̄] with r̄ = 1000 n/m, eq. (3) with
/// w_r = w_d = 1. Draws are a pure function of (seed, n, m).
fn grape_instance(n: usize, m: usize, seed: u64) -> ClusteringProblem {
    let scale = (n as f64 / 320.0).sqrt();
    let draw = |what: u64, i: usize, axis: u64| {
        unit(&[
            seed,
            Purpose::Placement.key(),
            n as u64,
            m as u64,
            what,
            i as u64,
            axis,
        ])
    };
    let point = |what, i, half: f64| [0, 1].map(|axis| half * (2.0 * draw(what, i, axis) - 1.0));
    let mean = 1000.0 * n as f64 / m as f64;
    ClusteringProblem {
        leaders: (0..n).map(|i| point(0, i, 300.0 * scale)).collect(),
        targets: (0..m).map(|k| point(1, k, 500.0 * scale)).collect(),
        importance: (0..m).map(|k| mean * (1.0 + draw(2, k, 0))).collect(),
        utility: UtilityModel::eq3_uniform(n, LeaderWeights::UNIT),
    }
}

/// The disk graph of `points` with the smallest radius of the sequence r₀ · 1.1^j that makes
/// it connected, r₀ giving a mean degree of ln n (the connectivity threshold of a random
/// geometric graph, ignoring the border). One neighbour list per point.
fn connected_geometric_graph(points: &[[f64; 2]], area: f64) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut radius = (area * (n as f64).ln().max(1.0) / (std::f64::consts::PI * n as f64)).sqrt();
    loop {
        let r2 = radius * radius;
        let graph: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                let p = points[i];
                (0..n)
                    .filter(|&j| {
                        let q = points[j];
                        j != i && (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) <= r2
                    })
                    .collect()
            })
            .collect();
        if is_connected(&graph) {
            return graph;
        }
        radius *= 1.1;
    }
}

/// Whether every node is reachable from node 0.
fn is_connected(graph: &[Vec<usize>]) -> bool {
    let mut reached = vec![false; graph.len()];
    let mut stack = vec![0];
    let mut count = 0;
    while let Some(i) = stack.pop() {
        if i < graph.len() && !std::mem::replace(&mut reached[i], true) {
            count += 1;
            stack.extend(graph[i].iter().copied().filter(|&j| !reached[j]));
        }
    }
    count == graph.len()
}

/// Runs GRAPE on a generated instance of `n` leaders and `m` targets over a connected random
/// geometric graph, and times [`run_synchronous`] alone.
pub fn grape_row(n: usize, m: usize, seed: u64) -> anyhow::Result<BenchRow> {
    let problem = grape_instance(n, m, seed);
    let side = 600.0 * (n as f64 / 320.0).sqrt();
    let graph = connected_geometric_graph(&problem.leaders, side * side);
    let started = Instant::now();
    let outcome = run_synchronous(&problem, &graph, seed, default_max_rounds(n))?;
    let wall_s = started.elapsed().as_secs_f64();
    anyhow::ensure!(
        outcome.agreed,
        "GRAPE on {n} x {m} did not agree in {} rounds",
        outcome.rounds
    );
    let rounds_per_s = outcome.rounds as f64 / wall_s;
    Ok(BenchRow {
        kind: "grape".into(),
        n,
        ticks_per_s: Some(rounds_per_s),
        robot_steps_per_s: Some(n as f64 * rounds_per_s),
        wall_s: Some(wall_s),
        rounds: Some(outcome.rounds),
        leaders: Some(n),
        targets: Some(m),
        ..BenchRow::default()
    })
}

/// The `grape` rows: 320 × 5 (the paper's Fig. 3) and 5,000 × 10, or 1,000 × 10 with `quick`.
/// Rounds grow about linearly with the leaders and each round costs O(n), so 5,000 × 10 takes
/// about two minutes on two shared cores.
pub fn grape_rows(quick: bool) -> anyhow::Result<Vec<BenchRow>> {
    let large = if quick { 1_000 } else { 5_000 };
    [(320, 5), (large, 10)]
        .iter()
        .map(|&(n, m)| grape_row(n, m, 1).with_context(|| format!("GRAPE benchmark, {n} x {m}")))
        .collect()
}

/// A table cell: the value, or `-` where it does not apply.
fn shown(v: Option<impl std::fmt::Display>) -> String {
    v.map_or_else(|| "-".into(), |v| v.to_string())
}

/// A table cell for a float with `digits` decimals.
fn fixed(v: Option<f64>, digits: usize) -> String {
    shown(v.map(|v| format!("{v:.digits$}")))
}

/// The rows as a plain-text table.
pub fn table(rows: &[BenchRow]) -> String {
    let mut out = format!(
        "{:<10} {:>7} {:>7} {:>8} {:>9} {:>12} {:>14} {:>10} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9} {:>9} {:>8}\n",
        "kind",
        "n",
        "ticks",
        "rounds",
        "wall_s",
        "ticks/s",
        "robot-steps/s",
        "x realtime",
        "setup_s",
        "agent_kib",
        "world_kib",
        "pss_mib",
        "x barrier",
        "x floor",
        "x ref",
        "on_time%"
    );
    for r in rows {
        out += &format!(
            "{:<10} {:>7} {:>7} {:>8} {:>9} {:>12} {:>14} {:>10} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9} {:>9} {:>8}\n",
            r.kind,
            r.n,
            shown(r.ticks),
            shown(r.rounds),
            fixed(r.wall_s, 3),
            fixed(r.ticks_per_s, 1),
            shown(r.robot_steps_per_s.map(|v| format!("{v:.3e}"))),
            fixed(r.real_time_factor, 1),
            fixed(r.startup_s, 2),
            shown(r.agent_peak_rss_kib),
            shown(r.world_peak_rss_kib),
            fixed(r.run_pss_kib.map(|kib| kib as f64 / 1024.0), 1),
            fixed(r.vs_barrier, 2),
            fixed(r.vs_floor, 2),
            fixed(r.vs_reference, 2),
            fixed(
                r.realtime
                    .as_ref()
                    .and_then(RealtimeTiming::on_time_share)
                    .map(|share| 100.0 * share),
                1
            ),
        );
    }
    out
}

/// Writes `rows` as `bench.json` into `out`.
fn write_rows(rows: &[BenchRow], out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("bench.json");
    let text = serde_json::to_string_pretty(rows)?;
    std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

/// Runs `corral bench`: every kind's rows, printed as a table and written to `bench.json`.
pub fn run(args: &BenchArgs) -> anyhow::Result<Vec<BenchRow>> {
    // Process rows first: a child's peak RSS from `wait4` counts the pages it was forked with,
    // so they run while this process is still small.
    let wants = |kind| args.kinds.contains(&kind);
    let mut rows = Vec::new();
    let sizes = args.sizes.as_deref();
    if wants(BenchKind::Processes) {
        rows.extend(process_rows(args.quick, sizes, args.ticks, &args.out)?);
    }
    if wants(BenchKind::Realtime) {
        rows.extend(realtime_rows(args.quick, sizes, args.ticks, &args.out)?);
    }
    if wants(BenchKind::Reference) {
        rows.extend(reference_rows(args.quick)?);
    }
    if wants(BenchKind::Grape) {
        rows.extend(grape_rows(args.quick)?);
    }
    print!("{}", table(&rows));
    write_rows(&rows, &args.out)?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_reference_run_gives_positive_finite_rates() {
        let row = reference_row(10, 5).expect("the benchmark scenario is valid");
        assert_eq!((row.n, row.ticks, row.targets), (10, Some(5), Some(1)));
        for v in [
            row.ticks_per_s,
            row.robot_steps_per_s,
            row.real_time_factor,
            row.wall_s,
        ] {
            assert!(v.is_some_and(|v| v.is_finite() && v > 0.0), "{row:?}");
        }
        let json = serde_json::to_value(&row).expect("serializable");
        assert!(json.get("rounds").is_none(), "unset fields are left out");
    }

    #[test]
    fn the_per_tick_ratio_is_the_base_rate_over_the_row_rate() {
        let rate = |ticks_per_s| BenchRow {
            ticks_per_s: Some(ticks_per_s),
            ..BenchRow::default()
        };
        // A row at 100 ticks/s spends 4x the wall time per tick of a base at 400 ticks/s.
        assert_eq!(per_tick_ratio(&rate(100.0), &rate(400.0)), Some(4.0));
        assert_eq!(per_tick_ratio(&BenchRow::default(), &rate(400.0)), None);
    }

    #[test]
    fn kinds_and_sizes_parse_and_impossible_sizes_are_refused() {
        use clap::Parser;
        use clap::error::ErrorKind::{InvalidValue, ValueValidation};
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            bench: BenchArgs,
        }
        let parse = |args: &[&str]| {
            Cli::try_parse_from(std::iter::once("bench").chain(args.iter().copied()))
                .map(|c| c.bench)
        };
        let all = parse(&[]).expect("defaults");
        assert_eq!(all.kinds, BenchKind::ALL);
        assert_eq!((all.sizes, all.ticks), (None, None));
        let some = parse(&[
            "--kinds",
            "processes,grape",
            "--sizes",
            "4,500",
            "--ticks",
            "8000",
        ])
        .expect("valid");
        assert_eq!(some.kinds, [BenchKind::Processes, BenchKind::Grape]);
        assert_eq!(some.sizes, Some(vec![4, 500]));
        assert_eq!(some.ticks, Some(8_000));
        for (bad, kind) in [
            (&["--sizes", "3"][..], ValueValidation),
            (&["--sizes", "2001"], ValueValidation),
            (&["--sizes", "ten"], ValueValidation),
            (&["--kinds", "barrier"], InvalidValue),
            (&["--ticks", "0"], ValueValidation),
            (&["--ticks", "10000001"], ValueValidation),
        ] {
            let error = parse(bad).expect_err("refused");
            assert_eq!(error.kind(), kind, "{bad:?}");
        }
    }

    #[test]
    fn process_runs_are_sized_to_a_fixed_number_of_robot_ticks() {
        assert_eq!(process_ticks(10, false), 20_000);
        assert_eq!(process_ticks(500, false), 400);
        assert_eq!(process_ticks(10_000, false), 200, "at least the floor");
        assert!(process_ticks(50, true) < process_ticks(50, false));
    }
}
