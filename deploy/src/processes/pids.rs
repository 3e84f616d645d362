//! `DIR/pids.json`: which process is which robot, while a run through processes is live, so that
//! a user can find robot 5's process (to watch it, or to kill it by hand):
//!
//! ```json
//! {"run":"r1f2e-3a4b","state":"running","launcher":4100,"world":4101,"robots":{"0":4102,"5":4107}}
//! ```
//!
//! `robots` maps each robot id to the pid of its live process; a robot without one (not joined
//! yet, killed by a fault, found crashed) is not listed. `state` is `starting` until the world
//! reports every robot present from the start connected, then `running` (the ticks have begun).
//! The launcher writes the file once the world and those robots are started and again whenever
//! that changes: the run starts ticking, a robot is killed by a fault, found crashed, restarted
//! or joins. Each write goes to `pids.json.tmp`, then is renamed over `pids.json`, so a reader
//! sees the old file or the new one, never half of one.
//!
//! The file is removed when the run ends, because its pids then name nothing of the run (the
//! kernel may give them to other processes): also when the launcher is interrupted (SIGINT,
//! SIGTERM). Only a launcher ended by SIGKILL leaves it behind, naming processes that died with
//! it.

use std::collections::BTreeMap;
use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use anyhow::Context;
use serde::Serialize;

use super::interrupt::PIDS_PATH;

/// Where a run stands, as `pids.json` tells it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum RunState {
    /// The processes are starting and connecting.
    Starting,
    /// The world is ticking.
    Running,
}

/// The contents of `pids.json`.
#[derive(Serialize)]
struct Contents<'a> {
    run: &'a str,
    state: RunState,
    launcher: u32,
    world: i32,
    robots: &'a BTreeMap<u32, i32>,
}

/// A run's `pids.json`: written by [`PidFile::write`], removed when dropped.
pub(super) struct PidFile {
    path: PathBuf,
    temporary: PathBuf,
    run: String,
    world: i32,
}

impl PidFile {
    /// The pid file of run `run` in `dir`, whose world process is `world`; also hands its path
    /// to the interrupt handler, which removes it.
    pub(super) fn new(dir: &Path, run: &str, world: i32) -> PidFile {
        let path = dir.join("pids.json");
        if let Ok(c_path) = CString::new(path.as_os_str().as_bytes()) {
            // Kept for the life of the process: the handler may read it at any time. One path
            // of a few bytes per run.
            PIDS_PATH.store(c_path.into_raw(), Ordering::SeqCst);
        }
        PidFile {
            temporary: dir.join("pids.json.tmp"),
            path,
            run: run.to_string(),
            world,
        }
    }

    /// Replaces the file with `robots` (robot id → pid of its live process) in `state`.
    pub(super) fn write(&self, state: RunState, robots: &BTreeMap<u32, i32>) -> anyhow::Result<()> {
        let contents = Contents {
            run: &self.run,
            state,
            launcher: std::process::id(),
            world: self.world,
            robots,
        };
        let text = serde_json::to_string(&contents)? + "\n";
        std::fs::write(&self.temporary, text)
            .with_context(|| format!("writing {}", self.temporary.display()))?;
        std::fs::rename(&self.temporary, &self.path)
            .with_context(|| format!("replacing {}", self.path.display()))
    }
}

impl Drop for PidFile {
    fn drop(&mut self) {
        PIDS_PATH.store(std::ptr::null_mut(), Ordering::SeqCst);
        let _ = std::fs::remove_file(&self.path);
        let _ = std::fs::remove_file(&self.temporary);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pid_file_maps_robots_to_pids_is_replaced_whole_and_removed_when_dropped() {
        let dir = std::env::temp_dir().join(format!("corral-pids-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = PidFile::new(&dir, "r1-2", 41);
        let read = || -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(dir.join("pids.json")).unwrap()).unwrap()
        };
        file.write(RunState::Starting, &BTreeMap::from([(0, 42), (5, 47)]))
            .unwrap();
        let json = read();
        assert_eq!(json["state"], "starting");
        assert_eq!(
            (json["run"].as_str(), json["world"].as_i64()),
            (Some("r1-2"), Some(41))
        );
        assert_eq!(
            json["launcher"].as_u64(),
            Some(u64::from(std::process::id()))
        );
        assert_eq!(json["robots"]["5"].as_i64(), Some(47));
        file.write(RunState::Running, &BTreeMap::from([(0, 42)]))
            .unwrap();
        let json = read();
        assert_eq!(json["state"], "running");
        assert!(
            json["robots"].get("5").is_none(),
            "a robot without a process is not listed"
        );
        assert!(
            !dir.join("pids.json.tmp").exists(),
            "the temporary file was renamed"
        );
        drop(file);
        assert!(!dir.join("pids.json").exists());
        assert!(PIDS_PATH.load(Ordering::SeqCst).is_null());
        std::fs::remove_dir(&dir).unwrap();
    }
}
