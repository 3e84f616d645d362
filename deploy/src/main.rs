//! `corral`: run, check and list scenarios, cluster GRAPE instances, benchmark.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use corral::run::run_reference;
use corral::scenario::{BUILT_IN, RunPlan, load};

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

#[derive(Clone, Copy, ValueEnum)]
enum TransportChoice {
    /// Every robot in this process, over the in-memory transport (the reference).
    Memory,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (a TOML file or a built-in name) and write summary.json and trace.csv.
    Run {
        /// Scenario file or built-in name (see `corral scenarios`).
        #[arg(default_value = "formation")]
        scenario: String,
        /// Output directory.
        #[arg(long, default_value = "runs/latest")]
        out: PathBuf,
        /// Seed (default: the scenario's `run.seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// How robots talk.
        #[arg(long, value_enum, default_value = "memory")]
        transport: TransportChoice,
    },
    /// Validate a scenario without running it.
    Check {
        /// Scenario file or built-in name.
        scenario: String,
    },
    /// List the built-in scenarios.
    Scenarios,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("corral: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn execute(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Run {
            scenario,
            out,
            seed,
            transport: TransportChoice::Memory,
        } => {
            let (name, scenario) = load(&scenario)?;
            let seed = seed.unwrap_or(scenario.run.seed);
            let plan = RunPlan::new(name, scenario, seed);
            let summary = run_reference(&plan, &out)?;
            println!(
                "{}: {} ticks in {:.2} s wall; formation error {:.4} -> {:.4}; followers inside hull {}/{}; collisions {}; wrote {}",
                summary.scenario,
                summary.ticks,
                summary.wall_time_s,
                summary.formation_error.initial,
                summary.formation_error.final_,
                summary.containment.followers_inside_hull,
                summary.containment.followers_total,
                summary.safety.collisions,
                out.display()
            );
            Ok(())
        }
        Command::Check { scenario } => {
            let (name, s) = load(&scenario)?;
            let plan = RunPlan::new(name, s, 0);
            println!(
                "{}: ok ({} targets, {} leaders, {} followers, {} ticks)",
                plan.name,
                plan.team.targets.len(),
                plan.team.leaders,
                plan.team.followers,
                plan.ticks
            );
            Ok(())
        }
        Command::Scenarios => {
            for (name, about, _) in BUILT_IN {
                println!("{name:<10} {about}");
            }
            Ok(())
        }
    }
}
