//! A run's name: part of every iceoryx2 file name and every Zenoh key expression of the run, so
//! one rule for both back ends.

/// The longest run name: iceoryx2's file names are short, and the prefix is part of each.
pub const MAX_RUN_NAME_LEN: usize = 24;

/// Why `run` cannot name a run, if it cannot: a name is 1 to [`MAX_RUN_NAME_LEN`] characters of
/// `[a-z0-9_-]`, which no file-name separator or key-expression operator is among.
pub fn invalid_run_name(run: &str) -> Option<&'static str> {
    if run.is_empty() {
        Some("empty")
    } else if run.len() > MAX_RUN_NAME_LEN {
        Some("longer than 24 characters")
    } else if !run
        .bytes()
        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
    {
        Some("only a-z, 0-9, '_' and '-' are allowed")
    } else {
        None
    }
}
