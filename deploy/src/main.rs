//! `corral`: run, check and list scenarios, cluster GRAPE instances, benchmark.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use corral::processes::{AgentOverride, Intruders, ProcessOptions, Wire};
use corral::run::{run_reference, run_through_processes};
use corral::scenario::{BUILT_IN, built_in_text, plan_run};
use corral::summary::Summary;
use corral_world::plan::Clock;

#[derive(Parser)]
#[command(
    name = "corral",
    version,
    about = "Cluster formation containment, one process per robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TransportChoice {
    /// One process per robot and one for the world, over iceoryx2 shared memory.
    Iceoryx2,
    /// One process per robot and one for the world, every one a Zenoh peer (TCP on loopback).
    Zenoh,
    /// Every robot in this process, over the in-memory transport (the reference).
    Memory,
}

#[derive(Clone, Copy, ValueEnum)]
enum ClockChoice {
    /// Tick k + 1 once every live robot answered tick k: deterministic for a seed.
    Lockstep,
    /// The world ticks on the wall clock at 1/dt.
    Realtime,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (a TOML file or a built-in name) and write summary.json, trace.csv and
    /// the figures; the default is the paper's search-and-rescue mission.
    Run {
        /// Scenario file or built-in name (see `corral scenarios`).
        #[arg(default_value = "rescue")]
        scenario: String,
        /// Output directory.
        #[arg(long, default_value = "runs/latest")]
        out: PathBuf,
        /// Seed (default: the scenario's `run.seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// How robots talk.
        #[arg(long, value_enum, default_value = "iceoryx2")]
        transport: TransportChoice,
        /// How the world's clock advances (processes only; the reference is lockstep).
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: ClockChoice,
        /// Lockstep: wall-clock deadline for a robot's answer, after which it holds still for
        /// that tick; realtime: how long a robot may send nothing before the world checks that
        /// its process is still there (ms, at least 1).
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
        deadline_ms: u64,
        /// Run PROGRAM instead of corral-agent for robot ID (ID=PROGRAM; for testing peers).
        #[arg(long = "agent-program", hide = true, value_parser = parse_override)]
        overrides: Vec<AgentOverride>,
        /// Also start PROGRAM inside the run's namespace (for testing misbehaving peers).
        #[arg(long = "extra-program", hide = true)]
        extra: Vec<PathBuf>,
        /// Do not draw snapshots.png and errors.png (`corral plot DIR` draws them later).
        #[arg(long)]
        no_figures: bool,
        /// Write every N-th tick to trace.csv instead of every `run.trace_every`-th (the
        /// summary, errors.csv and the recording do not depend on it).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        trace_every: Option<u64>,
        #[command(flatten)]
        live: corral::live::LiveArgs,
        #[command(flatten)]
        zenoh: corral::fleet::ZenohArgs,
    },
    /// Run robots of a run whose world is on another host, over Zenoh (the world's `corral run
    /// --transport zenoh --listen ENDPOINT --remote IDS`).
    Node(corral::fleet::node::NodeArgs),
    /// Sweep a scenario over one or two axes of values, many trials each, every trial a real
    /// run; writes trials.csv, curves.csv, experiment.json and experiment.png.
    Experiment(corral::experiment::ExperimentArgs),
    /// Join the shards of one sweep (`corral experiment … --shard K/N`) into what one
    /// unsharded run writes.
    Merge(corral::experiment::MergeArgs),
    /// List the built-in experiments.
    Experiments,
    /// Put a team under a stress profile's disturbances (network, churn, a rogue) over many
    /// seeds, each a real run, and check its invariants; writes stress.json and stress.png.
    Stress(corral::stress::StressArgs),
    /// Redraw the figures of a run directory (snapshots.png, errors.png) or of an experiment's
    /// (experiment.png).
    Plot {
        /// The run's output directory.
        dir: PathBuf,
        /// Draw the errors on a logarithmic axis, so the settled part stays readable.
        #[arg(long)]
        log: bool,
    },
    /// Validate a scenario without running it.
    Check {
        /// Scenario file or built-in name.
        scenario: String,
    },
    /// List the built-in scenarios, or print one's TOML to start your own from.
    Scenarios {
        /// Print built-in scenario NAME's TOML instead of the list.
        #[arg(long, value_name = "NAME")]
        show: Option<String>,
    },
    /// Run GRAPE clustering alone on an instance of the GRAPE demo's format; prints JSON.
    Grape(corral::grape_cmd::GrapeArgs),
    /// Benchmark the runtime; prints a table and writes bench.json.
    Bench(corral::bench::BenchArgs),
    /// One peer of the bare iceoryx2 barrier that `corral bench` measures ticks against.
    #[command(hide = true)]
    BarrierPeer {
        /// The barrier run's name.
        run: String,
        /// This peer's id, 0 to ROBOTS - 1.
        id: u32,
        /// Peers in the barrier.
        robots: usize,
    },
    /// One peer of the broadcast wake-up alone (the `floor` rows of `corral bench`), on the
    /// clock segment it inherits.
    #[command(hide = true)]
    FloorPeer {
        /// Peers in the floor run.
        robots: usize,
        /// Ticks to answer.
        ticks: u64,
    },
}

fn parse_override(s: &str) -> Result<AgentOverride, String> {
    let (id, program) = s.split_once('=').ok_or("expected ID=PROGRAM")?;
    let robot = id.parse().map_err(|_| format!("not a robot id: {id}"))?;
    Ok(AgentOverride {
        robot,
        program: PathBuf::from(program),
    })
}

fn main() -> ExitCode {
    // Like other command-line tools, end quietly when the reader of our output goes away
    // (`corral run | head -1`) instead of panicking on a broken pipe.
    // SAFETY: restoring the default disposition of a signal before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = Cli::parse();
    broker_free_net::iceoryx::quiet_logs();
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("corral: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A sweep's table and the files it wrote.
fn print_sweep(report: &corral::experiment::ExperimentReport, written: &[PathBuf]) {
    print!("{}", corral::experiment::table(report));
    for path in written {
        println!("wrote {}", path.display());
    }
}

fn print_summary(summary: &Summary, out: &std::path::Path) {
    let pacing = summary.realtime.as_ref().map_or(String::new(), |r| {
        let on_time = r.on_time_share().map_or(0.0, |share| 100.0 * share);
        format!(
            "; {on_time:.1} % of answers on time, {} ticks at least dt late",
            r.ticks_behind
        )
    });
    let live = summary.live.as_ref().map_or(String::new(), |l| {
        format!(
            "; served live on {} ({} connections, {} messages)",
            l.url, l.connections, l.messages_served
        )
    });
    let metres = |v: Option<f64>| v.map_or("none".to_string(), |v| format!("{v:.4} m"));
    let f = &summary.formation_error;
    let settled = f.settling_time_s.map_or("not settled".to_string(), |t| {
        format!("settled at {t:.2} s")
    });
    println!(
        "{} ({}, {}): {} ticks in {:.2} s wall{pacing}{live}; slot error {} -> {} ({settled}); followers inside hull {}/{}; collisions {}; wrote {}",
        summary.scenario,
        summary.transport,
        summary.clock,
        summary.ticks,
        summary.wall_time_s,
        metres(f.slot_initial),
        metres(f.slot_final),
        summary.containment.followers_inside_hull,
        summary.containment.followers_total,
        summary.safety.collisions,
        out.display()
    );
}

fn print_figures(dir: &std::path::Path, scale: corral::figures::Scale) -> anyhow::Result<()> {
    for path in corral::figures::draw_run_figures(dir, scale)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn execute(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Run {
            scenario,
            out,
            seed,
            transport,
            clock,
            deadline_ms,
            overrides,
            extra,
            no_figures,
            trace_every,
            live,
            zenoh,
        } => {
            if zenoh.any() && transport != TransportChoice::Zenoh {
                bail!("--listen, --remote and --tls-config need --transport zenoh");
            }
            let mut plan = plan_run(&scenario, seed)?;
            if let Some(n) = trace_every {
                plan.scenario.run.trace_every = n;
            }
            let clock = match clock {
                ClockChoice::Lockstep => Clock::Lockstep,
                ClockChoice::Realtime => Clock::Realtime,
            };
            let summary = match transport {
                TransportChoice::Memory => {
                    if clock == Clock::Realtime {
                        bail!(
                            "--clock realtime needs processes (--transport iceoryx2 or zenoh): the in-process reference is lockstep"
                        );
                    }
                    if live.any() {
                        bail!(
                            "--live and --pace need processes (--transport iceoryx2 or zenoh): the world process serves the live view"
                        );
                    }
                    run_reference(&plan, &out)?
                }
                TransportChoice::Iceoryx2 | TransportChoice::Zenoh => {
                    let pace = match clock {
                        Clock::Lockstep => live.lockstep_pace(),
                        Clock::Realtime if live.pace.is_some() => bail!(
                            "--pace needs --clock lockstep: the realtime clock runs at 1 simulated second per wall second"
                        ),
                        Clock::Realtime => None,
                    };
                    let options = ProcessOptions {
                        wire: if transport == TransportChoice::Zenoh {
                            Wire::Zenoh(zenoh.setup()?)
                        } else {
                            Wire::Iceoryx2
                        },
                        clock,
                        deadline_ms,
                        live: live.live,
                        pace,
                    };
                    run_through_processes(&plan, &out, options, &Intruders { overrides, extra })?
                }
            };
            print_summary(&summary, &out);
            if no_figures {
                return Ok(());
            }
            print_figures(&out, corral::figures::Scale::Linear)
        }
        Command::Node(args) => corral::fleet::node::run(&args),
        Command::Experiment(args) => {
            let outcome = corral::experiment::run(&args)?;
            if !args.quiet {
                print_sweep(&outcome.report, &outcome.written);
            }
            if outcome.interrupted {
                bail!(
                    "interrupted: the trials not yet run run when the same command is given again"
                );
            }
            if outcome.failed > 0 {
                bail!(
                    "{} trial(s) failed (status in {}): the others are recorded",
                    outcome.failed,
                    args.out.join("trials.csv").display()
                );
            }
            if !args.quiet {
                println!("{} trials run now", outcome.ran);
            }
            Ok(())
        }
        Command::Merge(args) => {
            let merged = corral::experiment::merge(&args)?;
            if !args.quiet {
                print_sweep(&merged.report, &merged.written);
            }
            Ok(())
        }
        Command::Stress(args) if args.list => {
            for (name, about, _) in corral::stress::BUILT_IN {
                println!("{name:<11} {about}");
            }
            Ok(())
        }
        Command::Stress(args) => {
            let outcome = corral::stress::run(&args)?;
            print!("{}", outcome.table);
            for path in &outcome.written {
                println!("wrote {}", path.display());
            }
            for failure in &outcome.failures {
                eprintln!("{failure}");
            }
            if outcome.interrupted {
                bail!(
                    "interrupted: the seeds not yet run run when the same command is given again"
                );
            }
            if !outcome.failures.is_empty() {
                bail!(
                    "{} of {} seeds failed",
                    outcome.report.failed,
                    outcome.report.seeds.len()
                );
            }
            Ok(())
        }
        Command::Experiments => {
            for (name, about, _) in corral::experiment::BUILT_IN {
                println!("{name:<13} {about}");
            }
            Ok(())
        }
        Command::Plot { dir, .. } if corral::experiment::is_sweep(&dir) => {
            let (figure, report) = corral::experiment::redraw(&dir)?;
            print!("{}", corral::experiment::table(&report));
            println!("wrote {}", figure.display());
            Ok(())
        }
        Command::Plot { dir, log } => {
            let scale = if log {
                corral::figures::Scale::Log
            } else {
                corral::figures::Scale::Linear
            };
            print_figures(&dir, scale)
        }
        Command::Check { scenario } => {
            print!("{}", corral::check::describe(&plan_run(&scenario, None)?));
            Ok(())
        }
        Command::Scenarios { show: Some(name) } => {
            print!("{}", built_in_text(&name)?);
            Ok(())
        }
        Command::Scenarios { show: None } => {
            for (name, about, _) in BUILT_IN {
                println!("{name:<10} {about}");
            }
            Ok(())
        }
        Command::Grape(args) => {
            let result = corral::grape_cmd::run(&args)?;
            println!(
                "{}",
                serde_json::to_string_pretty(&result).context("printing the result")?
            );
            Ok(())
        }
        Command::Bench(args) => corral::bench::run(&args).map(|_| ()),
        Command::BarrierPeer { run, id, robots } => {
            let ns = broker_free_net::iceoryx::RunNamespace::new(&run)?;
            Ok(broker_free_net::iceoryx::barrier::barrier_peer(
                &ns, id, robots,
            )?)
        }
        Command::FloorPeer { robots, ticks } => {
            let clock = broker_free_net::broadcast::ClockSegment::inherited(robots)?;
            Ok(broker_free_net::floor::floor_peer(&clock, ticks)?)
        }
    }
}
