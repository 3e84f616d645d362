//! Helpers for corral's whole-run tests: find (and if needed build) the binaries, run them,
//! and give each test its own scratch directory that is removed afterwards.

pub mod netns;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The directory the workspace's binaries of this test's profile are in: the one this test
/// executable is in, `target/<profile>/deps/…` (`debug` for the dev profile, `release`, `ci`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable has a path");
    exe.ancestors()
        .nth(2)
        .expect("tests run from target/<profile>/deps")
        .to_path_buf()
}

/// The cargo profile whose binaries are in [`profile_dir`]: its directory's name, but `dev` for
/// `debug`.
fn profile() -> String {
    let dir = profile_dir();
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("debug");
    match name {
        "debug" => "dev".to_string(),
        other => other.to_string(),
    }
}

/// The path of workspace binary `name`, built once per test process with the test's profile.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--quiet", "--workspace", "--bins"]);
        // What cargo set for this test (its package's name, manifest, output directory): build
        // scripts that watch these variables (ring's does) would otherwise be run again, and
        // everything above them rebuilt, as if the workspace had changed.
        for (key, _) in std::env::vars_os() {
            let key = key.to_string_lossy();
            let set_for_test = [
                "CARGO_PKG_",
                "CARGO_MANIFEST_",
                "CARGO_BIN_",
                "CARGO_CRATE_",
            ]
            .iter()
            .any(|p| key.starts_with(p))
                || ["CARGO_PRIMARY_PACKAGE", "CARGO_TARGET_TMPDIR", "OUT_DIR"].contains(&&*key);
            if set_for_test {
                cmd.env_remove(&*key);
            }
        }
        cmd.args(["--profile", &profile()]);
        let status = cmd.status().expect("cargo can be started");
        assert!(status.success(), "building the workspace's binaries failed");
    });
    profile_dir().join(name)
}

/// The program `name` in the directory of the running executable (the test binaries' helpers
/// find `rogue-hang` this way).
pub fn next_to_this_program(name: &str) -> Option<PathBuf> {
    Some(std::env::current_exe().ok()?.parent()?.join(name))
}

/// Replaces this process (test peer `me`) with `name`, found next to it, run with the same
/// arguments and standard streams and with `env` added to its environment. Returns only if that
/// failed, with the reason printed.
pub fn become_sibling(me: &str, name: &str, env: &[(&str, &str)]) -> std::process::ExitCode {
    use std::os::unix::process::CommandExt;
    let Some(program) = next_to_this_program(name) else {
        eprintln!("{me}: cannot locate {name}");
        return std::process::ExitCode::FAILURE;
    };
    let error = Command::new(&program)
        .args(std::env::args_os().skip(1))
        .envs(env.iter().copied())
        .exec();
    eprintln!("{me}: starting {}: {error}", program.display());
    std::process::ExitCode::FAILURE
}

/// The pids of the processes whose command line mentions `needle` (a run's name: every agent's
/// command line holds it).
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    broker_free_net::iceoryx::process_ids()
        .into_iter()
        .filter(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(needle))
        })
        .collect()
}

/// Runs `corral` with `args` and returns its output.
pub fn corral(args: &[&str]) -> Output {
    Command::new(binary("corral"))
        .args(args)
        .output()
        .expect("corral can be started")
}

/// Runs `corral run SCENARIO --out OUT --seed SEED --transport TRANSPORT EXTRA…`, asserts that
/// it succeeded and returns its `summary.json`.
pub fn run_scenario(
    scenario: &str,
    seed: &str,
    transport: &str,
    extra: &[&str],
    out: &Path,
) -> serde_json::Value {
    let out_arg = out.to_str().expect("a UTF-8 path");
    let mut args = vec![
        "run",
        scenario,
        "--out",
        out_arg,
        "--seed",
        seed,
        "--transport",
        transport,
    ];
    args.extend_from_slice(extra);
    let o = corral(&args);
    assert!(
        o.status.success(),
        "corral run {scenario} ({transport}) failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

/// Polls `done` every 20 ms for at most `limit`; returns whether it became true.
pub fn eventually(limit: std::time::Duration, mut done: impl FnMut() -> bool) -> bool {
    let start = std::time::Instant::now();
    while start.elapsed() < limit {
        if done() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    done()
}

/// Process tests of one test binary run one at a time: each starts dozens of processes on a
/// 2-core machine, and a robot only slow because another test took the cores would change
/// what is measured. Hold the guard for the test's length.
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// A scratch directory, removed when dropped.
pub struct Scratch(PathBuf);

impl Scratch {
    /// A new empty directory named after `label`.
    pub fn new(label: &str) -> Scratch {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("corral-test-{}-{label}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch directory can be created");
        Scratch(dir)
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside it.
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }

    /// Writes `text` (a scenario, say) to the file `name` inside it and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.join(name);
        std::fs::write(&path, text).expect("a file in the scratch directory can be written");
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Reads `summary.json` from a run directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json exists");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// The link model's counts in a summary's `net` (or `net.grape`) object: (sent, delivered,
/// dropped, duplicated, congested, in flight).
pub fn link_counts(net: &serde_json::Value) -> [u64; 6] {
    let keys = [
        "sent",
        "delivered",
        "dropped",
        "duplicated",
        "congested",
        "in_flight",
    ];
    keys.map(|key| (net[key].as_u64()).unwrap_or_else(|| panic!("{key} is not a count in {net}")))
}

/// The run name the launcher gave a run, from the world's plan in its output directory.
pub fn run_name(out: &Path) -> String {
    let text = std::fs::read_to_string(out.join("world_plan.json")).expect("world_plan.json");
    let plan: serde_json::Value = serde_json::from_str(&text).expect("world_plan.json is JSON");
    plan["run"]
        .as_str()
        .expect("the plan names its run")
        .to_string()
}

/// Files of run `run` left in /dev/shm (iceoryx2's root is /dev/shm/iceoryx2 for corral) or, from an
/// older layout, under /tmp/iceoryx2.
pub fn leftovers(run: &str) -> Vec<String> {
    shared_memory_files_starting(&format!("corral_{run}."))
}

/// Files whose names start with `prefix` in /dev/shm (with iceoryx2's root inside it) or under
/// /tmp/iceoryx2: `corral_r<pid in hex>-` names those of every run a launcher of that pid made.
pub fn shared_memory_files_starting(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut dirs = vec![
        std::path::PathBuf::from("/dev/shm"),
        std::path::PathBuf::from("/tmp/iceoryx2"),
    ];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let path = e.path();
            if path.is_dir() {
                dirs.push(path);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(path.display().to_string());
            }
        }
    }
    found
}

/// Asserts that the run through processes written to `processes` left nothing of itself behind
/// (no file in /dev/shm, no process holding its clock segment) and wrote the `trace.csv` of the
/// in-process reference written to `reference`, byte for byte.
pub fn assert_processes_match_the_reference(processes: &Path, reference: &Path) {
    let run = run_name(processes);
    assert!(leftovers(&run).is_empty(), "files of run {run} left");
    assert!(
        clock_holders(&run).is_empty(),
        "run {run}'s clock still held"
    );
    let trace = |dir: &Path| std::fs::read(dir.join("trace.csv")).expect("trace.csv");
    assert!(
        trace(processes) == trace(reference),
        "trace.csv through processes differs from the reference"
    );
}

/// The name under which run `run`'s clock segment (a memfd) shows in `/proc`.
fn clock_segment_name(run: &str) -> String {
    format!("/memfd:corral-clock-{run} ")
}

/// The processes that still hold run `run`'s clock segment, as a descriptor or a mapping. The
/// segment has no file anywhere: it exists as long as one of them does.
pub fn clock_holders(run: &str) -> Vec<u32> {
    let name = clock_segment_name(run);
    let pids = broker_free_net::iceoryx::process_ids().into_iter();
    pids.filter(|pid| {
        let maps = std::fs::read_to_string(format!("/proc/{pid}/maps")).unwrap_or_default();
        let fds = std::fs::read_dir(format!("/proc/{pid}/fd"))
            .into_iter()
            .flatten();
        maps.contains(&name)
            || fds.flatten().any(|fd| {
                std::fs::read_link(fd.path())
                    .is_ok_and(|to| format!("{} ", to.display()).starts_with(&name))
            })
    })
    .collect()
}

/// The inode of the clock segment process `pid` has mapped, and the run it was made for, if it
/// has mapped one.
pub fn mapped_clock_segment(pid: u32) -> Option<(u64, String)> {
    let maps = std::fs::read_to_string(format!("/proc/{pid}/maps")).ok()?;
    maps.lines().find_map(|line| {
        // address perms offset device inode path
        let fields: Vec<&str> = line.split_whitespace().collect();
        let run = fields.get(5)?.strip_prefix("/memfd:corral-clock-")?;
        Some((fields.get(4)?.parse().ok()?, run.to_string()))
    })
}

/// One row of `trace.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceRow {
    /// Simulated time (s).
    pub t: f64,
    /// Robot id.
    pub robot: u32,
    /// `target`, `leader` or `follower`.
    pub role: String,
    /// Position (m).
    pub position: [f64; 2],
    /// Cluster, -1 for none.
    pub cluster: i32,
}

/// Every row of a run's `trace.csv`.
pub fn trace_rows(dir: &Path) -> Vec<TraceRow> {
    let text = std::fs::read_to_string(dir.join("trace.csv")).expect("trace.csv exists");
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().expect("a number in trace.csv");
            TraceRow {
                t: num(0),
                robot: f[1].parse().expect("a robot id"),
                role: f[2].to_string(),
                position: [num(3), num(4)],
                cluster: f[7].parse().expect("a cluster"),
            }
        })
        .collect()
}
