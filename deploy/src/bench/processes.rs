//! The rows of runs through processes: `processes` (lockstep), `idle` (every robot answering a
//! zero control), `realtime`, each beside the `reference` and `barrier` rows of its size.

use std::path::Path;

use anyhow::Context;
use corral_world::plan::Clock;

use super::barrier::{barrier_row, floor_row};
use super::reference::{reference_row, reference_scenario};
use super::row::{BenchRow, per_tick_ratio};
use crate::fleet::ZenohSetup;
use crate::processes::{AgentOverride, Intruders, ProcessOptions, Wire, sibling};
use crate::run::run_through_processes;
use crate::scenario::RunPlan;

/// The sizes of the `processes` and `barrier` benchmarks (the first two with `--quick`).
const PROCESS_SIZES: [usize; 5] = [10, 50, 100, 200, 500];

/// Ticks of a `processes` or `barrier` run of `n` robots: a lockstep tick through processes
/// costs about 10 µs of wall time per robot on two shared cores, so 200,000 robot-ticks take
/// about two seconds (a tenth of that with `quick`).
fn process_ticks(n: usize, quick: bool) -> u64 {
    let (floor, robot_ticks) = if quick { (100, 20_000) } else { (200, 200_000) };
    (robot_ticks / n.max(1) as u64).max(floor)
}

/// What a row through processes runs: its kind (also the prefix of its run's directory), the
/// wire and the clock (lockstep with a 5 s deadline, or realtime), and the programs that replace
/// robots' agents.
struct ProcessRun {
    kind: &'static str,
    wire: Wire,
    clock: Clock,
    intruders: Intruders,
}

impl ProcessRun {
    /// The bench team's own agents, in lockstep over `wire`.
    fn lockstep(kind: &'static str, wire: Wire) -> ProcessRun {
        ProcessRun {
            kind,
            wire,
            clock: Clock::Lockstep,
            intruders: Intruders::default(),
        }
    }
}

/// Like the `processes` row, with every robot's process replaced by `corral-idle-agent`, which
/// answers each tick with a zero control: the run's skeleton (world, localization, recording,
/// replies) without what the robots hear and compute.
fn idle_row(n: usize, ticks: u64, out: &Path) -> anyhow::Result<BenchRow> {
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
    let idle = ProcessRun {
        intruders,
        ..ProcessRun::lockstep("idle", Wire::Iceoryx2)
    };
    process_run_row(idle, n, ticks, out)
}

/// A row of kind `run.kind` timing a run of [`reference_scenario`] of `n` robots for `ticks`
/// ticks through processes as `run` says, its outputs in `out`/KIND-`n`, of which only
/// summary.json is kept. The rows: `processes` (iceoryx2, lockstep), `zenoh` (Zenoh on loopback,
/// lockstep), `realtime` (iceoryx2, the world ticking every dt of wall time whether or not the
/// robots answered; the row's [`RealtimeTiming`](corral_world::pacing::RealtimeTiming) says how
/// many answers kept up), and `idle`.
fn process_run_row(run: ProcessRun, n: usize, ticks: u64, out: &Path) -> anyhow::Result<BenchRow> {
    let out = &out.join(format!("{}-{n}", run.kind));
    let plan = RunPlan::new(format!("bench-{n}"), reference_scenario(n, ticks)?, 1);
    let options = ProcessOptions {
        wire: run.wire,
        clock: run.clock,
        deadline_ms: 5000,
        live: None,
        pace: None,
    };
    let summary = run_through_processes(&plan, out, options, &run.intruders)
        .with_context(|| format!("{} benchmark, {n} robots", run.kind))?;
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
        kind: run.kind.into(),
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

/// The `reference` and `processes` rows of `n` robots and `ticks` ticks, the latter with its
/// ratio to the former; the process run writes into `out`/processes-`n`.
fn reference_and_processes(
    n: usize,
    ticks: u64,
    out: &Path,
) -> anyhow::Result<(BenchRow, BenchRow)> {
    let reference =
        reference_row(n, ticks).with_context(|| format!("reference benchmark, {n} robots"))?;
    let iceoryx2 = ProcessRun::lockstep("processes", Wire::Iceoryx2);
    let mut processes = process_run_row(iceoryx2, n, ticks, out)?;
    processes.vs_reference = per_tick_ratio(&processes, &reference);
    Ok((reference, processes))
}

/// For every size of `sizes` (by default `PROCESS_SIZES`, the first two with `quick`): a
/// `reference`, a `processes`, an `idle`, a `barrier` and a `floor` row of the same tick count
/// (`ticks`, or [`process_ticks`] of the size), the `processes` row with its ratios to the
/// reference, the barrier and the floor, the `idle` and `barrier` rows with theirs to the floor
/// (and the `idle` row to the barrier). Process runs write into `out`/processes-`n` and
/// `out`/idle-`n`.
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
        let (reference, mut processes) = reference_and_processes(n, ticks, out)?;
        let mut idle = idle_row(n, ticks, out)?;
        let (barrier, floor) = barrier_and_floor(n, ticks)?;
        for row in [&mut processes, &mut idle] {
            row.vs_barrier = per_tick_ratio(row, &barrier);
            row.vs_floor = per_tick_ratio(row, &floor);
        }
        rows.extend([reference, processes, idle, barrier, floor]);
    }
    Ok(rows)
}

/// For every size of `sizes` (as [`process_rows`]): a `barrier` and a `floor` row of the same
/// tick count as [`process_rows`]' (the barrier with its ratio to the floor), with no robot.
pub fn bare_rows(
    quick: bool,
    sizes: Option<&[u64]>,
    ticks: Option<u64>,
) -> anyhow::Result<Vec<BenchRow>> {
    let sizes = process_sizes(quick, sizes);
    let mut rows = Vec::with_capacity(2 * sizes.len());
    for n in sizes {
        let ticks = ticks.unwrap_or_else(|| process_ticks(n, quick));
        let (barrier, floor) = barrier_and_floor(n, ticks)?;
        rows.extend([barrier, floor]);
    }
    Ok(rows)
}

/// The `barrier` and `floor` rows of `n` robots and `ticks` ticks, the barrier with its ratio
/// to the floor.
fn barrier_and_floor(n: usize, ticks: u64) -> anyhow::Result<(BenchRow, BenchRow)> {
    let mut barrier =
        barrier_row(n, ticks).with_context(|| format!("barrier benchmark, {n} robots"))?;
    let floor = floor_row(n, ticks).with_context(|| format!("floor benchmark, {n} robots"))?;
    barrier.vs_floor = per_tick_ratio(&barrier, &floor);
    Ok((barrier, floor))
}

/// For every size of `sizes` (as [`process_rows`]): a `reference`, a `processes` (iceoryx2) and
/// a `zenoh` row of the same tick count, the last with its ratios to the other two. Process
/// runs write into `out`/processes-`n` and `out`/zenoh-`n`.
pub fn zenoh_rows(
    quick: bool,
    sizes: Option<&[u64]>,
    ticks: Option<u64>,
    out: &Path,
) -> anyhow::Result<Vec<BenchRow>> {
    let sizes = process_sizes(quick, sizes);
    let mut rows = Vec::with_capacity(3 * sizes.len());
    for n in sizes {
        let ticks = ticks.unwrap_or_else(|| process_ticks(n, quick));
        let (reference, processes) = reference_and_processes(n, ticks, out)?;
        let loopback = ProcessRun::lockstep("zenoh", Wire::Zenoh(ZenohSetup::default()));
        let mut zenoh = process_run_row(loopback, n, ticks, out)?;
        zenoh.vs_reference = per_tick_ratio(&zenoh, &reference);
        zenoh.vs_iceoryx2 = per_tick_ratio(&zenoh, &processes);
        rows.extend([reference, processes, zenoh]);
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
            let realtime = ProcessRun {
                clock: Clock::Realtime,
                ..ProcessRun::lockstep("realtime", Wire::Iceoryx2)
            };
            process_run_row(realtime, n, ticks, out)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn process_runs_are_sized_to_a_fixed_number_of_robot_ticks() {
        assert_eq!(process_ticks(10, false), 20_000);
        assert_eq!(process_ticks(500, false), 400);
        assert_eq!(process_ticks(10_000, false), 200, "at least the floor");
        assert!(process_ticks(50, true) < process_ticks(50, false));
    }
}
