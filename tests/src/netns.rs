//! Two hosts on one machine for tests: two network namespaces joined by a veth pair, made with
//! iproute2 and removed (with every process left in them) when dropped, however the test ends.

use std::process::Command;

/// The pair's addresses: the first namespace's end and the second's, on a /24 of their own.
pub const ADDRESSES: [&str; 2] = ["10.77.0.1", "10.77.0.2"];

/// Two namespaces, `names[0]` at [`ADDRESSES`]`[0]` and `names[1]` at [`ADDRESSES`]`[1]`.
pub struct TwoHosts {
    /// The namespaces' names.
    pub names: [String; 2],
    /// What `tc netem` added to the link, or why nothing was.
    pub delay: Result<String, String>,
    /// The veth pair's ends.
    ends: [String; 2],
}

/// Runs `ip ARGS`, returning its error output on failure.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip cannot be started: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl TwoHosts {
    /// Makes the namespaces `corral-<label>-a-<pid>` and `…-b-<pid>` joined by a veth pair, with
    /// `delay_ms` of `tc netem` delay each way where netem is available. Fails with the reason
    /// where namespaces cannot be made (not root, no iproute2).
    pub fn make(label: &str, delay_ms: u32) -> Result<TwoHosts, String> {
        let pid = std::process::id();
        let names = ["a", "b"].map(|side| format!("corral-{label}-{side}-{pid}"));
        let ends = [format!("cv{pid}a"), format!("cv{pid}b")];
        // Made first, so that whatever fails below is undone when it is dropped.
        let mut hosts = TwoHosts {
            names: names.clone(),
            delay: Err(String::new()),
            ends: ends.clone(),
        };
        for name in &names {
            ip(&["netns", "add", name])?;
        }
        ip(&[
            "link", "add", &ends[0], "type", "veth", "peer", "name", &ends[1],
        ])?;
        for i in 0..2 {
            ip(&["link", "set", &ends[i], "netns", &names[i]])?;
            let address = format!("{}/24", ADDRESSES[i]);
            ip(&["-n", &names[i], "addr", "add", &address, "dev", &ends[i]])?;
            ip(&["-n", &names[i], "link", "set", &ends[i], "up"])?;
            ip(&["-n", &names[i], "link", "set", "lo", "up"])?;
        }
        let delay = format!("{delay_ms}ms");
        let netem = (0..2).try_for_each(|i| {
            let out = Command::new("tc")
                .args([
                    "-n", &names[i], "qdisc", "add", "dev", &ends[i], "root", "netem",
                ])
                .args(["delay", &delay])
                .output()
                .map_err(|e| format!("tc cannot be started: {e}"))?;
            match out.status.success() {
                true => Ok(()),
                false => Err(String::from_utf8_lossy(&out.stderr).trim().to_string()),
            }
        });
        hosts.delay = netem.map(|()| format!("{delay} each way"));
        Ok(hosts)
    }

    /// A command running `program` inside namespace `host` (0 or 1).
    pub fn command(&self, host: usize, program: &std::path::Path) -> Command {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.names[host]]).arg(program);
        cmd
    }

    /// The processes inside namespace `host`.
    pub fn processes(&self, host: usize) -> Vec<u32> {
        let out = Command::new("ip")
            .args(["netns", "pids", &self.names[host]])
            .output();
        out.map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect()
        })
        .unwrap_or_default()
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for host in 0..2 {
            for pid in self.processes(host) {
                // SAFETY: killing a process this test started inside its own namespace.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            }
        }
        // Deleting a namespace deletes its end of the veth pair, and so the pair; a pair not
        // moved into them yet is deleted here.
        for name in &self.names {
            let _ = ip(&["netns", "del", name]);
        }
        let _ = ip(&["link", "del", &self.ends[0]]);
    }
}
