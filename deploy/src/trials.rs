//! Running many trials, a few at a time: each trial is a real `corral run` of one scenario and
//! seed in a child process (in its own process group, ended if this process dies), whose outcome
//! is kept as one file written whole (a temporary file renamed into place), so an interrupted
//! sweep loses at most the trials in flight and never leaves a half-written result. Running the
//! same trials into the same directory again runs only those without a result.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Serialize, de::DeserializeOwned};

use crate::processes::spawn;

/// One trial: what to run, and where its outcome goes.
#[derive(Clone, Debug)]
pub struct TrialJob {
    /// The scenario file the trial runs.
    pub scenario: PathBuf,
    /// Its seed.
    pub seed: u64,
    /// `corral run`'s output directory for it.
    pub run_dir: PathBuf,
    /// Where its outcome is kept.
    pub result: PathBuf,
}

/// How trials are run.
#[derive(Clone, Debug)]
pub struct TrialOptions {
    /// `memory` or `iceoryx2`.
    pub transport: String,
    /// Trials at once.
    pub jobs: usize,
    /// A trial still running after this long is ended and recorded as failed.
    pub timeout: Duration,
    /// The lockstep deadline of a robot's answer (ms).
    pub deadline_ms: u64,
    /// Keep each trial's run directory (trace, recording, summary) instead of removing it
    /// once its outcome is kept.
    pub keep_runs: bool,
    /// Write every tick of each trial's trace.csv; otherwise only its first row (a third of a
    /// trial's CPU otherwise), for trials whose outcome comes from elsewhere.
    pub full_trace: bool,
    /// More arguments for every trial's `corral run` (a clock, an extra program).
    pub extra_args: Vec<String>,
    /// The trial served live, if any.
    pub live: Option<LiveTrial>,
}

/// One trial of a sweep served live: its index among the jobs, and the `corral run` arguments
/// that serve and pace it.
#[derive(Clone, Debug)]
pub struct LiveTrial {
    /// The job's index.
    pub index: usize,
    /// `--live ADDR` and `--pace X`.
    pub args: Vec<String>,
}

/// How a trial's `corral run` ended.
#[derive(Clone, Debug)]
pub enum Ending {
    /// It succeeded: its run directory holds summary.json and errors.csv.
    Done,
    /// It failed or was ended: why.
    Failed(String),
}

/// Set by SIGINT or SIGTERM: start no more trials and end the ones running.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_interrupt(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Whether the sweep was interrupted.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// Reads a kept outcome, if the trial has one.
pub fn kept<T: DeserializeOwned>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Writes `value` to `path` whole: into a temporary file beside it, then renamed over it.
pub fn keep<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(&tmp, text + "\n").with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// A trial in flight.
struct Running {
    index: usize,
    child: std::process::Child,
    pid: i32,
    started: Instant,
    stderr: PathBuf,
}

/// Runs every job of `jobs` that has no kept outcome yet, `options.jobs` at a time, and hands
/// each finished one to `done(index, ending, wall_s)` (which keeps its outcome); `progress`
/// is told of every job that is done, run now or before. Returns how many ran now. Stops
/// starting trials once interrupted, ends the running ones and returns.
pub fn run_all(
    jobs: &[TrialJob],
    options: &TrialOptions,
    mut done: impl FnMut(usize, Ending, f64) -> anyhow::Result<()>,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<usize> {
    crate::processes::on_interrupt_signals(on_interrupt);
    let corral = std::env::current_exe().context("finding the corral executable")?;
    let mut pending: Vec<usize> = (0..jobs.len())
        .filter(|&i| !jobs[i].result.exists())
        .collect();
    progress.inc((jobs.len() - pending.len()) as u64);
    pending.reverse();
    let mut running: Vec<Running> = Vec::new();
    let mut ran = 0;
    while !(pending.is_empty() && running.is_empty()) {
        if interrupted() {
            for r in &running {
                // SAFETY: signalling our own child's process group.
                unsafe { libc::kill(-r.pid, libc::SIGTERM) };
            }
            for mut r in running.drain(..) {
                let _ = r.child.wait();
            }
            break;
        }
        while running.len() < options.jobs.max(1)
            && let Some(index) = pending.pop()
        {
            running.push(start(&corral, &jobs[index], index, options)?);
        }
        let mut finished = None;
        for (k, r) in running.iter_mut().enumerate() {
            if let Some(status) = r.child.try_wait()? {
                finished = Some((k, Some(status)));
                break;
            }
            if r.started.elapsed() > options.timeout {
                // SAFETY: signalling our own child's process group.
                unsafe { libc::kill(-r.pid, libc::SIGTERM) };
                let _ = r.child.wait();
                finished = Some((k, None));
                break;
            }
        }
        let Some((k, status)) = finished else {
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        let r = running.swap_remove(k);
        let wall = r.started.elapsed().as_secs_f64();
        let ending = match status {
            Some(s) if s.success() => Ending::Done,
            Some(s) => Ending::Failed(format!("corral run {s}: {}", last_line(&r.stderr))),
            None => Ending::Failed(format!("timeout after {} s", options.timeout.as_secs())),
        };
        let job = &jobs[r.index];
        done(r.index, ending, wall)?;
        let _ = std::fs::remove_file(&r.stderr);
        if !options.keep_runs {
            let _ = std::fs::remove_dir_all(&job.run_dir);
        }
        progress.inc(1);
        ran += 1;
    }
    Ok(ran)
}

/// Starts job `job`'s `corral run` (without figures) with `options`, its standard error into
/// a file beside its outcome.
fn start(
    corral: &Path,
    job: &TrialJob,
    index: usize,
    options: &TrialOptions,
) -> anyhow::Result<Running> {
    let stderr = job.result.with_extension("stderr");
    let log =
        std::fs::File::create(&stderr).with_context(|| format!("creating {}", stderr.display()))?;
    let mut cmd = Command::new(corral);
    cmd.arg("run")
        .arg(&job.scenario)
        .arg("--out")
        .arg(&job.run_dir)
        .args(["--seed", &job.seed.to_string()])
        .args(["--transport", &options.transport])
        .args(["--deadline-ms", &options.deadline_ms.to_string()])
        .arg("--no-figures")
        .args(&options.extra_args);
    if let Some(live) = options.live.as_ref().filter(|l| l.index == index) {
        cmd.args(&live.args);
    }
    if !options.full_trace {
        cmd.args(["--trace-every", &u64::MAX.to_string()]);
    }
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(log);
    // Its own process group, so that a Ctrl-C on the terminal reaches this sweep, which ends
    // the trials itself; SIGTERM if the sweep dies, on which `corral run` cleans up its run.
    let (child, pid) = spawn(cmd, 0, libc::SIGTERM, None)?;
    Ok(Running {
        index,
        child,
        pid,
        started: Instant::now(),
        stderr,
    })
}

/// The last non-empty line of the file at `path`, or a note that there is none.
fn last_line(path: &Path) -> String {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_else(|| "no message".into())
}
