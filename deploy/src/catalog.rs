//! The TOML files that ship inside corral (scenarios, experiments, stress profiles): each kind a
//! list of entries, looked up by name.

/// A built-in: its name, a one-line description, its TOML.
pub type BuiltIn = (&'static str, &'static str, &'static str);

/// The TOML of the entry of `list` named `name`, if there is one.
pub fn find(list: &[BuiltIn], name: &str) -> Option<&'static str> {
    list.iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, _, text)| *text)
}

/// The names in `list`, comma-separated (for messages).
pub fn names(list: &[BuiltIn]) -> String {
    list.iter()
        .map(|(name, _, _)| *name)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_built_in_is_found_by_its_whole_name_only() {
        let list: &[BuiltIn] = &[("delay", "a sweep", "x = 1"), ("loss", "another", "y = 2")];
        assert_eq!(find(list, "loss"), Some("y = 2"));
        assert_eq!(find(list, "los"), None);
        assert_eq!(names(list), "delay, loss");
    }
}
