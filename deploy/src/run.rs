//! One run of a scenario: lay it out, step the world until the duration is over, write
//! `summary.json` and `trace.csv` into the output directory — in-process (the reference) or
//! through one process per robot.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use corral_world::simulation::{Simulation, WorldReport};

use crate::figures::Scene;
use crate::processes::{Intruders, ProcessOptions, run_processes};
use crate::progress;
use crate::reference::InProcessTeam;
use crate::scenario::RunPlan;
use crate::summary::{RunInfo, Summary, summarize};

/// Runs `plan` in-process (the reference) and writes its outputs into `out`.
pub fn run_reference(plan: &RunPlan, out: &Path) -> anyhow::Result<Summary> {
    create_out(out)?;
    let obstacles = plan.scenario.world.validate()?;
    let trace_path = out.join("trace.csv");
    let trace = BufWriter::new(
        File::create(&trace_path).with_context(|| format!("creating {}", trace_path.display()))?,
    );
    let mut sim = Simulation::new(
        &plan.scenario.world,
        (obstacles, &plan.team_errors),
        &plan.bodies,
        trace,
        plan.scenario.run.trace_every,
    )?;
    sim.watch_phases(plan.phases.clone());
    let mut team = InProcessTeam::new(plan)?;
    let started = Instant::now();
    let mut faults = plan.faults.iter().peekable();
    let mut starts = plan.starts.iter().peekable();
    let dt = plan.scenario.world.dt;
    let bar = progress::run_bar(&plan.name, plan.ticks, dt);
    let every = progress::report_every(plan.ticks);
    for tick in 0..plan.ticks {
        while let Some(f) = faults.next_if(|f| f.tick <= tick) {
            sim.stop(f.robot as usize, "kill");
            team.kill(f.robot as usize);
        }
        while let Some(s) = starts.next_if(|s| s.tick <= tick) {
            let id = s.robot as usize;
            team.start(id)?;
            sim.start(id, s.entry(&plan.bodies), s.kind());
        }
        sim.step(&mut team)?;
        if tick.is_multiple_of(every) {
            progress::advance(&bar, tick, dt);
        }
    }
    bar.finish();
    let info = RunInfo {
        transport: "memory",
        clock: "lockstep",
        wall_time_s: started.elapsed().as_secs_f64(),
        realtime: None,
        processes: None,
        live: None,
    };
    let report = sim.report();
    let summary = summarize(plan, &report, info);
    sim.finish()?;
    write_summary(&summary, out)?;
    write_plot_inputs(plan, &report, out)?;
    Ok(summary)
}

/// Runs `plan` with one process per robot (over iceoryx2 or Zenoh, as `options` say) and
/// writes its outputs into `out`.
pub fn run_through_processes(
    plan: &RunPlan,
    out: &Path,
    options: ProcessOptions,
    intruders: &Intruders,
) -> anyhow::Result<Summary> {
    create_out(out)?;
    let (report, stats) = run_processes(plan, out, &options, intruders)?;
    let info = RunInfo {
        transport: options.wire.name(),
        clock: options.clock.name(),
        wall_time_s: report.wall_time_s,
        realtime: report.realtime,
        processes: Some(stats),
        live: report.live,
    };
    let summary = summarize(plan, &report.world, info);
    write_summary(&summary, out)?;
    write_plot_inputs(plan, &report.world, out)?;
    Ok(summary)
}

/// The header of `errors.csv`: time (s); ‖ξ_L‖ of eq. (15), the slot error and ‖ς_F‖ of eq.
/// (23) from the camera (m); the mean ‖u‖ of the live leaders and of the active followers
/// (m/s); input reversals per robot and second.
pub const ERRORS_HEADER: &str =
    "t,formation,slot,containment,leader_speed,follower_speed,reversals_per_s\n";

fn create_out(out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))
}

/// Writes `summary.json` into `out`.
pub fn write_summary(summary: &Summary, out: &Path) -> anyhow::Result<()> {
    let path = out.join("summary.json");
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

/// What `corral plot` draws from besides trace.csv and summary.json: `errors.csv` (per tick, the
/// team's errors from the camera and the control effort; an error is empty where it does not
/// exist) and `scene.json` (arena, obstacles, base, snapshot times).
pub fn write_plot_inputs(plan: &RunPlan, report: &WorldReport, out: &Path) -> anyhow::Result<()> {
    let path = out.join("errors.csv");
    let mut errors = BufWriter::new(
        File::create(&path).with_context(|| format!("creating {}", path.display()))?,
    );
    errors.write_all(ERRORS_HEADER.as_bytes())?;
    let dt = plan.scenario.world.dt;
    let value = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for s in &report.samples {
        let (l, f) = (&s.effort.leaders, &s.effort.followers);
        let reversals = (l.reversals + f.reversals) as f64;
        let robots = (l.robots + f.robots).max(1) as f64;
        writeln!(
            errors,
            "{},{},{},{},{},{},{}",
            s.t,
            value(s.errors.formation),
            value(s.errors.slot),
            value(s.errors.containment),
            l.mean_speed,
            f.mean_speed,
            reversals / robots / dt,
        )?;
    }
    errors.flush()?;
    let world = &plan.scenario.world;
    let mission = &plan.scenario.mission;
    let scene = Scene {
        arena: world.arena.clone(),
        robot_radius: world.robot_radius,
        obstacles: world.obstacles.clone(),
        snapshots: mission.snapshots.clone(),
        home: mission.home.clone(),
    };
    let path = out.join("scene.json");
    std::fs::write(&path, serde_json::to_string_pretty(&scene)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}
