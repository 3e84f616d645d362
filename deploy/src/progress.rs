//! A long run's progress on the terminal: simulated time against the scenario's duration.
//! Drawn on stderr only when it is a terminal, so logs and tests see nothing.

use indicatif::{ProgressBar, ProgressStyle};

/// How often (in ticks) a run reports its progress: a hundredth of the run.
pub fn report_every(ticks: u64) -> u64 {
    (ticks / 100).max(1)
}

/// A bar over `ticks` ticks of `dt` seconds, labelled with the scenario's name.
pub fn run_bar(name: &str, ticks: u64, dt: f64) -> ProgressBar {
    let bar = ProgressBar::new(ticks);
    let style = ProgressStyle::with_template(
        "{prefix} [{bar:40}] {msg} ({elapsed} wall, about {eta} left)",
    )
    .map(|s| s.progress_chars("=> "))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_prefix(name.to_string());
    let total = ticks as f64 * dt;
    bar.set_message(format!("t = 0.0 / {total:.1} s"));
    bar.with_finish(indicatif::ProgressFinish::AndClear)
}

/// Moves `bar` to `tick`.
pub fn advance(bar: &ProgressBar, tick: u64, dt: f64) {
    let total = bar.length().unwrap_or(0) as f64 * dt;
    bar.set_position(tick);
    bar.set_message(format!("t = {:.1} / {total:.1} s", tick as f64 * dt));
}

/// A bar over `n` things of a kind (`unit`: "trials", "runs"), done of all and time left,
/// labelled `name`.
pub fn count_bar(name: &str, unit: &str, n: u64) -> ProgressBar {
    let bar = ProgressBar::new(n);
    let template = format!(
        "{{prefix}} [{{bar:40}}] {{pos}}/{{len}} {unit} ({{elapsed}} wall, about {{eta}} left)"
    );
    let style = ProgressStyle::with_template(&template)
        .map(|s| s.progress_chars("=> "))
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_prefix(name.to_string());
    bar.with_finish(indicatif::ProgressFinish::AndClear)
}
