//! What `corral stress` writes: `stress.json`, the table it prints, and `stress.png`, each
//! seed's recovery time against its bound.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::invariants::{NAMES, SeedOutcome};
use crate::figures::{FONT, register_bundled_font};

/// `stress.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StressReport {
    /// The profile's name.
    pub profile: String,
    /// What it does.
    pub description: String,
    /// How robots talked and which clock the runs kept.
    pub transport: String,
    /// The clock.
    pub clock: String,
    /// Every seed's outcome, in seed order.
    pub seeds: Vec<SeedOutcome>,
    /// Seeds on which every invariant held.
    pub passed: usize,
    /// Seeds on which one did not.
    pub failed: usize,
}

/// The table `corral stress` prints: one row per seed, a mark per invariant.
pub fn table(report: &StressReport) -> String {
    let mut out = format!("{:>6}  {:>10}  {:>9}", "seed", "recovery_s", "bound_s");
    for name in NAMES {
        let _ = write!(out, "  {name:>9}");
    }
    out.push('\n');
    for s in &report.seeds {
        let recovery = s.recovery_s.map_or("none".into(), |r| format!("{r:.2}"));
        let _ = write!(
            out,
            "{:>6}  {recovery:>10}  {:>9.2}",
            s.seed, s.recovery_bound_s
        );
        for name in NAMES {
            let mark = match s.invariants.get(name) {
                Some(v) if v.passed => "ok",
                Some(_) => "FAILED",
                None => "-",
            };
            let _ = write!(out, "  {mark:>9}");
        }
        out.push('\n');
    }
    let _ = writeln!(
        out,
        "{}: {} of {} seeds passed",
        report.profile,
        report.passed,
        report.seeds.len()
    );
    out
}

/// The figure's size in pixels.
const SIZE: (u32, u32) = (1200, 700);
const BLUE: RGBColor = RGBColor(31, 119, 180);

/// Draws `stress.png` at `path`: each seed's recovery time (a bar; red when the seed failed,
/// pale to the top when there is none) and its bound (a black line).
pub fn draw(path: &Path, report: &StressReport) -> Result<()> {
    register_bundled_font()?;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "corral stress {}: recovery after the last disturbance ({} of {} seeds passed)",
        report.profile,
        report.passed,
        report.seeds.len()
    );
    let n = report.seeds.len().max(1);
    let top = (report.seeds.iter())
        .flat_map(|s| [s.recovery_s.unwrap_or(0.0), s.recovery_bound_s])
        .fold(0.1f64, f64::max)
        * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5f64..n as f64 - 0.5, 0f64..top)?;
    let seeds: Vec<u64> = report.seeds.iter().map(|s| s.seed).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc("seed")
        .y_desc("recovery (s)")
        .x_labels(n.min(25) + 1)
        .x_label_formatter(&|x| {
            // Bar i stands at x = i: only whole positions are labelled.
            let i = x.round();
            let whole = (x - i).abs() < 1e-6 && i >= 0.0;
            (whole.then(|| seeds.get(i as usize)).flatten()).map_or(String::new(), u64::to_string)
        })
        .label_style((FONT, 16))
        .draw()?;
    for (i, s) in report.seeds.iter().enumerate() {
        let x = i as f64;
        let colour = if s.passed { BLUE } else { RED };
        let height = s.recovery_s.unwrap_or(top);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - 0.3, 0.0), (x + 0.3, height)],
            colour
                .mix(if s.recovery_s.is_some() { 0.8 } else { 0.25 })
                .filled(),
        )))?;
        chart.draw_series(LineSeries::new(
            [(x - 0.4, s.recovery_bound_s), (x + 0.4, s.recovery_bound_s)],
            BLACK.stroke_width(3),
        ))?;
    }
    root.present()?;
    Ok(())
}
