//! A process's own memory, as it reports it when it ends: its peak resident set and its
//! proportional set.
//!
//! The resident set counts every page the process maps, also the pages every process of a run
//! shares (the program's code, the C library, the shared memory of the services it opened); the
//! proportional set (`Pss`) divides each shared page among the processes that map it, so summed
//! over a run's processes it is the memory the run takes.
//!
//! The launcher's `wait4` reports `ru_maxrss`, which also counts the launcher's own pages that a
//! forked child maps between `fork` and `exec` (several MiB for a launcher holding a 500-robot
//! plan), so every process of a run reports its memory itself when it ends.

/// What a process reports of its memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MemoryReport {
    /// `VmHWM` in KiB: the peak resident set since `exec`.
    pub peak_rss_kib: u64,
    /// `Pss` in KiB when the report was taken, if the kernel shows it (`smaps_rollup`).
    pub pss_kib: Option<u64>,
}

impl MemoryReport {
    /// This process's report now, if `/proc` has its peak resident set.
    pub fn own() -> Option<MemoryReport> {
        Some(MemoryReport {
            peak_rss_kib: own_peak_rss_kib()?,
            pss_kib: own_pss_kib(),
        })
    }

    /// The line an agent process prints on its standard output when it ends cleanly.
    pub fn line(&self) -> String {
        match self.pss_kib {
            Some(pss) => format!("peak_rss_kib {} pss_kib {pss}", self.peak_rss_kib),
            None => format!("peak_rss_kib {}", self.peak_rss_kib),
        }
    }

    /// The report of a [`MemoryReport::line`], if `line` is one.
    pub fn parse(line: &str) -> Option<MemoryReport> {
        let mut words = line.split_whitespace();
        if words.next()? != "peak_rss_kib" {
            return None;
        }
        let peak_rss_kib = words.next()?.parse().ok()?;
        let pss_kib = match (words.next(), words.next(), words.next()) {
            (None, _, _) => None,
            (Some("pss_kib"), Some(kib), None) => Some(kib.parse().ok()?),
            _ => return None,
        };
        Some(MemoryReport {
            peak_rss_kib,
            pss_kib,
        })
    }
}

/// `VmHWM` of this process in KiB (the peak resident set since `exec`), if `/proc` has it.
fn own_peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    kib_field(&status, "VmHWM:")
}

/// `Pss` of this process in KiB now, if `/proc` has it.
fn own_pss_kib() -> Option<u64> {
    let rollup = std::fs::read_to_string("/proc/self/smaps_rollup").ok()?;
    kib_field(&rollup, "Pss:")
}

/// The number of the first line of `text` that starts with `name` (`/proc`'s `Name:  123 kB`).
fn kib_field(text: &str, name: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_is_read_from_proc_and_survives_its_line() {
        let status = "Name:\tx\nVmPeak:\t  9000 kB\nVmHWM:\t    5484 kB\nVmRSS:\t 5000 kB\n";
        assert_eq!(kib_field(status, "VmHWM:"), Some(5484));
        assert_eq!(kib_field("Name:\tx\n", "VmHWM:"), None);
        let rollup = "Rss:  8536 kB\nPss:   1735 kB\nPss_Dirty:  1711 kB\n";
        assert_eq!(kib_field(rollup, "Pss:"), Some(1735));

        let own = MemoryReport::own().expect("Linux has /proc/self/status");
        let pss = own.pss_kib.expect("Linux has /proc/self/smaps_rollup");
        // A process's share of its pages is at most all of them, and it holds some alone.
        assert!(0 < pss && pss <= own.peak_rss_kib, "{own:?}");
        assert_eq!(MemoryReport::parse(&own.line()), Some(own));
        let without_pss = MemoryReport {
            pss_kib: None,
            ..own
        };
        assert_eq!(MemoryReport::parse(&without_pss.line()), Some(without_pss));
        for not_a_report in [
            "ready",
            "peak_rss_kib lots",
            "peak_rss_kib 12 pss_kib",
            "peak_rss_kib 12 pss_kib x",
            "peak_rss_kib 12 rss 3",
            "peak_rss_kib 12 pss_kib 3 more",
        ] {
            assert_eq!(MemoryReport::parse(not_a_report), None, "{not_a_report}");
        }
    }
}
