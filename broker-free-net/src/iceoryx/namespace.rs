//! One run's isolated iceoryx2 instance.
//!
//! Every file iceoryx2 creates starts with the config's `global.prefix`; a run gets the prefix
//! `corral_<run>.` so that two runs with different names never see each other's services. The
//! `.` cannot occur in a run name, so no run's prefix is the beginning of another's
//! (`corral_a.` vs `corral_a_b.`), and [`RunNamespace::remove_leftovers`] of one run never touches
//! another run's files.
//!
//! iceoryx2 by default scans all nodes for dead ones whenever a node is created or dropped or a
//! service is opened, which makes the start of N processes cost O(N²). A namespace turns those
//! scans off; instead the launcher removes the runs whose processes are all gone
//! ([`RunNamespace::remove_stale_runs`]) before it starts, and its own run's files
//! ([`RunNamespace::remove_leftovers`]) after the run (iceoryx2 leaves one `global_mgmt` file
//! per prefix behind even after a clean exit).

use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::Path as IceoryxPath;
use iceoryx2::prelude::{
    CallbackProgression, FileName, Node, NodeBuilder, NodeName, NodeState, SemanticString,
    ServiceName, SignalHandlingMode, ipc,
};

use super::IceoryxError;
use crate::run_name::invalid_run_name;

/// Where POSIX shared memory objects appear as files on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Where iceoryx2 keeps its other files for corral's runs: a directory on tmpfs.
const ROOT_DIR: &str = "/dev/shm/iceoryx2/";

/// The iceoryx2 node name of robot `id`'s agent process: how the world tells whether a robot's
/// process is still there.
pub fn agent_node_name(id: u32) -> String {
    format!("agent-{id}")
}

/// Connections to departed publishers a subscriber keeps until it has returned their samples.
const EXPIRED_CONNECTIONS: usize = 2;

/// How long opening a service waits for another process that is creating it (iceoryx2's
/// `creation_timeout`, 1 s by default). Creating takes microseconds, but while hundreds of
/// a run's processes start on two cores, a creator can be descheduled halfway for longer; only
/// a creator that died halfway makes an opener wait this long, and then fail.
pub const CREATION_TIMEOUT: Duration = Duration::from_secs(10);

/// One run's iceoryx2 instance: the config every node of the run uses, and the clean-up of the
/// run's files.
#[derive(Debug, Clone)]
pub struct RunNamespace {
    run: String,
    prefix: String,
    config: Config,
}

impl RunNamespace {
    /// The namespace of run `run`: a name [`invalid_run_name`] accepts. Pass a
    /// name unique on this machine (for instance with the launcher's process id in it).
    pub fn new(run: &str) -> Result<Self, IceoryxError> {
        let invalid = |reason| IceoryxError::InvalidRunName {
            name: run.to_string(),
            reason,
        };
        if let Some(reason) = invalid_run_name(run) {
            return Err(invalid(reason));
        }
        let prefix = format!("corral_{run}.");
        let mut config = Config::default();
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|_| invalid("not a valid iceoryx2 file name prefix"))?;
        // iceoryx2's own files (node monitors, service descriptions, event sockets) go to tmpfs
        // too: on a disk file system creating and syncing them dominates a run's start-up and
        // every subscription made while robots move.
        let root =
            IceoryxPath::new(ROOT_DIR.as_bytes()).map_err(|_| invalid("not a valid root path"))?;
        config.global.set_root_path(&root);
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        config.global.creation_timeout = CREATION_TIMEOUT;
        // Every subscriber keeps room for this many connections to publishers that went away
        // while it still held their samples; the default of 128 makes each subscription cost
        // 472 KiB of memory that is zeroed when it is made, and every receive walks the slots.
        // Our subscribers borrow at most EXPIRED_CONNECTIONS samples at once (the localization
        // two, a peer or the controls one), and a robot's publisher is only ever replaced by
        // one restart at a time.
        config
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
        Ok(RunNamespace {
            run: run.to_string(),
            prefix,
            config,
        })
    }

    /// The run's name.
    pub fn run(&self) -> &str {
        &self.run
    }

    /// The prefix of every file of this run, `corral_<run>.`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The iceoryx2 config every node of this run must use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// A node of this run named `name` (for instance `agent-7` or `world`). Signals keep their
    /// default action: a killed process leaves its files to [`RunNamespace::cleanup_dead_nodes`].
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, IceoryxError> {
        let node_name = NodeName::new(name).map_err(|e| IceoryxError::InvalidName {
            kind: "node",
            name: name.to_string(),
            reason: e.to_string(),
        })?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| IceoryxError::NodeCreation {
                node: name.to_string(),
                reason: e.to_string(),
            })
    }

    /// The service name `corral/<run>/<parts joined by '/'>`, e.g. `["peer", "7"]`.
    pub fn service_name(&self, parts: &[&str]) -> Result<ServiceName, IceoryxError> {
        let name = format!("corral/{}/{}", self.run, parts.join("/"));
        ServiceName::new(&name).map_err(|e| IceoryxError::InvalidName {
            kind: "service",
            name,
            reason: e.to_string(),
        })
    }

    /// Removes the resources of every dead node of this run (a process that was killed without
    /// cleaning up). Returns how many dead nodes were removed.
    pub fn cleanup_dead_nodes(&self) -> usize {
        self.remove_dead_nodes_named(|_| true)
    }

    /// Removes what the dead node `name` of this run left in the services it had open (its
    /// ports), so that a process starting again under that name can take its place. Called by
    /// a restarted robot for its own earlier process, which was killed between two ticks.
    pub fn remove_dead_node(&self, name: &str) {
        // Nothing removed: the caller's next step then fails with its reason.
        self.remove_dead_nodes_named(|n| n == Some(name));
    }

    /// Removes the resources of the dead nodes whose name (if readable) `wanted` accepts.
    /// Returns how many were removed; a failed listing removes nothing.
    fn remove_dead_nodes_named(&self, wanted: impl Fn(Option<&str>) -> bool) -> usize {
        let mut removed = 0;
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                let details = view.details();
                if wanted(details.as_ref().map(|d| d.name().as_str()))
                    && view.try_remove_stale_resources().is_ok()
                {
                    removed += 1;
                }
            }
            CallbackProgression::Continue
        });
        removed
    }

    /// How many nodes of this run are alive (their processes still hold their monitor lock).
    pub fn alive_nodes(&self) -> usize {
        let mut alive = 0;
        // A failed listing counts nobody, so a caller waiting for zero stops waiting.
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Alive(_) = state {
                alive += 1;
            }
            CallbackProgression::Continue
        });
        alive
    }

    /// The names of this run's nodes that are alive (their processes still hold their monitor
    /// lock). A process that ended, cleanly or not, has none.
    pub fn alive_node_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        // A failed listing names nobody: a caller then takes every node for gone, which a
        // caller that only asks about robots that already missed a deadline can afford.
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Alive(view) = &state
                && let Some(details) = view.details()
            {
                names.push(details.name().as_str().to_string());
            }
            CallbackProgression::Continue
        });
        names
    }

    /// The runs that left files in `/dev/shm`, found by their prefix, whatever their state.
    pub fn runs_with_files() -> Vec<String> {
        let mut runs: Vec<String> = std::fs::read_dir(SHM_DIR)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let rest = name.strip_prefix("corral_")?;
                rest.split_once('.').map(|(run, _)| run.to_string())
            })
            .collect();
        runs.sort();
        runs.dedup();
        runs
    }

    /// Removes what earlier runs that crashed left behind: for every run with files, no live
    /// node and for which `owner_alive` says no (e.g. its launcher has exited), all its files.
    /// They are deleted as plain files: iceoryx2's dead-node cleanup waits forever on a file
    /// that a process killed mid-creation left half made. Returns the runs removed.
    pub fn remove_stale_runs(owner_alive: impl Fn(&str) -> bool) -> Vec<String> {
        Self::runs_with_files()
            .into_iter()
            .filter(|run| !owner_alive(run))
            .filter(|run| {
                let Ok(ns) = RunNamespace::new(run) else {
                    return false;
                };
                ns.alive_nodes() == 0 && ns.remove_leftovers().is_ok()
            })
            .collect()
    }

    /// Deletes every file of this run in `/dev/shm` and under iceoryx2's root directory
    /// (`/dev/shm/iceoryx2/` for corral), and the directories that held them once they are empty.
    /// Call it after every process of the run has ended. Returns how many entries it removed.
    pub fn remove_leftovers(&self) -> io::Result<usize> {
        let mut removed = 0;
        for root in self.roots() {
            removed += self.sweep(&root, 0, &mut remove)?.removed;
        }
        Ok(removed)
    }

    /// Every file of this run that still exists in `/dev/shm` or under iceoryx2's root
    /// directory, each once (corral's iceoryx2 root is inside `/dev/shm`), sorted.
    pub fn leftover_files(&self) -> Vec<PathBuf> {
        let mut found = Vec::new();
        for root in self.roots() {
            // An unreadable directory has no files to report.
            let _ = self.sweep(&root, 0, &mut |path, is_dir| {
                if !is_dir {
                    found.push(path.to_path_buf());
                }
                Ok(false)
            });
        }
        found.sort();
        found.dedup();
        found
    }

    fn roots(&self) -> [PathBuf; 2] {
        [
            PathBuf::from(SHM_DIR),
            PathBuf::from(self.config.global.root_path().as_str()),
        ]
    }

    /// Walks `dir`, at `depth` below a root, without following links, and calls
    /// `visit(path, is_dir)` for every file whose name starts with the prefix and for every
    /// directory below the top level that held such a file and is now empty (a node's directory;
    /// shared directories such as `services/` stay). `visit` returns whether it removed the entry.
    fn sweep(
        &self,
        dir: &Path,
        depth: usize,
        visit: &mut dyn FnMut(&Path, bool) -> io::Result<bool>,
    ) -> io::Result<Swept> {
        let entries = match std::fs::read_dir(dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Swept::default()),
            Err(e) => return Err(e),
        };
        let mut swept = Swept::default();
        for entry in entries {
            let entry = entry?;
            let path = entry.path();
            if entry.file_type()?.is_dir() {
                let inner = self.sweep(&path, depth + 1, visit)?;
                swept.removed += inner.removed;
                if inner.own && depth >= 1 && is_empty_dir(&path) && visit(&path, true)? {
                    swept.removed += 1;
                }
            } else if entry
                .file_name()
                .to_string_lossy()
                .starts_with(&self.prefix)
            {
                swept.own = true;
                if visit(&path, false)? {
                    swept.removed += 1;
                }
            }
        }
        Ok(swept)
    }
}

/// What `RunNamespace::sweep` found in one directory.
#[derive(Default)]
struct Swept {
    /// The directory held a file of this run.
    own: bool,
    /// Entries removed in and below it.
    removed: usize,
}

fn remove(path: &Path, is_dir: bool) -> io::Result<bool> {
    let result = if is_dir {
        std::fs::remove_dir(path)
    } else {
        std::fs::remove_file(path)
    };
    match result {
        Ok(()) => Ok(true),
        // Removed meanwhile by iceoryx2 itself, or (a directory) refilled: nothing to do.
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(_) if is_dir => Ok(false),
        Err(e) => Err(e),
    }
}

fn is_empty_dir(path: &Path) -> bool {
    std::fs::read_dir(path)
        .map(|mut entries| entries.next().is_none())
        .unwrap_or(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_names_are_checked() {
        assert!(RunNamespace::new("run-1_a").is_ok());
        assert!(RunNamespace::new("a".repeat(24).as_str()).is_ok());
        for bad in ["", "Run", "a.b", "a/b", "a b", "ä", &"a".repeat(25)] {
            assert!(
                matches!(
                    RunNamespace::new(bad),
                    Err(IceoryxError::InvalidRunName { .. })
                ),
                "{bad:?} was accepted"
            );
        }
    }

    #[test]
    fn no_prefix_begins_another() {
        let a = RunNamespace::new("a").unwrap();
        let ab = RunNamespace::new("a_b").unwrap();
        assert!(!ab.prefix().starts_with(a.prefix()));
        assert_eq!(a.config().global.prefix.as_str(), "corral_a.");
        assert!(!a.config().global.node.cleanup_dead_nodes_on_creation);
        assert!(!a.config().global.node.cleanup_dead_nodes_on_destruction);
        assert!(!a.config().global.service.cleanup_dead_nodes_on_open);
    }
}
