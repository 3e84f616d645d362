//! A process's own peak resident set, as the kernel counts it for the program now running.
//!
//! The launcher's `wait4` reports `ru_maxrss`, which also counts the launcher's own pages that a
//! forked child maps between `fork` and `exec` (several MiB for a launcher holding a 500-robot
//! plan), so every process of a run reports its `VmHWM` itself when it ends.

/// `VmHWM` of this process in KiB (the peak resident set since `exec`), if `/proc` has it.
pub fn own_peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_vm_hwm(&status)
}

/// The line an agent process prints on its standard output when it ends cleanly.
pub fn report_line(kib: u64) -> String {
    format!("peak_rss_kib {kib}")
}

/// The KiB of a [`report_line`], if `line` is one.
pub fn parse_report_line(line: &str) -> Option<u64> {
    line.trim().strip_prefix("peak_rss_kib ")?.parse().ok()
}

fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_is_read_from_proc_and_survives_its_report_line() {
        let status = "Name:\tx\nVmPeak:\t  9000 kB\nVmHWM:\t    5484 kB\nVmRSS:\t 5000 kB\n";
        assert_eq!(parse_vm_hwm(status), Some(5484));
        assert_eq!(parse_vm_hwm("Name:\tx\n"), None);
        let own = own_peak_rss_kib().expect("Linux has /proc/self/status");
        assert!(own > 0);
        assert_eq!(parse_report_line(&report_line(own)), Some(own));
        assert_eq!(parse_report_line("ready"), None);
        assert_eq!(parse_report_line("peak_rss_kib lots"), None);
    }
}
